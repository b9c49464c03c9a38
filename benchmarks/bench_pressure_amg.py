"""The pressure QP against multigrid Poisson solves of the same active size (issue 6).

    python benchmarks/bench_pressure_amg.py [--dim 2|3] [--steps N] [--repeats R]

Runs a column collapse (the `suite.py` scenes: 2D 256 x 128 or 3D 32^3 cells, alpha 0.5) for N
steps, keeps the pressure problems of the last step (all staggered passes), and times, in the
same process and alternating R times (fastest kept):

* sandflow's MPRGP on each problem from its warm start, as the step solved it, and from zero;
* pyamg's smoothed-aggregation solver (setup and solve apart) on the standard Poisson problem
  (5- or 7-point Laplacian, Dirichlet boundary) with as many unknowns as the pressure QP has
  free ones (cells with p > 0 at the solution), solved from zero to a relative residual of 1e-5.

The ratio "MPRGP / AMG solve" is the issue's measure ("a pressure solve should cost no more
than a few multigrid Poisson solves of the same active size"). pyamg is an optional benchmark
dependency (`pip install pyamg`), never needed by `make test`.
"""
from __future__ import annotations

import argparse
import json
import time

import sandflow  # noqa: F401  (first: it asks for single-threaded BLAS before NumPy loads)
import numpy as np

from sandflow.solver import pressure as pressure_module
from sandflow.scene import parse_scene
from sandflow.simulation import build
from sandflow.solver.step import step, time_step

SCENES = {
    2: {"domain": {"size": [2.56, 1.28], "cell_size": 0.01},
        "sand": [{"shape": "box", "min": [0.0, 0.0], "max": [0.5, 1.0]}]},
    3: {"domain": {"size": [0.32, 0.32, 0.32], "cell_size": 0.01},
        "sand": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.1, 0.1, 0.2]}]},
}


def capture_pressure_problems(dim: int, steps: int):
    """Step the scene; return the pressure problems (problem, args) of the last step."""
    model, state = build(parse_scene({"material": {"alpha": 0.5}, "time": {"end": 10.0},
                                      **SCENES[dim]}))
    calls = []
    original = pressure_module.PressureProblem.solve

    def recording(self, phi, q_known, x0, *, tol, rtol=0.0, max_iter, coupled=None, **kw):
        calls.append((self, dict(phi=phi, q_known=q_known, x0=np.array(x0), tol=tol,
                                 max_iter=max_iter, rtol=rtol)))
        return original(self, phi, q_known, x0, tol=tol, rtol=rtol, max_iter=max_iter,
                        coupled=coupled, **kw)

    pressure_module.PressureProblem.solve = recording
    try:
        for _ in range(steps):
            calls.clear()
            step(model, state, time_step(model, state, 1.0))
    finally:
        pressure_module.PressureProblem.solve = original
    return calls


def poisson_of_size(n_free: int, dim: int):
    import pyamg
    side = max(int(round(n_free ** (1.0 / dim))), 2)
    return pyamg.gallery.poisson((side,) * dim, format="csr"), side ** dim


def time_best(fn, repeats):
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dim", type=int, choices=(2, 3), default=2)
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    try:
        import pyamg
    except ImportError:
        raise SystemExit("bench_pressure_amg: pyamg is not installed (pip install pyamg)")
    calls = capture_pressure_problems(args.dim, args.steps)
    rows = []
    for problem, kw in calls:
        if kw["rtol"] > 0:        # inexact pre-passes are cheap; compare the full solves
            continue

        def warm():
            return problem.solve(kw["phi"], kw["q_known"], kw["x0"], tol=kw["tol"],
                                 max_iter=kw["max_iter"])[0]

        def cold():
            return problem.solve(kw["phi"], kw["q_known"], np.zeros_like(kw["x0"]),
                                 tol=kw["tol"], max_iter=kw["max_iter"])[0]

        t_warm, r_warm = time_best(warm, args.repeats)
        t_cold, r_cold = time_best(cold, args.repeats)
        n_free = int(np.count_nonzero(r_cold.x > 0))
        A, n_amg = poisson_of_size(n_free, args.dim)
        b = np.random.default_rng(0).standard_normal(A.shape[0])
        t_setup, ml = time_best(lambda: pyamg.smoothed_aggregation_solver(A), args.repeats)
        t_solve, _ = time_best(lambda: ml.solve(b, tol=1e-5), args.repeats)
        residuals = []
        ml.solve(b, tol=1e-5, residuals=residuals)
        rows.append({"problem": "pressure" if problem.walls else "density correction",
                     "unknowns": int(r_cold.x.size), "free": n_free,
                     "mprgp_warm_s": t_warm, "mprgp_warm_iterations": r_warm.iterations,
                     "mprgp_cold_s": t_cold, "mprgp_cold_iterations": r_cold.iterations,
                     "amg_unknowns": int(n_amg), "amg_setup_s": t_setup, "amg_solve_s": t_solve,
                     "amg_cycles": len(residuals) - 1,
                     "warm_over_amg_solve": t_warm / t_solve,
                     "cold_over_amg_setup_and_solve": t_cold / (t_setup + t_solve)})
    for r in rows:
        print(f"{r['problem']} QP {r['unknowns']} unknowns ({r['free']} with p > 0): MPRGP warm "
              f"{r['mprgp_warm_s'] * 1e3:.1f} ms ({r['mprgp_warm_iterations']} it), cold "
              f"{r['mprgp_cold_s'] * 1e3:.1f} ms ({r['mprgp_cold_iterations']} it) | pyamg SA "
              f"Poisson {r['amg_unknowns']}: setup {r['amg_setup_s'] * 1e3:.1f} ms, solve "
              f"{r['amg_solve_s'] * 1e3:.1f} ms ({r['amg_cycles']} cycles) | warm/AMG solve "
              f"{r['warm_over_amg_solve']:.1f}x, cold/(AMG setup+solve) "
              f"{r['cold_over_amg_setup_and_solve']:.1f}x")
    print(json.dumps({"dim": args.dim, "rows": rows}))


if __name__ == "__main__":
    main()
