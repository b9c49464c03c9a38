"""Particle-grid transfer: conservation, exactness on linear fields, folding at walls."""
import numpy as np

from sandflow.solver.grid import Grid
from sandflow.solver.particles import particle_mass, seed_box
from sandflow.solver.transfer import gather, scatter


def test_scatter_conserves_mass_everywhere():
    for grid in (Grid((8, 6), 0.5), Grid((5, 4, 6), 0.5)):
        rng = np.random.default_rng(0)
        x = rng.random((500, grid.dim)) * grid.size
        m = rng.random(500)
        assert abs(scatter(grid, x, m).sum() - m.sum()) < 1e-10
        for a in range(grid.dim):
            assert abs(scatter(grid, x, m, a).sum() - m.sum()) < 1e-10


def test_uniform_fill_gives_phi_one_up_to_walls():
    grid = Grid((10, 8), 0.1)
    x = seed_box([0, 0], [1.0, 0.8], 0.1, per_axis=2, jitter=0.0)
    m = np.full(len(x), particle_mass(1600, 0.1, 2, 2))
    phi = scatter(grid, x, m) / (1600 * 0.01)
    assert np.allclose(phi, 1.0)


def test_gather_linear_field_exact_in_interior():
    grid = Grid((6, 5, 4), 0.2)
    rng = np.random.default_rng(1)
    x = 0.3 + rng.random((200, 3)) * (grid.size - 0.6)
    coef = np.array([1.5, -2.0, 0.5])
    for a in (None, 0, 1, 2):
        shape = grid.shape if a is None else grid.face_shape(a)
        offs = np.full(3, 0.5)
        if a is not None:
            offs[a] = 0.0
        pts = np.stack(np.meshgrid(*[(np.arange(n) + o) * grid.cell_size for n, o in zip(shape, offs)],
                                   indexing="ij"), -1)
        field = pts @ coef + 0.7
        assert np.allclose(gather(grid, x, field, a), x @ coef + 0.7)


def test_gather_face_vectors_is_gather_per_component():
    """The one-pass face-vector gather (``gather_faces_kernel``) gives, bit for bit, what
    ``gather`` gives for each component on its own layout, also for grains on and beyond the
    domain's faces (the stencils fold there)."""
    from sandflow.solver.transfer import gather_face_vector, gather_face_vectors
    rng = np.random.default_rng(3)
    for shape in [(6, 5), (4, 5, 3)]:
        grid = Grid(shape, 0.1)
        pos = rng.random((200, len(shape))) * np.array(grid.size)
        pos[:5] = 0.0
        pos[5:10] = np.array(grid.size)
        pos[10:15] = np.array(grid.size) * 1.02
        fields = [[rng.standard_normal(grid.face_shape(a)) for a in range(grid.dim)]
                  for _ in range(3)]
        got = gather_face_vectors(grid, pos, *fields)
        for g, f in zip(got, fields):
            ref = np.stack([gather(grid, pos, f[a], a) for a in range(grid.dim)], axis=1)
            assert np.array_equal(g, ref)
            assert np.array_equal(gather_face_vector(grid, pos, f), ref)


def test_splat_is_the_separate_scatters():
    """``transfer.splat`` (cells and every face layout in one pass) gives exactly the sums of
    ``scatter`` per layout, particles on and outside the walls included."""
    from sandflow.solver.transfer import splat
    rng = np.random.default_rng(4)
    for shape in [(7, 5), (5, 4, 6)]:
        grid = Grid(shape, 0.1)
        pos = rng.random((500, len(shape))) * (np.array(grid.size) + 0.2) - 0.1
        m, v = rng.random(500), rng.standard_normal((500, len(shape)))
        cell, face_m, face_mv = splat(grid, pos, m, v)
        assert np.array_equal(cell, scatter(grid, pos, m))
        for a in range(grid.dim):
            ref = scatter(grid, pos, np.stack([m, m * v[:, a]], 1), a)
            assert np.array_equal(face_m[a], ref[0]) and np.array_equal(face_mv[a], ref[1])


def test_single_value_kernels_are_the_generic_ones():
    """``scatter`` / ``gather`` of one value per particle (``scatter_one_kernel``,
    ``gather_one_kernel``: scalar samples) give, bit for bit, what the generic kernels give for
    that value as a one-column stack, on every layout, grains on and beyond the walls included."""
    from sandflow.solver.transfer import _layout, gather_kernel, scatter_kernel
    rng = np.random.default_rng(5)
    for shape in [(7, 5), (5, 4, 6)]:
        grid = Grid(shape, 0.1)
        pos = rng.random((400, len(shape))) * (np.array(grid.size) + 0.2) - 0.1
        values = rng.standard_normal(400)
        for a in (None,) + tuple(range(grid.dim)):
            lay, node = _layout(grid, a)
            ref = scatter_kernel(pos, values[:, None], 1.0 / grid.cell_size, lay, node)
            got = scatter(grid, pos, values, a)
            assert got.shape == tuple(lay) and np.array_equal(got.ravel(), ref[0])
            field = rng.standard_normal(tuple(lay))
            ref = gather_kernel(pos, field.reshape(1, -1), 1.0 / grid.cell_size, lay, node)
            assert np.array_equal(gather(grid, pos, field, a), ref[:, 0])
