"""Issue 14's solver probe: a truncated Newton correction for the friction QP (the TNNMG-style
plan of ../shared/notes/solver-speed.md), tried on captured final-pass QPs
(``benchmarks/friction_qps.py``) against FISTA, by flux error to a tightly solved reference.

    PYTHONPATH=src .venv/bin/python dev/probes/friction_newton.py runs/qps/qp_2d_*.npz
    PYTHONPATH=src .venv/bin/python dev/probes/friction_newton.py lm|pdas|primal|newton FILES
    PYTHONPATH=src .venv/bin/python -c "import sys; sys.path.insert(0, 'dev/probes'); \
        import friction_newton as f; f.amg_counts(sys.argv[1:])" runs/qps/qp_2d_50.npz

FISTA's own iteration counts on the same files: ``benchmarks/bench_friction_solvers.py``.
Environment: OUTER (Newton steps, 12), SMOOTH (FISTA iterations before each, 10), EPS (the
rigid cells' compliance, 1e-8), DELTA (how close to its bound a ball counts as active, 1e-6),
EDGES_FIXED=1 (wall edges never move), REF_ITS (reference iterations, 40000).

The Newton step. At a feasible x (after SMOOTH FISTA iterations, 10), with q = q_p + G x and
g = G^T q: a ball on its bound whose gradient points outwards is active, with the multiplier
mu = -g.n / m (n = x / |x|); its tangents are free with the Lagrangian's curvature mu, its radial
part fixed; a ball inside is free (rigid); a wall edge at its bound pushing out is fixed. With
W = (I - n n^T) / mu on active balls, I / EPS on free ones, 0 on fixed intervals, the step
min 1/2 |q + G d|^2 + 1/2 d^T W^+ d over the free directions is, by the push-through identity,
    (I + G W G^T) phi = q   (phi is the new flux),   d = -W G^T phi,
a face-space "viscous" solve (viscosity 1/mu where the sand flows, 1/EPS where it is rigid),
followed by a projected backtracking line search on x + t d. Here phi comes from a direct
sparse solve (splu): this asks only whether the outer count stays flat with the grid.

Findings (2026-12-21, main at d518948, cone, collapse captured at 0.15 s in 2D, 0.1 s in 3D):
- 2D (column 25 / 50 / 100 cells wide): flux error 1e-4 after 2 / 4 / 6 Newton steps and 1e-7
  after 3 / 5 / 7 (FISTA: 640 iterations to 1e-4 at every size, 2560 / 5120 / 5120 to 1e-5).
- 3D (column 10 cells): the projected line search accepts only t = 0.008-0.06; flux error stays
  near 5e-4 after 12 steps (FISTA: 320 iterations to 1e-4). 80 of the 161 free balls leave
  their ball under the full step. Not cured by EPS 1e-4 / 1e-2, DELTA 1e-2 / 0.1, fixed wall
  edges, or the primal-dual active set (``pdas``: classify by the gradient step, worse).
  It fails near the solution too (from 1,000 or 5,000 FISTA iterations, flux error 2.5e-5 /
  5e-6: accepted t <= 0.004). At EPS = 1e-8 the full step is 27x longer than in 2D (|d|_inf
  0.30 against 0.011) while G d is nearly 0: the direction is mostly a self-equilibrated
  stress, which the rigid cells' weak compliance makes cheap and which carries near-yield
  rigid cells out of their balls. The step's own flux phi is no better: 3e-3 to 5e-4 from the
  reference over 6 steps in 3D (2D: 7.5e-5, 2e-7, 5e-9 from the second step on), so the
  linearisation at FISTA's active set does not predict the 3D solution (the active count
  still grows 1,785 -> 1,894 of 2,052 balls over the steps). A Levenberg-Marquardt term on every free direction (``lm``,
  trust-region update of rho) converges in 2D (1e-7 after 12 steps from rho = 1e-2) but in 3D
  only reaches 4.6e-4 in 15 steps. The primal (flux-space) semismooth Newton with Huber
  smoothing and continuation in gamma (``primal_newton``, Armijo line search; no stress
  unknowns, so no indeterminate stress) stalls in 2D and 3D alike: accepted t falls to 1e-4 as
  gamma goes from 1e-3 to 1e-7, |q - q_ref| stays at 2.5e-2 (2D) and 4.8e-3 (3D).
  The next thing to try: keep the indeterminate stress of the
  rigid cells out of the step (a step in flux space only, with the rigid cells' stress
  recovered by a local projection), or TNNMG's own truncation with a block Gauss-Seidel
  smoother that keeps the rigid cells feasible.
- The face system is hard for off-the-shelf multigrid: pyamg smoothed aggregation with the
  rigid modes as near-null space (``amg_counts``) takes 150-420 PCG iterations at EPS 1e-3 and
  does not reach 1e-8 in 500 at EPS 1e-5 (plain CG: 335-828 and 2,500-4,200). Stress-space
  CG on the free set (``stress_space_cg``) with a Jacobi preconditioner: 360-1,800 iterations
  to 1e-2 in 2D, more than FISTA needs.
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

sys.path.insert(0, "benchmarks")
from bench_friction_solvers import fista as bench_fista  # noqa: E402
from friction_qps import load  # noqa: E402

from sandflow.solver.qp_kernels import project_balls_into  # noqa: E402


EPS = float(os.environ.get("EPS", "1e-8"))
DELTA = float(os.environ.get("DELTA", "1e-6"))


def fista(qp, x0, iters, tol=0.0):
    """(x, iterations, KKT residual) of the benchmark's FISTA (the step's compiled loop)."""
    x, it, res, _ = bench_fista(qp, x0, iters, tol)
    return x, it, res


def project(qp, v):
    out = np.empty_like(v)
    project_balls_into(v, qp["m"], int(qp["n_balls"]), int(qp["ball_k"]), out)
    return out


def flux(qp, x):
    return qp["q_p"] + qp["G"] @ x


def energy(qp, x):
    q = flux(qp, x)
    return 0.5 * float(q @ q)


def kkt(qp, x):
    g = qp["G"].T @ flux(qp, x)
    return float(np.abs(x - project(qp, x - g)).max())


def classify(qp, x, delta=DELTA):
    """The truncation at a feasible x: (q, g, n, mu, active, fixed) with q = q_p + G x,
    g = G^T q; per ball the unit n = x_c / |x_c|, the multiplier mu = -g_c.n / m_c and whether it
    is active (|x_c| >= (1 - delta) m_c with mu > 0); per interval whether it is fixed (at its
    bound, the gradient pushing out)."""
    G, m = qp["G"], qp["m"]
    k, nb = int(qp["ball_k"]), int(qp["n_balls"])
    q = flux(qp, x)
    g = G.T @ q
    cells = x[:k * nb].reshape(k, nb)
    gc = g[:k * nb].reshape(k, nb)
    r = np.sqrt((cells * cells).sum(axis=0))
    mb = m[:nb]
    on = r >= (1.0 - delta) * mb
    nvec = cells / np.maximum(r, 1e-300)
    mu = np.where(on, -(gc * nvec).sum(axis=0) / np.maximum(mb, 1e-300), 0.0)
    active = on & (mu > 0)
    xr, gr, mr = x[k * nb:], g[k * nb:], m[k * nb:]
    fixed = (np.abs(xr) >= (1.0 - delta) * mr) & (gr * np.sign(xr) < 0)
    if os.environ.get("EDGES_FIXED") == "1":
        fixed[:] = True
    return q, g, nvec, mu, active, fixed


def truncated_system(qp, x, free_weight, rho=0.0, delta=DELTA):
    """(S, q, g, W, active) of the face-space step (I + G W G^T) phi = q, d = -W G^T phi, with
    W = (I - n n^T) / (mu + rho) on active balls, free_weight I on free balls and intervals,
    0 on fixed intervals (free_weight = 1/EPS: Newton; 1/rho: Levenberg-Marquardt)."""
    G, m = qp["G"], qp["m"]
    k, nb = int(qp["ball_k"]), int(qp["n_balls"])
    n = m.size
    q, g, nvec, mu, active, fixed = classify(qp, x, delta)
    idx = np.arange(nb)
    rows, cols, vals = [], [], []
    for a in range(k):
        for b in range(k):
            w = np.where(active, ((1.0 if a == b else 0.0) - nvec[a] * nvec[b])
                         / np.where(active, mu + rho, 1.0), free_weight if a == b else 0.0)
            rows.append(a * nb + idx), cols.append(b * nb + idx), vals.append(w)
    rest = np.arange(k * nb, n)
    rows.append(rest), cols.append(rest), vals.append(np.where(fixed, 0.0, free_weight))
    W = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))
    S = (sp.identity(G.shape[0]) + G @ W @ G.T).tocsc()
    return S, q, g, W, active


def newton_direction(qp, x, eps=EPS, delta=DELTA):
    """The truncated Newton direction at x (module docstring); (d, active, free balls)."""
    S, q, _, W, active = truncated_system(qp, x, 1.0 / eps, 0.0, delta)
    phi = spla.splu(S).solve(q)
    return -(W @ (qp["G"].T @ phi)), int(active.sum()), int((~active).sum())


def newton_system(qp, x, eps, delta=DELTA):
    """(S, q, W) of the face-space Newton system S phi = q (``newton_direction``)."""
    S, q, _, W, _ = truncated_system(qp, x, 1.0 / eps, 0.0, delta)
    return S.tocsr(), q, W


def lm_direction(qp, x, rho, delta=DELTA):
    """``newton_direction`` with a Levenberg-Marquardt term rho |d|^2 / 2 on every free
    direction; (d, the model's decrease -(g.d + |G d|^2 / 2))."""
    S, q, g, W, _ = truncated_system(qp, x, 1.0 / rho, rho, delta)
    phi = spla.splu(S).solve(q)
    d = -(W @ (qp["G"].T @ phi))
    Gd = qp["G"] @ d
    return d, -(float(g @ d) + 0.5 * float(Gd @ Gd))


def stress_space_cg(qp, x, rtol=1e-6, maxit=5000, delta=DELTA):
    """CG iterations the Newton system takes in stress space, H d = -P g with
    H = P G^T G P + M (M = mu on the active balls' tangents), Jacobi-preconditioned."""
    G, m = qp["G"], qp["m"]
    k, nb = int(qp["ball_k"]), int(qp["n_balls"])
    _, g, nvec, mu, active, fixed = classify(qp, x, delta)
    rest = slice(k * nb, m.size)

    def P(v):
        out = np.array(v, dtype=np.float64)
        c = out[:k * nb].reshape(k, nb)
        c -= np.where(active, (c * nvec).sum(axis=0), 0.0) * nvec
        o = out[rest]
        o[fixed] = 0.0
        out[rest] = o
        return out

    def H(v):
        pv = P(v)
        out = P(G.T @ (G @ pv))
        out[:k * nb].reshape(k, nb)[:] += np.where(active, mu, 0.0) * pv[:k * nb].reshape(k, nb)
        return out

    dg = np.asarray(G.multiply(G).sum(axis=0)).ravel()
    dg[:k * nb] += np.tile(np.where(active, mu, 0.0), k)
    Minv = spla.LinearOperator((m.size, m.size), dtype=np.float64,
                               matvec=lambda v: P(P(v) / np.maximum(dg, 1e-300)))
    n_it = [0]
    op = spla.LinearOperator((m.size, m.size), matvec=H, dtype=np.float64)
    d, info = spla.cg(op, -P(g), rtol=rtol, maxiter=maxit, M=Minv,
                      callback=lambda _: n_it.__setitem__(0, n_it[0] + 1))
    return d, n_it[0], info


def line_search(qp, x, d, f0):
    t = 1.0
    for _ in range(30):
        xt = project(qp, x + t * d)
        ft = energy(qp, xt)
        if ft < f0:
            return xt, t, ft
        t *= 0.5
    return x, 0.0, f0


def line_searched(qp, x0, ref_q, direction, outer, smooth, label="outer", log=True):
    """Outer loop: SMOOTH FISTA iterations, then the step of ``direction(qp, x)`` (returning
    (d, active, free)) with the projected line search; the flux error per step."""
    x = project(qp, x0.copy())
    hist = []
    for o in range(outer):
        if smooth:
            x, _, _ = fista(qp, x, smooth)
        d, n_act, n_free = direction(qp, x)
        x, t, _ = line_search(qp, x, d, energy(qp, x))
        err = float(np.abs(flux(qp, x) - ref_q).max())
        hist.append((o + 1, err, kkt(qp, x), t))
        if log:
            print(f"    {label} {o + 1}: flux err {err:.2e}, kkt {hist[-1][2]:.2e}, t {t:.3g}, "
                  f"active {n_act}, free {n_free}", flush=True)
    return x, hist


def newton(qp, x0, ref_q, outer=int(os.environ.get("OUTER", "12")), smooth=10, log=True):
    return line_searched(qp, x0, ref_q, newton_direction, outer, smooth, "outer", log)


def cg_counts(paths):
    for path in paths:
        qp = load(path)
        x, _, _ = fista(qp, qp["x0"], 200)
        for rt in (1e-2, 1e-4, 1e-6):
            _, n, info = stress_space_cg(qp, x, rtol=rt)
            print(f"{path}: stress-space CG to {rt:.0e}: {n} its (info {info})")


def face_positions(qp):
    grid = tuple(int(v) for v in qp["grid"])
    d = len(grid)
    pos = []
    for a in range(d):
        fs = list(grid)
        fs[a] += 1
        I = np.indices(fs).reshape(d, -1).astype(float)
        for b in range(d):
            if b != a:
                I[b] += 0.5
        pos.append((a, I))
    axis = np.concatenate([np.full(p.shape[1], a) for a, p in pos])
    xyz = np.concatenate([p for _, p in pos], axis=1)
    rows = qp["rows"]
    return axis[rows], xyz[:, rows]


def rigid_modes(qp):
    axis, xyz = face_positions(qp)
    d = xyz.shape[0]
    c = xyz.mean(axis=1, keepdims=True)
    r = xyz - c
    B = [(axis == a).astype(float) for a in range(d)]
    pairs = [(0, 1)] if d == 2 else [(0, 1), (0, 2), (1, 2)]
    for i, j in pairs:        # rotation in the (i, j) plane: v_i = -r_j, v_j = r_i
        B.append(np.where(axis == i, -r[j], 0.0) + np.where(axis == j, r[i], 0.0))
    return np.array(B).T


def amg_counts(paths, eps_list=(1e-3, 1e-5, 1e-8)):
    import pyamg
    for path in paths:
        qp = load(path)
        x, _, _ = fista(qp, qp["x0"], 200)
        for eps in eps_list:
            S, q, W = newton_system(qp, x, eps)
            phi_ex = spla.spsolve(S.tocsc(), q)
            t0 = time.perf_counter()
            ml = pyamg.smoothed_aggregation_solver(S, B=rigid_modes(qp), max_coarse=200)
            t1 = time.perf_counter()
            res = []
            phi = ml.solve(q, tol=1e-8, accel="cg", residuals=res, maxiter=500)
            t2 = time.perf_counter()
            err = np.abs(phi - phi_ex).max()
            n_cg = [0]
            _, info = spla.cg(S, q, rtol=1e-8, maxiter=20000, callback=lambda _: n_cg.__setitem__(0, n_cg[0] + 1))
            print(f"{path} eps {eps:.0e}: faces {S.shape[0]}, AMG-PCG {len(res) - 1} its "
                  f"(setup {t1 - t0:.2f} s, solve {t2 - t1:.2f} s, err {err:.1e}); plain CG "
                  f"{n_cg[0]} its; levels {len(ml.levels)}")


def pdas_direction(qp, x, c=None, eps=1e-8):
    """Semismooth-Newton / primal-dual active-set direction: a block is active when the
    gradient step y = x - c g leaves its ball (c = 1/L); an active ball's new value has its
    radial component m along n = y/|y| (prescribed), its tangents free with the curvature
    mu = (|y|/m - 1)/c; an active interval is fixed at m sign(y); the rest is free (rigid)."""
    G, m = qp["G"], qp["m"]
    k, nb = int(qp["ball_k"]), int(qp["n_balls"])
    n = m.size
    if c is None:
        c = 1.0 / float(qp["lipschitz"])
    q = flux(qp, x)
    g = G.T @ q
    y = x - c * g
    cells = y[:k * nb].reshape(k, nb)
    r = np.sqrt((cells * cells).sum(axis=0))
    mb = m[:nb]
    active = r > mb
    nvec = cells / np.maximum(r, 1e-300)
    mu = np.where(active, (r / np.maximum(mb, 1e-300) - 1.0) / c, 0.0)
    xc = x[:k * nb].reshape(k, nb)
    radial = (xc * nvec).sum(axis=0)
    d_fixed = np.zeros(n)
    dfc = d_fixed[:k * nb].reshape(k, nb)
    dfc += np.where(active, mb - radial, 0.0) * nvec
    rest = np.arange(k * nb, n)
    yr, mr, xr = y[rest], m[rest], x[rest]
    fixed = np.abs(yr) > mr
    d_fixed[rest] = np.where(fixed, np.sign(yr) * mr - xr, 0.0)
    idx = np.arange(nb)
    rows, cols, vals = [], [], []
    for a in range(k):
        for bb in range(k):
            w = np.where(active, ((1.0 if a == bb else 0.0) - nvec[a] * nvec[bb])
                         / np.where(active, np.maximum(mu, 1e-300), 1.0),
                         (1.0 / eps) if a == bb else 0.0)
            rows.append(a * nb + idx), cols.append(bb * nb + idx), vals.append(w)
    rows.append(rest), cols.append(rest), vals.append(np.where(fixed, 0.0, 1.0 / eps))
    W = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))
    # the tangent part of the fixed move is not prescribed: only its radial part (d_fixed is
    # radial by construction), so the free part solves min 1/2 |q' + G d|^2 + 1/2 d^T M d
    qf = q + G @ d_fixed
    S = (sp.identity(G.shape[0]) + G @ W @ G.T).tocsc()
    phi = spla.splu(S).solve(qf)
    d = d_fixed - (W @ (G.T @ phi))
    return d, int(active.sum()), int((~active).sum())


def pdas(qp, x0, ref_q, outer=10, smooth=0, log=True):
    return line_searched(qp, x0, ref_q, pdas_direction, outer, smooth, "pdas", log)


def lm(qp, x0, ref_q, outer=15, rho=1e-2, smooth=0, log=True):
    """Trust-region (Levenberg-Marquardt) globalisation of the truncated Newton step: accept
    P(x + d) when it lowers f, rho /= 4 when the actual decrease is >= 3/4 of the model's,
    rho *= 4 when < 1/4 (or rejected)."""
    x = project(qp, x0.copy())
    f = energy(qp, x)
    hist = []
    for o in range(outer):
        if smooth:
            x, _, _ = fista(qp, x, smooth)
            f = energy(qp, x)
        d, pred = lm_direction(qp, x, rho)
        xt = project(qp, x + d)
        ft = energy(qp, xt)
        ratio = (f - ft) / pred if pred > 0 else -1.0
        if ft < f:
            x, f = xt, ft
        if ratio >= 0.75:
            rho /= 4.0
        elif ratio < 0.25:
            rho *= 4.0
        err = float(np.abs(flux(qp, x) - ref_q).max())
        hist.append((o + 1, err))
        if log:
            print(f"    lm {o + 1}: flux err {err:.2e}, kkt {kkt(qp, x):.2e}, ratio {ratio:.2f}, "
                  f"rho {rho:.1e}", flush=True)
    return x, hist


# ---- the primal (flux-space) semismooth Newton with Huber smoothing -------------------------
# The QP's Fenchel dual is min_q F(q) = 1/2 |q - q_p|^2 + sum_c m_c |(G^T q)_c| (balls; intervals
# alike with k = 1), whose minimiser is the QP's flux. With |z| smoothed to Huber's h_gamma,
# x_c(q) = -m_c z_c / max(|z_c|, gamma) is feasible at every q; Newton on F_gamma solves
# (I + G H G^T) dq = -grad F_gamma, H_c = m_c / |z_c| (I - zz^T/|z|^2) where |z_c| >= gamma
# (flowing), m_c / gamma I where it is below (rigid), and gamma goes to 0 by continuation.

def _blocks(qp, v):
    k, nb = int(qp["ball_k"]), int(qp["n_balls"])
    return v[:k * nb].reshape(k, nb), v[k * nb:]


def huber_parts(qp, q, gamma):
    """(x(q), F_gamma(q), H as a sparse matrix) at the flux q."""
    G, m = qp["G"], qp["m"]
    k, nb = int(qp["ball_k"]), int(qp["n_balls"])
    n = m.size
    z = G.T @ q
    zc, ze = _blocks(qp, z)
    mb, me = m[:nb], m[k * nb:]
    r = np.sqrt((zc * zc).sum(axis=0))
    flowing = r >= gamma
    scale = np.maximum(r, gamma)
    x = np.empty(n)
    xc, xe = _blocks(qp, x)
    xc[:] = -mb * zc / scale
    re = np.abs(ze)
    xe[:] = -me * ze / np.maximum(re, gamma)
    h_c = np.where(flowing, r - 0.5 * gamma, r * r / (2 * gamma))
    h_e = np.where(re >= gamma, re - 0.5 * gamma, re * re / (2 * gamma))
    dq = q - qp["q_p"]
    F = 0.5 * float(dq @ dq) + float(mb @ h_c) + float(me @ h_e)
    zn = zc / scale
    idx = np.arange(nb)
    rows, cols, vals = [], [], []
    for a in range(k):
        for b in range(k):
            w = np.where(flowing, (mb / scale) * ((1.0 if a == b else 0.0) - zn[a] * zn[b]),
                         (mb / gamma) if a == b else 0.0)
            rows.append(a * nb + idx), cols.append(b * nb + idx), vals.append(w)
    rest = np.arange(k * nb, n)
    rows.append(rest), cols.append(rest), vals.append(np.where(re >= gamma, 0.0, me / gamma))
    H = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))
    return x, F, H


def primal_newton(qp, x0, ref_q, gammas=(1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7), per_gamma=6,
                  tol=1e-9, log=True):
    G = qp["G"]
    q = flux(qp, project(qp, x0))
    total = 0
    for gamma in gammas:
        for it in range(per_gamma):
            x, F, H = huber_parts(qp, q, gamma)
            grad = q - qp["q_p"] - G @ x          # = q - q_p + G s, s = -x
            gnorm = float(np.abs(grad).max())
            if gnorm <= tol:
                break
            S = (sp.identity(G.shape[0]) + G @ H @ G.T).tocsc()
            dq = -spla.splu(S).solve(grad)
            t = 1.0
            slope = float(grad @ dq)
            for _ in range(30):
                _, Ft, _ = huber_parts(qp, q + t * dq, gamma)
                if Ft <= F + 1e-4 * t * slope:
                    break
                t *= 0.5
            q = q + t * dq
            total += 1
        x, _, _ = huber_parts(qp, q, gamma)
        err_q = float(np.abs(q - ref_q).max())
        err_x = float(np.abs(flux(qp, x) - ref_q).max())     # the flux of the feasible stress
        if log:
            print(f"    gamma {gamma:.0e}: {total} Newton steps so far, |q - q_ref| {err_q:.2e}, "
                  f"flux of x(q) {err_x:.2e}, last t {t:.3g}", flush=True)
    return q, total


def compare(method, paths):
    """Run one of the methods (newton, pdas, lm, primal) on each captured QP from its warm
    start, printing the flux error to a FISTA reference (REF_ITS iterations) per outer step."""
    for path in paths:
        qp = load(path)
        xr, it, res = fista(qp, qp["x0"], int(os.environ.get("REF_ITS", "40000")), tol=1e-11)
        ref_q = flux(qp, xr)
        print(f"{path}: ref kkt {res:.1e}", flush=True)
        outer = int(os.environ.get("OUTER", "12"))
        smooth = int(os.environ.get("SMOOTH", "10" if method == "newton" else "0"))
        if method == "newton":
            newton(qp, qp["x0"], ref_q, outer=outer, smooth=smooth)
        elif method == "pdas":
            pdas(qp, qp["x0"], ref_q, outer=outer, smooth=smooth)
        elif method == "lm":
            lm(qp, qp["x0"], ref_q, outer=outer, rho=float(os.environ.get("RHO", "1e-2")),
               smooth=smooth)
        else:
            primal_newton(qp, qp["x0"], ref_q, per_gamma=int(os.environ.get("PER_GAMMA", "6")))


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] in ("newton", "pdas", "lm", "primal"):
        compare(sys.argv[1], sys.argv[2:])
    else:
        compare("newton", sys.argv[1:])
