"""Friction feasible set: exact projection onto {sum = 0, |s_i| <= m}; edge bounds at walls."""
import functools

import numpy as np
import pytest
from scipy.optimize import minimize

from sandflow.solver.friction import FrictionProblem, edge_pressure, project_traceless_box
from sandflow.solver.grid import Grid, SolidMask


def test_traceless_projection_matches_reference():
    rng = np.random.default_rng(0)
    y = rng.standard_normal((3, 40)) * 2
    m = rng.random(40)
    m[:3] = 0.0
    x = project_traceless_box(y, m)
    assert np.allclose(x.sum(axis=0), 0, atol=1e-12)
    assert np.all(np.abs(x) <= m + 1e-12)
    for c in range(40):
        ref = minimize(lambda z: 0.5 * np.sum((z - y[:, c]) ** 2), np.zeros(3), method="SLSQP",
                       jac=lambda z: z - y[:, c], bounds=[(-m[c], m[c])] * 3,
                       constraints=[{"type": "eq", "fun": np.sum, "jac": lambda z: np.ones(3)}],
                       options={"ftol": 1e-14, "maxiter": 200})
        assert np.allclose(x[:, c], ref.x, atol=1e-6)


def test_edge_pressure_uses_wall_normal_stress():
    grid = Grid((4, 3), 1.0)
    mask = SolidMask(grid)
    p = np.zeros(grid.shape)
    pw = [np.zeros(grid.face_shape(a)) for a in range(2)]
    pw[1][:, 0] = 5.0          # floor carries a load, interior pressure zero (thin layer)
    p[1, 1] = 8.0
    pe = edge_pressure(mask, p, pw)[0]
    assert np.allclose(pe[1:-1, 0], 5.0)            # floor nodes: wall normal stress
    assert np.isclose(pe[2, 2], 8.0 / 4)            # interior node: mean of its 4 cells


def _friction_case(shape, seed):
    """A friction QP on a grid with solid cells, loaded in part of it (the rest has p = 0)."""
    from sandflow.solver.friction import FrictionProblem
    grid = Grid(shape, 0.1)
    solid = np.zeros(shape, bool)
    solid[0] = True
    solid[..., 0] = True
    solid[2:4, 1:3] = True
    mask = SolidMask(grid, solid)
    fp = FrictionProblem(mask)
    rng = np.random.default_rng(seed)
    p = np.where(rng.random(shape) < 0.5, rng.random(shape), 0.0)
    p_wall = [np.zeros(grid.face_shape(a)) for a in range(grid.dim)]
    q_p = [rng.standard_normal(grid.face_shape(a)) * mask.open_face[a] for a in range(grid.dim)]
    return fp, p, p_wall, q_p


def test_stress_div_matrix_is_the_operator():
    for shape in [(7, 5), (5, 4, 6)]:
        fp, *_ = _friction_case(shape, 0)
        v = np.random.default_rng(1).standard_normal(fp.packing.size)
        faces = np.concatenate([f.ravel() for f in fp.div(v)])
        assert np.allclose(fp.matrix @ v, faces, rtol=0, atol=1e-12)
        assert np.allclose(fp.matrix.T @ (fp.matrix @ v), fp.apply_A(v), rtol=0, atol=1e-12)
        # the operator on a support: products and adjoint are the restrictions
        from sandflow.solver.friction import SupportOperator
        support = np.flatnonzero(np.random.default_rng(2).random(v.size) < 0.3)
        op = SupportOperator(fp.matrix, support)
        w = np.zeros_like(v)
        w[support] = v[support]
        assert np.allclose(op(v[support]), fp.apply_A(w)[support], rtol=0, atol=1e-12)
        assert np.allclose(op.adjoint(faces), fp.div_adjoint(fp.div(v))[support], rtol=0,
                           atol=1e-12)


def test_solve_on_support_equals_solve_over_all_unknowns(monkeypatch):
    """Unknowns of bound 0 are 0 at every feasible point: dropping them changes nothing."""
    import sandflow.solver.friction as friction
    monkeypatch.setattr(friction, "CSR_SUPPORT_MAX",                     # always CSR on it
                        {"box": {2: 1.0, 3: 1.0}, "cone": {2: 1.0, 3: 1.0}})
    for shape in [(9, 7), (6, 5, 7)]:
        fp, p, p_wall, q_p = _friction_case(shape, 2)
        m = fp.bounds(0.5, p, p_wall)
        assert 0 < np.count_nonzero(m) < m.size
        x0 = np.random.default_rng(3).standard_normal(fp.packing.size) * 0.1
        full, q_full = fp.solve(q_p, 0.5, p, p_wall, x0, tol=1e-10, max_iter=20000,
                                support=False)
        part, q_part = fp.solve(q_p, 0.5, p, p_wall, x0, tol=1e-10, max_iter=20000,
                                support=True)
        assert full.converged and part.converged
        assert np.all(part.x[m == 0] == 0.0)
        # same problem: the KKT residual of the support solution over all unknowns is small
        g = fp.apply_A(part.x) + fp.div_adjoint(q_p)
        proj = fp.projector(m)
        assert np.abs(part.x - proj(part.x - g)).max() <= 1e-9
        for a, b in zip(q_full, q_part):
            assert np.allclose(a, b, rtol=0, atol=1e-7)


@pytest.mark.parametrize("yield_set", ["box", "cone"])
@pytest.mark.parametrize("shape", [(9, 7), (6, 5, 7)])
def test_stencil_support_path_takes_the_iterates_of_the_solve_over_all_unknowns(shape,
                                                                               yield_set):
    """The support path by the stencil (vectors on the loaded unknowns, the region's stencil on
    a vector 0 off them) is the solve over all unknowns bit for bit: its sums skip only terms
    that are exactly 0, in the same order. Same iterations, residual and flux."""
    from sandflow.solver.friction_cone import ConeFrictionProblem
    fp, p, p_wall, q_p = _friction_case(shape, 4)
    if yield_set == "cone":
        fp = ConeFrictionProblem(fp.mask)
    m = fp.bounds(0.5, p, p_wall)
    assert 0.1 < np.count_nonzero(m) / m.size < 0.9
    x0 = np.random.default_rng(5).standard_normal(fp.packing.size) * 0.1
    kw = dict(tol=1e-13, max_iter=5000)
    full, q_full = fp.solve(q_p, 0.5, p, p_wall, x0, support=False, **kw)
    part, q_part = fp.solve(q_p, 0.5, p, p_wall, x0, support="stencil", **kw)
    assert full.iterations == part.iterations > 30
    assert full.residual == part.residual
    assert np.array_equal(full.x, part.x)
    for a, b in zip(q_full, q_part):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("support", ["csr", "stencil", False])
def test_flux_stop_ends_the_solve_once_the_flux_stops_moving(support):
    """flux_tol > 0: the solve also ends at a residual check where the face flux moved by at
    most flux_tol (2-norm) since the previous check; the flux it returns is then within reach
    of the converged one, and a tolerance no check meets changes nothing."""
    from sandflow.solver.friction_cone import ConeFrictionProblem
    fp, p, p_wall, q_p = _friction_case((6, 5, 7), 6)
    fp = ConeFrictionProblem(fp.mask)
    x0 = np.zeros(fp.packing.size)
    kw = dict(tol=1e-12, max_iter=20000, support=support)
    ref, q_ref = fp.solve(q_p, 0.5, p, p_wall, x0, **kw)
    assert not ref.flux_stop and ref.converged
    never, _ = fp.solve(q_p, 0.5, p, p_wall, x0, flux_tol=1e-300, **kw)
    assert never.iterations == ref.iterations and np.array_equal(never.x, ref.x)
    flux = lambda q: np.concatenate([a.ravel() for a in q])       # noqa: E731
    for flux_tol in (1e-3, 1e-5):
        res, q = fp.solve(q_p, 0.5, p, p_wall, x0, flux_tol=flux_tol, **kw)
        assert res.flux_stop and res.converged
        assert res.iterations < ref.iterations and res.iterations % 5 == 0
        # one more check window moves the flux by at most flux_tol: redo the solve with the
        # cap at the previous check and compare the fluxes
        before, q_before = fp.solve(q_p, 0.5, p, p_wall, x0, tol=1e-12,
                                    max_iter=res.iterations - 5, support=support)
        assert np.linalg.norm(flux(q) - flux(q_before)) <= flux_tol * (1 + 1e-9)
        # measured 0.47-0.84 flux_tol on this small QP (it converges fast)
        assert np.linalg.norm(flux(q) - flux(q_ref)) < 10 * flux_tol


def test_support_path_choice():
    """CSR for few loaded unknowns, the stencil on the support in between, all unknowns when
    nearly all are loaded; with bodies the stencil on the support or all unknowns."""
    from sandflow.solver import friction
    fp, *_ = _friction_case((6, 5, 7), 0)
    lo, mid = friction.CSR_SUPPORT_MAX["box"][3], friction.STENCIL_SUPPORT_MAX[3]
    coupled = friction.SUPPORT_FRACTION_MAX[3]
    assert fp.support_path(lo / 2, False) == "csr"
    assert fp.support_path(lo / 2, True) == "stencil"
    assert fp.support_path(lo / 2, True, compiled=False) == "all"
    assert fp.support_path(coupled, True) == "stencil"
    assert fp.support_path(min(1.0, coupled * 1.01), True) == "all"
    if mid > lo:
        assert fp.support_path((lo + mid) / 2, False) == "stencil"
    assert fp.support_path(1.0, False) == ("stencil" if mid >= 1.0 else "all")
    # the cone's stencil path is cheaper (its T^T a gather): CSR only below its own threshold
    from sandflow.solver.friction_cone import ConeFrictionProblem
    cone = ConeFrictionProblem(fp.mask)
    cone_lo = friction.CSR_SUPPORT_MAX["cone"][3]
    assert cone.support_path(cone_lo / 2, False) == "csr"
    assert cone.support_path(cone_lo * 1.01, False) == "stencil"


def test_traceless_projection_of_clipped_triples():
    """Far-out points: one entry at +m, one at -m, or both (x = (m, 0, -m) up to order). The
    projection is clip(y - lam, -m, m) with h(lam) = sum clip(y - lam, -m, m) = 0; reference lam
    by bisection of the non-increasing h."""
    rng = np.random.default_rng(7)
    y = rng.standard_normal((3, 500)) * 5.0
    m = rng.random(500) + 0.1
    x = project_traceless_box(y, m)
    for c in range(500):
        lo, hi = y[:, c].min() - m[c], y[:, c].max() + m[c]        # h(lo) = 3m > 0 > h(hi)
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if np.clip(y[:, c] - mid, -m[c], m[c]).sum() > 0:
                lo = mid
            else:
                hi = mid
        ref = np.clip(y[:, c] - 0.5 * (lo + hi), -m[c], m[c])
        assert np.allclose(x[:, c], ref, rtol=0, atol=1e-12)


def test_compiled_support_loop_matches_apgd():
    """``SupportOperator.solve`` (the whole FISTA loop compiled) takes the iterates of
    ``qp.apgd`` with the same operator, projection and step: same iterations and solution."""
    from sandflow.solver.friction import SupportOperator
    from sandflow.solver.qp import apgd
    for shape in [(9, 7), (6, 5, 7)]:
        fp, p, p_wall, q_p = _friction_case(shape, 4)
        m = fp.bounds(0.5, p, p_wall)
        support = np.flatnonzero(m > 0)
        op = SupportOperator(fp.matrix, support)
        n_triples = (int(np.count_nonzero(m[:fp.packing.sizes[0] // 3] > 0))
                     if len(shape) == 3 else 0)
        m_s = np.ascontiguousarray(m[support])
        rng = np.random.default_rng(5)
        b = rng.standard_normal(support.size)
        x0 = rng.standard_normal(support.size)
        for rtol in (0.0, 0.01):
            ref = apgd(op, b, fp.projector(m_s, n_triples or None), x0, tol=1e-9,
                       max_iter=5000, rtol=rtol, lipschitz=fp.lipschitz)
            got = op.solve(b, m_s, n_triples, x0, tol=1e-9, rtol=rtol, max_iter=5000,
                           lipschitz=fp.lipschitz)
            assert got.iterations == ref.iterations > 5
            assert got.matvecs == ref.matvecs and got.converged == ref.converged
            assert np.allclose(got.x, ref.x, rtol=0, atol=1e-13)
            assert np.isclose(got.residual, ref.residual, rtol=1e-12, atol=0)


@pytest.mark.parametrize("yield_set", ["box", "cone"])
@pytest.mark.parametrize("shape", [(9, 7), (6, 5, 7)])
def test_backtracking_step_takes_the_python_iterates_on_every_path(shape, yield_set):
    """step_start (``SolverSettings.friction_step_start``) that starts the step beyond the
    bound's (here at 1 / (0.1 L_int)): the compiled loops on each path
    (CSR and stencil on the support, all unknowns) take the iterates of ``qp.apgd`` with the
    same lipschitz_start (``compiled=False``): same iterations, products (the redone steps
    counted), step; and they reach the fixed step's solution, with a longer step."""
    from sandflow.solver.friction_cone import ConeFrictionProblem
    fp, p, p_wall, q_p = _friction_case(shape, 4)
    if yield_set == "cone":
        fp = ConeFrictionProblem(fp.mask)
    x0 = np.random.default_rng(5).standard_normal(fp.packing.size) * 0.1
    kw = dict(tol=1e-11, max_iter=20000)
    fixed, q_fixed = fp.solve(q_p, 0.5, p, p_wall, x0, support=False, **kw)
    ref, q_ref = fp.solve(q_p, 0.5, p, p_wall, x0, compiled=False, step_start=0.1, **kw)
    assert ref.converged and ref.step > 1.0 / fp.lipschitz
    assert ref.matvecs > ref.iterations + 1                 # some steps were redone
    for support in ("csr", "stencil", False):
        got, q_got = fp.solve(q_p, 0.5, p, p_wall, x0, support=support, step_start=0.1, **kw)
        assert got.iterations == ref.iterations and got.matvecs == ref.matvecs
        assert got.step == ref.step
        assert np.allclose(got.x, ref.x, rtol=0, atol=1e-12 * np.abs(ref.x).max())
    for a, b in zip(q_ref, q_fixed):
        assert np.allclose(a, b, rtol=0, atol=1e-8 * np.abs(b).max())


@pytest.mark.parametrize("yield_set", ["box", "cone"])
@pytest.mark.parametrize("shape", [(9, 7), (6, 5, 7)])
def test_step_start_at_the_interior_eigenvalue_changes_only_the_3d_cone(shape, yield_set):
    """friction_step_start = 1 starts the step at 1 / L_int: where the bound is L_int itself
    (2D, the box) that is the fixed step bit for bit; the 3D cone's bound (8) is twice its L_int
    (4), and there the step starts longer and the solve takes fewer iterations to the same
    solution."""
    from sandflow.solver.friction_cone import ConeFrictionProblem
    fp, p, p_wall, q_p = _friction_case(shape, 4)
    if yield_set == "cone":
        fp = ConeFrictionProblem(fp.mask)
    x0 = np.random.default_rng(5).standard_normal(fp.packing.size) * 0.1
    kw = dict(tol=1e-10, max_iter=20000)
    fixed, q_fixed = fp.solve(q_p, 0.5, p, p_wall, x0, step_start=2.0, **kw)
    start, q_start = fp.solve(q_p, 0.5, p, p_wall, x0, step_start=1.0, **kw)
    if yield_set == "cone" and len(shape) == 3:
        assert fp.lipschitz == 2 * fp.lipschitz_interior
        assert start.step > fixed.step and start.iterations < fixed.iterations
        for a, b in zip(q_start, q_fixed):
            assert np.allclose(a, b, rtol=0, atol=1e-7 * np.abs(b).max())
    else:
        assert fp.lipschitz == fp.lipschitz_interior
        assert start.iterations == fixed.iterations and np.array_equal(start.x, fixed.x)


def test_friction_step_bound_holds_on_traceless_stresses():
    """lambda_max(P A2 P) <= ``lipschitz`` (16 in 3D, P the projection onto traceless diagonal
    triples; 8 in 2D) on grids with walls and solids, and the bound is nearly reached."""
    import scipy.sparse.linalg as sla
    for shape in [(16, 12), (9, 8, 10)]:
        fp, *_ = _friction_case(shape, 0)
        G = fp.matrix.astype(float)
        A = (G.T @ G).tocsr()
        n3 = fp.packing.sizes[0] if len(shape) == 3 else 0

        def PAP(v):
            v = np.array(v, dtype=float).ravel()
            if n3:
                t = v[:n3].reshape(3, -1)
                t -= t.mean(axis=0)
            w = A @ v
            if n3:
                t = w[:n3].reshape(3, -1)
                t -= t.mean(axis=0)
            return w
        op = sla.LinearOperator(A.shape, matvec=PAP, dtype=float)
        lam = float(sla.eigsh(op, k=1, which="LA", tol=1e-8)[0][0])
        assert lam <= fp.lipschitz
        assert lam >= 0.9 * fp.lipschitz


@functools.lru_cache(maxsize=None)
def _captured_coupled_qps(d, yield_set="box"):
    """The friction QPs (arguments of ``FrictionProblem.solve``) of two steps of a small scene
    with a dense sphere half sunk in a sand bed, alpha = 0.5: the coupled solves of the
    staggered passes, inexact (rtol > 0) and final (the first has no load yet: p = 0), with the
    box or the cone (``friction_cone``) yield set."""
    from sandflow.solver.bodies import RigidBody
    from sandflow.solver.friction import FrictionProblem
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    from sandflow.solver.step import step, time_step
    h, r = 0.01, 0.025
    size = (0.16, 0.1) if d == 2 else (0.1, 0.1, 0.1)
    bed = 0.05
    hi = list(size[:-1]) + [bed]
    model, state = build(parse_scene({
        "domain": {"size": list(size), "cell_size": h},
        "material": {"alpha": 0.5, "yield": yield_set},
        "time": {"end": 1.0}, "sand": [{"shape": "box", "min": [0.0] * d, "max": hi}]}))
    centre = np.array([s / 2 for s in size[:-1]] + [bed])
    mass = model.material.density * 3.0 * (np.pi * r * r if d == 2 else 4 / 3 * np.pi * r**3)
    state.bodies = [RigidBody("sphere", mass, centre, np.zeros(d), radius=r)]
    calls = []
    solve = FrictionProblem.solve

    def record(self, q_p, alpha, p_cell, p_wall, x0, *, tol, rtol=0.0, max_iter, coupled=None,
               **kw):
        if coupled is not None:
            calls.append((self, [q.copy() for q in q_p], alpha, p_cell.copy(),
                          [p.copy() for p in p_wall], np.array(x0, copy=True), tol, max_iter,
                          coupled, rtol))
        return solve(self, q_p, alpha, p_cell, p_wall, x0, tol=tol, rtol=rtol, max_iter=max_iter,
                     coupled=coupled, **kw)
    FrictionProblem.solve = record
    try:
        for _ in range(2):
            step(model, state, time_step(model, state, 1.0))
    finally:
        FrictionProblem.solve = solve
    return calls


def _assert_same_solve(got, q_got, ref, q_ref, rel, res_rtol):
    """Same iterations (> 5), matvecs, convergence; solution and fluxes equal to ``rel`` times
    their largest entry, residual to ``res_rtol`` relative."""
    assert got.iterations == ref.iterations > 5
    assert got.matvecs == ref.matvecs and got.converged == ref.converged
    scale = np.abs(ref.x).max()
    assert scale > 0
    assert np.allclose(got.x, ref.x, rtol=0, atol=rel * scale)
    assert np.isclose(got.residual, ref.residual, rtol=res_rtol, atol=0)
    for a, b in zip(q_got, q_ref):
        assert np.allclose(a, b, rtol=0, atol=rel * np.abs(b).max())


@pytest.mark.parametrize("yield_set", ["box", "cone"])
@pytest.mark.parametrize("d", [2, 3])
def test_compiled_coupled_friction_solve_matches_apgd(d, yield_set, monkeypatch):
    """With a coupling term, ``FrictionProblem.solve`` (compiled: ``solve_coupled``, the whole
    FISTA loop in ``qp_kernels.apgd_friction``) takes the iterates of the Python ``qp.apgd`` on
    A2 + D^T E D (``compiled=False``): same iterations, matvecs, residual and solution, on the
    QPs a step of a scene with a body in sand poses (inexact and final passes)."""
    import sandflow.solver.friction as friction
    # the first pass has p = 0 (no load, nothing to solve): left out
    calls = [c for c in _captured_coupled_qps(d, yield_set) if c[3].any()]
    assert len(calls) >= 4
    assert any(c[-1] > 0 for c in calls) and any(c[-1] == 0 for c in calls)
    python_runs = []
    apgd = friction.apgd

    def counted(*a, **kw):
        python_runs.append(1)
        return apgd(*a, **kw)
    monkeypatch.setattr(friction, "apgd", counted)
    for fp, q_p, alpha, p_cell, p_wall, x0, tol, max_iter, term, rtol in calls:
        # (the cone's cells are inert only with all 2 / 5 components: none in 3D here)
        assert term.norm > 0 and not term.inert.all()
        assert term.inert.any() or (yield_set == "cone" and d == 3)
        args = (q_p, alpha, p_cell, p_wall, x0)
        kw = dict(tol=tol, rtol=rtol, max_iter=max_iter, coupled=term)
        before = len(python_runs)
        got, q_got = fp.solve(*args, **kw, support=False)  # ``solve_coupled``
        assert len(python_runs) == before                  # no Python loop on this path
        ref, q_ref = fp.solve(*args, **kw, compiled=False)
        assert len(python_runs) == before + 1
        _assert_same_solve(got, q_got, ref, q_ref, 1e-12, 1e-12)


@pytest.mark.parametrize("yield_set", ["box", "cone"])
@pytest.mark.parametrize("d", [2, 3])
def test_coupled_friction_solve_on_support_equals_solve_over_all_unknowns(d, yield_set,
                                                                         monkeypatch):
    """With a coupling term too, the friction QP over its support (the stencil on vectors 0 off
    it plus the coupling term remapped to support positions, ``CoupledTerm.restricted``, in
    ``qp_kernels.apgd_stencil``) is the compiled solve over all unknowns (``solve_coupled``): the
    same step (``CoupledTerm.norm_on``), the full solve's unknowns of bound 0 stay exactly 0, and
    the same iterates to
    rounding (same iterations, solution, residual and fluxes), on the QPs of a scene with a
    body in sand."""
    import sandflow.solver.friction as friction
    from sandflow.solver.operator_kernels import coupled_apply
    calls = [c for c in _captured_coupled_qps(d, yield_set) if c[3].any()]    # (as it runs)
    assert len(calls) >= 4
    monkeypatch.setattr(friction, "SUPPORT_FRACTION_MAX", {2: 1.0, 3: 1.0})   # always on it
    runs = []
    stencil = friction.apgd_stencil

    def spy(*a, **kw):      # (shape, c0, c1, c2, coupled, cp, b, m, n_triples, x0, inv_L, ...)
        var = kw.get("var", a[15] if len(a) > 15 else None)
        runs.append((a[4], a[10], None if var is None else np.array(var)))
        return stencil(*a, **kw)
    monkeypatch.setattr(friction, "apgd_stencil", spy)
    rng = np.random.default_rng(11)
    for fp, q_p, alpha, p_cell, p_wall, x0, tol, max_iter, term, rtol in calls:
        m = fp.bounds(alpha, p_cell, p_wall)
        m[term.inert] = 0.0
        support = np.flatnonzero(m > 0)
        assert 0 < support.size < 0.8 * m.size
        # the remap matters: the bodies' rows reach unknowns on and off the support
        live = term.coefs != 0.0
        on = np.isin(term.cols, support)
        assert (live & on).any() and (live & ~on).any()
        # the restricted term is the full one's restriction, for v = 0 off the support
        v = np.zeros(m.size)
        v[support] = rng.standard_normal(support.size)
        ref = term.apply_into(v, np.zeros(m.size))[support]
        out = np.zeros(support.size)
        coupled_apply(v[support], out, *term.restricted(support))
        assert np.abs(ref).max() > 0
        assert np.allclose(out, ref, rtol=0, atol=1e-12 * np.abs(ref).max())

        args = (q_p, alpha, p_cell, p_wall, x0)
        kw = dict(tol=tol, rtol=rtol, max_iter=max_iter, coupled=term)
        del runs[:]
        part, q_part = fp.solve(*args, **kw)
        full, q_full = fp.solve(*args, **kw, support=False)
        # the same step, coupled both times; the first on the support only
        step = 1.0 / (fp.lipschitz + term.norm_on(m > 0))
        assert [r[:2] for r in runs] == [(True, step), (True, step)]
        assert np.array_equal(runs[0][2], support) and runs[1][2] is None
        assert np.all(full.x[m == 0] == 0.0) and np.all(part.x[m == 0] == 0.0)
        _assert_same_solve(part, q_part, full, q_full, 1e-10, 1e-8)


@pytest.mark.parametrize("yield_set", ["box", "cone"])
@pytest.mark.parametrize("d", [2, 3])
def test_coupled_step_bound_on_the_loaded_unknowns_holds_and_is_tighter(d, yield_set):
    """The coupled friction QP's step is 1 / (lipschitz + ``CoupledTerm.norm_on(m > 0)``): on
    the vectors that are 0 where the bound m is 0 and, in 3D, whose diagonal triples are
    traceless (where every iterate is) the coupled matrix's largest eigenvalue (power
    iteration, 300 steps) stays below lipschitz + norm_on; norm_on is
    at most ``norm`` (all unknowns: equal), and on these QPs (a sphere 3x as dense as the sand,
    half sunk) smaller."""
    calls = [c for c in _captured_coupled_qps(d, yield_set) if c[3].any()]
    rng = np.random.default_rng(5)
    for fp, q_p, alpha, p_cell, p_wall, x0, tol, max_iter, term, rtol in calls:
        m = fp.bounds(alpha, p_cell, p_wall)
        m[term.inert] = 0.0
        loaded = m > 0
        bound = fp.lipschitz + term.norm_on(loaded)
        assert term.norm_on(np.ones(m.size, bool)) == pytest.approx(term.norm, rel=1e-12)
        assert term.norm_on(loaded) < term.norm
        n_triples = fp.packing.sizes[0] // 3 if d == 3 and yield_set == "box" else 0

        def subspace(x):      # 0 where m = 0; in 3D each diagonal triple traceless
            x = x * loaded
            if n_triples:
                tri = x[:3 * n_triples].reshape(3, -1)
                tri -= tri.mean(axis=0)
            return x
        v = subspace(rng.standard_normal(m.size))
        for _ in range(300):
            w = subspace(term.apply_into(v, fp.apply_A(v)))
            lam = np.linalg.norm(w) / np.linalg.norm(v)
            v = w / np.linalg.norm(w)
        assert 0.5 * bound < lam <= bound, (lam, bound)


def test_compiled_div_and_its_adjoint_give_the_numpy_operators_values():
    """``div`` and ``div_adjoint`` (the friction product's two compiled passes) equal the NumPy
    operators ``stress_div`` / ``stress_div_adjoint`` (``div_reference``,
    ``div_adjoint_reference``) exactly, box and cone layouts, 2D and 3D, with solid cells and
    grids one cell thick."""
    from sandflow.solver.friction_cone import ConeFrictionProblem
    rng = np.random.default_rng(5)
    for shape in ((9, 7), (7, 6, 5), (1, 5), (4, 1, 3)):
        mask = SolidMask(Grid(shape, 0.1), rng.random(shape) < 0.25)
        for problem in (FrictionProblem(mask), ConeFrictionProblem(mask)):
            v = rng.standard_normal(problem.packing.size)
            for want, got in zip(problem.div_reference(v), problem.div(v)):
                assert np.array_equal(want, got)
            faces = [rng.standard_normal(mask.grid.face_shape(a)) for a in range(mask.grid.dim)]
            assert np.array_equal(problem.div_adjoint_reference(faces), problem.div_adjoint(faces))


@pytest.mark.parametrize("inner_tol", [0.0, 1e-3])
def test_the_staggered_passes_before_the_last_stop_at_friction_inner_tol(inner_tol, monkeypatch):
    """``friction_inner_tol`` is a floor on the friction tolerance of the staggered passes before
    the last (max(friction_tol, friction_inner_tol), with the relative reduction as before); the
    last pass keeps friction_tol and ends at it."""
    import sandflow.solver.friction as friction
    from sandflow.simulation import advance
    from tests.physics.helpers import make
    calls = []
    solve = friction.FrictionProblem.solve

    def recorded(self, *a, **kw):
        out = solve(self, *a, **kw)
        calls.append((kw["tol"], kw["rtol"], out[0].residual))
        return out
    monkeypatch.setattr(friction.FrictionProblem, "solve", recorded)
    model, state = make((0.4, 0.2), 0.02, [{"shape": "box", "min": [0.1, 0.0], "max": [0.3, 0.12]}],
                        solver={"friction_inner_tol": inner_tol}, end=0.1)
    ftol = model.settings.friction_tol
    for stats in advance(model, state, 0.1):
        step_calls, calls[:] = calls[:stats.staggered_iterations], calls[stats.staggered_iterations:]
        assert len(step_calls) == stats.staggered_iterations
        *inner, last = step_calls
        assert last[:2] == (ftol, 0.0) and last[2] <= ftol
        assert inner, "no staggered pass before the last"
        for tol, rtol, _ in inner:
            assert tol == max(ftol, inner_tol) and rtol == model.settings.staggered_inner_reduction


@pytest.mark.parametrize("yield_set", ["box", "cone"])
@pytest.mark.parametrize("shape", [(9, 7), (6, 5, 7)])
def test_step_share_caps_the_start_in_2d_and_for_the_box_too(shape, yield_set):
    """step_share (``SolverSettings.friction_step_share``) caps the start at step_share x L:
    1 changes nothing (bit for bit); 0.5 starts the 2D cone and the box at half their bound
    (where friction_step_start = 1 keeps the fixed step) and reaches the same solution, never
    with a step below 1 / L; the 3D cone's start is L_int = L / 2 already, so it is unchanged."""
    from sandflow.solver.friction_cone import ConeFrictionProblem
    fp, p, p_wall, q_p = _friction_case(shape, 4)
    if yield_set == "cone":
        fp = ConeFrictionProblem(fp.mask)
    x0 = np.random.default_rng(5).standard_normal(fp.packing.size) * 0.1
    kw = dict(tol=1e-10, max_iter=20000)
    default, q_default = fp.solve(q_p, 0.5, p, p_wall, x0, **kw)
    same, _ = fp.solve(q_p, 0.5, p, p_wall, x0, step_share=1.0, **kw)
    assert same.iterations == default.iterations and np.array_equal(same.x, default.x)
    half, q_half = fp.solve(q_p, 0.5, p, p_wall, x0, step_share=0.5, **kw)
    assert half.converged and half.step >= 1.0 / fp.lipschitz
    if yield_set == "cone" and len(shape) == 3:
        assert half.iterations == default.iterations and np.array_equal(half.x, default.x)
    else:
        assert half.step > default.step and half.matvecs != default.matvecs
        for a, b in zip(q_half, q_default):
            assert np.allclose(a, b, rtol=0, atol=1e-7 * np.abs(b).max())
