"""Many runs of a scene on Dask distributed: sweeps over scene keys (``cases``, ``runner``) and
the calibration of a key to a measured target. Dask is imported only when a sweep runs."""
