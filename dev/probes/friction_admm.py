"""Issue 14's probe of the augmented Lagrangian (ADMM) in face space for the friction QP, on
captured final-pass QPs (``benchmarks/friction_qps.py``), by flux error to a tightly solved
reference (FISTA, cached next to the file as FILE.ref.npy).

    PYTHONPATH=src .venv/bin/python dev/probes/friction_admm.py runs/qps/qp_3d_10.npz [R,R,..] [ITERS]

The QP min over x in C (the cells' balls, the wall edges' intervals) of 1/2 |q_p + G x|^2 is
the dual of the flux problem q* = argmin 1/2 |q - q_p|^2 + sigma_C(G^T q) (sigma_C the support
function: sum of m_c |e_c| over the balls, m_i |e_i| over the intervals). ADMM on the split
e = G^T q, with penalty r, is
    q   = (I + r G G^T)^-1 (q_p - G y + r G e)      (a face-space "viscous" solve),
    y   = P_C(y + r G^T q)                          (the stress, feasible at every iterate),
    e   = (y_old + r G^T q - y) / r,
on the unknowns of positive bound only, started from the step's warm start (y = x0,
q = q_p + G x0, e = G^T q). The face solve is a direct sparse factorisation (splu), standing in
for multigrid, so only the outer iteration count is in question: a mesh-independent count
with a Poisson-like inner solve would be the multigrid plan's alternative.

Findings (2026-12-21, main at 218377c, cone, the 3D column 10 cells wide captured at 0.1 s:
8,203 faces, 11,702 unknowns; warm start flux error 4.6e-3 in the inf-norm; FISTA needs 20
iterations to 1e-3 and 320 to 1e-4 from the same start): after 10 / 50 / 100 / 300 iterations
the flux error is, for r = 0.1: 4.5e-2 / 2.7e-2 / 1.7e-2 / 7.2e-3; r = 1: 1.8e-2 / 5.6e-3 /
3.8e-3 / 1.9e-3; r = 10: 4.7e-3 / 1.5e-3 / 9.2e-4 / 3.8e-4 (1e-3 first at 87); r = 100: 4.2e-3 /
3.2e-3 / 2.4e-3 / 8.6e-4 (1e-3 at 268). Every r first moves away from the warm start and none
reaches 1e-4 in 300 iterations, each of which costs a face solve. On the column of 20 cells
(55,709 faces, 85,448 unknowns; FISTA: 80 iterations to 1e-3, 1,280 to 1e-4) r = 3 / 10 give
1.9e-2 / 9.4e-3 after 10 iterations, 2.2e-3 / 9.5e-4 after 200, r = 10 first below 1e-3 at 191
(87 at 10 cells): the count grows with the grid too. ADMM is no candidate here.
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

sys.path.insert(0, "benchmarks")
from bench_friction_solvers import fista  # noqa: E402
from friction_qps import load  # noqa: E402

from sandflow.solver.qp_kernels import project_balls_into  # noqa: E402

TARGETS = (1e-3, 1e-4, 1e-5)


def reference(path: str, qp: dict, iterations: int) -> np.ndarray:
    """The reference stress (FISTA to KKT 1e-11 or ``iterations``), cached as PATH.ref.npy."""
    cached = path + ".ref.npy"
    if os.path.exists(cached):
        return np.load(cached)
    x, it, res, seconds = fista(qp, qp["x0"], iterations, tol=1e-11)
    print(f"reference: {it} FISTA iterations, KKT {res:.1e}, {seconds:.0f} s", flush=True)
    np.save(cached, x)
    return x


def admm(qp: dict, q_ref: np.ndarray, r: float, iterations: int):
    """(iteration first reaching each of TARGETS, flux errors per iteration, factor seconds)."""
    m = qp["m"]
    support = m > 0
    G = qp["G"][:, support].tocsc()
    t0 = time.perf_counter()
    lu = spla.splu((sp.identity(G.shape[0]) + r * (G @ G.T)).tocsc())
    factor_seconds = time.perf_counter() - t0

    def project(v):
        full = np.zeros(m.size)
        full[support] = v
        out = np.empty(m.size)
        project_balls_into(full, m, int(qp["n_balls"]), int(qp["ball_k"]), out)
        return out[support]

    y = qp["x0"][support].copy()
    e = G.T @ (qp["q_p"] + G @ y)
    first, errors = {}, []
    for k in range(1, iterations + 1):
        q = lu.solve(qp["q_p"] - G @ y + r * (G @ e))
        v = y + r * (G.T @ q)
        y = project(v)
        e = (v - y) / r
        errors.append(float(np.abs(q - q_ref).max()))
        for t in TARGETS:
            if t not in first and errors[-1] <= t:
                first[t] = k
    return first, errors, factor_seconds


def main(argv) -> int:
    path = argv[0]
    rs = [float(v) for v in (argv[1] if len(argv) > 1 else "0.1,1,10,100").split(",")]
    iterations = int(argv[2]) if len(argv) > 2 else 300
    qp = load(path)
    x_ref = reference(path, qp, int(os.environ.get("REF_ITS", "40000")))
    q_ref = qp["q_p"] + qp["G"] @ x_ref
    warm = float(np.abs(qp["q_p"] + qp["G"] @ qp["x0"] - q_ref).max())
    print(f"{path}: {qp['G'].shape[0]} faces, {int((qp['m'] > 0).sum())} unknowns of positive "
          f"bound, warm start flux error {warm:.1e}")
    for r in rs:
        first, errors, seconds = admm(qp, q_ref, r, iterations)
        marks = [i for i in (10, 50, 100, iterations) if i <= len(errors)]
        print(f"r = {r:g}: first below {first}; flux error after "
              + " / ".join(f"{i}: {errors[i - 1]:.1e}" for i in marks)
              + f" (factorisation {seconds:.1f} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
