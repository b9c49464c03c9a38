"""Rigid-body coupling operators: B^T is the adjoint of B, K is symmetric PSD, ||K|| bound holds."""
import numpy as np
import pytest

from sandflow.solver.bodies import RigidBody
from sandflow.solver.coupling import Coupling, NeutralCoupling, couple
from sandflow.solver.grid import Grid, SolidMask


def _case(d):
    if d == 2:
        grid = Grid((12, 10), 0.1)
        body = RigidBody("box", 2.0, np.array([0.55, 0.45]), np.array([0.3, -0.2]),
                         half=np.array([0.2, 0.1]), orientation=0.3, omega=1.0)
    else:
        grid = Grid((8, 7, 9), 0.1)
        body = RigidBody("box", 2.0, np.array([0.4, 0.35, 0.45]), np.array([0.3, -0.2, 0.1]),
                         half=np.array([0.2, 0.1, 0.15]), orientation=np.array([0.9, 0.1, 0.3, 0.2]),
                         omega=np.array([1.0, 0.5, -0.3]))
    sphere = RigidBody("sphere", 1.0, grid.size * 0.3, np.zeros(d), radius=0.12)
    return Coupling(grid, SolidMask(grid), np.zeros(d), [body, sphere], 0.01, 1600.0, np.zeros(d))


@pytest.mark.parametrize("d", [2, 3])
def test_B_adjoint_and_K_symmetric(d):
    c = _case(d)
    rng = np.random.default_rng(0)
    f = [rng.standard_normal(c.grid.face_shape(a)) for a in range(d)]
    g = [rng.standard_normal(c.grid.face_shape(a)) for a in range(d)]
    V = [rng.standard_normal(b.dofs) for b in c.bodies]
    lhs = sum(np.vdot(x, y) for x, y in zip(c.B(V), f))
    rhs = sum(np.vdot(v, bt) for v, bt in zip(V, c.BT(f)))
    assert abs(lhs - rhs) < 1e-10 * abs(lhs)
    kf_g = sum(np.vdot(x, y) for x, y in zip(c.K(f), g))
    f_kg = sum(np.vdot(x, y) for x, y in zip(f, c.K(g)))
    assert abs(kf_g - f_kg) < 1e-10 * abs(kf_g)
    assert sum(np.vdot(x, y) for x, y in zip(c.K(f), f)) >= 0
    # power iteration stays below the analytic bound
    x = f
    for _ in range(100):
        x = c.K(x)
        n = np.sqrt(sum(np.vdot(a, a) for a in x))
        x = [a / n for a in x]
    assert np.sqrt(sum(np.vdot(a, a) for a in c.K(x))) <= c.K_norm


def test_body_flux_of_translation_only_at_surface():
    """A translating body's volume-fraction flux has no divergence deep inside it."""
    from sandflow.solver.operators import divergence
    grid = Grid((30, 24), 0.05)
    body = RigidBody("box", 2.0, np.array([0.75, 0.6]), np.zeros(2), half=np.array([0.4, 0.25]),
                     orientation=0.2)
    c = Coupling(grid, SolidMask(grid), np.zeros(2), [body], 0.01, 1600.0, np.zeros(2))
    V = [np.array([1.0, 0.5, 0.0])]
    div = divergence(c.mask, c.body_flux(V))
    full = c.phi_solid >= 1.0
    inside = full.copy()                 # cells whose neighbours are all fully covered too
    inside[1:-1, 1:-1] &= full[:-2, 1:-1] & full[2:, 1:-1] & full[1:-1, :-2] & full[1:-1, 2:]
    inside[[0, -1], :] = inside[:, [0, -1]] = False
    assert inside.sum() >= 2 and np.allclose(div[inside], 0.0, atol=1e-12)
    assert np.abs(div).max() > 0.1          # but the leading and trailing edges move


def _problems(c):
    from sandflow.solver.friction import FrictionProblem
    from sandflow.solver.pressure import PressureProblem
    return [(PressureProblem(c.mask), "grad", "grad_adjoint", "norm_A", "p", c.pressure_extra),
            (FrictionProblem(c.mask), "div", "div_adjoint", "lipschitz", "s", c.friction_extra)]


@pytest.mark.parametrize("d", [2, 3])
def test_face_rows_are_the_rows_of_D(d):
    """face_rows reproduces D1 (with and without wall unknowns) and D2 B on every face, with
    static solid cells in the grid."""
    from sandflow.solver.friction import FrictionProblem
    from sandflow.solver.pressure import PressureProblem
    rng = np.random.default_rng(5)
    grid = Grid((7, 5) if d == 2 else (5, 4, 6), 0.1)
    mask = SolidMask(grid, rng.random(grid.shape) < 0.2)
    for problem, D in [(PressureProblem(mask), "grad"), (PressureProblem(mask, walls=False), "grad"),
                       (FrictionProblem(mask), "div")]:
        v = rng.standard_normal(problem.packing.size)
        faces = getattr(problem, D)(v)
        for a in range(d):
            cols, coefs = problem.face_rows(a, np.arange(faces[a].size))
            assert np.allclose((coefs * v[cols]).sum(axis=1), faces[a].ravel(),
                               rtol=0, atol=1e-14)


@pytest.mark.parametrize("d", [2, 3])
def test_coupled_term_is_DT_E_D(d):
    """The fused kernel equals the NumPy composition D^T E D (E = pressure_extra or
    friction_extra) to 1e-12, and is symmetric: <T x, y> = <x, T y>."""
    c = _case(d)
    rng = np.random.default_rng(2)
    for problem, D, Dt, _, kind, extra in _problems(c):
        D, Dt = getattr(problem, D), getattr(problem, Dt)
        term = c.term(problem, kind)
        x, y = rng.standard_normal((2, problem.packing.size))
        ref = Dt(extra(D(x)))
        tx = term.apply_into(x, np.zeros_like(x))
        assert np.abs(ref).max() > 1.0
        assert np.abs(tx - ref).max() <= 1e-12 * np.abs(ref).max(), kind
        ty = term.apply_into(y, np.zeros_like(y))
        assert abs(np.dot(tx, y) - np.dot(x, ty)) <= 1e-12 * abs(np.dot(tx, y))
        out = np.ones_like(x)            # it adds into out
        assert np.allclose(term.apply_into(x, out), 1.0 + tx, rtol=0, atol=1e-12)


@pytest.mark.parametrize("d", [2, 3])
def test_coupled_term_norm_is_the_norm_of_DT_K_D(d):
    """CoupledTerm.norm is ||D^T K D|| exactly (power iteration reaches it from below), for the
    pressure's D1 with the pressure rows and the friction's D2 with the full rows; it is far
    below the crude bound ||D||^2 ||K||; and base + norm bounds the whole coupled matrix
    D^T D + D^T E D (power iteration stays below it)."""
    c = _case(d)
    rng = np.random.default_rng(3)
    for problem, D, Dt, base, kind, _ in _problems(c):
        D, Dt = getattr(problem, D), getattr(problem, Dt)
        term = c.term(problem, kind)
        exact = term.norm
        x = rng.standard_normal(problem.packing.size)
        for _ in range(200):
            x = Dt(c.K(D(x), kind + kind))
            lam = np.linalg.norm(x)
            x /= lam
        assert 0.999 * exact <= lam <= exact * (1 + 1e-9), (kind, lam, exact)
        assert exact < 0.5 * getattr(problem, base) * c.K_norm
        for _ in range(300):
            x = term.apply_into(x, problem.apply_A(x))
            lam = np.linalg.norm(x)
            x /= lam
        assert lam <= getattr(problem, base) + exact, (kind, lam, exact)


def test_sphere_pressure_rows_carry_no_torque():
    """For a sphere the pressure couples to the translation only (B_p has no rotation
    columns), friction to all dofs; for a box both are the full rows."""
    c = _case(2)
    rng = np.random.default_rng(4)
    f = [rng.standard_normal(c.grid.face_shape(a)) for a in range(2)]
    box, sphere = c.BT(f, "p")
    assert np.all(sphere[2:] == 0) and np.any(c.BT(f, "s")[1][2:] != 0)
    assert np.array_equal(box, c.BT(f, "s")[0])


def test_inert_unknowns_are_those_inside_bodies():
    """CoupledTerm.inert marks the friction unknowns whose faces a body covers (nearly) fully:
    every cell unknown with all four faces covered (W = 0) is inert, none with a face of sand
    share W >= 0.1 is, and there are inert edge unknowns too."""
    from sandflow.solver.friction import FrictionProblem
    grid = Grid((30, 24), 0.05)
    body = RigidBody("box", 2.0, np.array([0.75, 0.6]), np.zeros(2), half=np.array([0.4, 0.25]),
                     orientation=0.2)
    c = Coupling(grid, SolidMask(grid), np.zeros(2), [body], 0.01, 1600.0, np.zeros(2))
    problem = FrictionProblem(c.mask)
    parts = problem.packing.unpack(c.term(problem, "s").inert)
    cell, node = parts[0][0], parts[1]
    faces = [c.W[0][:-1], c.W[0][1:], c.W[1][:, :-1], c.W[1][:, 1:]]
    covered = np.logical_and.reduce([w == 0 for w in faces])
    sand = np.logical_or.reduce([w >= 0.1 for w in faces])
    assert covered.sum() > 50 and np.all(cell[covered])
    assert sand.sum() > 50 and not np.any(cell[sand])
    assert node.sum() > 50


def test_inert_diagonal_triples_are_whole_in_3d():
    """3D: a cell's three diagonal unknowns form one feasible set (sum 0, |s_ii| <= m; the
    projector reads the bound from the first block), so they are inert together or not at all,
    and some are inert inside the box of ``_case``'s larger sibling."""
    from sandflow.solver.friction import FrictionProblem
    grid = Grid((14, 12, 12), 0.05)
    body = RigidBody("box", 2.0, np.array([0.35, 0.3, 0.3]), np.zeros(3),
                     half=np.array([0.22, 0.18, 0.2]), orientation=np.array([0.9, 0.1, 0.3, 0.2]))
    c = Coupling(grid, SolidMask(grid), np.zeros(3), [body], 0.01, 1600.0, np.zeros(3))
    problem = FrictionProblem(c.mask)
    inert = problem.packing.unpack(c.term(problem, "s").inert)[0]
    assert inert.all(axis=0).sum() > 5
    assert np.array_equal(inert.all(axis=0), inert.any(axis=0))


def test_lattice_is_the_meshgrid_stack():
    from sandflow.solver.coupling import _lattice
    for axes in ([np.arange(3.0), np.arange(4.0) + 0.5],
                 [np.arange(2), np.arange(3, 6), np.arange(4)]):
        ref = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))
        assert np.array_equal(_lattice(axes), ref) and _lattice(axes).dtype == ref.dtype


@pytest.mark.parametrize("d", [2, 3])
def test_compiled_coupled_pressure_solve_matches_mprgp(d):
    """``PressureProblem.solve_compiled`` with a coupling term takes the steps of ``qp.mprgp`` on
    A1 + D^T E D (``solve_python`` with the term's ``apply_into``): same iterations, matvecs
    and solution, with and without the inexact stop."""
    from sandflow.solver.pressure import PressureProblem
    c = _case(d)
    prob = PressureProblem(c.mask)
    term = c.term(prob, "p")
    rng = np.random.default_rng(8)
    shape = c.grid.shape
    phi = np.where(rng.random(shape) < 0.7, 0.9 + 0.3 * rng.random(shape), 0.0)
    q = [0.2 * rng.standard_normal(c.grid.face_shape(a)) for a in range(d)]
    b = prob.rhs(phi, q)
    x0 = np.clip(rng.standard_normal(b.size), 0, None)

    def apply(v):
        return term.apply_into(v, prob.apply_A(v))
    for rtol in (0.0, 0.01):
        ref = prob.solve_python(apply, prob.norm_A + term.norm, b, x0, tol=1e-9, rtol=rtol,
                                max_iter=5000)
        got = prob.solve_compiled(b, x0, tol=1e-9, rtol=rtol, max_iter=5000, coupled=term)
        assert got.iterations == ref.iterations > 3
        assert got.matvecs == ref.matvecs and got.converged == ref.converged
        assert np.allclose(got.x, ref.x, rtol=0, atol=1e-12)


@pytest.mark.parametrize("d", [2, 3])
def test_the_neutral_coupling_is_the_coupling_with_W_1_and_K_0(d):
    """Without bodies ``couple`` gives the NeutralCoupling, whose step methods (the ones
    ``step`` calls unconditionally) give what a Coupling gives when W = 1 and K = 0 everywhere:
    here the Coupling of a body far outside the grid. Equal bitwise, the gather to rounding (the
    Coupling's normalises by its weights)."""
    grid = Grid((12, 10) if d == 2 else (8, 7, 6), 0.1)
    mask = SolidMask(grid)
    gravity = np.zeros(d)
    gravity[-1] = -9.81
    neutral = couple(grid, mask, np.zeros(d), [], 0.01, 1600.0, gravity)
    assert isinstance(neutral, NeutralCoupling) and neutral.phi_solid is None
    far = RigidBody("sphere", 1.0, np.full(d, 5.0), np.zeros(d), radius=0.1)
    plain = couple(grid, mask, np.zeros(d), [far], 0.01, 1600.0, gravity)
    assert isinstance(plain, Coupling)
    assert all((w == 1.0).all() for w in plain.W) and plain.K_norm == 0.0
    rng = np.random.default_rng(1)
    q, g = ([rng.standard_normal(grid.face_shape(a)) for a in range(d)] for _ in range(2))
    for name, args in [("sand_flux", (q,)), ("known_flux", (q,)), ("stress_flux", (q,)),
                       ("friction_flux", (q, g))]:
        for a, b in zip(getattr(plain, name)(*args), getattr(neutral, name)(*args)):
            assert np.array_equal(a, b), name
    phi = 1.2 * rng.random(grid.shape)
    assert np.array_equal(plain.occupied(phi), neutral.occupied(phi))
    denom = np.maximum(np.abs(q[0]), 0.3)
    assert np.array_equal(plain.sand_share(denom, q[0], 0), neutral.sand_share(denom, q[0], 0))
    pos = rng.random((40, d)) * grid.size
    for a, b in zip(plain.gather(pos, q, g), neutral.gather(pos, q, g)):
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12)
    assert neutral.terms(None, None, 0.5) == (None, None)
    assert neutral.velocity_change(q, g) == []
