"""Captured friction QPs (issue 14): the final staggered pass's friction problem of a column
collapse at several resolutions, saved as plain arrays so that solvers can be compared on the
same problems (``bench_friction_solvers.py``).

    python benchmarks/friction_qps.py --dim 2 --cells 25 50 100 --time 0.15 [--out runs/qps]

A problem is the QP over the unknowns of positive bound (the support S, see
``friction.SupportOperator``), in scaled units:

    minimise  f(x) = 1/2 ||q_p + G x||^2  over x in K,

G = (D2 B)_S restricted to the faces it reaches (CSR, faces x unknowns; ``rows``: those faces'
indices into the grid's faces, axis 0's first, each axis C-ordered), q_p the flux with the
pressure impulse on those faces, K the product of n_balls balls |x_c| <= m_c of ball_k
components (unknown c + j n_balls, j < ball_k; ball_k = 0: the box yield set, then the first
3 n_balls unknowns are 3D traceless triples, or none in 2D) and the intervals |x_i| <= m_i of
the remaining unknowns. x0 is the step's warm start (the previous pass's stress).

The scene is the suite's collapse (``suite._collapse``: a 0.5 x 1.0 m column in 2D, 0.2 x 0.2 x
0.4 m in 3D, alpha 0.5) scaled so that the column is ``cells`` cells wide; it is stepped to
``time`` seconds (mid-collapse: the sand flows over most of the column and stands at rest in
its core), and the last step's final pass is kept. Files: ``qp_{dim}d_{cells}.npz``.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import sandflow  # noqa: F401  (first: it asks for single-threaded BLAS before NumPy loads)
import numpy as np
import scipy.sparse as sp

from sandflow.solver import friction as friction_module
from sandflow.scene import parse_scene
from sandflow.simulation import build
from sandflow.solver.step import step, time_step

ROOT = Path(__file__).resolve().parent.parent


def collapse_scene(dim: int, cells: int, yield_set: str = "cone") -> dict:
    """The suite's column collapse with the column ``cells`` cells wide (2D: 0.5 x 1.0 m in a
    2.56 x 1.28 m box; 3D: 0.2 x 0.2 x 0.4 m in a 0.64 x 0.64 x 0.48 m box, in a corner)."""
    if dim == 2:
        size, width, column = [2.56, 1.28], 0.5, [0.5, 1.0]
    else:
        size, width, column = [0.64, 0.64, 0.48], 0.2, [0.2, 0.2, 0.4]
    return {"domain": {"size": size, "cell_size": width / cells},
            "material": {"alpha": 0.5, "yield": yield_set},
            "time": {"end": 100.0},
            "sand": [{"shape": "box", "min": [0.0] * dim, "max": column}]}


def capture(dim: int, cells: int, t_end: float, yield_set: str = "cone") -> dict:
    """Step the collapse to t_end and return the last step's final friction QP (module
    docstring) as a dict of arrays, with the step's own solve statistics."""
    model, state = build(parse_scene(collapse_scene(dim, cells, yield_set)))
    calls = []
    original = friction_module.FrictionProblem.solve

    def recording(self, q_p, alpha, p_cell, p_wall, x0, *, tol, rtol=0.0, max_iter,
                  coupled=None, **kw):
        bounds = []
        res, q = original(self, q_p, alpha, p_cell, p_wall, x0, tol=tol, rtol=rtol,
                          max_iter=max_iter, coupled=coupled, bounds_out=bounds, **kw)
        calls.append((self, [np.array(a) for a in q_p], bounds[0], np.array(x0), res, rtol))
        return res, q

    friction_module.FrictionProblem.solve = recording
    t = 0.0
    steps = 0
    try:
        while t < t_end - 1e-12:
            calls.clear()
            dt = time_step(model, state, t_end - t)
            step(model, state, dt)
            t += dt
            steps += 1
    finally:
        friction_module.FrictionProblem.solve = original
    problem, q_p, m, x0, res, rtol = calls[-1]
    support = np.flatnonzero(m > 0)
    g = problem.matrix[:, support].tocsr()
    rows = np.flatnonzero(np.diff(g.indptr))
    g = g[rows]
    q_flat = np.concatenate([a.ravel() for a in q_p])[rows]
    k = problem.ball_k
    n_cells_sets = problem._n_cells_sets()
    n_balls = problem._n_sets(m[:n_cells_sets])
    return {"indptr": g.indptr.astype(np.int64), "indices": g.indices.astype(np.int64),
            "data": g.data, "shape": np.array(g.shape), "q_p": q_flat, "rows": rows,
            "m": m[support], "x0": np.asarray(x0)[support], "ball_k": np.array(k),
            "n_balls": np.array(n_balls), "dim": np.array(dim), "cells": np.array(cells),
            "time": np.array(t), "steps": np.array(steps), "dt": np.array(dt),
            "grid": np.array(problem.mask.grid.shape), "rtol": np.array(rtol),
            "step_iterations": np.array(res.iterations), "step_residual": np.array(res.residual),
            "lipschitz": np.array(problem.lipschitz)}


def load(path) -> dict:
    with np.load(path) as z:
        qp = {k: z[k] for k in z.files}
    qp["G"] = sp.csr_matrix((qp["data"], qp["indices"], qp["indptr"]), shape=tuple(qp["shape"]))
    return qp


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dim", type=int, default=2, choices=(2, 3))
    ap.add_argument("--cells", type=int, nargs="+", default=[25, 50, 100])
    ap.add_argument("--time", type=float, default=0.15, help="simulated time [s]")
    ap.add_argument("--yield", dest="yield_set", default="cone", choices=("cone", "box"))
    ap.add_argument("--out", default=str(ROOT / "runs" / "qps"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for cells in args.cells:
        t0 = time.perf_counter()
        qp = capture(args.dim, cells, args.time, args.yield_set)
        name = out / f"qp_{args.dim}d_{cells}{'' if args.yield_set == 'cone' else '_box'}.npz"
        np.savez(name, **qp)
        print(f"{name.name}: grid {tuple(qp['grid'])}, {qp['steps']} steps to {qp['time']:.3f} s, "
              f"{qp['m'].size} unknowns ({qp['n_balls']} balls), {qp['shape'][0]} faces; the "
              f"step's final pass: {qp['step_iterations']} iterations to residual "
              f"{qp['step_residual']:.2e}; {time.perf_counter() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
