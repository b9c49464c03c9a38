"""Issue 14's probe of the active-set multigrid pressure solve (``solver.pressure_multigrid``)
against MPRGP on the pressure and density QPs captured from one step of a collapse.

    PYTHONPATH=src .venv/bin/python dev/probes/pressure_mg.py [--dim 2|3] [--steps N] [--cells C]
"""
from __future__ import annotations

import argparse
import sys
import time

import sandflow  # noqa: F401
import numpy as np

sys.path.insert(0, "benchmarks")
from bench_pressure_amg import capture_pressure_problems, SCENES  # noqa: E402

from sandflow.solver import pressure_multigrid as pmg  # noqa: E402


def kkt(problem, x, b):
    g = problem.apply_A(x) + b
    var = problem.variable
    xv, gv = x[var], g[var]
    return float(np.abs(xv - np.maximum(xv - gv, 0.0)).max())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dim", type=int, default=2)
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--cell", type=float, default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--outer", type=int, default=8)
    args = ap.parse_args()
    if args.cell:
        SCENES[args.dim]["domain"]["cell_size"] = args.cell
    calls = capture_pressure_problems(args.dim, args.steps)
    for problem, kw in calls:
        b = problem.rhs(kw["phi"], kw["q_known"])
        tol = kw["tol"]
        x0 = kw["x0"]
        best = {}
        for rep in range(args.repeats):
            t0 = time.perf_counter()
            r0 = problem.solve_compiled(b, x0, tol=tol, rtol=kw["rtol"], max_iter=kw["max_iter"])
            t1 = time.perf_counter()
            solver = pmg.ActiveSetMultigrid(problem, max_outer=args.outer)
            t2 = time.perf_counter()
            xw, tol_used = solver.solve(b, x0, tol=tol, rtol=kw["rtol"])
            t3 = time.perf_counter()
            r1 = problem.solve_compiled(b, xw, tol=tol, rtol=0.0, max_iter=kw["max_iter"])
            t4 = time.perf_counter()
            for k, v in (("mprgp", t1 - t0), ("build", t2 - t1), ("mg", t3 - t2), ("finish", t4 - t3)):
                best[k] = min(best.get(k, np.inf), v)
        print(f"{'pressure' if problem.walls else 'density '} n={b.size} tol {tol_used:.1e} | MPRGP "
              f"{r0.iterations} it {best['mprgp']*1e3:.1f} ms | MG {solver.stats} "
              f"{best['mg']*1e3:.1f} ms (+build {best['build']*1e3:.1f}) KKT {kkt(problem, xw, b):.1e}"
              f" finish {r1.iterations} it {best['finish']*1e3:.1f} ms; "
              f"|x-x_mprgp| {np.abs(r1.x - r0.x).max():.1e}", flush=True)


if __name__ == "__main__":
    main()
