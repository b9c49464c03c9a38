"""The cone yield set (``friction_cone``): its change of variables, operator, step bound, ball
projection, and its QP's solution against an independent conic solver (Clarabel)."""
import numpy as np
import pytest
import scipy.sparse as sp

from sandflow.solver.friction_cone import (SURFACE_LOAD_PHI, ConeFrictionProblem, interior_edges,
                                          surface_load)
from sandflow.solver.grid import Grid, SolidMask
from sandflow.solver.qp_kernels import project_balls_into


def _case(shape, seed=0, walls_loaded=True):
    """A cone friction QP on a grid with solid cells, loaded in part of it."""
    grid = Grid(shape, 0.1)
    solid = np.zeros(shape, bool)
    solid[0] = True
    solid[..., 0] = True
    solid[(slice(2, 4), slice(2, 4))] = True
    mask = SolidMask(grid, solid)
    cp = ConeFrictionProblem(mask)
    rng = np.random.default_rng(seed)
    p = np.where(rng.random(shape) < 0.6, rng.random(shape), 0.0)
    p_wall = [np.where(mask.wall_face[a], rng.random(grid.face_shape(a)), 0.0) * walls_loaded
              for a in range(grid.dim)]
    q_p = [rng.standard_normal(grid.face_shape(a)) * mask.open_face[a] for a in range(grid.dim)]
    return cp, p, p_wall, q_p


@pytest.mark.parametrize("shape", [(7, 6), (5, 4, 6)])
def test_cone_map_and_its_adjoint_match_the_sparse_matrix(shape):
    cp, *_ = _case(shape)
    rng = np.random.default_rng(1)
    v = rng.standard_normal(cp.packing.size)
    g = rng.standard_normal(cp.box_packing.size)
    T = cp.map_matrix
    assert np.allclose(cp.to_box(v), T @ v, atol=1e-14)
    assert np.allclose(cp.from_box(g), T.T @ g, atol=1e-14)


@pytest.mark.parametrize("shape", [(7, 6), (5, 4, 6)])
def test_cone_operator_is_T_transpose_A2_box_T(shape):
    cp, *_ = _case(shape)
    v = np.random.default_rng(2).standard_normal(cp.packing.size)
    G = cp.matrix
    ref = G.T @ (G @ v)
    assert np.allclose(cp.apply_A(v), ref, atol=1e-12)
    assert np.allclose(cp.apply_A_reference(v), ref, atol=1e-12)
    faces = cp.div(v)
    assert np.allclose(np.concatenate([f.ravel() for f in faces]), G @ v, atol=1e-12)


def test_deviator_basis_is_orthonormal_and_traceless():
    """|m| = ||s||_F: the cell components map to traceless diagonals isometrically, and a shear
    component of one cell puts s_ab = m / sqrt 2 on each of its interior edges (mean of 4)."""
    for shape, k in [((6, 6), 2), ((5, 5, 5), 5)]:
        grid = Grid(shape, 1.0)
        cp = ConeFrictionProblem(SolidMask(grid))
        n = int(np.prod(shape))
        centre = np.ravel_multi_index(tuple(s // 2 for s in shape), shape)
        diag_k = 1 if len(shape) == 2 else 2
        rows = []
        for c in range(diag_k):
            v = np.zeros(cp.packing.size)
            v[c * n + centre] = 1.0
            s_diag, _ = cp.stresses(v)
            d = s_diag.reshape(len(shape), n)[:, centre]
            assert abs(d.sum()) < 1e-14
            rows.append(d)
        gram = np.array(rows) @ np.array(rows).T
        # 2D: s_xx = -s_yy = m0/sqrt2 gives ||diag||^2 = 1 in the d-dim trace
        assert np.allclose(gram, np.eye(diag_k))
        for c in range(diag_k, k):
            v = np.zeros(cp.packing.size)
            v[c * n + centre] = 1.0
            _, off = cp.stresses(v)
            e = c - diag_k
            vals = off[e][off[e] != 0]
            assert vals.size == 4 and np.allclose(vals, 0.25 / np.sqrt(2))


@pytest.mark.parametrize("shape,bound", [((24, 16), 4.0), ((12, 10, 11), 8.0)])
def test_cone_step_bound_holds(shape, bound):
    """lambda_max(A2_cone) <= 4 (2D), 8 (3D): power iteration from random starts."""
    grid = Grid(shape, 0.1)
    solid = np.zeros(shape, bool)
    solid[3:5, 2:4] = True
    cp = ConeFrictionProblem(SolidMask(grid, solid))
    assert cp.lipschitz == bound
    rng = np.random.default_rng(3)
    for _ in range(2):
        x = rng.standard_normal(cp.packing.size)
        for _ in range(400):
            y = cp.apply_A(x)
            lam = np.linalg.norm(y)
            x = y / lam
        assert lam <= bound * (1 + 1e-9)
        assert lam > 0.6 * bound       # the bound is not vacuous


def test_ball_projection():
    rng = np.random.default_rng(4)
    n, k = 30, 5
    v = rng.standard_normal(k * n + 7) * 2
    m = np.concatenate([np.repeat(rng.random(n)[None], k, 0).ravel(), rng.random(7)])
    m[:1] = 0.0
    out = np.empty_like(v)
    project_balls_into(v, m, n, k, out)
    balls, vb = out[:k * n].reshape(k, n), v[:k * n].reshape(k, n)
    r = m[:n]
    norm = np.linalg.norm(balls, axis=0)
    assert np.all(norm <= r + 1e-12)
    inside = np.linalg.norm(vb, axis=0) <= r
    assert np.allclose(balls[:, inside], vb[:, inside])
    # outside: the radial scaling, i.e. the nearest point of the ball
    out_ = ~inside & (r > 0)
    assert np.allclose(balls[:, out_], vb[:, out_] * (r[out_] / np.linalg.norm(vb[:, out_], axis=0)))
    assert np.allclose(out[k * n:], np.clip(v[k * n:], -m[k * n:], m[k * n:]))


def _clarabel_solution(cp, q_p, m):
    """min 1/2 ||q_p + G v||^2 over the cone's set of bound m, by Clarabel's interior point."""
    clarabel = pytest.importorskip("clarabel")
    G = cp.matrix.tocsc()
    qf = np.concatenate([f.ravel() for f in q_p])
    n = cp.packing.size
    ncell = cp.packing.sizes[0] // cp.k
    P = sp.csc_matrix(G.T @ G)
    q = G.T @ qf
    rows, data, b, cones = [], [], [], []
    A_rows = []
    r = 0
    # balls: s = (m_c, v_c) in the second-order cone
    for c in range(ncell):
        idx = [j * ncell + c for j in range(cp.k)]
        b.append(m[c])
        A_rows.append(sp.csr_matrix((1, n)))
        for i in idx:
            b.append(0.0)
            A_rows.append(sp.csr_matrix(([-1.0], ([0], [i])), shape=(1, n)))
        cones.append(clarabel.SecondOrderConeT(cp.k + 1))
    rest = np.arange(cp.k * ncell, n)
    E = sp.csr_matrix((np.ones(rest.size), (np.arange(rest.size), rest)), shape=(rest.size, n))
    A = sp.vstack(A_rows + [E, -E]).tocsc()
    b = np.concatenate([b, m[rest], m[rest]])
    cones.append(clarabel.NonnegativeConeT(2 * rest.size))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = 1e-12
    settings.tol_feas = 1e-12
    sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    x = np.array(sol.x)
    return x, 0.5 * float(np.sum((qf + G @ x) ** 2))


@pytest.mark.parametrize("shape", [(8, 7), (5, 5, 5)])
@pytest.mark.parametrize("support", ["csr", "stencil", False])
def test_cone_solve_matches_clarabel(shape, support):
    """The FISTA solve (on the support by CSR or by the stencil, or over all unknowns by the
    stencil) reaches the conic solver's optimum: the same objective and the same face flux
    (unique: the objective is strictly convex in G v), feasible, and the KKT conditions hold per
    ball."""
    cp, p, p_wall, q_p = _case(shape)
    alpha = 0.4
    res, q = cp.solve(q_p, alpha, p, p_wall, np.zeros(cp.packing.size), tol=1e-11,
                      max_iter=200000, support=support)
    m = cp.bounds(alpha, p, p_wall)
    x_ref, f_ref = _clarabel_solution(cp, q_p, m)
    qf = np.concatenate([f.ravel() for f in q])
    f_ours = 0.5 * float(np.sum(qf ** 2))
    assert res.converged
    assert f_ours <= f_ref + 1e-8 * max(1.0, abs(f_ref))
    assert f_ours >= f_ref - 1e-6 * max(1.0, abs(f_ref))      # Clarabel's own accuracy
    q_ref = np.concatenate([f.ravel() for f in q_p]) + cp.matrix @ x_ref
    assert np.abs(qf - q_ref).max() < 1e-4
    ncell = cp.packing.sizes[0] // cp.k
    x = res.x
    balls = x[:cp.k * ncell].reshape(cp.k, ncell)
    assert np.all(np.linalg.norm(balls, axis=0) <= m[:ncell] * (1 + 1e-12))
    # KKT per ball: the gradient vanishes inside, is -lambda x on the surface (lambda >= 0)
    G = cp.matrix
    grad = G.T @ qf
    gb = grad[:cp.k * ncell].reshape(cp.k, ncell)
    norm = np.linalg.norm(balls, axis=0)
    scale = np.abs(gb).max()
    inside = norm < m[:ncell] * (1 - 1e-6)
    assert np.abs(gb[:, inside & (m[:ncell] > 0)]).max(initial=0) < 1e-6 * scale
    on = (m[:ncell] > 0) & ~inside
    lam = -(gb[:, on] * balls[:, on]).sum(axis=0) / norm[on] ** 2
    assert np.all(lam >= -1e-6 * scale)
    assert np.abs(gb[:, on] + lam * balls[:, on]).max(initial=0) < 1e-5 * scale


def test_interior_edges_need_four_fluid_cells():
    grid = Grid((5, 4), 1.0)
    solid = np.zeros((5, 4), bool)
    solid[2, 1] = True
    inner = interior_edges(SolidMask(grid, solid))[0]
    assert inner.shape == (6, 5)
    assert not inner[0].any() and not inner[-1].any()           # domain walls
    assert not inner[:, 0].any() and not inner[:, -1].any()
    assert not inner[2:4, 1:3].any()                             # around the solid cell
    assert inner[1, 1] and inner[4, 3]


def test_surface_load_in_a_layer():
    """p~ = p + 1/2 the rise towards the more loaded neighbour: a hydrostatic p = (8.875 - j)
    rho g h in a 10-cell layer (p = 0 in the top cell) gives (9.375 - j) against the overburden
    9.5 - j, the top cell half its neighbour's; a free face adds nothing inwards."""
    grid = Grid((6, 12), 1.0)
    mask = SolidMask(grid)
    j = np.arange(12)
    column = np.where(j < 9, 8.875 - j, 0.0)
    p = np.tile(column, (6, 1))
    phi = np.tile(np.where(j < 9, 1.0, np.where(j == 9, 0.875, 0.125)), (6, 1))
    phi[:, 10:] = 0.0
    load = surface_load(mask, p, phi)
    assert np.allclose(load[2, :9], 9.375 - j[:9])
    assert np.isclose(load[2, 9], 0.5 * p[2, 8])
    assert np.all(load[2, 10:] == 0.0)
    overburden = 9.5 - j[:10]
    assert np.abs(load[2, :10] - overburden).max() <= 0.15
    # vertical free face at x = 3: the cell next to it gets nothing from the empty side
    p2 = p.copy()
    p2[4:] = 0.0
    phi2 = phi.copy()
    phi2[4:] = 0.0
    load2 = surface_load(mask, p2, phi2)
    assert np.allclose(load2[3, :9], load[3, :9])


def _edge_pressure_numpy(mask, p_cell, p_wall):
    """``friction.edge_pressure`` as NumPy array arithmetic (its formula before it was compiled)."""
    from sandflow.solver.grid import pad_axis, take
    grid = mask.grid
    fluid = mask.fluid_cell.astype(float)
    out = []
    for i, j in grid.edge_pairs:
        ni, nj = grid.shape[i] + 1, grid.shape[j] + 1
        pc, fc = pad_axis(pad_axis(p_cell, i), j), pad_axis(pad_axis(fluid, i), j)
        cell_sum = sum(take(take(pc, i, di, di + ni), j, dj, dj + nj) for di in (0, 1) for dj in (0, 1))
        cell_cnt = sum(take(take(fc, i, di, di + ni), j, dj, dj + nj) for di in (0, 1) for dj in (0, 1))
        wall_sum = wall_cnt = 0.0
        for face_axis, other in ((i, j), (j, i)):
            pw = pad_axis(p_wall[face_axis], other)
            wf = pad_axis(mask.wall_face[face_axis].astype(float), other)
            n = grid.shape[other] + 1
            wall_sum = wall_sum + take(pw, other, 0, n) + take(pw, other, 1, n + 1)
            wall_cnt = wall_cnt + take(wf, other, 0, n) + take(wf, other, 1, n + 1)
        out.append(np.where(wall_cnt > 0, wall_sum / np.maximum(wall_cnt, 1),
                            cell_sum / np.maximum(cell_cnt, 1)))
    return out


def _surface_load_numpy(mask, p_cell, phi):
    """``friction_cone.surface_load`` as NumPy array arithmetic (before it was compiled)."""
    from sandflow.solver.grid import pad_axis, take
    fluid = mask.fluid_cell
    p = np.where(fluid, p_cell, 0.0)
    rise_sq = np.zeros_like(p)
    for a in range(mask.grid.dim):
        pp, fp = pad_axis(p, a, value=0.0), pad_axis(fluid, a, value=False)
        p_lo, p_hi = take(pp, a, None, -2), take(pp, a, 2, None)
        f_lo, f_hi = take(fp, a, None, -2), take(fp, a, 2, None)
        lo = np.where(f_lo, p_lo, np.where(f_hi, 2.0 * p - p_hi, -np.inf))
        hi = np.where(f_hi, p_hi, np.where(f_lo, 2.0 * p - p_lo, -np.inf))
        rise = np.maximum(np.maximum(lo, hi) - p, 0.0)
        rise_sq += rise * rise
    keep = fluid if phi is None else fluid & (phi >= SURFACE_LOAD_PHI)
    return np.where(keep, p + 0.5 * np.sqrt(rise_sq), p)


def test_compiled_bound_loads_give_the_numpy_formulas_bit_for_bit():
    """The edges' bounding pressure and the cells' reconstructed load, compiled, equal their
    NumPy formulas exactly: 2D and 3D grids (one a single cell thick), solid cells, wall faces
    with their own pressures, phi given or not."""
    from sandflow.solver.friction import edge_pressure
    rng = np.random.default_rng(3)
    for shape in ((9, 7), (7, 6, 5), (1, 5), (4, 1, 3)):
        grid = Grid(shape, 0.1)
        solid = rng.random(shape) < 0.25
        mask = SolidMask(grid, solid)
        p = rng.random(shape) * (rng.random(shape) < 0.7)
        p_wall = [rng.random(grid.face_shape(a)) * mask.wall_face[a] for a in range(grid.dim)]
        assert any(w.any() for w in mask.wall_face)
        for want, got in zip(_edge_pressure_numpy(mask, p, p_wall), edge_pressure(mask, p, p_wall)):
            assert np.array_equal(want, got)
        for phi in (None, rng.random(shape)):
            assert np.array_equal(_surface_load_numpy(mask, p, phi),
                                  surface_load(mask, p, phi))
