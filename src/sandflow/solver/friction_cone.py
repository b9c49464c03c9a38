"""Friction with the exact Drucker-Prager cone (method text eq. 5.4), ``[material] yield = "cone"``.

The yield set is the method text's own, ||s||_F <= sqrt(3) alpha p, i.e. sqrt(J2) <= mu p with
mu = sqrt(3/2) alpha, isotropic in 2D and 3D; the box of thesis eq. 5.15 (``friction``) bounds
each component separately, which is weak in extension and not isotropic.

Unknowns (in scaled units, as in ``friction``). Each fluid cell carries its full deviator in an
orthonormal basis of the symmetric traceless tensors, so that |m_c| = ||s_c||_F:
    2D: s = m0 (e_xx - e_yy) / sqrt 2 + m1 (e_xy + e_yx) / sqrt 2;
    3D: m0 (e_xx - e_yy) / sqrt 2, m1 (e_xx + e_yy - 2 e_zz) / sqrt 6, then m2, m3, m4 the
        shears of the pairs (0, 1), (0, 2), (1, 2), each (e_ab + e_ba) / sqrt 2.
The MAC divergence needs the off-diagonal s_ab on the edges: on an interior edge (its 4 cells
fluid) it is the mean of those cells' s_ab. An edge that touches a wall face keeps an unknown
of its own (Coulomb friction against the wall's normal stress, as with the box), scaled alike:
s_ab = t / sqrt 2. So D2_cone = D2_box T for the fixed map T (``operator_kernels.cone_to_box``), and

    minimise  1/2 v^T T^T A2_box T v + (T^T b2_box)^T v
    subject to  |m_c| <= sqrt(3) alpha p~_c  per cell (one ball of 2 or 5 components),
                |t_e| <= sqrt(2) mu_wall p_wall,e  per wall edge.

The projection is a rescale per ball (``qp_kernels.project_balls_into``).

Step bound. ||T w|| <= ||w|| in the Frobenius norm of the stresses it describes (the diagonal
part is an isometry onto the traceless diagonals, the cell-to-edge mean has ||P|| <= 1 since
each cell feeds 4 edges and each edge averages 4 cells with weight 1/4, wall and interior
edges are disjoint). On the infinite grid the face symbol of D2 over traceless diagonals plus
off-diagonals weighted 1/sqrt 2 is |k|^2 I / 2 in 2D and |k|^2 I / 2 + k k^H / 6 in 3D
(``friction.FrictionProblem``'s symbols with the edge part halved), whose largest eigenvalues are
|k|^2 / 2 <= 4 and (2/3) |k|^2 <= 8; our operator is a compression of that one. So
lambda_max(A2_cone) <= 4 (2D) and 8 (3D), half the box's bounds; tests check it by power
iteration.

The load (``surface_load``). The pressure's complementarity puts p = 0 at the centre of the
partly filled top cell, not at the sand's surface, so the discrete p lags the overburden by
about half a cell of its own gradient at every depth (``../shared/notes/friction-review.md``,
1.2: p / overburden = 0.56 one cell under the top of a 10-cell layer). The cone is bounded by
the pressure half a cell towards the more loaded neighbour, p~ = p + (h/2) |g| with
g_a = max(0, max over the neighbours along a of p_n - p) / h (a solid neighbour counts as the
linear extrapolation from the other side): in a layer p + rho g h / 2
(the overburden at the cell centre within 0.15 rho g h), in a surface cell with p = 0 half its
loaded neighbour's pressure, and next to a vertical free face no more than p (the increase
points inwards). It vanishes as h -> 0 and adds nothing where no neighbour is more loaded.
Hydrostatics are unchanged: the pressure QP does not see it.
"""
from __future__ import annotations

import functools
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .config import YieldSet
from .friction import FrictionProblem, edge_pressure
from .grid import SolidMask, axes_view, pad_axis, take
from .operator_kernels import box_to_cone, cone_to_box, surface_load_kernel
from .packing import Packing
from .qp_kernels import ball_gradient_step, ball_residual, cone_apply_flat, project_balls_into

SURFACE_LOAD_PHI = 0.3
"""Cells with a volume fraction below this keep p~ = p (a nearly empty cell next to loaded sand
gets no strength from its neighbour)."""

_R2 = 1.0 / np.sqrt(2.0)
_R6 = 1.0 / np.sqrt(6.0)


def surface_load(mask: SolidMask, p_cell: np.ndarray, phi: np.ndarray | None) -> np.ndarray:
    """p~ = p + 1/2 |g|, g_a = max(0, max_n p_n - p) over the neighbours n along a, a solid one
    standing for 2 p - p_opposite (unit differences: p in any units, the result in the same),
    in cells with phi >= SURFACE_LOAD_PHI
    (all fluid cells when phi is None); p elsewhere. See the module docstring."""
    out = np.empty(mask.grid.shape)
    p = np.asarray(p_cell, dtype=np.float64)
    use_phi = phi is not None
    # without phi the kernel reads no phi: p stands in for it
    phi = np.asarray(phi, dtype=np.float64) if use_phi else p
    view = functools.partial(axes_view, order=(0, 1, 2))
    surface_load_kernel(view(p), view(mask.fluid_cell), view(phi), SURFACE_LOAD_PHI, use_phi,
                        mask.grid.dim, view(out))
    return out


def interior_edges(mask: SolidMask) -> list[np.ndarray]:
    """Per edge pair, the edges whose 4 surrounding cells are all fluid (inside the grid)."""
    grid = mask.grid
    out = []
    fluid = mask.fluid_cell
    for i, j in grid.edge_pairs:
        f = pad_axis(pad_axis(fluid, i, value=False), j, value=False)
        ni, nj = grid.shape[i] + 1, grid.shape[j] + 1
        all4 = np.ones(grid.edge_shape(i, j), dtype=bool)
        for di in (0, 1):
            for dj in (0, 1):
                all4 &= take(take(f, i, di, di + ni), j, dj, dj + nj)
        out.append(all4)
    return out


class BallProjector:
    """Projection onto the cone's feasible set: the first k n unknowns are n cells' deviators
    (k blocks of n), each projected onto the ball of radius m (read from the first block); the
    rest are clipped to [-m, m]. Fused steps for ``qp.apgd``."""

    def __init__(self, m: np.ndarray, n_cells: int, k: int):
        self.m = np.ascontiguousarray(m, dtype=np.float64)
        self.n, self.k = int(n_cells), int(k)
        self._work = np.empty(self.m.size)

    def __call__(self, v):
        out = np.empty(self.m.size)
        project_balls_into(np.ascontiguousarray(v, dtype=np.float64), self.m, self.n, self.k, out)
        return out

    def gradient_step(self, y, Ay, b, inv_L, out):
        ball_gradient_step(y, Ay, b, inv_L, self.m, self.n, self.k, out)

    def residual(self, x, Ax, b) -> float:
        return ball_residual(x, Ax, b, self.m, self.n, self.k, self._work)


class ConeFrictionProblem(FrictionProblem):
    """The friction QP of the cone yield set on one solid mask (see the module docstring); the
    same interface as ``FrictionProblem`` (the box), whose operators it composes."""

    yield_set = YieldSet.CONE

    def __init__(self, mask: SolidMask):
        grid = mask.grid
        d = grid.dim
        self.mask = mask
        self.box = FrictionProblem(mask)        # the box layout's operators, composed with T
        self.box_packing = self.box.packing
        self.diag_basis = self.box.diag_basis
        self.k = 2 if d == 2 else 5
        self.packing = Packing([(self.k, *grid.shape)]
                               + [grid.edge_shape(a, b) for a, b in grid.edge_pairs])
        self.ball_k = self.k
        self.lipschitz = 4.0 if d == 2 else 8.0       # module docstring, tested
        # on the infinite grid the 4-cell mean to the edges kills the shears at k = pi: 4 in 3D
        # too (docs/method.md, "Friction step bound"); walls and solids raise it, up to 6.7
        self.lipschitz_interior = 4.0
        self.interior = interior_edges(mask)
        self._cone_interior = np.ascontiguousarray(
            np.concatenate([e.ravel() for e in self.interior]).astype(np.int8))
        self._shape3 = (tuple(int(n) for n in grid.shape) + (0,))[:3]
        self._flat_args = self.box._flat_args
        self._n_box = self.box_packing.size
        self._matrix = None

    # ---- the change of variables T ---------------------------------------------------------
    def to_box(self, vec) -> np.ndarray:
        """T v: the box layout's unknowns (``FrictionProblem``) of the stresses v describes."""
        nx, ny, nz = self._shape3
        return cone_to_box(np.ascontiguousarray(vec, dtype=np.float64), nx, ny, nz,
                           self._cone_interior)

    def from_box(self, g) -> np.ndarray:
        """T^T g for g in the box layout."""
        nx, ny, nz = self._shape3
        return box_to_cone(np.ascontiguousarray(g, dtype=np.float64), nx, ny, nz,
                           self._cone_interior)

    @cached_property
    def map_matrix(self) -> sp.csr_matrix:
        """T as a sparse matrix (box unknowns x cone unknowns)."""
        grid = self.mask.grid
        d = grid.dim
        n = int(np.prod(grid.shape))
        kd = self.box_packing.shapes[0][0]
        cells = np.arange(n)
        rows, cols, vals = [], [], []
        if d == 2:
            rows.append(cells), cols.append(cells), vals.append(np.full(n, _R2))
        else:
            for r, c, v in ((0, 0, _R2), (1, 0, -_R2), (0, 1, _R6), (1, 1, _R6), (2, 1, -2 * _R6)):
                rows.append(r * n + cells), cols.append(c * n + cells), vals.append(np.full(n, v))
        cell_index = np.arange(n).reshape(grid.shape)
        for e, (i, j) in enumerate(grid.edge_pairs):
            comp = (1 if d == 2 else 2 + e) * n
            shape = grid.edge_shape(i, j)
            off_box = self.box_packing.offsets[1 + e]
            off_cone = self.packing.offsets[1 + e]
            flat = np.arange(int(np.prod(shape))).reshape(shape)
            inner = self.interior[e]
            wall = ~inner
            rows.append(off_box + flat[wall]), cols.append(off_cone + flat[wall])
            vals.append(np.full(int(wall.sum()), _R2))
            idx = np.nonzero(inner)
            for di in (0, 1):
                for dj in (0, 1):
                    c = list(idx)
                    c[i] = c[i] - di
                    c[j] = c[j] - dj
                    rows.append(off_box + flat[idx])
                    cols.append(comp + cell_index[tuple(c)])
                    vals.append(np.full(idx[0].size, 0.25 * _R2))
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(self.box_packing.size, self.packing.size))

    # ---- the interface of FrictionProblem ----------------------------------------------------
    @property
    def matrix(self) -> sp.csc_matrix:
        """D2_cone = D2_box T as a sparse matrix (built on first use)."""
        if self._matrix is None:
            self._matrix = sp.csc_matrix(self.box.matrix @ self.map_matrix)
        return self._matrix

    def stresses(self, vec):
        """(s_diag (d, *cells), s_off edge arrays) of the stresses v describes (box layout)."""
        return self.box.stresses(self.to_box(vec))

    def div(self, vec) -> list[np.ndarray]:
        return self.box.box_div(self.to_box(vec))

    def div_adjoint(self, faces) -> np.ndarray:
        return self.from_box(self.box.div_adjoint(faces))

    def div_adjoint_reference(self, faces) -> np.ndarray:
        return self.from_box(self.box.div_adjoint_reference(faces))

    def face_rows(self, axis: int, idx: np.ndarray):
        """Rows of D2_cone for the faces ``idx`` (flat indices into the faces normal to
        ``axis``): (cols, coefs) padded with zero coefficients to the longest row of the
        matrix (the same width for every axis)."""
        grid = self.mask.grid
        idx = np.asarray(idx, dtype=np.int64)
        start = sum(int(np.prod(grid.face_shape(a))) for a in range(axis))
        g = self.matrix_csr[start + idx]
        width = self._row_width
        counts = np.diff(g.indptr)
        rows = np.repeat(np.arange(idx.size), counts)
        slot = np.arange(g.indices.size) - np.repeat(g.indptr[:-1], counts)
        # padding points at a real column of its row (adds 0), or column 0 for empty rows
        first = np.where(counts > 0, g.indices[np.minimum(g.indptr[:-1], g.indices.size - 1)]
                         if g.indices.size else 0, 0)
        cols = np.repeat(first[:, None], width, axis=1).astype(np.int64)
        coefs = np.zeros((idx.size, width))
        cols[rows, slot] = g.indices
        coefs[rows, slot] = g.data
        return cols, coefs

    @cached_property
    def matrix_csr(self) -> sp.csr_matrix:
        return self.matrix.tocsr()

    @cached_property
    def _row_width(self) -> int:
        """The longest row of D2_cone (one width for every axis' rows)."""
        return max(int(np.diff(self.matrix_csr.indptr).max(initial=0)), 1)

    def apply_A(self, vec):
        """A2 vec = T^T A2_box T vec (compiled; same as ``apply_A_reference`` to rounding)."""
        shape, c0, c1, c2 = self._flat_args
        return cone_apply_flat(np.ascontiguousarray(vec, dtype=np.float64), shape, c0, c1, c2,
                               self._cone_interior, self.box_packing.size)

    def bounds(self, alpha, p_cell, p_wall, phi=None, wall_mu=None):
        """Per-unknown bound (packed like the unknowns): sqrt(3) alpha p~ on each cell's ball
        (p~ = ``surface_load``), sqrt(2) mu_wall p_wall on the wall edges (mu_wall = wall_mu,
        default the cone's mu = sqrt(3/2) alpha), 0 on interior edges."""
        mu_wall = np.sqrt(1.5) * alpha if wall_mu is None else wall_mu
        load = surface_load(self.mask, p_cell, phi)
        m_cell = np.sqrt(3.0) * alpha * np.where(self.mask.solid, 0.0, load)
        m_edges = [np.where(inner, 0.0, np.sqrt(2.0) * mu_wall * pe)
                   for inner, pe in zip(self.interior, edge_pressure(self.mask, p_cell, p_wall))]
        return self.packing.pack([np.broadcast_to(m_cell, (self.k, *m_cell.shape)), *m_edges])

    def projector(self, m, n_cells=None):
        return BallProjector(m, self.packing.sizes[0] // self.k if n_cells is None else n_cells,
                             self.k)

    def yield_ratio(self, vec, m) -> float:
        """max over the cells of |m_c| / bound_c where the bound is positive (1 on the cone)."""
        n = self.packing.sizes[0] // self.k
        cells = np.asarray(vec[:self.k * n]).reshape(self.k, n)
        norm = np.sqrt((cells * cells).sum(axis=0))
        bound = m[:n]
        on = bound > 0
        return float((norm[on] / bound[on]).max(initial=0.0))
