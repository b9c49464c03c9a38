"""Does the friction QP's duality gap bound its flux error? (issue 14, the final pass's stop)

    python benchmarks/friction_gap_study.py runs/qps/*.npz runs/qps/start/*.npz

For the captured final-pass QPs (``friction_qps.py``), minimise f(x) = 1/2 ||q_p + G x||^2 over
the cone's balls |x_c| <= m_c and the wall edges' intervals |x_e| <= m_e. Its Frank-Wolfe (duality)
gap at a feasible x,

    gap(x) = max_{u feasible} grad f(x) . (x - u) = sum_c (m_c |g_c| + g_c . x_c)
             + sum_e (m_e |g_e| + g_e x_e),     g = G^T (q_p + G x),

bounds f(x) - f* from above (convexity), and f(x) - f* >= 1/2 ||G (x - x*)||^2 = 1/2 ||q - q*||^2
(optimality of x*), so ||q - q*||_2 <= sqrt(2 gap): a certified bound on the flux error in the
QP's own (kinetic-energy) norm, computable from the gradient FISTA already has.

Per QP the table gives, after n FISTA iterations from the step's warm start (n = 5 * 2^j), the
KKT residual (the step's stop today), the bound sqrt(2 gap), and the true flux errors (inf- and
2-norm) against a reference solved to KKT 1e-11 (or REF_ITERATIONS).

Measured (bcb3bca, the captured mid-collapse QPs of friction_qps.py, column 50 in 2D and 10 in
3D; deterministic iteration counts):
- The bound holds everywhere and is loose: sqrt(2 gap) / err_2 = 2.8 - 95 (2D, typically 8) and
  6 - 48 (3D, growing as the iterations go). As a stop it would cost many more iterations than
  the flux error it guarantees needs.
- The KKT residual says less than the flux error means: at KKT 1.1e-4 (the step's stop, 40
  iterations in both) err_inf is 9.2e-4 (2D) and 8.2e-4 (3D); at KKT 6.8e-6 (2D, 160 its)
  still 4.0e-4.
- So neither is the flux-error estimate the final pass needs (issue 14): the KKT residual
  under-states it 8-60x, the gap over-states it 3-50x. A stop on the flux's own change, tied
  to the staggered loop's, is still to be built and validated.
"""
from __future__ import annotations

import sys

import numpy as np

from bench_friction_solvers import fista
from friction_qps import load


def gap(qp, x) -> float:
    g = qp["G"].T @ (qp["q_p"] + qp["G"] @ x)
    m = qp["m"]
    n, k = int(qp["n_balls"]), int(qp["ball_k"])
    gb = g[:k * n].reshape(k, n)
    xb = x[:k * n].reshape(k, n)
    balls = m[:n] * np.sqrt((gb * gb).sum(axis=0)) + (gb * xb).sum(axis=0)
    rest = m[k * n:] * np.abs(g[k * n:]) + g[k * n:] * x[k * n:]
    return float(balls.sum() + rest.sum())


REF_ITERATIONS = 100000


def study(path, max_iterations=10240):
    qp = load(path)
    x_ref, *_ = fista(qp, qp["x0"], REF_ITERATIONS, tol=1e-11)
    q_ref = qp["q_p"] + qp["G"] @ x_ref
    print(f"\n{path}: faces {qp['shape'][0]}, unknowns {qp['m'].size}, reference gap {gap(qp, x_ref):.1e}")
    print(f"{'its':>6} {'kkt':>9} {'sqrt(2gap)':>10} {'err_2':>9} {'err_inf':>9}")
    n = 5
    while n <= max_iterations:
        x, it, kkt, _ = fista(qp, qp["x0"], n)
        d = qp["q_p"] + qp["G"] @ x - q_ref
        print(f"{it:6d} {kkt:9.2e} {np.sqrt(2 * max(gap(qp, x), 0.0)):10.2e} "
              f"{np.linalg.norm(d):9.2e} {np.abs(d).max():9.2e}", flush=True)
        n *= 2


if __name__ == "__main__":
    for p in sys.argv[1:]:
        study(p)
