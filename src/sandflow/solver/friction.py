"""Friction: Drucker-Prager stress from the principle of maximum dissipation (method text 5.3.3).

In scaled units s_hat = s dt^2 / (rho_max h^2), with the pressure p fixed, the face flux is
q = q_p + D2 s_hat where q_p already contains the pressure impulse. The method text's weighted
kinetic energy (eq. 5.16, weight w = rho / rho_max) is, up to a positive constant, 1/2 ||q||^2
summed over faces, so the friction solves

    minimise  E(u) = 1/2 u^T A2 u + b2^T u,   A2 = B^T D2^T D2 B,   b2 = B^T D2^T q_p,
    subject to  |s_ab| <= alpha p_ab  (box, method text eq. 5.15), s traceless,

where u are the unknowns and s = B u the stress components.

Tracelessness. In 2D one unknown per cell, s_xx = -s_yy = u (B maps u to (u, -u)), and the box
|s_xx|, |s_yy| <= alpha p is |u| <= alpha p. In 3D the three diagonal entries of each cell are
unknowns and the feasible set of each triple is {sum = 0, |s_ii| <= alpha p}: a convex set whose
Euclidean projection is computed exactly (``project_traceless_box``), so the QP is solved by
accelerated projected gradient. Off-diagonal s_ab live on edges, |s_ab| <= alpha p_edge.

Bounds on edges. Away from solids p_edge is the mean pressure of the 4 cells around the edge.
On an edge that touches wall faces it is the mean normal stress of those wall faces, so wall
friction is Coulomb friction against the real load even where a thin layer has phi < 1 and
zero interior pressure.
"""
from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .config import YieldSet
from .grid import SolidMask, axes_view, pad_axis, take
from .operator_kernels import (csr_normal_apply, csr_transpose_apply, edge_pressure_pair,
                               face_classes, friction_apply_2d, friction_apply_3d,
                               stress_div_adjoint_into, stress_div_faces)
from .operators import stress_div, stress_div_adjoint
from .packing import Packing
from .qp import BoxProjector, QPResult, apgd
from .qp_kernels import (NO_COUPLING, apgd_csr, apgd_stencil, project_traceless_into,
                         traceless_gradient_step, traceless_residual)


def project_traceless_box(y, m):
    """Project each column y[:, c] (3 entries) onto {x : sum(x) = 0, |x_i| <= m[c]}.

    The projection is x_i = clip(y_i - lam, -m, m), lam the root of the non-increasing, piecewise
    linear h(lam) = sum_i clip(y_i - lam, -m, m) (``qp_kernels.project_triple``)."""
    y = np.ascontiguousarray(y, dtype=np.float64)
    n = y.shape[1]
    out = np.empty(3 * n)
    project_traceless_into(y.ravel(), np.ascontiguousarray(m, dtype=np.float64), n, out)
    return out.reshape(3, n)


class TracelessBoxProjector:
    """Projection onto the 3D friction set: the first 3 n unknowns are n cells' diagonal triples
    (three blocks of n), each projected onto {sum = 0, |s_ii| <= m}; the rest are clipped to
    [-m, m]. Fused steps for ``apgd``."""

    def __init__(self, m: np.ndarray, n_cells: int):
        self.m = np.ascontiguousarray(m, dtype=np.float64)
        self.n = n_cells
        self._work = np.empty(self.m.size)

    def __call__(self, v):
        out = np.empty(self.m.size)
        project_traceless_into(np.ascontiguousarray(v, dtype=np.float64), self.m, self.n, out)
        return out

    def gradient_step(self, y, Ay, b, inv_L, out):
        traceless_gradient_step(y, Ay, b, inv_L, self.m, self.n, out)

    def residual(self, x, Ax, b) -> float:
        return traceless_residual(x, Ax, b, self.m, self.n, self._work)


def edge_pressure(mask: SolidMask, p_cell: np.ndarray, p_wall: list[np.ndarray]) -> list[np.ndarray]:
    """Pressure that bounds each off-diagonal stress (see module docstring), per edge pair: on
    an edge with wall faces the mean of their wall pressures, else the mean of the pressures of
    the fluid cells around it (``operator_kernels.edge_pressure_pair``)."""
    grid = mask.grid
    fluid = mask.fluid_cell.astype(np.float64)
    wall = [mask.wall_face[a].astype(np.float64) for a in range(grid.dim)]
    out = []
    for i, j in grid.edge_pairs:
        order = (i, j, 3 - i - j)
        res = np.empty(grid.edge_shape(i, j))
        edge_pressure_pair(*(axes_view(v, order) for v in (
            np.asarray(p_cell, dtype=np.float64), fluid, np.asarray(p_wall[i], dtype=np.float64),
            np.asarray(p_wall[j], dtype=np.float64), wall[i], wall[j], res)))
        out.append(res)
    return out


def stress_div_matrix(mask: SolidMask, diag_basis: np.ndarray, packing: Packing) -> sp.csc_matrix:
    """D2 B as a sparse matrix: rows the faces (axis 0's faces first, each axis C-ordered),
    columns the packed unknowns (``FrictionProblem``'s layout); rows of closed faces are empty.
    The entries are +-1 (+-basis coefficients for the diagonal unknowns), the differences of
    ``operators.stress_div``."""
    grid = mask.grid
    k = diag_basis.shape[1]
    unknowns = [np.arange(o, o + n).reshape(s) for o, n, s in
                zip(packing.offsets, packing.sizes, packing.shapes)]
    face_sizes = [int(np.prod(grid.face_shape(a))) for a in range(grid.dim)]
    face_offsets = np.concatenate([[0], np.cumsum(face_sizes)]).astype(int)
    rows, cols, vals = [], [], []

    def add_diff(a, index, axis, coef):
        """Face field a += coef * diff(index-array field, axis)."""
        face_rows = (np.arange(face_sizes[a]).reshape(grid.face_shape(a)) + face_offsets[a])
        for part, sign in ((take(index, axis, 1, None), 1.0), (take(index, axis, None, -1), -1.0)):
            keep = (part >= 0) & mask.open_face[a]
            rows.append(face_rows[keep])
            cols.append(part[keep])
            vals.append(np.full(int(keep.sum()), sign * coef))

    for a in range(grid.dim):
        for c in range(k):
            if diag_basis[a, c] != 0.0:
                add_diff(a, pad_axis(unknowns[0][c], a, value=-1), a, float(diag_basis[a, c]))
        for e, (i, j) in enumerate(grid.edge_pairs):
            if a == i:
                add_diff(a, unknowns[1 + e], j, 1.0)
            elif a == j:
                add_diff(a, unknowns[1 + e], i, 1.0)
    return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(int(face_offsets[-1]), packing.size))


SUPPORT_FRACTION_MAX = {2: 0.3, 3: 0.4}
"""Per dimension, with bodies: the coupled friction QP runs on its support (the stencil on a
vector 0 off it) when at most this fraction of the unknowns has a positive bound, else over all
unknowns. (Without bodies this was the CSR path's threshold until ``CSR_SUPPORT_MAX``;
the figures below are the measurements it was set by.)
Measured (friction s/step or ms per iteration, same states, support vs stencil): 2D 256 x 128
collapse, 84% loaded: 0.144 vs 0.048 ms/it (3x slower); collapse_3d_64, 60% loaded: 0.97 vs
0.69 ms/it; the 2 m cube of benchmarks/compare_newton.py (first 0.2 s), 32-39% loaded: 0.45
vs 0.50 ms/it; 1.6 m cube, 25-28% loaded: 1.78 vs 1.86-2.25 s/step; 1 m cube, 14-19% loaded:
0.22 vs 0.54 s/step. A sparse product costs 2-7 ns per nonzero (3 per unknown in 3D; more when
the matrix outgrows the cache) against 2.5-3 ns per unknown for the stencil kernel; the support
path's whole loop is compiled (``SupportOperator.solve``). With bodies the same fractions, after
the inert unknowns are fixed (there the support path runs the stencil on a vector that is 0 off
the support, ``solve_coupled``): ``bodies_3d``'s coupled QPs, 35% loaded, 0.157 vs 0.231 ms/it;
``spheres_impact_2d``'s, 62% loaded (above 2D's 0.3), forced onto the support 26.9 vs 26.4 us/it.
(These compared the CSR product with the stencil over all unknowns; above this fraction a QP
without bodies now runs the stencil on its support, ``STENCIL_SUPPORT_MAX``.)"""


CSR_SUPPORT_MAX = {"box": {2: 0.1, 3: 0.25}, "cone": {2: 0.1, 3: 0.15}}
"""Per yield set and dimension, without bodies: up to this fraction of loaded unknowns the
friction QP runs by the CSR normal product of the support's columns (``SupportOperator``, built
per solve), above it by the stencil on the support (up to ``STENCIL_SUPPORT_MAX``). Measured
(``benchmarks/bench_friction_paths.py``, captured final-pass QPs, ms per iteration with the
CSR build, CSR vs stencil on the support, 2-core EPYC): 3D cone 40 / 38 / 33 / 28% loaded
3.98 vs 3.09, 1.45 vs 0.80, 4.43 vs 3.33, 1.73 vs 1.26; 18% 3.96 vs 5.63 and 2.07 vs 2.46, 11%
5.38 vs 8.42; 3D box 24% 2.24 vs 2.14, 12% 2.80 vs 4.49 (so 3D crossed near 0.23-0.25); 2D cone
27 / 26 / 16 / 13% 0.431 vs 0.202, 0.467 vs 0.231, 0.674 vs 0.411, 0.660 vs 0.528, 2D box 26 /
19% 0.395 vs 0.177, 0.332 vs 0.153 (2D: the stencil wins down to the lowest fraction measured,
13%; CSR is kept below 0.1). With the cone's T^T as a gather (451c887) its stencil path got
faster: 3D cone 18% 1.72 vs 1.24 and 3.08 vs 2.67, 11% 3.01 vs 4.75, so the cone crosses near
0.15 in 3D. Until session 11 CSR ran up to ``SUPPORT_FRACTION_MAX`` (0.3 / 0.4); the two paths
agree to rounding only."""


STENCIL_SUPPORT_MAX = {2: 0.8, 3: 1.0}
"""Per dimension, without bodies: above ``CSR_SUPPORT_MAX`` and up to this fraction of
loaded unknowns the friction QP's vectors live on the support and its product is the region's
stencil on a vector 0 off it (``FrictionProblem.support_path``; bitwise the solve over all
unknowns). Measured (``benchmarks/bench_friction_paths.py``, ms per iteration, all unknowns vs
stencil on the support): 3D cone 40-49% loaded 3.4 vs 1.7-2.7, 3D box 59% 0.88 vs 0.70; 2D cone
57% 0.101 vs 0.087, 2D box 84% 0.077 vs 0.078, 89% 0.132 vs 0.144 (so 2D stops at 0.8)."""


def start_step(lipschitz_start: float | None) -> float:
    """The compiled FISTA's starting step inv_L0: 1 / lipschitz_start, or 0 for None (the fixed
    step; the loop also keeps it where inv_L0 is not above 1 / the bound)."""
    return 0.0 if lipschitz_start is None else 1.0 / float(lipschitz_start)


class SupportOperator:
    """A2 restricted to the unknowns of positive bound (the support S): A2_SS = G_S^T G_S, G_S
    the columns S of D2 B with its empty rows removed, applied by one pass over G_S's rows.

    An unknown of bound 0 is 0 at every feasible point, so the QP over S alone has the same
    solution, iterates and KKT residual as the QP over all unknowns; its cost per iteration
    follows the loaded sand instead of the region's box."""

    def __init__(self, matrix: sp.csc_matrix, support: np.ndarray):
        g = matrix[:, support].tocsr()
        self.rows = np.flatnonzero(np.diff(g.indptr))     # faces the support reaches
        g = g[self.rows]
        self.indptr = g.indptr.astype(np.int64)
        self.indices = g.indices.astype(np.int64)
        self.data = g.data.astype(np.float64)
        self.size = support.size

    def adjoint(self, faces: np.ndarray) -> np.ndarray:
        """G_S^T f for a face vector f over all faces (packed per axis)."""
        return csr_transpose_apply(self.indptr, self.indices, self.data,
                                   np.ascontiguousarray(faces[self.rows], dtype=np.float64),
                                   self.size)

    def __call__(self, x):
        return csr_normal_apply(self.indptr, self.indices, self.data,
                                np.ascontiguousarray(x, dtype=np.float64))

    def solve(self, b, m, n_triples, x0, *, tol, rtol=0.0, max_iter, lipschitz,
              check_every=5, ball_k=0, flux_tol=0.0, lipschitz_start=None) -> QPResult:
        """``qp.apgd`` on min 1/2 x^T A2_SS x + b^T x over the traceless box of bound m (its
        first 3 n_triples entries the diagonal triples; n_triples = 0: the box |x| <= m; with
        ball_k > 0 the cone's n_triples balls of ball_k components), step 1/lipschitz, as one
        compiled loop (``qp_kernels.apgd_csr``; same iterates; flux_tol: its flux stop;
        lipschitz_start < lipschitz: the step backtracks from 1 / lipschitz_start)."""
        x, it, matvecs, res, tol_used, flux_stop, step = apgd_csr(
            self.indptr, self.indices, self.data, np.ascontiguousarray(b, dtype=np.float64),
            np.ascontiguousarray(m, dtype=np.float64), int(n_triples),
            np.ascontiguousarray(x0, dtype=np.float64), 1.0 / float(lipschitz), tol=float(tol),
            rtol=float(rtol), max_iter=int(max_iter), check_every=int(check_every),
            ball_k=int(ball_k), flux_tol=float(flux_tol),
            inv_L0=start_step(lipschitz_start))
        return QPResult(x=x, iterations=int(it), matvecs=int(matvecs), residual=float(res),
                        converged=bool(res <= tol_used or flux_stop), flux_stop=bool(flux_stop),
                        step=float(step))


class FrictionProblem:
    """The friction QP on one solid mask (matrix-free), box yield set (module docstring)."""

    yield_set = YieldSet.BOX
    ball_k = 0                  # the cone's ball size (``friction_cone``); 0: box / triples
    _cone_interior = None       # the cone's interior-edge flags for the compiled stencil
    _n_box = 0                  # the cone's box-layout size (the layout its product composes)

    def __init__(self, mask: SolidMask):
        self.mask = mask
        grid = mask.grid
        d = grid.dim
        self.diag_basis = np.array([[1.0], [-1.0]]) if d == 2 else np.eye(3)
        k = self.diag_basis.shape[1]
        self.packing = Packing([(k, *grid.shape)] + [grid.edge_shape(a, b) for a, b in grid.edge_pairs])
        # Step bound: the largest eigenvalue of A2 on the subspace the iterates live in. On the
        # infinite grid the Fourier symbol of D2 B (D2 B)^T is |k|^2 I in 2D (s_xx = -s_yy = u
        # and s_xy form a Cauchy-Riemann pair), |k_a|^2 <= 4, so 8. In 3D it is
        # |k|^2 I + k k^H - diag|k_a|^2 over all unknowns (20), but the iterates stay traceless
        # (the projection keeps each diagonal triple's sum 0, so the step sees P A2 P, P the
        # projection onto traceless triples); there the diagonal stresses contribute
        # diag|k_a|^2 - k k^H / 3, and the symbol is M = |k|^2 I + (2/3) k k^H - diag|k_a|^2.
        # For a unit v, v^H M v <= w^T N w with w_a = |v_a| and the entrywise non-negative
        # N = diag(sum_{b != a} c_b) + (2/3) sqrt(c c^T), c_a = |k_a|^2 in [0, 4]; N's entries
        # grow with every c_a, so its Perron root is largest at c = 4: 8 I + (8/3) 1 1^T, 16.
        # Our operator is a compression of the infinite one (fewer unknowns, masked faces; a
        # cell's triple is in or out whole, so its traceless subspace is a subspace of the
        # infinite one's), whose norm is no larger. Power iteration on 8^3, 16^3, 24^3 grids:
        # 15.52, 15.86, 15.94 (over all unknowns 19.4, 19.8, 19.9).
        self.lipschitz = 8.0 if d == 2 else 16.0
        # the infinite grid's own largest eigenvalue, where ``solve``'s backtracking step starts
        # at friction_step_start = 1 (the box's bound is that one: tight)
        self.lipschitz_interior = self.lipschitz
        # Numba kernel for apply_A (only the open/closed distinction of the faces matters)
        self._kernel = friction_apply_2d if d == 2 else friction_apply_3d
        self._kernel_args = tuple(face_classes(mask))
        # the same for the compiled solver (``qp_kernels.apgd_stencil``): shape (nx, ny, nz),
        # nz = 0 in 2D, and the face classes flattened
        classes = [c.ravel() for c in self._kernel_args]
        if d == 2:
            classes.append(np.zeros(0, dtype=np.int8))
        self._flat_args = ((tuple(int(n) for n in grid.shape) + (0,))[:3], *classes)
        self._matrix = None

    @property
    def matrix(self) -> sp.csc_matrix:
        """D2 B as a sparse matrix (built on first use, then kept with the region)."""
        if self._matrix is None:
            self._matrix = stress_div_matrix(self.mask, self.diag_basis, self.packing)
        return self._matrix

    @property
    def layouts(self) -> list[tuple[int, ...]]:
        """Per packed part, the axes on which it is node-aligned (``Region.crop``): () for the
        cells' diagonal stresses, (a, b) for the edges of the off-diagonal s_ab."""
        return [()] + list(self.mask.grid.edge_pairs)

    def stresses(self, vec):
        """(s_diag (d, *cells), s_off edge arrays) from the packed unknowns."""
        parts = self.packing.unpack(vec)
        s_diag = np.tensordot(self.diag_basis, parts[0], axes=(1, 0))
        return s_diag, parts[1:]

    def div(self, vec) -> list[np.ndarray]:
        """D2 B vec on the faces (0 on closed ones): ``operators.stress_div`` of
        ``stresses(vec)``, by the compiled pass of the product (``operator_kernels.
        stress_div_faces``; the same values, up to the sign of zeros)."""
        return self.box_div(vec)

    def box_div(self, box_vec) -> list[np.ndarray]:
        """D2 B of a vector in this (the box) layout, compiled (``div``)."""
        return stress_div_faces(self.packing.unpack(np.ascontiguousarray(box_vec,
                                                                          dtype=np.float64)),
                                self._kernel_args)

    def div_adjoint(self, faces) -> np.ndarray:
        """(D2 B)^T of a face field, packed: ``operators.stress_div_adjoint`` of the faces
        (masked to the open ones) with B^T on the diagonal part, by the compiled pass of the
        product (``operator_kernels.stress_div_adjoint_into``; the same values, up to the sign
        of zeros)."""
        out = np.empty(self.packing.size)
        masked = [np.where(o, np.asarray(f, dtype=np.float64), 0.0)
                  for o, f in zip(self.mask.open_face, faces)]
        stress_div_adjoint_into(masked, self.packing.unpack(out))
        return out

    def face_rows(self, axis: int, idx: np.ndarray):
        """Rows of D2 B for the faces ``idx`` (flat indices into the faces normal to ``axis``):
        (cols, coefs) of shape (len(idx), 2 d) with (D2 B v)_f = sum_k coefs[f, k] v[cols[f, k]]
        for packed v: the diagonal entry s_aa of the cells on the face's high (+) and low (-)
        side, then for each off-diagonal s_ab touching the face its edges on the high (+) and
        low (-) side along b (see ``operators.stress_div``); coefficients 0 for cells outside
        the grid and on closed faces."""
        mask, grid = self.mask, self.mask.grid
        d = grid.dim
        idx = np.asarray(idx, dtype=np.int64)
        I = np.unravel_index(idx, grid.face_shape(axis))
        n = grid.shape[axis]
        ncell = int(np.prod(grid.shape))
        cols = np.zeros((idx.size, 2 * d), dtype=np.int64)
        coefs = np.zeros((idx.size, 2 * d))
        comp = int(np.flatnonzero(self.diag_basis[axis])[0])     # s_aa = c u_comp
        c = self.diag_basis[axis, comp]
        m = I[axis]
        for k, (shift, sign) in enumerate(((0, 1.0), (-1, -1.0))):
            cell = tuple(np.clip(x + shift, 0, n - 1) if j == axis else x for j, x in enumerate(I))
            inside = (m + shift >= 0) & (m + shift < n)
            cols[:, k] = comp * ncell + np.ravel_multi_index(cell, grid.shape)
            coefs[:, k] = np.where(inside, sign * c, 0.0)
        k = 2
        for e, (i, j) in enumerate(grid.edge_pairs):
            if axis not in (i, j):
                continue
            other = j if axis == i else i
            shape = grid.edge_shape(i, j)
            up = tuple(x + 1 if t == other else x for t, x in enumerate(I))
            cols[:, k] = self.packing.offsets[1 + e] + np.ravel_multi_index(up, shape)
            cols[:, k + 1] = self.packing.offsets[1 + e] + np.ravel_multi_index(I, shape)
            coefs[:, k], coefs[:, k + 1] = 1.0, -1.0
            k += 2
        coefs *= mask.open_face[axis].ravel()[idx][:, None]
        return cols, coefs

    @cached_property
    def _wall_edges(self) -> list[np.ndarray]:
        """Per edge pair, the edges that touch a wall face (bounded by the walls' stress)."""
        grid = self.mask.grid
        out = []
        for i, j in grid.edge_pairs:
            cnt = 0.0
            for face_axis, other in ((i, j), (j, i)):
                wf = pad_axis(self.mask.wall_face[face_axis].astype(float), other)
                n = grid.shape[other] + 1
                cnt = cnt + take(wf, other, 0, n) + take(wf, other, 1, n + 1)
            out.append(cnt > 0)
        return out

    def _n_sets(self, m_first) -> int:
        """The projection's set count for the first block of bounds ``m_first`` (cells): the
        3D box's triples or the cone's balls; 0 for the 2D box (a plain box)."""
        if self.ball_k > 0 or self.mask.grid.dim == 3:
            return int(np.count_nonzero(m_first > 0))
        return 0

    def _n_cells_sets(self) -> int:
        if self.ball_k > 0:
            return self.packing.sizes[0] // self.ball_k
        return self.packing.sizes[0] // 3 if self.mask.grid.dim == 3 else 0

    @cached_property
    def diagonal(self) -> np.ndarray:
        """diag(A2) = the squared column norms of D2 B (packed like the unknowns)."""
        return np.asarray(self.matrix.multiply(self.matrix).sum(axis=0)).ravel()

    def apply_A(self, vec):
        """A2 vec = B^T D2^T D2 B vec (fused Numba kernel; same result as ``apply_A_reference``)."""
        return self._kernel(np.ascontiguousarray(vec, dtype=np.float64), *self._kernel_args)

    def apply_A_reference(self, vec):
        """A2 vec composed from the NumPy operators (the definition; used by the tests)."""
        return self.div_adjoint_reference(self.div_reference(vec))

    def div_reference(self, vec) -> list[np.ndarray]:
        """``div`` by the NumPy operator (``operators.stress_div``; the tests' reference)."""
        return stress_div(self.mask, *self.stresses(vec))

    def div_adjoint_reference(self, faces) -> np.ndarray:
        """``div_adjoint`` by the NumPy operator (``operators.stress_div_adjoint``; the tests'
        reference)."""
        diag, off = stress_div_adjoint(self.mask, faces)
        u = np.tensordot(self.diag_basis.T, diag, axes=(1, 0))
        return self.packing.pack([u, *off])

    def bounds(self, alpha, p_cell, p_wall, phi=None, wall_mu=None):
        """Per-unknown bound m >= 0 (|s| <= m), packed like the unknowns: alpha p on cells and
        interior edges, wall_mu (default alpha) times the walls' normal stress on the edges
        that touch walls (the box is bounded by the cell pressures; phi is not used)."""
        k = self.diag_basis.shape[1]
        m_cell = alpha * np.where(self.mask.solid, 0.0, p_cell)
        mu_wall = alpha if wall_mu is None else wall_mu
        m_edges = [np.where(on_wall, mu_wall, alpha) * pe for on_wall, pe in
                   zip(self._wall_edges, edge_pressure(self.mask, p_cell, p_wall))]
        return self.packing.pack([np.broadcast_to(m_cell, (k, *m_cell.shape)), *m_edges])

    def yield_ratio(self, vec, m) -> float:
        """max |s| / bound over the unknowns of positive bound m (1 on the yield surface)."""
        on = m > 0
        return float((np.abs(vec[on]) / m[on]).max(initial=0.0))

    def projector(self, m, n_cells=None):
        """Projection onto the feasible set of bound m (a box in 2D; ``TracelessBoxProjector``
        in 3D, whose first 3 n_cells entries are the diagonal triples, default all cells)."""
        if self.mask.grid.dim == 2:
            return BoxProjector(-m, m, m.size)
        # m holds the diagonal bound once per diagonal unknown (three equal blocks); the
        # projector reads the triple's bound from the first block
        return TracelessBoxProjector(m, self.packing.sizes[0] // 3 if n_cells is None else n_cells)

    def solve(self, q_p, alpha, p_cell, p_wall, x0, *, tol, rtol=0.0, max_iter, coupled=None,
              support=True, compiled=True, phi=None, wall_mu=None, bounds_out=None,
              flux_tol=0.0, step_start=1.0, step_share=1.0):
        """Returns (QPResult, face flux q = q_p + D2 s) (without the coupling's share in q).

        coupled: optional rigid-body coupling term (``coupling.CoupledTerm``, kind "s"): its
        (D2 B)^T E D2 B is added to A2 by a fused kernel; the unknowns it marks inert (inside
        bodies, acting on no sand) are fixed to 0, and the step is 1 / (lipschitz +
        coupled.norm_on(m > 0)), an upper bound of A2's largest eigenvalue on the vectors that
        are 0 where the bound m is 0, where all the iterates lie (proved in ``CoupledTerm`` and
        ``CoupledTerm.norm_on``). rtol: relative
        tolerance of an inexact solve (see ``qp``). support: solve over the unknowns of
        positive bound only (``_solve_on_support``; same solution, cheaper where the region
        holds air) when at most ``STENCIL_SUPPORT_MAX`` of them are, by CSR up to
        ``CSR_SUPPORT_MAX`` (with ``coupled``: up to ``SUPPORT_FRACTION_MAX``, after the inert
        ones are fixed to 0; then only if ``compiled``). compiled: with ``coupled``,
        run ``qp.apgd``'s loop compiled (on the support or ``solve_coupled``; the same
        iterates), else the Python ``qp.apgd`` over all unknowns. support = True chooses by
        ``support_path``; "csr", "stencil" (the two support paths) or False (all unknowns)
        force one. flux_tol > 0 (``compiled`` only): stop also once the face flux moves by at
        most flux_tol (2-norm) from one residual check to the next (``qp_kernels.apgd_friction``).
        step_start: FISTA's step starts at 1 / min(L, step_start lipschitz_interior) (L the
        step bound, with the coupling term's norm added to both) and backtracks (``qp.apgd``'s
        lipschitz_start; ``SolverSettings.friction_step_start``); step_share caps that start
        at step_share times the sand's bound (``SolverSettings.friction_step_share``, which the
        step passes: 0.5 by default; this function's 1 is no cap, the fixed step in 2D).
        phi, wall_mu: see ``bounds``;
        bounds_out: a list that receives the bounds used."""
        m = self.bounds(alpha, p_cell, p_wall, phi=phi, wall_mu=wall_mu)
        if bounds_out is not None:
            bounds_out.append(m)
        lipschitz = self.lipschitz
        if coupled is not None:
            m[coupled.inert] = 0.0
            lipschitz += coupled.norm_on(m > 0)
        start = (min(step_start * self.lipschitz_interior, step_share * self.lipschitz)
                 + (lipschitz - self.lipschitz))
        lipschitz_start = start if start < lipschitz else None
        path = self.support_path(np.count_nonzero(m) / max(m.size, 1), coupled is not None,
                                 compiled) if support is True else (support or "all")
        if path != "all":
            res = self._solve_on_support(q_p, m, x0, tol=tol, rtol=rtol, max_iter=max_iter,
                                         coupled=coupled, lipschitz=lipschitz,
                                         csr=path == "csr", flux_tol=flux_tol,
                                         lipschitz_start=lipschitz_start)
        elif compiled:
            # the compiled loop (the same iterates as ``qp.apgd``'s; for the cone its product
            # composes three kernels, whose temporaries the loop allocates once)
            res = self.solve_coupled(self.div_adjoint(q_p), m, x0, tol=tol, rtol=rtol,
                                     max_iter=max_iter, coupled=coupled, lipschitz=lipschitz,
                                     flux_tol=flux_tol, lipschitz_start=lipschitz_start)
        else:
            if coupled is None:
                apply = self.apply_A
            else:
                def apply(v):
                    return coupled.apply_into(v, self.apply_A(v))
            res = apgd(apply, self.div_adjoint(q_p), self.projector(m), x0, tol=tol, rtol=rtol,
                       max_iter=max_iter, lipschitz=lipschitz,
                       lipschitz_start=lipschitz_start)
        ds = self.div(res.x)
        return res, [a + b_ for a, b_ in zip(q_p, ds)]

    def solve_coupled(self, b, m, x0, *, tol, rtol=0.0, max_iter, coupled, check_every=5,
                      support=None, n_triples=None, lipschitz=None, flux_tol=0.0,
                      lipschitz_start=None) -> QPResult:
        """``qp.apgd`` on min 1/2 x^T (A2 + D^T E D) x + b^T x over all packed unknowns, feasible
        set of bound m (``projector(m)``: in 3D every cell's diagonal triple traceless), step
        1 / lipschitz (default self.lipschitz + coupled.norm; ``solve`` passes the tighter
        self.lipschitz + coupled.norm_on(m > 0)), A2 by the stencil kernel and D^T E D by
        ``coupled``'s (a ``coupling.CoupledTerm``), as one compiled loop
        (``qp_kernels.apgd_stencil``: the same products and iterates as the Python loop with
        ``coupled.apply_into(v, apply_A(v))``).
        support: the QP over these sorted unknowns only (b, m, x0 given on them, n_triples
        their diagonal triples; the others fixed at 0, see ``_solve_on_support``): the
        stencil on a vector that is 0 off them, and the term ``coupled.restricted(support)``.

        The stencil rather than the CSR normal product of ``matrix``: on the 9 coupled QPs of 3
        steps of ``bodies_3d`` (51,776 unknowns, 35% loaded, 1,560 iterations) 0.22 ms per
        iteration against 0.44 (the Python loop: 0.24); on those of ``spheres_impact_2d``
        (1,220 iterations) 24 us against 71 (Python: 29). Most of a 3D iteration is the vector
        work shared with ``qp.apgd`` (projection, momentum, residual: 65 + 65 + 100 / 5 us
        against 70 us for the product with the coupling term), so compiling the loop saves
        little more than its Python overhead; on the support (35% of the unknowns) that work
        shrinks: 0.157 against 0.231 ms per iteration on 9 such QPs (1,855 iterations either
        way). There too the stencil, over all unknowns, beats the CSR normal product of the
        support's columns (``SupportOperator``: 44 + 15 us for the stencil with the scatter and
        gather, 120 us for the CSR product, 55,135 nonzeros): with it the support path took
        0.240 ms per iteration, no gain."""
        var, n_full = (None, 0) if support is None else (support, self.packing.size)
        if support is None:
            n_triples = self._n_cells_sets()
        if coupled is None:
            terms = NO_COUPLING
        elif support is None:
            terms = coupled.kernel_arrays()
        else:
            terms = coupled.restricted(support)
        if lipschitz is None:
            lipschitz = self.lipschitz + (0.0 if coupled is None else coupled.norm)
        x, it, matvecs, res, tol_used, flux_stop, step = apgd_stencil(
            *self._flat_args, coupled is not None, terms,
            np.ascontiguousarray(b, dtype=np.float64), np.ascontiguousarray(m, dtype=np.float64),
            int(n_triples), np.ascontiguousarray(x0, dtype=np.float64),
            1.0 / lipschitz, tol=float(tol), rtol=float(rtol), max_iter=int(max_iter),
            check_every=int(check_every), var=var, n_full=n_full, ball_k=self.ball_k,
            interior=self._cone_interior, n_box=self._n_box, flux_tol=float(flux_tol),
            inv_L0=start_step(lipschitz_start))
        return QPResult(x=x, iterations=int(it), matvecs=int(matvecs), residual=float(res),
                        converged=bool(res <= tol_used or flux_stop), flux_stop=bool(flux_stop),
                        step=float(step))

    def support_path(self, loaded: float, coupled: bool, compiled: bool = True) -> str:
        """Which product a QP with this fraction of loaded unknowns (positive bound) runs on:
        "csr" (``SupportOperator``, the CSR normal product of the support's columns), "stencil"
        (the region's stencil on a vector that is 0 off the support, the solver's vectors on the
        support only) or "all" (every unknown). Without bodies: "csr" up to
        ``CSR_SUPPORT_MAX``, "stencil" up to ``STENCIL_SUPPORT_MAX``, else "all"; with
        ``coupled`` "stencil" up to ``SUPPORT_FRACTION_MAX`` (only ``compiled``), else "all"."""
        dim = self.mask.grid.dim
        if coupled:
            return "stencil" if compiled and loaded <= SUPPORT_FRACTION_MAX[dim] else "all"
        if loaded <= CSR_SUPPORT_MAX["cone" if self.ball_k else "box"][dim]:
            return "csr"
        return "stencil" if loaded <= STENCIL_SUPPORT_MAX[dim] else "all"

    def _solve_on_support(self, q_p, m, x0, *, tol, rtol=0.0, max_iter, coupled=None,
                          lipschitz=None, csr=True, flux_tol=0.0,
                          lipschitz_start=None) -> QPResult:
        """The QP over the unknowns of positive bound only (without ``coupled`` and with
        ``csr``: by ``SupportOperator``, b_S = G_S^T q_p); the others are 0. The diagonal
        triples keep their three-block layout (a cell's three entries share one bound, so they
        are in or out together; so are the inert unknowns of ``coupled``, and a ball's
        components).

        Otherwise (``solve_coupled`` on S) the matrix is A2_SS (+ (D^T E D)_SS with bodies: the
        stencil on a vector 0 off S, ``CoupledTerm.restricted``) and the step 1 / ``lipschitz``,
        as over all unknowns, whose iterates are these on S and exactly 0 off
        it: the projection clamps an unknown of bound 0 to 0 (x_0, every x_k, hence y_k), so
        (A y)_S = A_SS y_S, and the residual, restart test and momentum get nothing from the
        zeros. Without bodies the iterates are the same bit for bit (a sum skips only terms
        that are exactly 0, in the same order: tested); with bodies they agree to rounding (the
        coupling term's restricted sums); by the CSR product to rounding too."""
        support = np.flatnonzero(m > 0)
        x = np.zeros(m.size)
        if support.size == 0:
            return QPResult(x=x, iterations=0, matvecs=0, residual=0.0, converged=True)
        n_triples = self._n_sets(m[:self._n_cells_sets()])
        m_s = np.ascontiguousarray(m[support])
        x0_s = np.ascontiguousarray(np.asarray(x0, dtype=np.float64)[support])
        if coupled is None and csr:
            op = SupportOperator(self.matrix, support)
            b_s = op.adjoint(np.concatenate([np.asarray(f, dtype=np.float64).ravel()
                                             for f in q_p]))
            res = op.solve(b_s, m_s, n_triples, x0_s, tol=tol, rtol=rtol, max_iter=max_iter,
                           lipschitz=self.lipschitz, ball_k=self.ball_k, flux_tol=flux_tol,
                           lipschitz_start=lipschitz_start)
        else:
            b_s = np.ascontiguousarray(self.div_adjoint(q_p)[support])
            res = self.solve_coupled(b_s, m_s, x0_s, tol=tol,
                                     rtol=rtol, max_iter=max_iter, coupled=coupled,
                                     support=support, n_triples=n_triples, lipschitz=lipschitz,
                                     flux_tol=flux_tol, lipschitz_start=lipschitz_start)
        x[support] = res.x
        return QPResult(x=x, iterations=res.iterations, matvecs=res.matvecs,
                        residual=res.residual, converged=res.converged, flux_stop=res.flux_stop,
                        step=res.step)
