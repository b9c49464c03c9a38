"""The friction QP's convergence in flux on captured final-pass problems (issue 14).

    python benchmarks/friction_qps.py --dim 3 --cells 10 20 30 --time 0.1   # capture first
    python benchmarks/bench_friction_solvers.py runs/qps/qp_3d_*.npz [--ref-iterations N]

For each captured QP (``friction_qps.py``: minimise 1/2 ||q_p + G x||^2 over the cone's balls
and the wall edges' intervals) a reference is solved by the same FISTA (``qp_kernels.apgd_csr``,
the step's own loop on the support) to a natural KKT residual of 1e-11 or ``--ref-iterations``;
then FISTA runs from the step's warm start x0 and the table gives, per flux-error target
||q - q_ref||_inf (scaled flux: volume fraction of a cell per step), the iterations needed
(searched over 5 * 2^j), the KKT residual then, and the seconds; and what the step's own stopping
rule (KKT residual <= 1e-4, ``SolverSettings.friction_tol``) leaves as flux error.

Figures are iterations on fixed problems (deterministic); the seconds are this machine's, one
process, the load printed. The records are appended to benchmarks/results.jsonl
(benchmark "friction_solvers").
"""
from __future__ import annotations

import argparse
import time

import _common as C
import numpy as np

from friction_qps import load
from sandflow.solver.qp_kernels import apgd_csr

TARGETS = (1e-3, 1e-4, 1e-5)
STEP_TOL = 1e-4


def fista(qp, x0, max_iter, tol=0.0):
    """FISTA with restart on the captured QP (the step's compiled loop); (x, its, kkt, s)."""
    b = qp["G"].T @ qp["q_p"]
    t0 = time.perf_counter()
    x, it, _, res, _, _, _ = apgd_csr(qp["indptr"], qp["indices"], qp["data"], b, qp["m"],
                                int(qp["n_balls"]), np.asarray(x0, dtype=np.float64),
                                1.0 / float(qp["lipschitz"]), tol=float(tol), rtol=0.0,
                                max_iter=int(max_iter), check_every=5, ball_k=int(qp["ball_k"]))
    return x, int(it), float(res), time.perf_counter() - t0


def flux_error(qp, x, ref_q) -> float:
    return float(np.abs(qp["q_p"] + qp["G"] @ x - ref_q).max())


def measure(path, ref_iterations: int, max_iterations: int) -> dict:
    qp = load(path)
    x_ref, it_ref, kkt_ref, s_ref = fista(qp, qp["x0"], ref_iterations, tol=1e-11)
    ref_q = qp["q_p"] + qp["G"] @ x_ref
    rec = {"file": str(path), "dim": int(qp["dim"]), "column_cells": int(qp["cells"]),
           "time": float(qp["time"]), "region": [int(v) for v in qp["grid"]],
           "unknowns": int(qp["m"].size), "balls": int(qp["n_balls"]),
           "faces": int(qp["shape"][0]), "reference_iterations": it_ref,
           "reference_kkt": kkt_ref, "warm_start_flux_error": flux_error(qp, qp["x0"], ref_q)}
    x, it, kkt, sec = fista(qp, qp["x0"], max_iterations, tol=STEP_TOL)
    rec["step_rule"] = {"iterations": it, "kkt": kkt, "flux_error": flux_error(qp, x, ref_q),
                        "seconds": sec}
    rec["to_flux_error"] = {}
    n = 5
    for target in TARGETS:
        while n <= max_iterations:
            x, it, kkt, sec = fista(qp, qp["x0"], n)
            err = flux_error(qp, x, ref_q)
            if err <= target:
                rec["to_flux_error"][f"{target:.0e}"] = {"iterations": it, "kkt": kkt,
                                                         "seconds": sec, "flux_error": err}
                break
            n *= 2
        else:
            rec["to_flux_error"][f"{target:.0e}"] = None
    return rec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--ref-iterations", type=int, default=100000)
    ap.add_argument("--max-iterations", type=int, default=40960)
    ap.add_argument("--no-record", action="store_true", help="do not append to results.jsonl")
    args = ap.parse_args(argv)
    print(C.machine_line(C.machine()))
    print("file | region | unknowns | ref its (kkt) | step rule: its, flux err | "
          + " | ".join(f"to {t:.0e}: its (kkt, s)" for t in TARGETS))
    for path in args.files:
        rec = measure(path, args.ref_iterations, args.max_iterations)
        cols = []
        for t in TARGETS:
            r = rec["to_flux_error"][f"{t:.0e}"]
            cols.append("> max" if r is None else
                        f"{r['iterations']} ({r['kkt']:.1e}, {r['seconds']:.2f})")
        sr = rec["step_rule"]
        print(f"{path} | {'x'.join(map(str, rec['region']))} | {rec['unknowns']} | "
              f"{rec['reference_iterations']} ({rec['reference_kkt']:.0e}) | {sr['iterations']}, "
              f"{sr['flux_error']:.1e} | " + " | ".join(cols), flush=True)
        if not args.no_record:
            C.append_result(C.stamp(rec, "friction_solvers"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
