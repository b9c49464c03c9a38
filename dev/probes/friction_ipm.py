"""Issue 14's probe of an interior point method on the friction QP (captured final-pass QPs of
``benchmarks/friction_qps.py``): Clarabel (the test-only reference solver; primal-dual interior
point with Nesterov-Todd scaling and a direct LDL^T factorisation of each step's KKT system)
from its own cold start, by flux error to a tightly solved reference.

    PYTHONPATH=src .venv/bin/python dev/probes/friction_ipm.py TOLS FILE [FILE ...]

e.g. ``... friction_ipm.py 1e-4,1e-6,1e-8 runs/qps/qp_3d_10.npz``. The QP min over x in K of
1/2 |q_p + G x|^2 (K: the cells' balls |x_c| <= m_c, the wall edges' intervals |x_i| <= m_i) is
posed with the flux as its own variable, so the KKT matrix stays as sparse as G:

    minimise 1/2 |w|^2  over (x, w)  subject to  w - G x = q_p,  (m_c, x_c) in SOC(k + 1),

an interval being a cone of dimension 2. TOLS sets Clarabel's gap and feasibility tolerances
(all three alike). The reference flux is FILE.ref.npy's stress (FISTA to KKT 1e-11, cached by
``friction_admm.py``) where it exists, else this probe's own solve at the tightest tolerance
asked, cached as FILE.ipm_q.npy. Printed per solve: the interior point iterations, seconds,
and the flux error's inf-norm.

The question is the outer count: a mesh-independent count would make the method's cost that
of its linear solves, each a face-space system I + G W G^T with W the cones' scaling blocks
(a variable-viscosity "Stokes-like" operator), which would then need a multigrid.

Findings (2026-12-21, main at 16b4197, cone, the captured QPs of docs/method.md's table: 2D
columns 25 / 50 / 100 cells at 0.15 s, 3D columns 10 / 20 cells at 0.1 s; idle 2-core EPYC):
- The count is flat. 2D 25 / 50 / 100 (2.6k / 10k / 40k unknowns): 7 / 7 / 9 iterations to
  tolerance 1e-4 (flux error 2.9e-4 / 4.4e-4 / 3.7e-4 against the solve to 1e-10), 9 / 10 / 11
  to 1e-6 (3.1e-5 / 2.1e-5 / 6.1e-5), 11 / 12 / 13 to 1e-8, 13 / 13 / 15 to 1e-10 (0.4 / 1.8 /
  15 s to 1e-4 on the loaded machine). 3D 10 / 20 (11.7k / 85k
  unknowns): 11 / 11 iterations to 1e-6 with flux errors 3.4e-5 / 4.6e-5 against FISTA's
  reference, 14 / 15 to 1e-8 with 4.1e-6 / 4.4e-6 (FISTA from the step's warm start: 1,280 /
  1,280 iterations to 1e-4 and 5,120 / 10,240 to 1e-5); 3D 10 to 1e-4 / 1e-10: 7 / 18
  iterations, 4.4e-4 / 7.3e-7. So unlike FISTA, block Gauss-Seidel, ADMM and the truncated Newton step in 3D, the
  interior point method's iterations do not grow with the grid, from a cold start, and it
  reaches flux errors FISTA does not reach in thousands of iterations.
- Its cost is the linear algebra: 3.5 / 5.0 / 7.7 s for 3D 10 (7 / 11 / 14 iterations) and 313
  / 384 s for 3D 20 (11 / 15 iterations) with the direct factorisation, against 20-80 ms for FISTA's
  step-sized solve. The interior point method is only a candidate with an iterative solve of
  its KKT systems whose cost is a few dozen products, and those systems are the high-contrast
  ones of the truncated Newton step (the scaling of a cone at its bound grows as 1 / the
  barrier parameter in its normal direction), on which pyamg needed 150-420 PCG iterations
  at a contrast of 1e3 (``friction_newton.py``). Nor does it warm-start: each staggered pass
  and step would pay its 7-11 iterations from scratch, where FISTA's warm start makes most of
  today's 190-260 iterations per step.
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, "benchmarks")
from friction_qps import load  # noqa: E402


def conic_problem(qp: dict):
    """Clarabel's (P, c, A, b, cones) for the QP of the module docstring, variables (x, w)."""
    import clarabel

    G = qp["G"].tocsc()
    n_faces, n = G.shape
    n_balls, k = int(qp["n_balls"]), int(qp["ball_k"])
    m = qp["m"]
    P = sp.block_diag([sp.csc_matrix((n, n)), sp.identity(n_faces)], format="csc")
    c = np.zeros(n + n_faces)
    rows, cols, b_cones, cones = [], [], [], [clarabel.ZeroConeT(n_faces)]
    blocks = [[c_ + j * n_balls for j in range(k)] for c_ in range(n_balls)] if k else []
    blocks += [[i] for i in range(n_balls * k, n)]
    row = 0
    for members in blocks:
        b_cones.append(m[members[0]])             # the cone's first entry: the bound
        row += 1
        for unknown in members:                   # then the unknowns: s = b - A z = x_c
            rows.append(row)
            cols.append(unknown)
            b_cones.append(0.0)
            row += 1
        cones.append(clarabel.SecondOrderConeT(len(members) + 1))
    A_cones = sp.csc_matrix((-np.ones(len(rows)), (rows, cols)), shape=(row, n + n_faces))
    A = sp.vstack([sp.hstack([-G, sp.identity(n_faces)]), A_cones], format="csc")
    b = np.concatenate([qp["q_p"], np.array(b_cones)])
    return P, c, A, b, cones


def solve(qp: dict, tol: float):
    """(status, iterations, seconds, flux q) of Clarabel at gap and feasibility tolerance tol."""
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
    start = time.perf_counter()
    solution = clarabel.DefaultSolver(*conic_problem(qp), settings).solve()
    seconds = time.perf_counter() - start
    x = np.array(solution.x)[: qp["m"].size]
    return str(solution.status), int(solution.iterations), seconds, qp["q_p"] + qp["G"] @ x


def main() -> None:
    tols = sorted((float(t) for t in sys.argv[1].split(",")))
    for path in sys.argv[2:]:
        qp = load(path)
        if os.path.exists(path + ".ref.npy"):
            q_ref, source = qp["q_p"] + qp["G"] @ np.load(path + ".ref.npy"), "FISTA"
        elif os.path.exists(path + ".ipm_q.npy"):
            q_ref, source = np.load(path + ".ipm_q.npy"), "interior point"
        else:
            q_ref, source = None, "interior point"
        for tol in tols:                           # tightest first: it may be the reference
            status, its, seconds, q = solve(qp, tol)
            if q_ref is None:
                q_ref = q
                np.save(path + ".ipm_q.npy", q)
            error = np.abs(q - q_ref).max()
            print(f"{path}: {qp['m'].size} unknowns, tol {tol:g}: {status}, {its} iterations, "
                  f"{seconds:.1f} s, flux error {error:.1e} (against {source})", flush=True)


if __name__ == "__main__":
    main()
