"""Density correction (method text eq. 5.14).

Where advection left phi > 1, find a displacement field dx = -grad(y) / rho (y >= 0) that
removes the over-fill:  phi_new = phi - div(phi dx) <= 1. In cell units (flux q = phi dx / h)
this is the pressure QP with dt = 1 and no velocity,

    minimise 1/2 y^T D1^T D1 y + (1 - phi)^T y   subject to  y >= 0,

with walls treated as closed (zero flux, homogeneous Neumann). It is unilateral: only over-full
cells get y > 0, and they push material into neighbours only as far as those have room. The face
displacement is dx_f = h q_f / phi_donor (donor: the cell the material leaves), interpolated to
the particles, which move without changing velocity. Displacements are clamped per particle.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .grid import SolidMask, axis_first, pad_axis, take
from .pressure import PressureProblem
from .transfer import gather_face_vector


def occupied(phi, phi_solid):
    """Occupied volume fraction of cells that bodies cover in part, as the pressure QP counts it:
    phi + phi_s, but where that exceeds 1 with phi <= 1 (the splatted sand smeared into a body)
    the overlap is tolerated, not corrected: min(phi + phi_s, max(phi, 1))."""
    return np.minimum(phi + phi_solid, np.maximum(phi, 1.0))


class DensityCorrection:
    def __init__(self, mask: SolidMask):
        self.mask = mask
        self.problem = PressureProblem(mask, walls=False)

    def face_displacement(self, phi, y0, *, tol, rtol=0.0, max_iter, phi_solid=None):
        """Solve for y (to the KKT residual tol, or rtol times the residual at y0: see ``qp``);
        return (QPResult, face displacements [cells]).

        With bodies (their cell fraction ``phi_solid``) the constraint counts their volume,
        ``occupied`` - div q <= 1, as the pressure QP does: the correction finds no room in the
        share of a cell that a body fills. (The flux may still pass through a body's cells, so
        sand can still be displaced into it: where the flux leaves a cell holding no sand the
        particles cannot follow; see docs/method.md, Density correction.)"""
        room = phi if phi_solid is None else occupied(phi, phi_solid)
        res, q = self.problem.solve(room, [np.zeros(self.mask.grid.face_shape(a))
                                           for a in range(self.mask.grid.dim)],
                                    y0, tol=tol, rtol=rtol, max_iter=max_iter)
        disp = []
        phi = np.asarray(phi, dtype=np.float64)
        for a in range(self.mask.grid.dim):
            d = np.empty(self.mask.grid.face_shape(a))
            q_a = np.asarray(q[a], dtype=np.float64)
            donor_displacement(axis_first(phi, a), axis_first(q_a, a), axis_first(d, a))
            disp.append(d)
        return res, disp

    def moving(self, pos, face_disp) -> np.ndarray:
        """Indices of the particles whose interpolated displacement may be non-zero: those in
        the cells next to a face that moves, and their neighbours (the face interpolation
        reaches one cell across), a superset. The passes after the first touch only these."""
        grid = self.mask.grid
        touched = np.zeros(grid.shape, dtype=bool)
        for a, d in enumerate(face_disp):
            moves = d != 0.0
            touched |= take(moves, a, None, -1) | take(moves, a, 1, None)
        near = touched.copy()
        for a in range(grid.dim):          # dilate by one cell along each axis in turn: 3^d
            pad = pad_axis(near, a)
            near = near | take(pad, a, None, -2) | take(pad, a, 2, None)
        return particles_in(near.reshape(near.shape + (1,) * (3 - near.ndim)), pos,
                            float(grid.cell_size))

    def particle_displacement(self, pos, face_disp, max_cells):
        """Interpolated displacement [m], its length clamped to max_cells cells."""
        grid = self.mask.grid
        dx = gather_face_vector(grid, pos, face_disp)
        clamp_to_metres(dx, float(max_cells), float(grid.cell_size))
        return dx


@nb.njit(cache=True)
def donor_displacement(phi, q, out):
    """Per face along one axis (views with it first, ``grid.axis_first``): the displacement
    q / phi_donor [cells], phi_donor the volume fraction of the cell the flux leaves (below
    when q > 0, above otherwise; 0 outside the grid), 0 where phi_donor <= 1e-6 (q divided by
    max(phi_donor, 1e-6) as the NumPy formula did, so bit for bit its value)."""
    n, nb_, nc = phi.shape
    for f in range(n + 1):
        for b in range(nb_):
            for k in range(nc):
                left = phi[f - 1, b, k] if f > 0 else 0.0
                right = phi[f, b, k] if f < n else 0.0
                qv = q[f, b, k]
                donor = left if qv > 0 else right
                out[f, b, k] = qv / max(donor, 1e-6) if donor > 1e-6 else 0.0


@nb.njit(cache=True)
def particles_in(cells, pos, h):
    """Indices (ascending) of the particles whose cell, clip(trunc(pos / h), 0, shape - 1) per
    axis, is flagged in ``cells`` (bool, 3 axes; a 2D grid's with a trailing axis of 1)."""
    n, dim = pos.shape
    shape = cells.shape
    out = np.empty(n, dtype=np.int64)
    count = 0
    for i in range(n):
        c0 = min(max(int(pos[i, 0] / h), 0), shape[0] - 1)
        c1 = min(max(int(pos[i, 1] / h), 0), shape[1] - 1)
        c2 = min(max(int(pos[i, 2] / h), 0), shape[2] - 1) if dim == 3 else 0
        if cells[c0, c1, c2]:
            out[count] = i
            count += 1
    return out[:count]


@nb.njit(cache=True)
def clamp_to_metres(dx, max_cells, h):
    """In place, per row (a particle's displacement in cells): dx = dx min(1, max_cells / |dx|) h,
    with |dx| the Euclidean length (max(|dx|, 1e-300) in the division). The same operations in
    the same order as the NumPy ``dx * minimum(1, max_cells / maximum(norm(dx, axis=1),
    1e-300)) * h``, so bit for bit its result."""
    n, dim = dx.shape
    for i in range(n):
        sq = dx[i, 0] * dx[i, 0]
        for a in range(1, dim):
            sq += dx[i, a] * dx[i, a]
        scale = min(1.0, max_cells / max(np.sqrt(sq), 1e-300))
        for a in range(dim):
            dx[i, a] = dx[i, a] * scale * h
