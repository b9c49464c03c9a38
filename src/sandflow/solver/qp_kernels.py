"""Fused Numba loops for the vector work of the QP solvers (``qp``).

Each MPRGP or FISTA iteration does one matrix-vector product and a dozen vector operations
(projections, splits into free and chopped gradients, dot products, axpys). As separate NumPy
calls these cost several times the product itself (each one a pass over memory plus a
temporary); here each group is one pass without temporaries. The arithmetic is the same as the
NumPy formulation in ``qp``'s docstrings, so iterates agree to rounding.

Projections:
* box: clip to [lower, upper] entrywise;
* traceless box (friction in 3D): the first 3 n entries hold n triples (stored as three blocks of
  n, the layout of ``FrictionProblem``); each triple y is projected onto
  {x : x_1 + x_2 + x_3 = 0, |x_i| <= m}, the rest are clipped to [-m, m]
  (see ``project_triple``).
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .operator_kernels import (box_to_cone_into, cone_to_box_into, coupled_apply, csr_normal_apply_into,
                      friction_apply_2d, friction_apply_2d_into, friction_apply_3d,
                      friction_apply_3d_into, pressure_apply_flat_into)


@nb.njit(cache=True, inline="always")
def _clip(v, lo, hi):
    return min(max(v, lo), hi)


@nb.njit(cache=True)
def project_triple(y0, y1, y2, m):
    """Euclidean projection of (y0, y1, y2) onto {x : sum(x) = 0, |x_i| <= m} (m >= 0).

    x_i = clip(y_i - lam, -m, m) with lam the root of the non-increasing h(lam) = sum_i
    clip(y_i - lam, -m, m). Usually no clipping is active and lam = mean(y). Otherwise, with
    y_hi >= y_mid >= y_lo, at most one entry is clipped at +m and one at -m (the sum is 0), so
    the root is one of: only y_hi clipped, lam = (y_mid + y_lo + m) / 2, when y_hi - lam >= m
    and y_mid - y_lo <= m; only y_lo clipped, lam = (y_hi + y_mid - m) / 2, when
    y_lo - lam <= -m and y_hi - y_mid <= m; both, lam = y_mid (x = (m, 0, -m)) otherwise."""
    if m <= 0.0:
        return 0.0, 0.0, 0.0
    lam = (y0 + y1 + y2) / 3.0
    a0, a1, a2 = y0 - lam, y1 - lam, y2 - lam
    if abs(a0) <= m and abs(a1) <= m and abs(a2) <= m:
        return a0, a1, a2
    hi = max(y0, max(y1, y2))
    lo = min(y0, min(y1, y2))
    mid = max(min(y0, y1), min(max(y0, y1), y2))
    lam = 0.5 * (mid + lo + m)
    if not (hi - lam >= m and mid - lo <= m):
        lam = 0.5 * (hi + mid - m)
        if not (lo - lam <= -m and hi - mid <= m):
            lam = mid
    return _clip(y0 - lam, -m, m), _clip(y1 - lam, -m, m), _clip(y2 - lam, -m, m)


@nb.njit(cache=True)
def project_traceless_into(v, m, n_triples, out):
    """out = P(v) for the traceless-box set (module docstring); v and out may be the same."""
    n = n_triples
    for c in range(n):
        x0, x1, x2 = project_triple(v[c], v[n + c], v[2 * n + c], m[c])
        out[c], out[n + c], out[2 * n + c] = x0, x1, x2
    for i in range(3 * n, v.size):
        out[i] = _clip(v[i], -m[i], m[i])


@nb.njit(cache=True)
def box_gradient_step(y, Ay, b, inv_L, lo, hi, out):
    """out = clip(y - (A y + b) / L, lo, hi)."""
    for i in range(y.size):
        out[i] = _clip(y[i] - (Ay[i] + b[i]) * inv_L, lo[i], hi[i])


@nb.njit(cache=True)
def traceless_gradient_step(y, Ay, b, inv_L, m, n_triples, out):
    """out = P(y - (A y + b) / L) for the traceless-box set."""
    for i in range(y.size):
        out[i] = y[i] - (Ay[i] + b[i]) * inv_L
    project_traceless_into(out, m, n_triples, out)


@nb.njit(cache=True)
def box_residual(x, Ax, b, lo, hi):
    """||x - clip(x - (A x + b), lo, hi)||_inf."""
    r = 0.0
    for i in range(x.size):
        r = max(r, abs(x[i] - _clip(x[i] - (Ax[i] + b[i]), lo[i], hi[i])))
    return r


@nb.njit(cache=True)
def traceless_residual(x, Ax, b, m, n_triples, work):
    """||x - P(x - (A x + b))||_inf for the traceless-box set (``work``: scratch of x's size)."""
    for i in range(x.size):
        work[i] = x[i] - (Ax[i] + b[i])
    project_traceless_into(work, m, n_triples, work)
    r = 0.0
    for i in range(x.size):
        r = max(r, abs(x[i] - work[i]))
    return r


@nb.njit(cache=True)
def project_balls_into(v, m, n_balls, k, out):
    """out = P(v) for the ball set of the cone yield (``friction_cone``): the first k n entries
    hold n balls of k components, stored as k blocks of n (component j of ball c at j n + c);
    ball c is projected onto {|x| <= m[c]} (Euclidean norm; the radius is read from the first
    block), i.e. scaled by min(1, m[c] / |x|); the rest are clipped to [-m, m]. v and out may
    be the same."""
    n = n_balls
    for c in range(n):
        r = m[c]
        if r <= 0.0:
            for j in range(k):
                out[j * n + c] = 0.0
            continue
        sq = 0.0
        for j in range(k):
            sq += v[j * n + c] * v[j * n + c]
        scale = 1.0
        if sq > r * r:
            scale = r / np.sqrt(sq)
        for j in range(k):
            out[j * n + c] = scale * v[j * n + c]
    for i in range(k * n, v.size):
        out[i] = _clip(v[i], -m[i], m[i])


@nb.njit(cache=True)
def ball_gradient_step(y, Ay, b, inv_L, m, n_balls, k, out):
    """out = P(y - (A y + b) / L) for the ball set."""
    for i in range(y.size):
        out[i] = y[i] - (Ay[i] + b[i]) * inv_L
    project_balls_into(out, m, n_balls, k, out)


@nb.njit(cache=True)
def ball_residual(x, Ax, b, m, n_balls, k, work):
    """||x - P(x - (A x + b))||_inf for the ball set (``work``: scratch of x's size)."""
    for i in range(x.size):
        work[i] = x[i] - (Ax[i] + b[i])
    project_balls_into(work, m, n_balls, k, work)
    r = 0.0
    for i in range(x.size):
        r = max(r, abs(x[i] - work[i]))
    return r


@nb.njit(cache=True)
def fista_momentum(x, Ax, xn, Axn, y, Ay, t):
    """FISTA extrapolation with gradient restart, in place on (y, Ay); returns the new t.

    Restart (t = 1, y = xn) when (y - xn) . (xn - x) > 0; otherwise t' = (1 + sqrt(1 + 4 t^2))/2,
    y = xn + (t - 1)/t' (xn - x) and A y by the same combination of A xn and A x."""
    dot = 0.0
    for i in range(x.size):
        dot += (y[i] - xn[i]) * (xn[i] - x[i])
    return fista_extrapolate(x, Ax, xn, Axn, y, Ay, t, dot)


@nb.njit(cache=True)
def fista_step_terms(x, xn, y, Axn, Ay):
    """(restart test (y - xn) . (xn - x), d . A d, d . d) for the step d = xn - y (A d = A xn -
    A y) in one pass: the backtracking FISTA's descent-lemma test and ``fista_momentum``'s
    restart test (summed in the same order, so ``fista_extrapolate`` with it is
    ``fista_momentum``)."""
    dot = 0.0
    dAd = 0.0
    dd = 0.0
    for i in range(x.size):
        d = xn[i] - y[i]
        dot -= d * (xn[i] - x[i])
        dAd += d * (Axn[i] - Ay[i])
        dd += d * d
    return dot, dAd, dd


@nb.njit(cache=True)
def fista_extrapolate(x, Ax, xn, Axn, y, Ay, t, dot):
    """``fista_momentum`` given its restart test ``dot`` = (y - xn) . (xn - x): restart or
    extrapolate, in place on (y, Ay); returns the new t."""
    if dot > 0.0:
        for i in range(x.size):
            y[i] = xn[i]
            Ay[i] = Axn[i]
        return 1.0
    tn = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
    mom = (t - 1.0) / tn
    for i in range(x.size):
        y[i] = xn[i] + mom * (xn[i] - x[i])
        Ay[i] = Axn[i] + mom * (Axn[i] - Ax[i])
    return tn


@nb.njit(cache=True, fastmath={"reassoc"})
def step_curvature(xn, y, Axn, Ay):
    """(d . A d, d . d) for the step d = xn - y (A d = A xn - A y)."""
    dAd = 0.0
    dd = 0.0
    for i in range(xn.size):
        d = xn[i] - y[i]
        dAd += d * (Axn[i] - Ay[i])
        dd += d * d
    return dAd, dd


# ---- MPRGP (two-sided bounds) ---------------------------------------------------------------

@nb.njit(cache=True)
def mprgp_split(x, g, lo, hi, abar, phi, beta):
    """Free gradient phi, chopped gradient beta (in place); returns (beta.beta, phit.phi, res).

    phi = g on the free set lo < x < hi; beta = min(g, 0) at lower and max(g, 0) at upper bounds
    (0 for fixed entries); phit = min((x - lo)/abar, phi) where phi > 0, max((x - hi)/abar, phi)
    where phi < 0; res = ||x - clip(x - g, lo, hi)||_inf, the natural residual."""
    bb = 0.0
    pp = 0.0
    res = 0.0
    inv_abar = 1.0 / abar
    for i in range(x.size):
        xi, gi, li, ui = x[i], g[i], lo[i], hi[i]
        at_lo = xi <= li
        at_hi = xi >= ui
        f = 0.0
        c = 0.0
        if not (at_lo or at_hi):
            f = gi
        elif at_lo and not at_hi:
            c = min(gi, 0.0)
        elif at_hi and not at_lo:
            c = max(gi, 0.0)
        phi[i] = f
        beta[i] = c
        bb += c * c
        if f > 0.0:
            pp += min((xi - li) * inv_abar, f) * f
        elif f < 0.0:
            pp += max((xi - ui) * inv_abar, f) * f
        res = max(res, abs(xi - _clip(xi - gi, li, ui)))
    return bb, pp, res


@nb.njit(cache=True)
def max_step(x, d, lo, hi):
    """Largest a >= 0 with lo <= x - a d <= hi."""
    a = np.inf
    for i in range(x.size):
        di = d[i]
        if di > 0.0:
            a = min(a, (x[i] - lo[i]) / di)
        elif di < 0.0:
            a = min(a, (x[i] - hi[i]) / di)
    return max(a, 0.0)


@nb.njit(cache=True)
def step_and_project(x, a, d, lo, hi):
    """x = clip(x - a d, lo, hi) in place."""
    for i in range(x.size):
        x[i] = _clip(x[i] - a * d[i], lo[i], hi[i])


@nb.njit(cache=True)
def axpy(y, a, x):
    """y += a x in place."""
    for i in range(y.size):
        y[i] += a * x[i]


@nb.njit(cache=True)
def conjugate_direction(phi, coef, p):
    """p = phi - coef p in place."""
    for i in range(p.size):
        p[i] = phi[i] - coef * p[i]


@nb.njit(cache=True, fastmath={"reassoc"})
def dot(a, b):
    """a . b; the sum may be reassociated (vectorised), so it can differ from a sequential sum in
    the last bits, deterministically for a given build."""
    s = 0.0
    for i in range(a.size):
        s += a[i] * b[i]
    return s


# ---- restarted FISTA on the friction operator, the whole loop compiled -----------------------

@nb.njit(cache=True)
def friction_apply_flat(x, shape, c0, c1, c2):
    """A2 x (``operator_kernels.friction_apply_2d`` / ``_3d``, a new array) with the face classes
    flattened (1D, C order) and the grid shape as a tuple of 3 (nz = 0 in 2D), so that one
    compiled solver (``apgd_friction``) serves both dimensions."""
    nx, ny, nz = shape
    if nz == 0:
        return friction_apply_2d(x, c0.reshape((nx + 1, ny)), c1.reshape((nx, ny + 1)))
    return friction_apply_3d(x, c0.reshape((nx + 1, ny, nz)), c1.reshape((nx, ny + 1, nz)),
                             c2.reshape((nx, ny, nz + 1)))


@nb.njit(cache=True)
def cone_work(shape, n_box):
    """Scratch arrays of ``cone_apply_into`` for the grid ``shape`` (nz = 0 in 2D) and a box
    layout of n_box unknowns: (w, A2_box w, the three face arrays; f2 empty in 2D)."""
    nx, ny, nz = shape
    if nz == 0:
        return (np.empty(n_box), np.empty(n_box), np.empty((nx + 1) * ny),
                np.empty(nx * (ny + 1)), np.empty(0))
    return (np.empty(n_box), np.empty(n_box), np.empty((nx + 1) * ny * nz),
            np.empty(nx * (ny + 1) * nz), np.empty(nx * ny * (nz + 1)))


@nb.njit(cache=True)
def cone_apply_into(x, out, shape, c0, c1, c2, interior, work):
    """out = T^T A2_box T x, the cone yield set's A2 (``operator_kernels.cone_to_box_into``,
    ``box_to_cone_into``, the box stencil between them), with the scratch arrays ``work`` of
    ``cone_work`` (no allocation: fresh large arrays per product cost page faults, 9 against 1.2
    ms on 40 x 40 x 48 cells)."""
    nx, ny, nz = shape
    w, a, f0, f1, f2 = work
    cone_to_box_into(x, w, nx, ny, nz, interior)
    if nz == 0:
        friction_apply_2d_into(w, a, f0.reshape((nx + 1, ny)), f1.reshape((nx, ny + 1)),
                               c0.reshape((nx + 1, ny)), c1.reshape((nx, ny + 1)))
    else:
        friction_apply_3d_into(w, a, f0.reshape((nx + 1, ny, nz)), f1.reshape((nx, ny + 1, nz)),
                               f2.reshape((nx, ny, nz + 1)), c0.reshape((nx + 1, ny, nz)),
                               c1.reshape((nx, ny + 1, nz)), c2.reshape((nx, ny, nz + 1)))
    box_to_cone_into(a, out, nx, ny, nz, interior)


@nb.njit(cache=True)
def cone_apply_flat(x, shape, c0, c1, c2, interior, n_box):
    """The cone yield set's A2 x (``cone_apply_into``), a new array."""
    out = np.empty(x.size)
    cone_apply_into(x, out, shape, c0, c1, c2, interior, cone_work(shape, n_box))
    return out


@nb.njit(cache=True)
def _friction_operator(x, out, indptr, indices, data, shape, c0, c1, c2, cone, interior, work,
                       coupled, cp, var, full, afull):
    """A x for ``apgd_friction``'s operator: A = G^T G for the CSR matrix G (indptr, indices,
    data) when indptr is not empty, computed into ``out`` (which must not be x); else A = A2 by
    the stencil (``friction_apply_flat``), over all unknowns when ``var`` is empty (a new
    array: copying it into ``out``, a Numba slice assignment, cost twice the product, 105
    against 55 us on 51,776 unknowns), or restricted to the unknowns ``var`` (x and out on
    var, the others 0: full[var] = x, then (A2 full)[var] into ``out``; ``full`` a scratch
    vector of all unknowns, 0 off var); with ``cone`` the stencil is the cone yield set's
    (``cone_apply_into`` with the edges' ``interior`` flags and its scratch ``work``, into
    ``out``, or with var into ``afull``, a scratch of all unknowns); when ``coupled``, plus the
    bodies' term D^T E D (``operator_kernels.coupled_apply`` with the arrays ``cp`` of a
    ``CoupledTerm``, indexed like x). Returns the array holding A x."""
    if indptr.size > 0:
        csr_normal_apply_into(indptr, indices, data, x, out)
    elif var.size > 0:
        for k in range(var.size):
            full[var[k]] = x[k]
        if cone:
            cone_apply_into(full, afull, shape, c0, c1, c2, interior, work)
            a = afull
        else:
            a = friction_apply_flat(full, shape, c0, c1, c2)
        for k in range(var.size):
            out[k] = a[var[k]]
    elif cone:
        cone_apply_into(x, out, shape, c0, c1, c2, interior, work)
    else:
        out = friction_apply_flat(x, shape, c0, c1, c2)
    if coupled:
        coupled_apply(x, out, cp[0], cp[1], cp[2], cp[3], cp[4], cp[5], cp[6], cp[7], cp[8],
                       cp[9])
    return out


@nb.njit(cache=True)
def _residual(x, Ax, b, box, lo, m, n_triples, ball_k, work):
    """The natural residual ||x - P(x - (A x + b))||_inf: ``box_residual`` on [lo, m] when
    ``box`` (n_triples = 0, ball_k = 0, lo = -m), ``ball_residual`` when ball_k > 0 (n_triples
    balls of ball_k components), else ``traceless_residual``."""
    if box:
        return box_residual(x, Ax, b, lo, m)
    if ball_k > 0:
        return ball_residual(x, Ax, b, m, n_triples, ball_k, work)
    return traceless_residual(x, Ax, b, m, n_triples, work)


BACKTRACK = 1.5
"""The factor by which a backtracking FISTA step (``apgd_friction``'s inv_L0, ``qp.apgd``'s
lipschitz_start) shrinks when it fails the descent-lemma test."""


@nb.njit(cache=True)
def apgd_friction(indptr, indices, data, shape, c0, c1, c2, cone, interior, n_box, coupled, cp,
                  var, full, b, m, n_triples, ball_k, x0, inv_L, tol, rtol, max_iter, check_every,
                  flux_tol, inv_L0):
    """``qp.apgd`` on min 1/2 x^T A x + b^T x over the traceless-box set of bound m with n_triples
    triples (n_triples = 0: the box |x_i| <= m_i), or with ball_k > 0 over the ball set of
    n_triples balls of ball_k components (``project_balls_into``), A given as in
    ``_friction_operator``
    (G^T G for a CSR G, or the stencil A2 on the grid ``shape`` with flattened face classes
    c0, c1, c2, restricted to the unknowns ``var`` unless it is empty; plus the coupling term
    D^T E D when ``coupled``), as one compiled loop: the same iterates and stopping rule as
    ``qp.apgd`` with step inv_L. With y_0 = x_0 = P(x0), t_0 = 1:
        x_{k+1} = P(y_k - (A y_k + b) inv_L),
        restart (t = 1, y_{k+1} = x_{k+1}) when (y_k - x_{k+1}) . (x_{k+1} - x_k) > 0, else
        t' = (1 + sqrt(1 + 4 t^2)) / 2, y_{k+1} = x_{k+1} + (t - 1) / t' (x_{k+1} - x_k)
    (``fista_momentum``; A y by the same combination, one product per iteration); the natural
    residual r(x) = ||x - P(x - (A x + b))||_inf is tested every check_every iterations, stop
    when r <= max(tol, rtol r(x_0)) or after max_iter iterations. With flux_tol > 0 also when,
    at a check, the flux moved by at most flux_tol since the previous check (x_0 for the
    first): ||G (x_k - x_j)||_2 = sqrt((x_k - x_j) . (A x_k - A x_j)) <= flux_tol, the energy
    norm of A = G^T G (+ the coupling term), i.e. the 2-norm of the face flux's change.
    With inv_L0 > inv_L the step backtracks (``qp.apgd``'s ``lipschitz_start``): it starts at
    inv_L0, and a step d = x_{k+1} - y_k with d . A d > d . d / step is redone with the step
    divided by BACKTRACK (never below inv_L; it never grows back), so every accepted step
    satisfies the descent lemma of a 1/step step (Beck & Teboulle 2009, sec. 4).
    Returns (x, iterations, matvecs, residual, the tolerance used, stopped on the flux, the
    final step)."""
    n = b.size
    x = np.empty(n)
    work = cone_work(shape, n_box) if cone else cone_work((0, 0, 0), 0)
    afull = np.empty(full.size if cone else 0)
    if ball_k > 0:
        project_balls_into(x0, m, n_triples, ball_k, x)
    else:
        project_traceless_into(x0, m, n_triples, x)
    # box: the one-pass box steps (``BoxProjector``'s, same arithmetic)
    box = n_triples == 0 and ball_k == 0
    lo = -m
    Ax = _friction_operator(x, np.empty(n), indptr, indices, data, shape, c0, c1, c2, cone,
                            interior, work, coupled, cp, var, full, afull)
    scratch = np.empty(n)
    res = _residual(x, Ax, b, box, lo, m, n_triples, ball_k, scratch)
    tol = max(tol, rtol * res)
    y = x.copy()
    Ay = Ax.copy()
    xn = np.empty(n)
    Axn = np.empty(n)
    t = 1.0
    it = 0
    checked = True
    every = max(check_every, 1)
    track = flux_tol > 0.0
    x_check = x.copy() if track else np.empty(0)
    Ax_check = Ax.copy() if track else np.empty(0)
    flux_stop = False
    backtrack = inv_L0 > inv_L
    step = max(inv_L, inv_L0)
    redone = 0
    dot = 0.0
    while res > tol and it < max_iter:
        it += 1
        while True:
            if box:
                box_gradient_step(y, Ay, b, step, lo, m, xn)
            elif ball_k > 0:
                ball_gradient_step(y, Ay, b, step, m, n_triples, ball_k, xn)
            else:
                traceless_gradient_step(y, Ay, b, step, m, n_triples, xn)
            Axn = _friction_operator(xn, Axn, indptr, indices, data, shape, c0, c1, c2, cone,
                                     interior, work, coupled, cp, var, full, afull)
            if not backtrack:
                break
            dot, dAd, dd = fista_step_terms(x, xn, y, Axn, Ay)
            if dAd * step <= dd or step <= inv_L:
                break
            step = max(step / BACKTRACK, inv_L)
            redone += 1
        if backtrack:
            t = fista_extrapolate(x, Ax, xn, Axn, y, Ay, t, dot)
        else:
            t = fista_momentum(x, Ax, xn, Axn, y, Ay, t)
        x, xn = xn, x
        Ax, Axn = Axn, Ax
        checked = it % every == 0
        if checked:
            res = _residual(x, Ax, b, box, lo, m, n_triples, ball_k, scratch)
            if track and res > tol:
                moved = 0.0
                for i in range(n):
                    moved += (x[i] - x_check[i]) * (Ax[i] - Ax_check[i])
                if moved <= flux_tol * flux_tol:
                    flux_stop = True
                    break
                x_check[:] = x
                Ax_check[:] = Ax
    if not checked:
        res = _residual(x, Ax, b, box, lo, m, n_triples, ball_k, scratch)
    return x, it, it + 1 + redone, res, tol, flux_stop, step


NO_COUPLING = (np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2)), np.zeros(0),
               np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0),
               np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0), np.zeros(0))
"""Placeholder arrays of ``coupling.CoupledTerm.kernel_arrays``'s types for a solve without
bodies."""

_NO_CSR = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0))
_ALL = (np.zeros(0, dtype=np.int64), np.zeros(0))      # var, full: all unknowns
_NO_GRID = ((0, 0, 0), np.zeros(0, dtype=np.int8), np.zeros(0, dtype=np.int8),
            np.zeros(0, dtype=np.int8))


_NOT_CONE = (False, np.zeros(0, dtype=np.int8), 0)


def apgd_csr(indptr, indices, data, b, m, n_triples, x0, inv_L, *, tol, rtol, max_iter,
             check_every=5, ball_k=0, flux_tol=0.0, inv_L0=0.0):
    """``apgd_friction`` for A = G^T G (G in CSR form: indptr, indices, data)
    without coupling: ``qp.apgd``'s iterates over the traceless-box set of bound m (ball_k > 0:
    the ball set of n_triples balls). Returns (x, iterations, matvecs, residual, the tolerance
    used, stopped on the flux: ``flux_tol``, the last step taken: where ``inv_L0``'s
    backtracking ended)."""
    return apgd_friction(indptr, indices, data, *_NO_GRID, *_NOT_CONE, False, NO_COUPLING,
                         *_ALL, b, m, n_triples, int(ball_k), x0, inv_L, tol, rtol, max_iter,
                         check_every, float(flux_tol), float(inv_L0))


def apgd_stencil(shape, c0, c1, c2, coupled, cp, b, m, n_triples, x0, inv_L, *, tol, rtol,
                 max_iter, check_every=5, var=None, n_full=0, ball_k=0, interior=None, n_box=0,
                 flux_tol=0.0, inv_L0=0.0):
    """``apgd_friction`` for A = A2 by the stencil (plus the coupling term ``cp`` when
    ``coupled``), over all unknowns, or when ``var`` is given over those of its (sorted)
    indices into the n_full unknowns only (b, m, x0 and ``cp`` indexed like var, the others
    fixed at 0). With ``interior`` (the edges' flags) the cone yield set's stencil (n_box: the
    size of the box layout it composes) and, with ball_k > 0, its ball set. Returns (x,
    iterations, matvecs, residual, the tolerance used, stopped on the flux: ``flux_tol``, the
    last step taken: where ``inv_L0``'s backtracking ended)."""
    sub = _ALL if var is None else (np.ascontiguousarray(var, dtype=np.int64), np.zeros(n_full))
    cone = _NOT_CONE if interior is None else (
        True, np.ascontiguousarray(interior, dtype=np.int8), int(n_box))
    return apgd_friction(*_NO_CSR, shape, c0, c1, c2, *cone, coupled, cp, *sub, b, m, n_triples,
                         int(ball_k), x0, inv_L, tol, rtol, max_iter, check_every,
                         float(flux_tol), float(inv_L0))


# ---- MPRGP on the pressure operator, the whole loop compiled ---------------------------------

@nb.njit(cache=True)
def _apply_compact(v, out, var, full, afull, shape, c0, c1, c2, walls, coupled, cp):
    """out = A1 v (plus, when ``coupled``, the bodies' term D^T E D: ``operator_kernels.
    coupled_apply`` with the arrays ``cp`` of a ``CoupledTerm``) restricted to the entries
    ``var`` (the others fixed at 0): full[var] = v, then (A full)[var]; ``full`` is a scratch
    vector of the whole layout, 0 outside var, ``afull`` one for A full (no allocation)."""
    for k in range(var.size):
        full[var[k]] = v[k]
    pressure_apply_flat_into(full, afull, shape, c0, c1, c2, walls)
    if coupled:
        coupled_apply(full, afull, cp[0], cp[1], cp[2], cp[3], cp[4], cp[5], cp[6], cp[7],
                      cp[8], cp[9])
    for k in range(var.size):
        out[k] = afull[var[k]]


@nb.njit(cache=True)
def _gradient(x, g, var, full, afull, shape, c0, c1, c2, walls, coupled, cp, b):
    """g = A x + b on the entries var (``_apply_compact``)."""
    _apply_compact(x, g, var, full, afull, shape, c0, c1, c2, walls, coupled, cp)
    for i in range(g.size):
        g[i] += b[i]


@nb.njit(cache=True)
def _copy_into(src, dst):
    """dst = src entrywise, in place (a plain loop: Numba's slice assignment cost more)."""
    for i in range(src.size):
        dst[i] = src[i]


@nb.njit(cache=True)
def mprgp_pressure(shape, c0, c1, c2, walls, coupled, cp, var, n_full, b, lo, hi, x0, tol, rtol,
                   max_iter, abar):
    """``qp.mprgp`` for A = A1 (``operator_kernels.pressure_apply_flat_into``: grid shape,
    flattened face classes, walls; plus the bodies' coupling term when ``coupled``, see
    ``_apply_compact``)
    restricted to the entries ``var`` (the others are fixed at 0 and left out;
    b, lo, hi, x0 are given on var), as one compiled loop: the same steps, stopping rule and
    drift control as ``qp.mprgp`` with expansion step abar on the same restricted problem. Its
    vectors are allocated once (a fresh array per product cost page faults).
    Returns (x on var, iterations, matvecs, residual, the tolerance used)."""
    n = b.size
    full = np.zeros(n_full)
    afull = np.empty(n_full)
    x = np.empty(n)
    for i in range(n):
        x[i] = _clip(x0[i], lo[i], hi[i])
    phi = np.empty(n)
    beta = np.empty(n)
    g = np.empty(n)
    Ap = np.empty(n)            # A p, or A beta in a proportioning step
    g_half = np.empty(n)
    _gradient(x, g, var, full, afull, shape, c0, c1, c2, walls, coupled, cp, b)
    calls = 1
    bb, pp, res = mprgp_split(x, g, lo, hi, abar, phi, beta)
    tol = max(tol, rtol * res)
    p = phi.copy()
    it = 0
    since_exact = 0
    exact = True
    while it < max_iter:
        if res <= tol:
            if exact:
                break
            _gradient(x, g, var, full, afull, shape, c0, c1, c2, walls, coupled, cp, b)  # confirm
            calls += 1
            bb, pp, res = mprgp_split(x, g, lo, hi, abar, phi, beta)
            _copy_into(phi, p)
            since_exact = 0
            exact = True
            continue
        it += 1
        if bb <= pp:
            gp = dot(g, p)
            if not gp > 0.0:            # safeguard: restart CG on the free gradient
                _copy_into(phi, p)
                gp = dot(g, p)
            _apply_compact(p, Ap, var, full, afull, shape, c0, c1, c2, walls, coupled, cp)
            calls += 1
            pAp = dot(p, Ap)
            a_cg = gp / pAp if pAp > 0 else np.inf
            a_f = max_step(x, p, lo, hi)
            if a_cg <= a_f and np.isfinite(a_cg):        # conjugate gradient step
                step_and_project(x, a_cg, p, lo, hi)
                axpy(g, -a_cg, Ap)
                bb, pp, res = mprgp_split(x, g, lo, hi, abar, phi, beta)
                conjugate_direction(phi, dot(phi, Ap) / pAp, p)
                since_exact += 1
            elif np.isfinite(a_f):                       # expansion step
                step_and_project(x, a_f, p, lo, hi)
                for i in range(n):
                    g_half[i] = g[i] - a_f * Ap[i]
                mprgp_split(x, g_half, lo, hi, abar, phi, beta)
                step_and_project(x, abar, phi, lo, hi)
                _gradient(x, g, var, full, afull, shape, c0, c1, c2, walls, coupled, cp, b)
                calls += 1
                bb, pp, res = mprgp_split(x, g, lo, hi, abar, phi, beta)
                _copy_into(phi, p)
                since_exact = 0
            else:                                        # unbounded below along p
                break
        else:                                            # proportioning step
            _apply_compact(beta, Ap, var, full, afull, shape, c0, c1, c2, walls, coupled, cp)
            calls += 1
            dAd = dot(beta, Ap)
            a = min(bb / dAd if dAd > 0 else np.inf, max_step(x, beta, lo, hi))
            if not np.isfinite(a):
                break
            step_and_project(x, a, beta, lo, hi)
            axpy(g, -a, Ap)
            bb, pp, res = mprgp_split(x, g, lo, hi, abar, phi, beta)
            _copy_into(phi, p)
            since_exact += 1
        if since_exact >= 50:                            # drift control
            _gradient(x, g, var, full, afull, shape, c0, c1, c2, walls, coupled, cp, b)
            calls += 1
            bb, pp, res = mprgp_split(x, g, lo, hi, abar, phi, beta)
            since_exact = 0
        exact = since_exact == 0
    if not exact:
        _gradient(x, g, var, full, afull, shape, c0, c1, c2, walls, coupled, cp, b)
        calls += 1
        bb, pp, res = mprgp_split(x, g, lo, hi, abar, phi, beta)
    return x, it, calls, res, tol
