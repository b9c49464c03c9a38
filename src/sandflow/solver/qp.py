"""Matrix-free solvers for convex quadratic programs

    minimise  f(x) = 1/2 x^T A x + b^T x   subject to  x in C,

with A symmetric positive semi-definite and known only through ``apply_A(x) = A @ x``.

* :func:`mprgp` -- box constraints ``lower <= x <= upper``: MPRGP (modified proportioning with
  reduced gradient projections) of Z. Dostál and J. Schöberl, "Minimizing quadratic functions
  subject to bound constraints with the rate of convergence and finite termination",
  Comput. Optim. Appl. 30(1):23-43, 2005, extended from one-sided to two-sided bounds.
* :func:`apgd` -- any closed convex C given by its Euclidean projection: FISTA of A. Beck and
  M. Teboulle, "A fast iterative shrinkage-thresholding algorithm for linear inverse problems",
  SIAM J. Imaging Sci. 2(1):183-202, 2009, with the gradient-based adaptive restart of
  B. O'Donoghue and E. Candès, "Adaptive restart for accelerated gradient schemes",
  Found. Comput. Math. 15(3):715-732, 2015.

Both report the natural (projected-gradient) KKT residual in the infinity norm,
``||x - P_C(x - (A x + b))||_inf``, which is zero exactly at the minimisers.

One signature for every solve entry point of the QP family (these two, the compiled wrappers
``qp_kernels.apgd_csr`` / ``apgd_stencil``, and the problems' ``PressureProblem.solve``,
``FrictionProblem.solve``, ``DensityCorrection.face_displacement`` and their helpers): the
problem data positionally, then the stopping rule as keyword-only arguments in the order
``tol`` (absolute KKT tolerance), ``rtol`` (relative to the residual at the start, 0: off),
``max_iter`` (the iteration cap), then the rest (step bounds, coupling term, options).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import qp_kernels as qk

ApplyA = Callable[[np.ndarray], np.ndarray]


@dataclass
class QPResult:
    """Outcome of a QP solve."""

    x: np.ndarray      # solution, feasible (exactly inside C)
    iterations: int    # outer iterations performed
    matvecs: int       # number of apply_A calls (norm estimation included)
    residual: float    # ||x - P_C(x - (A x + b))||_inf, from an exactly computed gradient
    converged: bool    # residual <= tol (or, for friction, its flux stop: flux_stop)
    flux_stop: bool = False     # the friction QP stopped on its flux's change (``flux_tol``)
    step: float = 0.0           # FISTA: the last step taken (backtracking: where it ended)


def natural_residual(x: np.ndarray, grad: np.ndarray, project: Callable[[np.ndarray], np.ndarray]) -> float:
    """Natural KKT residual ``||x - project(x - grad)||_inf`` (0 for an empty vector)."""
    return float(np.max(np.abs(x - project(x - grad)), initial=0.0))


class _Counted:
    """Wraps ``apply_A`` and counts its calls."""

    def __init__(self, apply_A: ApplyA):
        self.apply_A, self.calls = apply_A, 0

    def __call__(self, v: np.ndarray) -> np.ndarray:
        self.calls += 1
        return np.asarray(self.apply_A(v), dtype=np.float64)


def _norm_estimate(A: _Counted, n: int, iters: int = 30) -> float:
    """1.1 x (power-iteration estimate of ||A||_2), deterministic start; 1.0 if A looks like 0."""
    if n == 0:
        return 1.0
    v = np.random.default_rng(12345).standard_normal(n)
    v /= np.linalg.norm(v)
    lam = 0.0
    for _ in range(iters):
        w = A(v)
        lam = float(np.linalg.norm(w))
        if lam == 0.0:
            break
        v = w / lam
    return 1.1 * lam if lam > 0.0 else 1.0


def mprgp(apply_A: ApplyA, b: np.ndarray, lower: np.ndarray, upper: np.ndarray, x0: np.ndarray, *,
          tol: float = 1e-6, rtol: float = 0.0, max_iter: int = 1000,
          norm_A: float | None = None) -> QPResult:
    """Minimise ``1/2 x^T A x + b^T x`` subject to ``lower <= x <= upper`` by MPRGP.

    A is symmetric positive semi-definite (given as ``apply_A``); bounds may be -inf/+inf and
    ``lower == upper`` fixes an entry. With g = A x + b, the free set is lower < x < upper,
    phi (free gradient) is g on the free set, beta (chopped gradient) is min(g, 0) at lower and
    max(g, 0) at upper bounds (0 for fixed entries), and the reduced free gradient is
    phi_tilde = min((x - lower)/alpha_bar, phi) where phi > 0, max((x - upper)/alpha_bar, phi)
    where phi < 0. An iterate is proportional when ||beta||^2 <= Gamma^2 phi_tilde . phi
    (Gamma = 1); then a conjugate-gradient step on the free set is taken, or, when it would leave
    the box, an expansion step (feasible half step, then x <- P(x - alpha_bar phi) with
    alpha_bar = 1.9/norm_A). Otherwise a proportioning step along -beta is taken; for two-sided
    bounds it is cut at the opposite bound (this keeps monotone decrease of f).

    x0 is projected onto the box. ``norm_A`` is an upper bound of ||A||_2 (estimated by 30 power
    iterations x 1.1 when None). Stops when the natural residual
    ``||x - P(x - (A x + b))||_inf <= tol``; the gradient is updated incrementally, recomputed
    every 50 iterations and for every convergence test that passes, so the reported residual
    always comes from an exact gradient. With rtol > 0 the target is relaxed to
    max(tol, rtol x the residual at x0) (an inexact solve, as in the staggered passes before the
    last). If f is unbounded below along a search direction the
    iteration stops with ``converged=False``. The vector work of each iteration is fused into
    Numba loops (``qp_kernels``).
    """
    b = np.ascontiguousarray(b, dtype=np.float64)
    lo = np.ascontiguousarray(np.broadcast_to(np.asarray(lower, dtype=np.float64), b.shape))
    hi = np.ascontiguousarray(np.broadcast_to(np.asarray(upper, dtype=np.float64), b.shape))
    if np.any(lo > hi):
        raise ValueError("lower must not exceed upper")
    A = _Counted(apply_A)
    n = b.size
    abar = 1.9 / (_norm_estimate(A, n) if norm_A is None else float(norm_A))
    phi, beta = np.empty(n), np.empty(n)

    def gradient(x):
        return A(x) + b

    def split(x, g):
        return qk.mprgp_split(x, g, lo, hi, abar, phi, beta)

    x = np.clip(np.asarray(x0, dtype=np.float64), lo, hi)
    g = gradient(x)
    bb, pp, res = split(x, g)
    tol = max(tol, rtol * res)
    p = phi.copy()
    it, since_exact, exact = 0, 0, True
    while it < max_iter:
        if res <= tol:
            if exact:
                break
            g = gradient(x)                   # confirm with an exact gradient
            bb, pp, res = split(x, g)
            p, since_exact, exact = phi.copy(), 0, True
            continue
        it += 1
        if bb <= pp:
            if not qk.dot(g, p) > 0.0:        # safeguard: restart CG on the free gradient
                p = phi.copy()
            Ap = A(p)
            pAp = qk.dot(p, Ap)
            a_cg = qk.dot(g, p) / pAp if pAp > 0 else np.inf
            a_f = qk.max_step(x, p, lo, hi)
            if a_cg <= a_f and np.isfinite(a_cg):  # conjugate gradient step
                qk.step_and_project(x, a_cg, p, lo, hi)
                qk.axpy(g, -a_cg, Ap)
                bb, pp, res = split(x, g)
                qk.conjugate_direction(phi, qk.dot(phi, Ap) / pAp, p)
                since_exact += 1
            elif np.isfinite(a_f):            # expansion step
                qk.step_and_project(x, a_f, p, lo, hi)
                g_half = g - a_f * Ap
                split(x, g_half)
                qk.step_and_project(x, abar, phi, lo, hi)
                g = gradient(x)
                bb, pp, res = split(x, g)
                p, since_exact = phi.copy(), 0
            else:                             # unbounded below along p
                break
        else:                                 # proportioning step
            Ad = A(beta)
            dAd = qk.dot(beta, Ad)
            a = min(bb / dAd if dAd > 0 else np.inf, qk.max_step(x, beta, lo, hi))
            if not np.isfinite(a):
                break
            qk.step_and_project(x, a, beta, lo, hi)
            qk.axpy(g, -a, Ad)
            bb, pp, res = split(x, g)
            p = phi.copy()
            since_exact += 1
        if since_exact >= 50:                 # drift control
            g = gradient(x)
            bb, pp, res = split(x, g)
            since_exact = 0
        exact = since_exact == 0
    if not exact:
        g = gradient(x)
        _, _, res = split(x, g)
    return QPResult(x=x, iterations=it, matvecs=A.calls, residual=res, converged=bool(res <= tol))


class BoxProjector:
    """Projection onto the box lower <= x <= upper, with the fused steps ``apgd`` uses."""

    def __init__(self, lower, upper, size: int):
        self.lower = np.ascontiguousarray(np.broadcast_to(np.asarray(lower, dtype=np.float64), (size,)))
        self.upper = np.ascontiguousarray(np.broadcast_to(np.asarray(upper, dtype=np.float64), (size,)))

    def __call__(self, v: np.ndarray) -> np.ndarray:
        return np.clip(v, self.lower, self.upper)

    def gradient_step(self, y, Ay, b, inv_L, out):
        """out = P(y - (A y + b) inv_L)."""
        qk.box_gradient_step(y, Ay, b, inv_L, self.lower, self.upper, out)

    def residual(self, x, Ax, b) -> float:
        """||x - P(x - (A x + b))||_inf."""
        return qk.box_residual(x, Ax, b, self.lower, self.upper)


class _CallableProjector:
    """Adapts a plain function v -> P_C(v) to the projector interface of ``apgd``."""

    def __init__(self, project: Callable[[np.ndarray], np.ndarray]):
        self.project = project

    def __call__(self, v):
        return np.asarray(self.project(v), dtype=np.float64)

    def gradient_step(self, y, Ay, b, inv_L, out):
        out[:] = self(y - (Ay + b) * inv_L)

    def residual(self, x, Ax, b) -> float:
        return natural_residual(x, Ax + b, self)


def apgd(apply_A: ApplyA, b: np.ndarray, project, x0: np.ndarray, *,
         tol: float = 1e-6, rtol: float = 0.0, max_iter: int = 1000,
         lipschitz: float | None = None, check_every: int = 5,
         adaptive: bool = False, lipschitz_start: float | None = None) -> QPResult:
    """Minimise ``1/2 x^T A x + b^T x`` over a closed convex set C by restarted FISTA.

    A is symmetric positive semi-definite (given as ``apply_A``); C is given by its Euclidean
    projection: a function ``project(v) -> P_C(v)`` (which must not modify v), or a projector
    object with fused ``gradient_step`` and ``residual`` methods such as ``BoxProjector``. Step
    1/lipschitz, lipschitz an upper bound of ||A||_2 (30 power iterations x 1.1 when None).
    Momentum is reset whenever (y_k - x_{k+1}) . (x_{k+1} - x_k) > 0 (gradient restart). One
    matvec per iteration: A x_k is computed exactly and A y_k is its linear combination, so the
    natural residual ``||x - P_C(x - (A x + b))||_inf`` at x_k needs only one extra projection;
    it is tested every ``check_every`` iterations, stopping when it is <= tol (or, with rtol > 0,
    <= max(tol, rtol x the residual at x0)).

    adaptive: estimate the step from the local curvature instead of the global bound (FISTA with
    backtracking, Beck & Teboulle 2009 sec. 4, allowed to decrease as in K. Scheinberg,
    D. Goldfarb, X. Bai, Found. Comput. Math. 14:389-417, 2014): start at L = lipschitz/2,
    accept a step d = x_{k+1} - y_k when d.A d <= L d.d (the descent-lemma condition, so every
    accepted step decreases the model as a 1/L step must), else double L (capped at lipschitz)
    and redo it; after each accepted step L shrinks by 2%. L never exceeds the global bound, so
    no step is shorter than the fixed scheme's. On the friction QPs of a 3D collapse it took 23%
    fewer matrix-vector products, but sub-critical piles held with it rested worse (bulk creep
    up to 0.017 against 0.005 cell/s over six piles), so it is off by default.

    lipschitz_start (below lipschitz; not with adaptive): monotone backtracking (Beck & Teboulle
    2009, sec. 4). The step starts at 1/lipschitz_start; a step d = x_{k+1} - y_k with
    d.A d > d.d / step is redone with the step divided by ``qp_kernels.BACKTRACK`` (never below
    1/lipschitz), and the step never grows back, so the accepted steps satisfy the descent
    lemma and FISTA keeps its O(1/k^2) rate with the largest step taken's constant. Where the
    global bound is loose (the cone's in 3D: docs/method.md, "Friction step bound") the steps
    are longer. The result's ``step`` is the last one, a start for the next solve.
    """
    b = np.ascontiguousarray(b, dtype=np.float64)
    proj = project if hasattr(project, "gradient_step") else _CallableProjector(project)
    A = _Counted(apply_A)
    L = _norm_estimate(A, b.size) if lipschitz is None else float(lipschitz)
    x = np.array(proj(np.asarray(x0, dtype=np.float64)), dtype=np.float64)
    Ax = A(x)
    res = proj.residual(x, Ax, b)
    tol = max(tol, rtol * res)
    y, Ay, t, it, checked = x.copy(), Ax.copy(), 1.0, 0, True
    xn = np.empty_like(x)
    every = max(int(check_every), 1)
    L_max = L
    if adaptive:
        L = 0.5 * L_max
    backtrack = lipschitz_start is not None and not adaptive
    step = max(1.0 / L, 1.0 / lipschitz_start) if backtrack else 1.0 / L
    while res > tol and it < max_iter:
        it += 1
        while True:
            if backtrack:
                proj.gradient_step(y, Ay, b, step, xn)
                Axn = A(xn)
                dot, dAd, dd = qk.fista_step_terms(x, xn, y, Axn, Ay)
                if dAd * step <= dd or step <= 1.0 / L_max:
                    break
                step = max(step / qk.BACKTRACK, 1.0 / L_max)
                continue
            proj.gradient_step(y, Ay, b, 1.0 / L, xn)
            Axn = A(xn)
            if not adaptive:
                break
            dAd, dd = qk.step_curvature(xn, y, Axn, Ay)
            if dAd <= L * dd or L >= L_max:
                L = max(0.98 * L, 1e-3 * L_max)
                break
            L = min(2.0 * L, L_max)
        if backtrack:
            t = qk.fista_extrapolate(x, Ax, xn, Axn, y, Ay, t, dot)
        else:
            t = qk.fista_momentum(x, Ax, xn, Axn, y, Ay, t)
        x, xn, Ax = xn, x, Axn
        checked = it % every == 0
        if checked:
            res = proj.residual(x, Ax, b)
    if not checked:
        res = proj.residual(x, Ax, b)
    return QPResult(x=x, iterations=it, matvecs=A.calls, residual=res, converged=bool(res <= tol),
                    step=step if backtrack else 1.0 / L)
