"""D1, D2 and their adjoints on MAC grids with random solid cells (2D and 3D)."""
import numpy as np

from sandflow.solver.friction import FrictionProblem
from sandflow.solver.operators import divergence, grad, grad_adjoint, stress_div, stress_div_adjoint
from sandflow.solver.pressure import PressureProblem


def _faces(grid, rng):
    return [rng.standard_normal(grid.face_shape(a)) for a in range(grid.dim)]


def test_grad_adjoint_exact(mask):
    rng = np.random.default_rng(1)
    grid = mask.grid
    p = rng.standard_normal(grid.shape)
    pw = _faces(grid, rng)
    f = _faces(grid, rng)
    lhs = sum(np.vdot(g, fa) for g, fa in zip(grad(mask, p, pw), f))
    cell, wall = grad_adjoint(mask, f)
    rhs = np.vdot(p, cell) + sum(np.vdot(a, b) for a, b in zip(pw, wall))
    assert abs(lhs - rhs) < 1e-12 * max(1.0, abs(lhs))
    # Neumann variant
    lhs = sum(np.vdot(g, fa) for g, fa in zip(grad(mask, p, walls=False), f))
    assert abs(lhs - np.vdot(p, grad_adjoint(mask, f, walls=False))) < 1e-12 * max(1.0, abs(lhs))


def test_stress_div_adjoint_exact(mask):
    rng = np.random.default_rng(2)
    grid = mask.grid
    diag = rng.standard_normal((grid.dim, *grid.shape))
    off = [rng.standard_normal(grid.edge_shape(a, b)) for a, b in grid.edge_pairs]
    f = _faces(grid, rng)
    lhs = sum(np.vdot(a, b) for a, b in zip(stress_div(mask, diag, off), f))
    d_adj, o_adj = stress_div_adjoint(mask, f)
    rhs = np.vdot(diag, d_adj) + sum(np.vdot(a, b) for a, b in zip(off, o_adj))
    assert abs(lhs - rhs) < 1e-12 * max(1.0, abs(lhs))


def test_packed_operators_symmetric(mask):
    rng = np.random.default_rng(3)
    for prob in (PressureProblem(mask), FrictionProblem(mask)):
        n = prob.packing.size
        x, y = rng.standard_normal(n), rng.standard_normal(n)
        ax, ay = prob.apply_A(x), prob.apply_A(y)
        assert abs(np.vdot(ax, y) - np.vdot(x, ay)) < 1e-10 * np.abs(ax).sum()
        assert np.vdot(x, ax) >= -1e-12


def test_norm_bounds_hold(mask):
    """The solvers' step bounds: ||A1|| for the pressure, and lambda_max of A2 on the subspace
    the friction iterates live in (traceless diagonal triples in 3D: the projection onto the
    friction set with infinite bounds)."""
    rng = np.random.default_rng(4)
    friction = FrictionProblem(mask)
    onto_subspace = friction.projector(np.full(friction.packing.size, np.inf))
    for prob, bound, P in ((PressureProblem(mask), PressureProblem(mask).norm_A, lambda v: v),
                           (friction, friction.lipschitz, onto_subspace)):
        x = P(rng.standard_normal(prob.packing.size))
        for _ in range(400):
            x = P(prob.apply_A(x))
            x /= np.linalg.norm(x)
        assert np.vdot(x, prob.apply_A(x)) <= bound


def test_divergence_counts_wall_and_interior_faces():
    from sandflow.solver.grid import Grid, SolidMask
    grid = Grid((4, 3), 1.0)
    mask = SolidMask(grid)
    q = [np.ones(grid.face_shape(0)), np.zeros(grid.face_shape(1))]
    assert np.allclose(divergence(mask, q), 0)          # uniform flux: in = out everywhere
    q[0][:] = 0
    q[0][0] = 1.0          # through the left wall into column 0
    q[0][2] = 1.0          # from column 1 into column 2
    div = divergence(mask, q)
    assert np.allclose(div[0], -1) and np.allclose(div[1], 1) and np.allclose(div[2], -1)
    assert np.allclose(div[3], 0)


def test_wall_faces_classified():
    from sandflow.solver.grid import Grid, SolidMask
    grid = Grid((4, 3), 1.0)
    solid = np.zeros(grid.shape, bool)
    solid[2, 1] = True
    mask = SolidMask(grid, solid)
    assert mask.wall_minus[0][0].all() and mask.wall_plus[0][-1].all()
    assert mask.wall_plus[0][2, 1] and mask.wall_minus[0][3, 1]
    assert not mask.fluid_face[0][2, 1] and mask.fluid_face[0][1, 1]


def test_compiled_pressure_gradient_and_its_adjoint_give_the_numpy_operators_values():
    """``PressureProblem.grad`` / ``grad_adjoint`` (compiled, one axis at a time) equal the NumPy
    operators (``grad_reference``, ``grad_adjoint_reference``) exactly: 2D and 3D, with and
    without wall unknowns, solid cells, grids one cell thick along any axis."""
    from sandflow.solver.grid import Grid, SolidMask
    rng = np.random.default_rng(7)
    for shape in ((9, 7), (7, 6, 5), (1, 5), (4, 1, 3), (3, 4, 1)):
        mask = SolidMask(Grid(shape, 0.1), rng.random(shape) < 0.25)
        for walls in (True, False):
            problem = PressureProblem(mask, walls=walls)
            v = rng.standard_normal(problem.packing.size)
            for want, got in zip(problem.grad_reference(v), problem.grad(v)):
                assert np.array_equal(want, got)
            faces = [rng.standard_normal(mask.grid.face_shape(a)) for a in range(mask.grid.dim)]
            assert np.array_equal(problem.grad_adjoint_reference(faces),
                                  problem.grad_adjoint(faces))
