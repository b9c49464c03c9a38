"""Does the cone hold slopes steeper than its static bound asin(mu)? (validation, issue 13)

In 2D the cone sqrt(J2) <= mu p (mu = sqrt(3/2) alpha) cannot hold an infinite slope steeper
than asin(mu) (lower-bound theorem; validation/theory.py, cone_static). This cuts the wedge of
validation/scenes/repose_wedge_2d.toml (crest 0.2 m, h = 0.01 m, PIC) at beta and lets it stand
for 1 s; a column that changed by less than one cell counts as standing (validation.repose.wedge).
Both yield sets at the same alpha.

    PYTHONPATH=src .venv/bin/python dev/probes/cone_static_bound.py      # ALPHA=0.3 BETAS=20,24,28,32

Measured (src d3b8d58, alpha = 0.3, mu = 0.367, asin(mu) = 21.6 deg; box static bound 23.2):
    cone beta = 20 / 24 / 28 / 32: max column change 0.28 / 0.44 / 2.10 / 3.67 cells
    box  beta = 20 / 24 / 28 / 32: max column change 0.32 / 0.84 / 3.03 / 4.79 cells
so the cone stands at 24 deg, 2.4 deg above asin(mu), and the poured cone heap at alpha = 0.3
settles at 27.6 deg (validation report, repose: pour PIC), 6 deg above it. Not explained.
"""
import math
import os
import sys

import numpy as np

sys.path.insert(0, ".")
from sandflow.simulation import advance, build  # noqa: E402
from sandflow.solver.state import State  # noqa: E402
from sandflow.measures import column_heights  # noqa: E402
from validation.common import scene  # noqa: E402

ALPHA = float(os.environ.get("ALPHA", "0.3"))
BETAS = [float(b) for b in os.environ.get("BETAS", "20,24,28,32").split(",")]

mu = math.sqrt(1.5) * ALPHA
print(f"alpha = {ALPHA}, mu = {mu:.3f}, asin(mu) = "
      f"{math.degrees(math.asin(min(mu, 1))):.1f} deg, atan(mu) = {math.degrees(math.atan(mu)):.1f}")
for ys in ("cone", "box"):
    for beta in BETAS:
        sc = scene("repose_wedge_2d", [f"material.alpha={ALPHA}", "solver.flip_ratio=0",
                                       f"material.yield={ys}"])
        model, state = build(sc)
        assert model.material.yield_set == ys
        h = model.grid.cell_size
        xc = sc.size[0] / 2
        keep = state.x[:, 1] <= 0.2 - np.abs(state.x[:, 0] - xc) * math.tan(math.radians(beta))
        state = State(x=np.ascontiguousarray(state.x[keep]), v=np.ascontiguousarray(state.v[keep]),
                      m=state.m[keep].copy())
        H0 = column_heights(model, state)
        advance(model, state, 1.0)
        H1 = column_heights(model, state)
        v = np.linalg.norm(state.v, axis=1)
        print(f"{ys} beta = {beta:g}: max column change {np.abs(H1 - H0).max() / h:.2f} cells, "
              f"crest drop {(H0.max() - H1.max()) / h:.2f} cells, v99 {np.quantile(v, 0.99):.4f} m/s",
              flush=True)
