"""The active-set multigrid pressure solve (``solver.pressure_multigrid``): its level 0 is the
Schur complement of A1 on the free set (free walls eliminated), each coarse level the Galerkin
product P^T S P, the V-cycle a symmetric positive definite preconditioner, and the solve (with
MPRGP's finish) a solution of the pressure QP to its tolerance, in 2D and 3D, with and without
wall unknowns."""
from __future__ import annotations

import numpy as np
import pytest

from sandflow.solver import pressure_multigrid as pmg
from sandflow.solver.grid import Grid, SolidMask
from sandflow.solver.pressure import PressureProblem

SHAPES = [(9, 7), (16, 11), (6, 5, 7), (9, 4, 10)]


@pytest.fixture(autouse=True)
def _small_coarsest(monkeypatch):
    """Coarsen these small grids down to a few cells, so that every level is exercised."""
    monkeypatch.setattr(pmg, "COARSEST", 4)


def _problem(shape, walls, seed=0):
    rng = np.random.default_rng(seed)
    solid = rng.random(shape) < 0.12
    return PressureProblem(SolidMask(Grid(shape, 0.1), solid), walls=walls), rng


def _free_set(prob, rng):
    free = np.zeros(prob.packing.size, dtype=bool)
    free[prob.variable] = rng.random(prob.variable.size) < 0.7
    return free


def _levels(prob, free):
    mg = pmg.ActiveSetMultigrid(prob)
    h = mg.hierarchy
    c0, c1, c2, walls = mg.flat[1:]
    h.coarse_idx, h.coarse_inv = pmg.setup_levels(h.dims, h.offsets, c0, c1, c2, free, walls,
                                                  mg.wall_offsets, h.D, h.weights, h.diag)
    return mg, h


def _dense_level(h, level):
    """S of one level, on its padded cells, column by column through ``_residual``."""
    lo, hi = h.offsets[level], h.offsets[level + 1]
    n = hi - lo
    S = np.zeros((n, n))
    zero = np.zeros(h.offsets[-1])
    for j in range(n):
        x = np.zeros(h.offsets[-1])
        x[lo + j] = 1.0
        out = np.zeros(h.offsets[-1])
        pmg._residual(h.dims, h.offsets, level, h.weights, h.diag, zero, x, out)
        S[:, j] = -out[lo:hi]
    return S


def _dense_A(prob):
    n = prob.packing.size
    return np.column_stack([prob.apply_A(np.eye(n)[j]) for j in range(n)])


@pytest.mark.parametrize("shape", SHAPES, ids=str)
@pytest.mark.parametrize("walls", [True, False], ids=["walls", "neumann"])
def test_level_zero_is_the_schur_complement_of_A1_on_the_free_set(shape, walls):
    prob, rng = _problem(shape, walls)
    free = _free_set(prob, rng)
    mg, h = _levels(prob, free)
    A = _dense_A(prob)
    n_cells = mg.n_cells
    cells = np.flatnonzero(free[:n_cells])
    fw = n_cells + np.flatnonzero(free[n_cells:])
    # S = A_cc - A_cw A_ww^-1 A_wc on the free cells and walls (A_ww = I on the free walls)
    schur = A[np.ix_(cells, cells)] - A[np.ix_(cells, fw)] @ A[np.ix_(fw, cells)]
    S = _dense_level(h, 0)
    idx = h.cell_index[cells]
    assert np.allclose(S[np.ix_(idx, idx)], schur, atol=1e-12)
    others = np.setdiff1d(np.arange(S.shape[0]), idx)
    assert not np.abs(S[others]).any() and not np.abs(S[:, others]).any()
    assert np.allclose(A[np.ix_(fw, fw)], np.eye(fw.size))


@pytest.mark.parametrize("shape", SHAPES, ids=str)
def test_each_coarse_level_is_the_galerkin_product(shape):
    prob, rng = _problem(shape, True, seed=3)
    mg, h = _levels(prob, _free_set(prob, rng))
    assert h.dims.shape[0] >= 3
    for level in range(h.dims.shape[0] - 1):
        fine, coarse = _dense_level(h, level), _dense_level(h, level + 1)
        # P: each padded fine cell to its block's padded coarse cell (the transfer kernels)
        nf = fine.shape[0]
        P = np.zeros((nf, coarse.shape[0]))
        for j in range(coarse.shape[0]):
            e = np.zeros(h.offsets[-1])
            e[h.offsets[level + 1] + j] = 1.0
            out = np.zeros(h.offsets[-1])
            pmg._prolong_add(h.dims, h.offsets, level, e, out, 1.0)
            P[:, j] = out[h.offsets[level]:h.offsets[level + 1]]
        assert np.allclose(P.T @ fine @ P, coarse, atol=1e-10)


@pytest.mark.parametrize("shape", SHAPES, ids=str)
@pytest.mark.parametrize("sweeps", [1, 2])
def test_the_vcycle_is_symmetric_and_positive_on_the_free_cells(shape, sweeps):
    prob, rng = _problem(shape, True, seed=5)
    free = _free_set(prob, rng)
    mg, h = _levels(prob, free)
    idx = h.cell_index[np.flatnonzero(free[:mg.n_cells])]

    def apply(r_cells):
        r = np.zeros(h.offsets[-1])
        r[idx] = r_cells
        x = np.zeros_like(r)
        pmg.vcycle(h.dims, h.offsets, h.weights, h.diag, h.coarse_idx, h.coarse_inv, r, x,
                   np.zeros_like(r), pmg.OVER, sweeps)
        return x[idx]

    B = np.column_stack([apply(e) for e in np.eye(idx.size)])
    assert np.allclose(B, B.T, atol=1e-10 * np.abs(B).max())
    S = _dense_level(h, 0)[np.ix_(idx, idx)]
    # a good preconditioner: B S's spectrum positive and clustered (measured 1.3-1.8 on these
    # grids, where S's own condition number is 10-15)
    eig = np.linalg.eigvals(B @ S).real
    eig = eig[np.abs(eig) > 1e-9]
    assert eig.min() > 0.0
    assert eig.max() / eig.min() < 3.0


@pytest.mark.parametrize("shape", SHAPES, ids=str)
@pytest.mark.parametrize("walls", [True, False], ids=["walls", "neumann"])
@pytest.mark.parametrize("sweeps", [1, 2])
def test_the_solve_reaches_the_qp_solution(shape, walls, sweeps):
    """On a random over-filled phi the multigrid route (``PressureProblem.solve`` with
    multigrid, its V-cycle smoothed by 1 or 2 sweeps: ``pressure_mg_sweeps``) meets the KKT
    conditions to the tolerance and reaches the objective of plain MPRGP solved tightly."""
    prob, rng = _problem(shape, walls, seed=11)
    grid = prob.mask.grid
    phi = np.where(prob.mask.solid, 0.0, rng.uniform(0.3, 1.4, grid.shape))
    q = [rng.standard_normal(grid.face_shape(a)) * 0.05 for a in range(grid.dim)]
    x0 = np.zeros(prob.packing.size)
    tol = 1e-7
    res_mg, _ = prob.solve(phi, q, x0, tol=tol, max_iter=5000, multigrid=True, mg_sweeps=sweeps)
    res_ref, _ = prob.solve(phi, q, x0, tol=1e-11, max_iter=20000)
    assert res_mg.converged and res_mg.residual <= tol
    b = prob.rhs(phi, q)
    x = res_mg.x
    assert (x >= 0).all() and not x[~np.isin(np.arange(x.size), prob.variable)].any()
    g = prob.apply_A(x) + b
    var = prob.variable
    assert np.abs(x[var] - np.maximum(x[var] - g[var], 0.0)).max() <= tol * (1 + 1e-9)

    def objective(v):
        return 0.5 * v @ prob.apply_A(v) + b @ v
    assert objective(x) <= objective(res_ref.x) + 1e-6 * max(1.0, abs(objective(res_ref.x)))
    # the multigrid stage did the work: its conjugate gradients, then few MPRGP steps
    assert prob._multigrid.stats["cg_iterations"] > 0


def test_the_scene_file_chooses_the_pressure_solver():
    from sandflow.scene import parse_scene
    from sandflow.solver.config import PressureSolver
    base = {"domain": {"size": [0.2, 0.2], "cell_size": 0.02}, "time": {"end": 0.1},
            "sand": [{"shape": "box", "min": [0.0, 0.0], "max": [0.1, 0.1]}]}
    assert parse_scene(base).settings.pressure_solver == PressureSolver.MULTIGRID
    chosen = parse_scene({**base, "solver": {"pressure_solver": "mprgp"}})
    assert chosen.settings.pressure_solver == PressureSolver.MPRGP
    assert parse_scene(base).settings.pressure_mg_sweeps == 2
    assert parse_scene({**base, "solver": {"pressure_mg_sweeps": 1}}).settings.pressure_mg_sweeps == 1
    from sandflow.scene import SceneError
    with pytest.raises(SceneError, match="pressure_mg_sweeps"):
        parse_scene({**base, "solver": {"pressure_mg_sweeps": 0}})
