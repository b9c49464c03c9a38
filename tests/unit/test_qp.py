"""Tests of sandflow.solver.qp (MPRGP and restarted FISTA) against scipy references and the KKT conditions."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear, minimize

from sandflow.solver.qp import BoxProjector, QPResult, apgd, mprgp, natural_residual


# ----------------------------------------------------------------------------- helpers
def make_problem(seed: int, kind: str):
    """Random least-squares QP: A = D^T D (+ shift I), b = -D^T t, so f(x) = 1/2||Dx - t||^2 - 1/2||t||^2.

    kind: "tall" (full column rank), "shifted" (D^T D + 1e-2 I, D short), "singular" (D short).
    Returns (A, b, Daug, taug) where A = Daug^T Daug, b = -Daug^T taug.
    """
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 61))
    m = 2 * n if kind == "tall" else max(n // 2, 2)
    D = rng.standard_normal((m, n))
    t = rng.standard_normal(m)
    if kind == "shifted":
        D = np.vstack([D, np.sqrt(1e-2) * np.eye(n)])
        t = np.concatenate([t, np.zeros(n)])
    return D.T @ D, -D.T @ t, D, t


def make_bounds(seed: int, n: int, kind: str):
    rng = np.random.default_rng(seed + 1000)
    if kind == "lower":
        return np.zeros(n), np.full(n, np.inf)
    if kind == "two_sided":
        mm = rng.uniform(0.0, 1.0, n)
        mm[rng.random(n) < 0.2] = 0.0
        return -mm, mm
    assert kind == "fixed"   # x >= -0.3 or unbounded, ~30 % of the entries fixed at random values
    lo = np.where(rng.random(n) < 0.5, -0.3, -np.inf)
    hi = np.full(n, np.inf)
    fixed = rng.random(n) < 0.3
    fixed[0] = True
    c = rng.uniform(-1.0, 1.0, n)
    lo[fixed] = hi[fixed] = c[fixed]
    return lo, hi


def objective(A, b, x):
    return 0.5 * x @ A @ x + b @ x


def box_reference(A, b, D, t, lo, hi, full_rank: bool):
    """Reference minimiser over the box: fixed entries eliminated, then bvls (full rank) or L-BFGS-B."""
    fixed = lo == hi
    x = np.where(fixed, lo, 0.0)
    F = ~fixed
    DF, tF = D[:, F], t - D[:, fixed] @ x[fixed]
    if full_rank:
        sol = lsq_linear(DF, tF, bounds=(lo[F], hi[F]), method="bvls", tol=1e-15, max_iter=10_000)
        x[F] = sol.x
    else:
        AF, bF = DF.T @ DF, -DF.T @ tF
        res = minimize(lambda z: (0.5 * z @ AF @ z + bF @ z, AF @ z + bF), np.clip(np.zeros(F.sum()), lo[F], hi[F]),
                       jac=True, method="L-BFGS-B", bounds=list(zip(lo[F], hi[F])),
                       options=dict(ftol=1e-16, gtol=1e-13, maxiter=50_000, maxcor=50))
        x[F] = res.x
    return np.clip(x, lo, hi)


def box_residual(A, b, lo, hi, x):
    return natural_residual(x, A @ x + b, lambda v: np.clip(v, lo, hi))


def counted(A):
    calls = [0]

    def apply_A(v):
        calls[0] += 1
        return A @ v
    return apply_A, calls


def grid_laplacian(N: int, shift: float):
    """Matrix-free 5-point graph Laplacian on an N x N cell grid (Neumann) plus shift * I."""
    def apply(v):
        u = v.reshape(N, N)
        out = shift * u
        d = u[1:, :] - u[:-1, :]
        out[1:, :] += d
        out[:-1, :] -= d
        d = u[:, 1:] - u[:, :-1]
        out[:, 1:] += d
        out[:, :-1] -= d
        return out.ravel()
    return apply


def project_block_sum_zero(v, m):
    """Euclidean projection onto {x in R^(3k): each block of 3 sums to 0, |x_i| <= m_i}.

    x = clip(v - lam_j, -m, m) with one shift lam_j per block, found by vectorised bisection."""
    V, M = v.reshape(-1, 3), m.reshape(-1, 3)
    lo = np.min(V - M, axis=1)      # block sum >= 0 here
    hi = np.max(V + M, axis=1)      # block sum <= 0 here
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        s = np.clip(V - mid[:, None], -M, M).sum(axis=1)
        lo, hi = np.where(s > 0, mid, lo), np.where(s > 0, hi, mid)
    return np.clip(V - 0.5 * (lo + hi)[:, None], -M, M).ravel()


CASES = [(seed, pk, bk) for pk in ("tall", "shifted", "singular")
         for bk in ("lower", "two_sided", "fixed") for seed in range(4)]


# ----------------------------------------------------------------------------- natural residual
def test_natural_residual_values():
    proj = lambda v: np.clip(v, 0.0, 1.0)  # noqa: E731
    x = np.array([0.0, 0.5, 1.0, 0.2])
    g = np.array([3.0, 0.1, -2.0, 0.5])   # optimal, 0.1 off, optimal, clipped to distance 0.2
    assert natural_residual(x, g, proj) == pytest.approx(0.2)
    assert natural_residual(x[[0, 2]], g[[0, 2]], proj) == 0.0
    assert natural_residual(np.zeros(0), np.zeros(0), proj) == 0.0


# ----------------------------------------------------------------------------- MPRGP vs scipy
@pytest.mark.parametrize("seed,pkind,bkind", CASES)
def test_mprgp_matches_reference(seed, pkind, bkind):
    A, b, D, t = make_problem(seed, pkind)
    n = b.size
    lo, hi = make_bounds(seed, n, bkind)
    x0 = 3.0 * np.random.default_rng(seed + 7).standard_normal(n)   # infeasible start: must be projected
    tol = 1e-9
    apply_A, calls = counted(A)
    r = mprgp(apply_A, b, lo, hi, x0, tol=tol, max_iter=5000)
    assert isinstance(r, QPResult)
    assert r.converged and r.residual <= tol
    assert r.matvecs == calls[0]
    assert 0 < r.iterations < 5000
    assert np.all(lo <= r.x) and np.all(r.x <= hi)
    assert np.array_equal(r.x[lo == hi], lo[lo == hi])
    assert r.residual == pytest.approx(box_residual(A, b, lo, hi, r.x), rel=1e-6, abs=1e-13)

    xr = box_reference(A, b, D, t, lo, hi, full_rank=pkind != "singular")
    f, fr = objective(A, b, r.x), objective(A, b, xr)
    scale = max(1.0, abs(fr))
    if pkind == "singular":                      # minimiser not unique: compare objective values only
        assert f <= fr + 1e-9 * scale
        assert abs(f - fr) <= 1e-7 * scale
    else:
        assert box_residual(A, b, lo, hi, xr) < 1e-8     # the reference itself is accurate
        assert np.linalg.norm(r.x - xr) <= 1e-5 * max(1.0, np.linalg.norm(xr))
        assert abs(f - fr) <= 1e-10 * scale


@pytest.mark.parametrize("seed,pkind,bkind", [c for c in CASES if c[2] != "fixed"])
def test_kkt_conditions(seed, pkind, bkind):
    A, b, _, _ = make_problem(seed, pkind)
    lo, hi = make_bounds(seed, b.size, bkind)
    tol = 1e-9
    for solver in ("mprgp", "apgd"):
        if solver == "mprgp":
            r = mprgp(lambda v: A @ v, b, lo, hi, np.zeros(b.size), tol=tol, max_iter=5000)
        else:
            r = apgd(lambda v: A @ v, b, lambda v: np.clip(v, lo, hi), np.zeros(b.size), tol=tol, max_iter=100_000)
        assert r.converged
        x, g = r.x, A @ r.x + b
        at_lo, at_hi = (x == lo) & (lo < hi), (x == hi) & (lo < hi)
        inside = (x - lo > tol) & (hi - x > tol)
        assert np.all(g[at_lo] >= -tol)
        assert np.all(g[at_hi] <= tol)
        assert np.all(np.abs(g[inside]) <= tol)
        # every entry is either on a bound, strictly inside, fixed, or within tol of a bound
        near = ~(at_lo | at_hi | inside | (lo == hi))
        assert np.all(np.minimum(x - lo, hi - x)[near] <= tol)
        if pkind != "singular":                   # (singular: interior minimisers may exist)
            assert at_lo.any() and inside.any()   # the test exercises both kinds of entries


@pytest.mark.parametrize("bkind", ["lower", "two_sided"])
@pytest.mark.parametrize("seed", range(3))
def test_b_zero_singular(seed, bkind):
    A, _, D, _ = make_problem(seed, "singular")
    n = A.shape[0]
    lo, hi = make_bounds(seed, n, bkind)
    x0 = np.abs(np.random.default_rng(seed).standard_normal(n))
    r = mprgp(lambda v: A @ v, np.zeros(n), lo, hi, x0, tol=1e-10, max_iter=5000)
    assert r.converged and r.residual <= 1e-10
    assert np.all(lo <= r.x) and np.all(r.x <= hi)
    assert np.linalg.norm(D @ x0) > 1e-1                 # the start is not optimal
    assert np.linalg.norm(D @ r.x) <= 1e-6               # min of 1/2||Dx||^2 over the box is 0 (x = 0 feasible)


# ----------------------------------------------------------------------------- warm start
@pytest.mark.parametrize("seed,pkind,bkind", [(s, p, bk) for s in range(3) for p in ("tall", "shifted")
                                              for bk in ("lower", "two_sided", "fixed")])
def test_warm_start_from_solution(seed, pkind, bkind):
    A, b, D, t = make_problem(seed, pkind)
    lo, hi = make_bounds(seed, b.size, bkind)
    xr = box_reference(A, b, D, t, lo, hi, full_rank=True)
    cold = mprgp(lambda v: A @ v, b, lo, hi, np.zeros(b.size), tol=1e-8, max_iter=5000)
    warm = mprgp(lambda v: A @ v, b, lo, hi, xr, tol=1e-8, max_iter=5000)
    assert warm.converged and warm.iterations <= 2 < cold.iterations
    wa = apgd(lambda v: A @ v, b, lambda v: np.clip(v, lo, hi), xr, tol=1e-8, check_every=1, lipschitz=np.linalg.norm(A, 2))
    assert wa.converged and wa.iterations <= 2
    # a start a hair outside the box (where the bound is active) must still give an exactly feasible x
    out = xr - 1e-12 * (xr == lo) + 1e-12 * ((xr == hi) & (lo < hi))
    assert np.any(out != xr)
    for r in (mprgp(lambda v: A @ v, b, lo, hi, out, tol=1e-8),
              apgd(lambda v: A @ v, b, lambda v: np.clip(v, lo, hi), out, tol=1e-8)):
        assert r.converged and np.all(lo <= r.x) and np.all(r.x <= hi)


# ----------------------------------------------------------------------------- APGD
@pytest.mark.parametrize("seed,pkind,bkind", [c for c in CASES if c[1] != "singular"][::2])
def test_apgd_box_matches_mprgp(seed, pkind, bkind):
    A, b, _, _ = make_problem(seed, pkind)
    lo, hi = make_bounds(seed, b.size, bkind)
    x0 = np.random.default_rng(seed).standard_normal(b.size)
    rm = mprgp(lambda v: A @ v, b, lo, hi, x0, tol=1e-10, max_iter=5000)
    apply_A, calls = counted(A)
    ra = apgd(apply_A, b, lambda v: np.clip(v, lo, hi), x0, tol=1e-10, max_iter=100_000)
    assert rm.converged and ra.converged and ra.residual <= 1e-10
    assert ra.matvecs == calls[0] <= ra.iterations + 31   # one matvec per iteration (+ 30 power iterations)
    assert np.all(lo <= ra.x) and np.all(ra.x <= hi)
    assert ra.residual == pytest.approx(box_residual(A, b, lo, hi, ra.x), rel=1e-6, abs=1e-14)
    assert np.linalg.norm(ra.x - rm.x) <= 1e-5 * max(1.0, np.linalg.norm(rm.x))
    assert abs(objective(A, b, ra.x) - objective(A, b, rm.x)) <= 1e-10 * max(1.0, abs(objective(A, b, rm.x)))


@pytest.mark.parametrize("seed,pkind,bkind", [c for c in CASES if c[1] != "singular"][1::2])
def test_apgd_adaptive_step_and_rtol(seed, pkind, bkind):
    """The curvature-adaptive step reaches the same minimiser; rtol stops (FISTA and MPRGP) once
    the residual fell below rtol x its value at the start."""
    A, b, _, _ = make_problem(seed, pkind)
    lo, hi = make_bounds(seed, b.size, bkind)
    x0 = np.random.default_rng(seed).standard_normal(b.size)
    L = np.linalg.norm(A, 2)
    proj = BoxProjector(lo, hi, b.size)
    fixed = apgd(lambda v: A @ v, b, proj, x0, tol=1e-10, max_iter=100_000, lipschitz=L)
    adapt = apgd(lambda v: A @ v, b, proj, x0, tol=1e-10, max_iter=100_000, lipschitz=L, adaptive=True)
    assert adapt.converged and np.all(lo <= adapt.x) and np.all(adapt.x <= hi)
    assert np.linalg.norm(adapt.x - fixed.x) <= 1e-5 * max(1.0, np.linalg.norm(fixed.x))
    assert adapt.residual == pytest.approx(box_residual(A, b, lo, hi, adapt.x), rel=1e-6, abs=1e-14)
    r0 = box_residual(A, b, lo, hi, np.clip(x0, lo, hi))
    loose = apgd(lambda v: A @ v, b, proj, x0, tol=1e-12, max_iter=100_000, lipschitz=L, rtol=0.1,
                 check_every=1)
    assert loose.residual <= 0.1 * r0 and loose.iterations < fixed.iterations
    loose_m = mprgp(lambda v: A @ v, b, lo, hi, x0, tol=1e-12, max_iter=5000, rtol=0.1)
    assert loose_m.residual <= 0.1 * r0


@pytest.mark.parametrize("seed,pkind,bkind", [c for c in CASES if c[1] != "singular"][::2])
def test_apgd_backtracking_step_keeps_the_descent_lemma_and_the_minimiser(seed, pkind, bkind):
    """lipschitz_start: the step starts at 1 / lipschitz_start and shrinks (never below 1 / L)
    only where a step fails d.A d <= d.d / step, so every accepted step decreases the model as
    a 1/step step must; it reaches the fixed step's minimiser, and a start at the bound is the
    fixed step."""
    A, b, _, _ = make_problem(seed, pkind)
    lo, hi = make_bounds(seed, b.size, bkind)
    x0 = np.random.default_rng(seed).standard_normal(b.size)
    L = np.linalg.norm(A, 2)
    proj = BoxProjector(lo, hi, b.size)
    steps = []

    def apply(v):
        steps.append(v.copy())
        return A @ v
    fixed = apgd(lambda v: A @ v, b, proj, x0, tol=1e-10, max_iter=100_000, lipschitz=L)
    same = apgd(lambda v: A @ v, b, proj, x0, tol=1e-10, max_iter=100_000, lipschitz=L,
                lipschitz_start=L)
    assert same.iterations == fixed.iterations and np.array_equal(same.x, fixed.x)
    back = apgd(apply, b, proj, x0, tol=1e-10, max_iter=100_000, lipschitz=L,
                lipschitz_start=0.05 * L)
    assert back.converged and np.all(lo <= back.x) and np.all(back.x <= hi)
    assert 1.0 / L <= back.step <= 20.0 / L
    assert back.matvecs > back.iterations + 1               # it did backtrack
    assert np.linalg.norm(back.x - fixed.x) <= 1e-5 * max(1.0, np.linalg.norm(fixed.x))
    assert back.residual == pytest.approx(box_residual(A, b, lo, hi, back.x), rel=1e-6, abs=1e-14)


@pytest.mark.parametrize("seed", range(8))
def test_apgd_block_sum_zero_matches_slsqp(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 5))
    n = 3 * k
    D = rng.standard_normal((n, n))
    A = D.T @ D + 0.1 * np.eye(n)
    b = 10.0 * rng.standard_normal(n)
    m = rng.uniform(0.05, 1.0, n)
    proj = lambda v: project_block_sum_zero(v, m)  # noqa: E731

    # the test's projection is a projection: feasible, idempotent, obtuse-angle property
    v = 3.0 * rng.standard_normal(n)
    pv = proj(v)
    v_copy = v.copy()
    proj(v)
    assert np.array_equal(v, v_copy)
    assert np.all(np.abs(pv) <= m) and np.allclose(pv.reshape(-1, 3).sum(axis=1), 0.0, atol=1e-12)
    assert np.allclose(proj(pv), pv, atol=1e-13)
    for _ in range(20):
        z = proj(3.0 * rng.standard_normal(n))
        assert (v - pv) @ (z - pv) <= 1e-10

    tol = 1e-9
    r = apgd(lambda u: A @ u, b, proj, np.zeros(n), tol=tol, max_iter=100_000, check_every=3)
    assert r.converged and r.residual <= tol
    assert r.residual == pytest.approx(natural_residual(r.x, A @ r.x + b, proj), rel=1e-6, abs=1e-14)
    assert np.all(np.abs(r.x) <= m) and np.allclose(r.x.reshape(-1, 3).sum(axis=1), 0.0, atol=1e-12)

    E = np.kron(np.eye(k), np.ones((1, 3)))
    ref = minimize(lambda z: 0.5 * z @ A @ z + b @ z, np.zeros(n), jac=lambda z: A @ z + b, method="SLSQP",
                   bounds=list(zip(-m, m)), constraints=[dict(type="eq", fun=lambda z: E @ z, jac=lambda z: E)],
                   options=dict(ftol=1e-12, maxiter=1000))
    assert ref.success
    assert np.linalg.norm(r.x - ref.x) <= 1e-5 * max(1.0, np.linalg.norm(ref.x))
    f, fr = objective(A, b, r.x), objective(A, b, ref.x)
    assert f <= fr + 1e-9 * max(1.0, abs(fr))
    assert abs(f - fr) <= 1e-8 * max(1.0, abs(fr))
    assert np.any(np.abs(np.abs(r.x) - m) < 1e-12)   # some bound is active: the constraints matter


# ----------------------------------------------------------------------------- matrix-free Laplacian
# observed: 509 (offset 0, ~1 % active) and 69 (offset 0.3, ~39 % active) iterations; the bounds leave ~2x room
@pytest.mark.parametrize("offset,max_expected", [(0.0, 1000), (0.3, 150)])
def test_mprgp_grid_laplacian(offset, max_expected):
    N = 64
    n = N * N
    lap = grid_laplacian(N, 1e-3)
    rng = np.random.default_rng(42)
    v = rng.standard_normal(n)
    w = rng.standard_normal(n)
    assert v @ lap(w) == pytest.approx(w @ lap(v), rel=1e-12)     # symmetric
    assert np.allclose(lap(np.ones(n)), 1e-3)                      # Neumann: constants in the kernel of L
    b = rng.standard_normal(n)
    b += offset - b.mean()
    lo, hi = np.zeros(n), np.full(n, np.inf)
    max_iter = 5000

    def independent_residual(x):
        g = lap(x) + b
        return float(np.max(np.abs(x - np.maximum(x - g, 0.0))))

    r = mprgp(lap, b, lo, hi, np.zeros(n), tol=1e-8, max_iter=max_iter)
    assert r.converged and r.residual <= 1e-8
    assert r.iterations <= max_expected < max_iter
    assert np.all(r.x >= 0.0)
    # the reported residual comes from an exactly recomputed gradient: bitwise equal to ours
    assert r.residual == independent_residual(r.x)
    active = r.x == 0.0
    assert 0 < active.sum() < n                                    # a genuinely constrained problem
    assert np.all((lap(r.x) + b)[active] >= -1e-8)
    # with the bound on ||A|| given (||L|| <= 8 + shift), no power-iteration matvecs are spent
    r2 = mprgp(lap, b, lo, hi, np.zeros(n), tol=1e-8, max_iter=max_iter, norm_A=8.0 + 1e-3)
    assert r2.converged and r2.residual <= 1e-8 and r2.iterations <= max_expected
    assert r2.matvecs <= 1.3 * r2.iterations + 10      # ~1 matvec per CG/proportioning step, 2 per expansion
    assert np.linalg.norm(r2.x - r.x) <= 1e-3 * np.linalg.norm(r.x)
    # stopped early (mid CG sequence): not converged, residual still exact
    r3 = mprgp(lap, b, lo, hi, np.zeros(n), tol=1e-8, max_iter=7)
    assert r3.iterations == 7 and not r3.converged
    assert r3.residual == independent_residual(r3.x) > 1e-8


def test_compiled_pressure_mprgp_matches_mprgp():
    """``PressureProblem.solve_compiled`` (the MPRGP loop compiled) takes the steps of
    ``qp.mprgp`` on the same problem (over the variable entries, ``solve_python``): same
    iterations, matvecs and solution (2D, 3D, with and without wall unknowns, from a warm start
    and inexact); and leaving the fixed entries out gives the solution of the full problem."""
    from sandflow.solver.grid import Grid, SolidMask
    from sandflow.solver.pressure import PressureProblem
    rng = np.random.default_rng(11)
    for shape in [(14, 9), (7, 6, 5)]:
        grid = Grid(shape, 0.1)
        solid = np.zeros(shape, bool)
        solid[0] = True
        solid[2:4, 1:3] = True
        mask = SolidMask(grid, solid)
        for walls in (True, False):
            prob = PressureProblem(mask, walls=walls)
            phi = np.where(rng.random(shape) < 0.6, 0.9 + 0.3 * rng.random(shape), 0.0)
            q = [0.2 * rng.standard_normal(grid.face_shape(a)) * mask.open_face[a]
                 for a in range(grid.dim)]
            b = prob.rhs(phi, q)
            x0 = np.clip(rng.standard_normal(b.size), 0, None)
            for rtol in (0.0, 0.01):
                ref = prob.solve_python(prob.apply_A, prob.norm_A, b, x0, tol=1e-9, rtol=rtol,
                                        max_iter=5000)
                got = prob.solve_compiled(b, x0, tol=1e-9, rtol=rtol, max_iter=5000)
                assert got.iterations == ref.iterations > 3
                assert got.matvecs == ref.matvecs and got.converged == ref.converged
                assert np.allclose(got.x, ref.x, rtol=0, atol=1e-12)
                assert np.isclose(got.residual, ref.residual, rtol=1e-9, atol=1e-15)
                assert prob.variable.size < b.size
            full = mprgp(prob.apply_A, b, prob.lower, prob.upper, x0, tol=1e-11,
                         max_iter=20000, norm_A=prob.norm_A)
            got = prob.solve_compiled(b, x0, tol=1e-11, max_iter=20000)
            assert full.converged and got.converged
            assert np.allclose(got.x, full.x, rtol=0, atol=1e-8)
