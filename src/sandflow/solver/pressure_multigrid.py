"""Multigrid for the pressure QP (issue 14; ``[solver] pressure_solver = "multigrid"``): an
active-set solve whose linear steps are conjugate gradients preconditioned by aggregation
multigrid. (It applies to the density correction's QP alike, which keeps MPRGP: docs/method.md.)

The QPs are min 1/2 p^T A1 p + b^T p over 0 <= p (``pressure.PressureProblem``; entries on
solids and off the walls fixed at 0), A1 = D1^T D1 the graph Laplacian with unit weights on the
non-solid cells and the wall unknowns (each wall unknown a leaf on its cell). ``solve`` runs the
primal-dual active set method (Hintermueller, Ito & Kunisch 2003, SIAM J. Optim. 13): with the
free set F, solve A_FF p_F = -b_F (p = 0 off F); F loses the entries where p < 0 and gains those
at 0 whose gradient (A1 p + b) is negative; repeat until F does not change, or ``max_outer``
times. A1 is an M-matrix, for which the iteration with exact solves is monotone and ends after
finitely many sets; here the solves are inexact and the count is capped, so the result is only
a warm start: ``PressureProblem`` finishes with MPRGP, which keeps the solvers' contract (the KKT
residual's inf-norm below the tolerance, p >= 0).

The linear steps are CG on A_FF, stopped when the residual's inf-norm (the KKT residual on F)
is below ``cg_tol``, preconditioned by one symmetric V-cycle on the cells:
- The free wall unknowns are eliminated exactly (a wall unknown w on cell c has A_ww = 1, A_wc =
  -1): the cells' Schur complement S sees a cell's face to a free wall as closed (Neumann), one to
  a wall held at 0 as Dirichlet; z_w = r_w + z_c afterwards.
- S is a weighted graph Laplacian on the grid plus a diagonal (faces to held-at-0 neighbours):
  (S x)_c = D_c x_c + sum over the cell's faces f of W_f (x_c - x_neighbour).
- Coarse levels are the Galerkin products P^T S P for P constant on blocks of 2 x 2 (x 2) cells
  (unsmoothed aggregation), which keep that form exactly: a coarse face's weight is the sum of
  the fine weights across it, a coarse cell's D the sum of its children's.
- Smoother: red-black Gauss-Seidel, red then black before the coarse correction and black then
  red after it (so the V-cycle is symmetric); the coarse correction is scaled by ``OVER`` (an
  aggregation's piecewise constant interpolation under-corrects the smooth error; Braess 1995);
  the coarsest level (at most ``COARSEST`` cells) is solved by its pseudo-inverse.
All levels live in flat arrays with per-level offsets (2D is a grid one cell thick in z), so
one compiled V-cycle serves 2D and 3D.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .operator_kernels import pressure_apply_flat_into

INTERIOR, WALL_PLUS, WALL_MINUS = 1, 2, 3
COARSEST = 64
"""Cells of the coarsest level (solved by its pseudo-inverse) at most."""
OVER = 1.6
"""Scale of the coarse-grid correction (B S's spectrum 1.3-1.8 wide on the unit tests' grids)."""
SWEEPS = 2
"""Red-black Gauss-Seidel sweeps before and after each coarse correction, by default (the
simulator passes ``SolverSettings.pressure_mg_sweeps``)."""


# ------------------------------------------------------------------------------------------
# Levels: each level's cells are stored with a ghost layer (padded shape (nx + 2, ny + 2,
# nz + 2), or nz = pz = 1 in 2D), all levels one after the other: ``dims`` (L, 6) int64 holds per
# level (nx, ny, nz, px, py, pz), ``offsets`` (L + 1) the start of each level. Per padded cell:
# D (the Dirichlet diagonal), diag = D + the sum of its face weights, and ``weights`` (6, cells):
# the weights of its faces towards -x, +x, -y, +y, -z, +z (0 on ghosts and closed faces).
# ------------------------------------------------------------------------------------------

@nb.njit(cache=True, inline="always")
def _steps(dims, level):
    """The padded index steps along x, y, z (0 along z in 2D)."""
    py, pz = dims[level, 4], dims[level, 5]
    return py * pz, pz, 1 if pz > 1 else 0


@nb.njit(cache=True, inline="always")
def _level(dims, level):
    """(nx, ny, nz, py, pz) of a level."""
    return dims[level, 0], dims[level, 1], dims[level, 2], dims[level, 4], dims[level, 5]


@nb.njit(cache=True)
def fine_level(dims, offsets, c0, c1, c2, free, walls, wall_offsets, D, weights, diag):
    """Level 0 from the face classes (``operator_kernels.face_classes``, flattened; c2 empty
    in 2D) and the free set ``free`` (bool per packed entry: the cells in C order, then the
    wall faces of each axis at ``wall_offsets``), module docstring."""
    nx, ny, nz, py, pz = _level(dims, 0)
    base = offsets[0]
    for c in range(base, offsets[1]):
        D[c] = 0.0
        diag[c] = 0.0
        for q in range(6):
            weights[q, c] = 0.0
    zg = 1 if pz > 1 else 0
    dims3 = c2.size > 0
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                cell = (i * ny + j) * nz + k
                if not free[cell]:
                    continue
                c = base + ((i + 1) * py + j + 1) * pz + k + zg
                for q in range(6 if dims3 else 4):
                    a = q // 2
                    high = q % 2
                    if a == 0:
                        f = ((i + high) * ny + j) * nz + k
                        cls = c0[f]
                        other = cell + (ny * nz if high else -ny * nz)
                    elif a == 1:
                        f = (i * (ny + 1) + j + high) * nz + k
                        cls = c1[f]
                        other = cell + (nz if high else -nz)
                    else:
                        f = (i * ny + j) * (nz + 1) + k + high
                        cls = c2[f]
                        other = cell + (1 if high else -1)
                    if cls == INTERIOR:
                        if free[other]:
                            weights[q, c] = 1.0
                        else:
                            D[c] += 1.0
                    elif (cls == WALL_PLUS and high == 1) or (cls == WALL_MINUS and high == 0):
                        if not (walls and free[wall_offsets[a] + f]):
                            D[c] += 1.0
                s = D[c]
                for q in range(6):
                    s += weights[q, c]
                diag[c] = s


@nb.njit(cache=True)
def coarsen(dims, offsets, level, D, weights, diag):
    """Level + 1 (the Galerkin product P^T S P, P constant on the 2^d blocks) from level."""
    nx, ny, nz, py, pz = _level(dims, level)
    cpy, cpz = dims[level + 1, 4], dims[level + 1, 5]
    rx = 2 if nx > 1 else 1
    ry = 2 if ny > 1 else 1
    rz = 2 if nz > 1 else 1
    zg, czg = (1 if pz > 1 else 0), (1 if cpz > 1 else 0)
    for c in range(offsets[level + 1], offsets[level + 2]):
        D[c] = 0.0
        diag[c] = 0.0
        for q in range(6):
            weights[q, c] = 0.0
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                f = offsets[level] + ((i + 1) * py + j + 1) * pz + k + zg
                I, J, K = i // rx, j // ry, k // rz
                c = offsets[level + 1] + ((I + 1) * cpy + J + 1) * cpz + K + czg
                D[c] += D[f]
                if (i - 1) // rx != I:
                    weights[0, c] += weights[0, f]
                if (i + 1) // rx != I:
                    weights[1, c] += weights[1, f]
                if (j - 1) // ry != J:
                    weights[2, c] += weights[2, f]
                if (j + 1) // ry != J:
                    weights[3, c] += weights[3, f]
                if (k - 1) // rz != K:
                    weights[4, c] += weights[4, f]
                if (k + 1) // rz != K:
                    weights[5, c] += weights[5, f]
    for c in range(offsets[level + 1], offsets[level + 2]):
        s = D[c]
        for q in range(6):
            s += weights[q, c]
        diag[c] = s


# ``_gs_colour`` and ``_residual`` write the same six-neighbour stencil out, each in a 2D and a
# 3D loop: one shared inline stencil helper (the same sums bit for bit) made the V-cycle 9%
# slower in 3D and 20% in 2D (interleaved timings on the captured pressure QPs), a branch on
# the sign or on 2D inside it 2x slower.
@nb.njit(cache=True)
def _gs_colour(dims, offsets, level, weights, diag, r, x, colour):
    """One Gauss-Seidel half-sweep of S x = r on the level's cells of parity ``colour``."""
    nx, ny, nz, py, pz = _level(dims, level)
    base = offsets[level]
    w0, w1, w2, w3, w4, w5 = (weights[0], weights[1], weights[2], weights[3], weights[4],
                              weights[5])
    if pz == 1:
        for i in range(nx):
            row = base + (i + 1) * py + 1
            for j in range((colour + i) % 2, ny, 2):
                c = row + j
                d = diag[c]
                if d > 0.0:
                    x[c] = (r[c] + w0[c] * x[c - py] + w1[c] * x[c + py] + w2[c] * x[c - 1]
                            + w3[c] * x[c + 1]) / d
        return
    sx = py * pz
    for i in range(nx):
        for j in range(ny):
            row = base + ((i + 1) * py + j + 1) * pz + 1
            for k in range((colour + i + j) % 2, nz, 2):
                c = row + k
                d = diag[c]
                if d > 0.0:
                    x[c] = (r[c] + w0[c] * x[c - sx] + w1[c] * x[c + sx] + w2[c] * x[c - pz]
                            + w3[c] * x[c + pz] + w4[c] * x[c - 1] + w5[c] * x[c + 1]) / d


@nb.njit(cache=True)
def _residual(dims, offsets, level, weights, diag, r, x, out):
    """out = r - S x on the level's cells (ghosts untouched)."""
    nx, ny, nz, py, pz = _level(dims, level)
    base = offsets[level]
    w0, w1, w2, w3, w4, w5 = (weights[0], weights[1], weights[2], weights[3], weights[4],
                              weights[5])
    if pz == 1:
        for i in range(nx):
            row = base + (i + 1) * py + 1
            for j in range(ny):
                c = row + j
                out[c] = r[c] - (diag[c] * x[c] - w0[c] * x[c - py] - w1[c] * x[c + py]
                                 - w2[c] * x[c - 1] - w3[c] * x[c + 1])
        return
    sx = py * pz
    for i in range(nx):
        for j in range(ny):
            row = base + ((i + 1) * py + j + 1) * pz + 1
            for k in range(nz):
                c = row + k
                out[c] = r[c] - (diag[c] * x[c] - w0[c] * x[c - sx] - w1[c] * x[c + sx]
                                 - w2[c] * x[c - pz] - w3[c] * x[c + pz] - w4[c] * x[c - 1]
                                 - w5[c] * x[c + 1])


@nb.njit(cache=True)
def _restrict(dims, offsets, level, fine, coarse):
    """coarse = P^T fine (the sum over each block's children; ghosts stay 0)."""
    nx, ny, nz, py, pz = _level(dims, level)
    cpy, cpz = dims[level + 1, 4], dims[level + 1, 5]
    rx = 2 if nx > 1 else 1
    ry = 2 if ny > 1 else 1
    rz = 2 if nz > 1 else 1
    zg, czg = (1 if pz > 1 else 0), (1 if cpz > 1 else 0)
    for c in range(offsets[level + 1], offsets[level + 2]):
        coarse[c] = 0.0
    for i in range(nx):
        for j in range(ny):
            row = offsets[level] + ((i + 1) * py + j + 1) * pz + zg
            crow = offsets[level + 1] + ((i // rx + 1) * cpy + j // ry + 1) * cpz + czg
            for k in range(nz):
                coarse[crow + k // rz] += fine[row + k]


@nb.njit(cache=True)
def _prolong_add(dims, offsets, level, coarse, fine, scale):
    """fine += scale P coarse."""
    nx, ny, nz, py, pz = _level(dims, level)
    cpy, cpz = dims[level + 1, 4], dims[level + 1, 5]
    rx = 2 if nx > 1 else 1
    ry = 2 if ny > 1 else 1
    rz = 2 if nz > 1 else 1
    zg, czg = (1 if pz > 1 else 0), (1 if cpz > 1 else 0)
    for i in range(nx):
        for j in range(ny):
            row = offsets[level] + ((i + 1) * py + j + 1) * pz + zg
            crow = offsets[level + 1] + ((i // rx + 1) * cpy + j // ry + 1) * cpz + czg
            for k in range(nz):
                fine[row + k] += scale * coarse[crow + k // rz]


@nb.njit(cache=True)
def coarsest_inverse(dims, offsets, weights, diag):
    """(the coarsest level's connected cells, the pseudo-inverse of S on them)."""
    last = dims.shape[0] - 1
    base, n_pad = offsets[last], offsets[last + 1] - offsets[last]
    sx, sy, sz = _steps(dims, last)
    slot = np.full(n_pad, -1, dtype=np.int64)
    n = 0
    for a in range(n_pad):
        if diag[base + a] > 0.0:
            slot[a] = n
            n += 1
    idx = np.empty(n, dtype=np.int64)
    S = np.zeros((n, n))
    for a in range(n_pad):
        m = slot[a]
        if m < 0:
            continue
        c = base + a
        idx[m] = c
        S[m, m] = diag[c]
        for q, step in ((0, -sx), (1, sx), (2, -sy), (3, sy), (4, -sz), (5, sz)):
            w = weights[q, c]
            if w != 0.0:
                S[m, slot[a + step]] -= w
    out = np.zeros((n, n))
    if n == 0:
        return idx, out
    w, v = np.linalg.eigh(S)
    top = 0.0
    for e in w:
        top = max(top, e)
    for m in range(n):
        if w[m] > 1e-10 * top:
            for a in range(n):
                va = v[a, m] / w[m]
                if va != 0.0:
                    for b in range(n):
                        out[a, b] += va * v[b, m]
    return idx, out


@nb.njit(cache=True)
def vcycle(dims, offsets, weights, diag, coarse_idx, coarse_inv, r, x, tmp, over, sweeps):
    """x = B r on level 0's cells (r, x, tmp: all levels; r's coarse levels are overwritten):
    one symmetric V-cycle (module docstring)."""
    last = dims.shape[0] - 1
    for level in range(last):
        for c in range(offsets[level], offsets[level + 1]):
            x[c] = 0.0
        for _ in range(sweeps):
            _gs_colour(dims, offsets, level, weights, diag, r, x, 0)
            _gs_colour(dims, offsets, level, weights, diag, r, x, 1)
        _residual(dims, offsets, level, weights, diag, r, x, tmp)
        _restrict(dims, offsets, level, tmp, r)
    for c in range(offsets[last], offsets[last + 1]):
        x[c] = 0.0
    n = coarse_idx.size
    for a in range(n):
        s = 0.0
        for b in range(n):
            s += coarse_inv[a, b] * r[coarse_idx[b]]
        x[coarse_idx[a]] = s
    for level in range(last - 1, -1, -1):
        _prolong_add(dims, offsets, level, x, x, over)
        for _ in range(sweeps):
            _gs_colour(dims, offsets, level, weights, diag, r, x, 1)
            _gs_colour(dims, offsets, level, weights, diag, r, x, 0)


@nb.njit(cache=True)
def setup_levels(dims, offsets, c0, c1, c2, free, walls, wall_offsets, D, weights, diag):
    """All levels and the coarsest pseudo-inverse for the free set ``free``."""
    fine_level(dims, offsets, c0, c1, c2, free, walls, wall_offsets, D, weights, diag)
    for level in range(dims.shape[0] - 1):
        coarsen(dims, offsets, level, D, weights, diag)
    return coarsest_inverse(dims, offsets, weights, diag)


def level_dims(shape3) -> np.ndarray:
    """The levels' (nx, ny, nz, px, py, pz), coarsening every axis longer than 1 by 2 until a
    level has at most ``COARSEST`` cells."""
    shapes = [tuple(int(v) for v in shape3)]
    while int(np.prod(shapes[-1])) > COARSEST and max(shapes[-1]) > 1:
        shapes.append(tuple((n + 1) // 2 if n > 1 else 1 for n in shapes[-1]))
    return np.array([(nx, ny, nz, nx + 2, ny + 2, nz + 2 if nz > 1 else 1)
                     for nx, ny, nz in shapes], dtype=np.int64)


class Hierarchy:
    """The levels' arrays for one grid (allocated once per problem)."""

    def __init__(self, shape3):
        self.dims = level_dims(shape3)
        sizes = [int(d[3] * d[4] * d[5]) for d in self.dims]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        n = int(self.offsets[-1])
        self.D, self.diag = np.zeros(n), np.zeros(n)
        self.weights = np.zeros((6, n))
        self.r, self.x, self.tmp = np.zeros(n), np.zeros(n), np.zeros(n)
        d0 = self.dims[0]
        zg = 1 if d0[5] > 1 else 0
        # level 0's padded index of each cell (C order over the unpadded grid)
        i, j, k = np.meshgrid(np.arange(d0[0]), np.arange(d0[1]), np.arange(d0[2]),
                              indexing="ij")
        self.cell_index = (((i + 1) * d0[4] + j + 1) * d0[5] + k + zg).ravel().astype(np.int64)
        self.coarse_idx = np.zeros(0, dtype=np.int64)
        self.coarse_inv = np.zeros((0, 0))


@nb.njit(cache=True)
def _precondition(r, z, free, n_cells, wall_cell, dims, offsets, weights, diag, cell_index,
                  coarse_idx, coarse_inv, rl, xl, tmp, over, sweeps):
    """z = the preconditioner applied to r (packed; zero off the free set): the free walls'
    residuals moved onto their cells (the Schur complement's right-hand side), one V-cycle on
    the cells, then z_w = r_w + z_c on the free walls."""
    for c in range(n_cells):
        rl[cell_index[c]] = r[c] if free[c] else 0.0
    for w in range(wall_cell.size):
        c = wall_cell[w]
        if c >= 0 and free[n_cells + w] and free[c]:
            rl[cell_index[c]] += r[n_cells + w]
    vcycle(dims, offsets, weights, diag, coarse_idx, coarse_inv, rl, xl, tmp, over, sweeps)
    for c in range(n_cells):
        z[c] = xl[cell_index[c]] if free[c] else 0.0
    for w in range(wall_cell.size):
        i = n_cells + w
        c = wall_cell[w]
        if c >= 0 and free[i]:
            z[i] = r[i] + (xl[cell_index[c]] if free[c] else 0.0)
        else:
            z[i] = 0.0


@nb.njit(cache=True)
def pcg_free(shape, c0, c1, c2, walls, free, b, x, tol, max_iter, n_cells, wall_cell, dims,
             offsets, weights, diag, cell_index, coarse_idx, coarse_inv, rl, xl, tmp, over, sweeps):
    """CG on A_FF x_F = -b_F (F = ``free``; x is packed and 0 off F on entry), preconditioned by
    ``_precondition``, until the residual's inf-norm is at most tol. Returns (iterations,
    residual inf-norm, products)."""
    n = b.size
    ax = np.empty(n)
    pressure_apply_flat_into(x, ax, shape, c0, c1, c2, walls)
    r = np.zeros(n)
    res = 0.0
    for i in range(n):
        if free[i]:
            r[i] = -b[i] - ax[i]
            res = max(res, abs(r[i]))
    if res <= tol:
        return 0, res, 1
    z = np.empty(n)
    _precondition(r, z, free, n_cells, wall_cell, dims, offsets, weights, diag, cell_index,
                  coarse_idx, coarse_inv, rl, xl, tmp, over, sweeps)
    p = z.copy()
    rz = 0.0
    for i in range(n):
        rz += r[i] * z[i]
    products = 1
    it = 0
    while it < max_iter:
        it += 1
        pressure_apply_flat_into(p, ax, shape, c0, c1, c2, walls)
        products += 1
        pap = 0.0
        for i in range(n):
            if free[i]:
                pap += p[i] * ax[i]
        if not pap > 0.0:
            break
        alpha = rz / pap
        res = 0.0
        for i in range(n):
            if free[i]:
                x[i] += alpha * p[i]
                r[i] -= alpha * ax[i]
                res = max(res, abs(r[i]))
        if res <= tol:
            break
        _precondition(r, z, free, n_cells, wall_cell, dims, offsets, weights, diag,
                          cell_index, coarse_idx, coarse_inv, rl, xl, tmp, over, sweeps)
        rz_new = 0.0
        for i in range(n):
            rz_new += r[i] * z[i]
        beta = rz_new / rz
        rz = rz_new
        for i in range(n):
            p[i] = z[i] + beta * p[i]
    return it, res, products


def wall_cells(shape, classes, walls):
    """Per wall-face entry of the packing (axis 0's faces first): the flat index of the cell it
    bounds, or -1 where the face is not a wall (``operator_kernels.face_classes``)."""
    if not walls:
        return np.zeros(0, dtype=np.int64)
    out = []
    cell_index = np.arange(int(np.prod(shape))).reshape(shape)
    for a, cls in enumerate(classes):
        cells = np.full(cls.shape, -1, dtype=np.int64)
        lo = np.take(cell_index, np.clip(np.arange(cls.shape[a]) - 1, 0, shape[a] - 1), axis=a)
        hi = np.take(cell_index, np.clip(np.arange(cls.shape[a]), 0, shape[a] - 1), axis=a)
        cells[cls == WALL_PLUS] = lo[cls == WALL_PLUS]
        cells[cls == WALL_MINUS] = hi[cls == WALL_MINUS]
        out.append(cells.ravel())
    return np.concatenate(out)


class ActiveSetMultigrid:
    """The primal-dual active set solve with multigrid-preconditioned CG for one
    ``PressureProblem`` (module docstring)."""

    def __init__(self, problem, max_outer: int = 8, max_cg: int = 200):
        grid = problem.mask.grid
        shape = tuple(int(n) for n in grid.shape)
        self.problem = problem
        self.max_outer = max_outer
        self.max_cg = max_cg
        self.n_cells = int(np.prod(shape))
        shape_flat, c0, c1, c2, walls = problem._flat_args
        self.flat = (shape_flat, c0, c1, c2, walls)
        classes = problem._kernel_args[:-1]
        self.wall_cell = wall_cells(shape, classes, walls)
        self.wall_offsets = np.zeros(3, dtype=np.int64)
        if walls:
            for a in range(len(shape)):
                self.wall_offsets[a] = problem.packing.offsets[1 + a]
        self.hierarchy = Hierarchy(shape + (1,) * (3 - len(shape)))     # 2D: one cell thick
        self.variable = np.zeros(problem.packing.size, dtype=bool)
        self.variable[problem.variable] = True
        self.stats = {}

    def gradient(self, x, b):
        g = np.empty_like(x)
        pressure_apply_flat_into(x, g, *self.flat)
        g += b
        return g

    def solve(self, b, x0, *, tol: float, rtol: float = 0.0, sweeps: int = SWEEPS):
        """(a warm start for MPRGP: the active-set iterate, packed, >= 0 and 0 on the fixed
        entries; the tolerance max(tol, rtol * the KKT residual at x0)). The conjugate
        gradients stop at half that tolerance; their V-cycle smooths by ``sweeps`` red-black
        Gauss-Seidel sweeps before and after each coarse correction."""
        h, (shape_flat, c0, c1, c2, walls) = self.hierarchy, self.flat
        b = np.ascontiguousarray(b, dtype=np.float64)
        x = np.where(self.variable, np.maximum(np.asarray(x0, dtype=np.float64), 0.0), 0.0)
        g = self.gradient(x, b)
        var = self.variable
        res0 = float(np.abs(x[var] - np.maximum(x[var] - g[var], 0.0)).max()) if var.any() else 0.0
        tol_used = max(tol, rtol * res0)
        cg_tol = 0.5 * tol_used
        free = var & ((x > 0.0) | (g < 0.0))
        cg_its = outer = products = 0
        for outer in range(1, self.max_outer + 1):
            h.coarse_idx, h.coarse_inv = setup_levels(h.dims, h.offsets, c0, c1, c2, free, walls,
                                        self.wall_offsets, h.D, h.weights, h.diag)
            x[~free] = 0.0
            its, res, prods = pcg_free(shape_flat, c0, c1, c2, walls, free, b, x, cg_tol,
                                       self.max_cg, self.n_cells, self.wall_cell, h.dims,
                                       h.offsets, h.weights, h.diag, h.cell_index,
                                       h.coarse_idx, h.coarse_inv, h.r, h.x, h.tmp, OVER, sweeps)
            cg_its += its
            products += prods + 1
            g = self.gradient(x, b)
            leave = free & (x < 0.0)
            enter = self.variable & ~free & (g < 0.0)
            if not leave.any() and not enter.any():
                break
            free = (free & ~leave) | enter
        self.stats = {"outer": outer, "cg_iterations": cg_its, "products": products}
        return np.maximum(x, 0.0), tol_used
