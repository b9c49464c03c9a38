"""Validation of sandflow against experiments and theory (issue 4).

``python -m validation.run_all`` (``make validate``) runs every case, writes
``docs/validation/README.md`` and the plots it refers to. Each case is a scene file under
``validation/scenes/`` and an analysis module named after the experiment or the property it
checks (``repose``, ``lube2005_collapse``, ``hydrostatics``, ``archimedes``, ``invariance``,
``convergence``, ...).
The theory the cases are compared with is in ``theory``.
"""
