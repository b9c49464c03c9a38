"""Numba kernels for the matrix-free QP operators A1 = D1^T D1 and A2 = B^T D2^T D2 B.

They compute exactly the products of ``PressureProblem.apply_A_reference`` and
``FrictionProblem.apply_A_reference`` (the NumPy compositions of ``operators``), in one or two
passes per axis over the grid, with the same floating-point operations in the same order, so the
results agree bit for bit (up to the sign of zeros) for finite input. Each kernel takes the
packed vector (1-D, C-contiguous float64) and returns a new packed vector; the layouts are those
of the problems' ``Packing``.

Face classification (``face_classes``), one int8 array of face shape per axis:
    0 closed (both sides solid), 1 interior (both sides fluid),
    2 wall face with the solid on its +side (``SolidMask.wall_plus``),
    3 wall face with the solid on its -side (``SolidMask.wall_minus``).
The ghost layer outside the domain counts as solid. Face i along an axis lies between cells i-1
and i.
"""
from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

from .grid import SolidMask

CLOSED, INTERIOR, WALL_PLUS, WALL_MINUS = 0, 1, 2, 3

# Compile the kernels with parallel=True (prange over the outermost loop; each output entry is
# still computed by one thread, so results are identical). On a 2-core machine this halves the
# time of one apply_A when the cores are otherwise idle, but when other processes keep the cores
# busy a parallel region can stall for milliseconds (measured: 16 ms instead of 58 us per call),
# so it is off. Flip it here, not at run time: Numba's cache key does not include the flags, but
# editing this file invalidates the cache.
_PARALLEL = False


def face_classes(mask: SolidMask, walls: bool = True) -> list[np.ndarray]:
    """int8 face classification per axis (see module docstring).

    With walls=False the wall faces are classified closed (the Neumann variant of D1)."""
    out = []
    for a in range(mask.grid.dim):
        c = np.zeros(mask.grid.face_shape(a), dtype=np.int8)
        c[mask.fluid_face[a]] = INTERIOR
        if walls:
            c[mask.wall_plus[a]] = WALL_PLUS
            c[mask.wall_minus[a]] = WALL_MINUS
        out.append(np.ascontiguousarray(c))
    return out


# --------------------------------------------------------------------------------------------
# Pressure: D1^T D1 on [cell pressures, wall-face pressures per axis].
#
# For a cell and an axis, gl / gr are the gradients (D1 p) on its low / high face; the cell output
# is  sum over axes (in axis order) of  gl [low face interior or wall_minus]
#                                     - gr [high face interior or wall_plus],
# and a wall face's output is g_f on wall_plus, -g_f on wall_minus, 0 elsewhere. One pass per
# axis, each cell writing the wall output of its low face (the last cell also that of its high
# face), so every output entry is written exactly once. The arrays are viewed as (A, n, B) with
# the axis in the middle, so that the inner loop runs over contiguous memory (B) and vectorises;
# the last axis (B = 1) has its own loop with the boundary cells peeled off.
# --------------------------------------------------------------------------------------------

@nb.njit(cache=True, inline="always")
def _cell_term(pc, pm, pp, wlo, whi, cl, cr):
    """(gl - gr, wall output of the low face) for one cell and axis.

    pc, pm, pp: pressure of the cell and of its low / high neighbour (any value where that
    neighbour is not fluid); wlo, whi: wall pressures on the low / high face; cl, cr: their
    classes."""
    b = pc - wlo
    gl = (pc - pm) if cl == 1 else (b if cl == 3 else 0.0)
    rl = -b if cl == 3 else ((wlo - pm) if cl == 2 else 0.0)
    gr = (pp - pc) if cr == 1 else ((whi - pc) if cr == 2 else 0.0)
    return gl - gr, rl


@nb.njit(cache=True, inline="always")
def _cell_term_neumann(pc, pm, pp, cl, cr):
    """gl - gr without wall faces (classes are 0 or 1 only)."""
    gl = (pc - pm) if cl == 1 else 0.0
    gr = (pp - pc) if cr == 1 else 0.0
    return gl - gr


@nb.njit(cache=True, parallel=_PARALLEL)
def _pressure_pass(p, w, c, q, r, first, walls):
    """One axis that is not the last: cells p, q (A, n, B), faces w, c, r (A, n+1, B).

    q = (0 if first else q) + (gl - gr); r (wall outputs) written when walls, and w read only
    then (otherwise w and r may be dummies)."""
    na, n, nb_ = p.shape
    for am in prange(na * n):
        a = am // n
        m = am - a * n
        mm = max(m - 1, 0)                # neighbours outside the grid are never used
        mp = min(m + 1, n - 1)
        P = p[a, m]
        PM = p[a, mm]
        PP = p[a, mp]
        CL = c[a, m]
        CR = c[a, m + 1]
        Q = q[a, m]
        if walls:
            WL = w[a, m]
            WH = w[a, m + 1]
            R = r[a, m]
            for b in range(nb_):
                t, rl = _cell_term(P[b], PM[b], PP[b], WL[b], WH[b], CL[b], CR[b])
                R[b] = rl
                Q[b] = (0.0 if first else Q[b]) + t
            if m == n - 1:                # the last face: closed or wall_plus
                R = r[a, n]
                for b in range(nb_):
                    R[b] = (WH[b] - P[b]) if CR[b] == 2 else 0.0
        else:
            for b in range(nb_):
                t = _cell_term_neumann(P[b], PM[b], PP[b], CL[b], CR[b])
                Q[b] = (0.0 if first else Q[b]) + t


@nb.njit(cache=True, parallel=_PARALLEL)
def _pressure_pass_last(p, w, c, q, r, walls):
    """The last axis: cells p, q (A, n), faces w, c, r (A, n+1); accumulates into q."""
    na, n = p.shape
    for a in prange(na):
        P = p[a]
        C = c[a]
        Q = q[a]
        if walls:
            W = w[a]
            R = r[a]
            t, rl = _cell_term(P[0], P[0], P[min(1, n - 1)], W[0], W[1], C[0], C[1])
            R[0] = rl
            Q[0] += t
            for m in range(1, n - 1):
                t, rl = _cell_term(P[m], P[m - 1], P[m + 1], W[m], W[m + 1], C[m], C[m + 1])
                R[m] = rl
                Q[m] += t
            if n > 1:
                t, rl = _cell_term(P[n - 1], P[n - 2], P[n - 1], W[n - 1], W[n], C[n - 1], C[n])
                R[n - 1] = rl
                Q[n - 1] += t
            R[n] = (W[n] - P[n - 1]) if C[n] == 2 else 0.0
        else:
            Q[0] += _cell_term_neumann(P[0], P[0], P[min(1, n - 1)], C[0], C[1])
            for m in range(1, n - 1):
                Q[m] += _cell_term_neumann(P[m], P[m - 1], P[m + 1], C[m], C[m + 1])
            if n > 1:
                Q[n - 1] += _cell_term_neumann(P[n - 1], P[n - 2], P[n - 1], C[n - 1], C[n])


@nb.njit(cache=True)
def pressure_apply_2d(vec, c0, c1, walls):
    """D1^T D1 vec in 2D; c0, c1 from ``face_classes(mask, walls)``."""
    out = np.empty_like(vec)
    pressure_apply_2d_into(vec, out, c0, c1, walls)
    return out


@nb.njit(cache=True)
def pressure_apply_2d_into(vec, out, c0, c1, walls):
    """``pressure_apply_2d`` into ``out`` (vec's size, not vec)."""
    nx, ny = c1.shape[0], c0.shape[1]
    n = nx * ny
    m0 = (nx + 1) * ny
    m1 = nx * (ny + 1)
    if vec.size != (n + m0 + m1 if walls else n) or out.size != vec.size:
        raise ValueError("vector size does not match the grid")
    p = vec[:n]
    q = out[:n]
    if walls:
        src, dst, o = vec, out, n
    else:                                 # never read or written
        src = dst = np.empty(m0 + m1)
        o = 0
    _pressure_pass(p.reshape((1, nx, ny)), src[o:o + m0].reshape((1, nx + 1, ny)),
                   c0.reshape((1, nx + 1, ny)), q.reshape((1, nx, ny)),
                   dst[o:o + m0].reshape((1, nx + 1, ny)), True, walls)
    _pressure_pass_last(p.reshape((nx, ny)), src[o + m0:o + m0 + m1].reshape((nx, ny + 1)), c1,
                        q.reshape((nx, ny)), dst[o + m0:o + m0 + m1].reshape((nx, ny + 1)), walls)


@nb.njit(cache=True)
def pressure_apply_3d(vec, c0, c1, c2, walls):
    """D1^T D1 vec in 3D; c0, c1, c2 from ``face_classes(mask, walls)``."""
    out = np.empty_like(vec)
    pressure_apply_3d_into(vec, out, c0, c1, c2, walls)
    return out


@nb.njit(cache=True)
def pressure_apply_3d_into(vec, out, c0, c1, c2, walls):
    """``pressure_apply_3d`` into ``out`` (vec's size, not vec)."""
    nx, ny, nz = c1.shape[0], c0.shape[1], c0.shape[2]
    n = nx * ny * nz
    m0 = (nx + 1) * ny * nz
    m1 = nx * (ny + 1) * nz
    m2 = nx * ny * (nz + 1)
    if vec.size != (n + m0 + m1 + m2 if walls else n) or out.size != vec.size:
        raise ValueError("vector size does not match the grid")
    p = vec[:n]
    q = out[:n]
    if walls:
        src, dst, o = vec, out, n
    else:                                 # never read or written
        src = dst = np.empty(m0 + m1 + m2)
        o = 0
    w0, r0 = src[o:o + m0], dst[o:o + m0]
    w1, r1 = src[o + m0:o + m0 + m1], dst[o + m0:o + m0 + m1]
    w2, r2 = src[o + m0 + m1:o + m0 + m1 + m2], dst[o + m0 + m1:o + m0 + m1 + m2]
    _pressure_pass(p.reshape((1, nx, ny * nz)), w0.reshape((1, nx + 1, ny * nz)),
                   c0.reshape((1, nx + 1, ny * nz)), q.reshape((1, nx, ny * nz)),
                   r0.reshape((1, nx + 1, ny * nz)), True, walls)
    _pressure_pass(p.reshape((nx, ny, nz)), w1.reshape((nx, ny + 1, nz)), c1,
                   q.reshape((nx, ny, nz)), r1.reshape((nx, ny + 1, nz)), False, walls)
    _pressure_pass_last(p.reshape((nx * ny, nz)), w2.reshape((nx * ny, nz + 1)),
                        c2.reshape((nx * ny, nz + 1)), q.reshape((nx * ny, nz)),
                        r2.reshape((nx * ny, nz + 1)), walls)


# --------------------------------------------------------------------------------------------
# Friction: B^T D2^T D2 B on [diagonal unknowns (k, *cells), edge arrays per pair].
#
# Pass 1 computes the masked face values fm = [open face] D2 B u (the diagonal entries of
# solid cells are used as given, as in ``operators.stress_div``); pass 2 applies D2^T and B^T:
#   diag_a(cell) = fm_a(low face) - fm_a(high face),
#   off_ab(edge) = -(fm_a(e) - fm_a(e - e_b)) - (fm_b(e) - fm_b(e - e_a)), out of range = 0;
# 2D: B u = (u, -u) and B^T (d0, d1) = d0 - d1; 3D: B = identity.
# --------------------------------------------------------------------------------------------

@nb.njit(cache=True, parallel=_PARALLEL)
def _friction_faces_2d(u, t, c0, c1, f0, f1):
    nx, ny = u.shape
    for i in prange(nx + 1):
        for j in range(ny):
            v = 0.0
            if c0[i, j] != 0:
                a = u[i, j] if i < nx else 0.0
                b = u[i - 1, j] if i > 0 else 0.0
                v = (a - b) + (t[i, j + 1] - t[i, j])
            f0[i, j] = v
        if i < nx:
            for j in range(ny + 1):
                v = 0.0
                if c1[i, j] != 0:
                    a = -u[i, j] if j < ny else 0.0
                    b = -u[i, j - 1] if j > 0 else 0.0
                    v = (a - b) + (t[i + 1, j] - t[i, j])
                f1[i, j] = v


def stress_div_faces(parts, classes) -> list[np.ndarray]:
    """D2 B v on the faces, 0 on closed ones (``operators.stress_div`` of the stresses v
    describes, with the same operations in the same order: pass 1 of the friction product),
    from v's unpacked parts in the box layout (``FrictionProblem.packing``: the diagonal
    unknowns (k, *cells), then the edge arrays) and the face classes (``face_classes``)."""
    diag = parts[0]
    faces = [np.empty(c.shape) for c in classes]
    if len(classes) == 2:
        _friction_faces_2d(diag[0], parts[1], classes[0], classes[1], *faces)
    else:
        _friction_faces_3d(diag[0], diag[1], diag[2], parts[1], parts[2], parts[3], *classes,
                           *faces)
    return faces


def stress_div_adjoint_into(masked_faces, parts) -> None:
    """(D2 B)^T of a face field already 0 on the closed faces (``operators.
    stress_div_adjoint`` followed by B^T on the diagonal part, the same operations in the same
    order: pass 2 of the friction product), written into ``parts``, the unpacked views of the
    box layout (``FrictionProblem.packing``)."""
    diag = parts[0]
    if len(masked_faces) == 2:
        _friction_adjoint_2d(*masked_faces, diag[0], parts[1])
    else:
        _friction_adjoint_3d(*masked_faces, diag[0], diag[1], diag[2], parts[1], parts[2],
                             parts[3])


@nb.njit(cache=True, parallel=_PARALLEL)
def _friction_adjoint_2d(f0, f1, ou, ot):
    nx, ny = ou.shape
    for i in prange(nx + 1):
        for j in range(ny + 1):
            a = f0[i, j] if j < ny else 0.0
            b = f0[i, j - 1] if j > 0 else 0.0
            c = f1[i, j] if i < nx else 0.0
            d = f1[i - 1, j] if i > 0 else 0.0
            ot[i, j] = -(a - b) - (c - d)
        if i < nx:
            for j in range(ny):
                ou[i, j] = (f0[i, j] - f0[i + 1, j]) - (f1[i, j] - f1[i, j + 1])


@nb.njit(cache=True)
def friction_apply_2d_into(vec, out, f0, f1, c0, c1):
    """``friction_apply_2d`` into ``out`` with the face scratch arrays f0 (nx+1, ny), f1
    (nx, ny+1) given (no allocation)."""
    nx, ny = c1.shape[0], c0.shape[1]
    n = nx * ny
    _friction_faces_2d(vec[:n].reshape((nx, ny)), vec[n:].reshape((nx + 1, ny + 1)), c0, c1, f0, f1)
    _friction_adjoint_2d(f0, f1, out[:n].reshape((nx, ny)), out[n:].reshape((nx + 1, ny + 1)))


@nb.njit(cache=True)
def friction_apply_2d(vec, c0, c1):
    """B^T D2^T D2 B vec in 2D (unknowns [u (1, nx, ny), s_xy (nx+1, ny+1)])."""
    nx, ny = c1.shape[0], c0.shape[1]
    n = nx * ny
    e = (nx + 1) * (ny + 1)
    if vec.size != n + e:
        raise ValueError("vector size does not match the grid")
    out = np.empty_like(vec)
    friction_apply_2d_into(vec, out, np.empty((nx + 1, ny)), np.empty((nx, ny + 1)), c0, c1)
    return out


@nb.njit(cache=True, parallel=_PARALLEL)
def _friction_faces_3d(s0, s1, s2, t01, t02, t12, c0, c1, c2, f0, f1, f2):
    nx, ny, nz = s0.shape
    for i in prange(nx + 1):
        for j in range(ny):
            for k in range(nz):
                v = 0.0
                if c0[i, j, k] != 0:
                    a = s0[i, j, k] if i < nx else 0.0
                    b = s0[i - 1, j, k] if i > 0 else 0.0
                    v = ((a - b) + (t01[i, j + 1, k] - t01[i, j, k])) \
                        + (t02[i, j, k + 1] - t02[i, j, k])
                f0[i, j, k] = v
        if i < nx:
            for j in range(ny + 1):
                for k in range(nz):
                    v = 0.0
                    if c1[i, j, k] != 0:
                        a = s1[i, j, k] if j < ny else 0.0
                        b = s1[i, j - 1, k] if j > 0 else 0.0
                        v = ((a - b) + (t01[i + 1, j, k] - t01[i, j, k])) \
                            + (t12[i, j, k + 1] - t12[i, j, k])
                    f1[i, j, k] = v
            for j in range(ny):
                for k in range(nz + 1):
                    v = 0.0
                    if c2[i, j, k] != 0:
                        a = s2[i, j, k] if k < nz else 0.0
                        b = s2[i, j, k - 1] if k > 0 else 0.0
                        v = ((a - b) + (t02[i + 1, j, k] - t02[i, j, k])) \
                            + (t12[i, j + 1, k] - t12[i, j, k])
                    f2[i, j, k] = v


@nb.njit(cache=True, parallel=_PARALLEL)
def _friction_adjoint_3d(f0, f1, f2, o0, o1, o2, e01, e02, e12):
    nx, ny, nz = o0.shape
    for i in prange(nx + 1):
        # pair (0, 1): edges (nx+1, ny+1, nz)
        for j in range(ny + 1):
            for k in range(nz):
                a = f0[i, j, k] if j < ny else 0.0
                b = f0[i, j - 1, k] if j > 0 else 0.0
                c = f1[i, j, k] if i < nx else 0.0
                d = f1[i - 1, j, k] if i > 0 else 0.0
                e01[i, j, k] = -(a - b) - (c - d)
        # pair (0, 2): edges (nx+1, ny, nz+1)
        for j in range(ny):
            for k in range(nz + 1):
                a = f0[i, j, k] if k < nz else 0.0
                b = f0[i, j, k - 1] if k > 0 else 0.0
                c = f2[i, j, k] if i < nx else 0.0
                d = f2[i - 1, j, k] if i > 0 else 0.0
                e02[i, j, k] = -(a - b) - (c - d)
        if i < nx:
            # pair (1, 2): edges (nx, ny+1, nz+1)
            for j in range(ny + 1):
                for k in range(nz + 1):
                    a = f1[i, j, k] if k < nz else 0.0
                    b = f1[i, j, k - 1] if k > 0 else 0.0
                    c = f2[i, j, k] if j < ny else 0.0
                    d = f2[i, j - 1, k] if j > 0 else 0.0
                    e12[i, j, k] = -(a - b) - (c - d)
            # diagonal
            for j in range(ny):
                for k in range(nz):
                    o0[i, j, k] = f0[i, j, k] - f0[i + 1, j, k]
                    o1[i, j, k] = f1[i, j, k] - f1[i, j + 1, k]
                    o2[i, j, k] = f2[i, j, k] - f2[i, j, k + 1]


@nb.njit(cache=True)
def friction_apply_3d_into(vec, out, f0, f1, f2, c0, c1, c2):
    """``friction_apply_3d`` into ``out`` with the face scratch arrays f0, f1, f2 (face shapes)
    given (no allocation)."""
    nx, ny, nz = c1.shape[0], c0.shape[1], c0.shape[2]
    n = nx * ny * nz
    m01 = (nx + 1) * (ny + 1) * nz
    m02 = (nx + 1) * ny * (nz + 1)
    m12 = nx * (ny + 1) * (nz + 1)
    o01 = 3 * n
    o02 = o01 + m01
    o12 = o02 + m02
    o_end = o12 + m12
    _friction_faces_3d(vec[:n].reshape((nx, ny, nz)), vec[n:2 * n].reshape((nx, ny, nz)),
                       vec[2 * n:3 * n].reshape((nx, ny, nz)),
                       vec[o01:o02].reshape((nx + 1, ny + 1, nz)),
                       vec[o02:o12].reshape((nx + 1, ny, nz + 1)),
                       vec[o12:o_end].reshape((nx, ny + 1, nz + 1)),
                       c0, c1, c2, f0, f1, f2)
    _friction_adjoint_3d(f0, f1, f2, out[:n].reshape((nx, ny, nz)),
                         out[n:2 * n].reshape((nx, ny, nz)), out[2 * n:3 * n].reshape((nx, ny, nz)),
                         out[o01:o02].reshape((nx + 1, ny + 1, nz)),
                         out[o02:o12].reshape((nx + 1, ny, nz + 1)),
                         out[o12:o_end].reshape((nx, ny + 1, nz + 1)))


@nb.njit(cache=True)
def friction_apply_3d(vec, c0, c1, c2):
    """B^T D2^T D2 B vec in 3D (unknowns [s_diag (3, *cells), s_01, s_02, s_12 edge arrays])."""
    nx, ny, nz = c1.shape[0], c0.shape[1], c0.shape[2]
    n = nx * ny * nz
    m01 = (nx + 1) * (ny + 1) * nz
    m02 = (nx + 1) * ny * (nz + 1)
    m12 = nx * (ny + 1) * (nz + 1)
    if vec.size != 3 * n + m01 + m02 + m12:
        raise ValueError("vector size does not match the grid")
    out = np.empty_like(vec)
    friction_apply_3d_into(vec, out, np.empty((nx + 1, ny, nz)), np.empty((nx, ny + 1, nz)),
                           np.empty((nx, ny, nz + 1)), c0, c1, c2)
    return out



# --------------------------------------------------------------------------------------------
# Friction on its support: G^T G x for a CSR matrix G (rows = faces, columns = the unknowns whose
# bound is positive), one pass over G's rows without storing G x.
# --------------------------------------------------------------------------------------------

@nb.njit(cache=True)
def csr_normal_apply(indptr, indices, data, x):
    """G^T (G x) for G in CSR form (indptr, indices, data); x has G's column count."""
    out = np.empty(x.size)
    csr_normal_apply_into(indptr, indices, data, x, out)
    return out


@nb.njit(cache=True)
def csr_normal_apply_into(indptr, indices, data, x, out):
    """out = G^T (G x) (``csr_normal_apply`` into a given array, which must not be x)."""
    out[:] = 0.0
    for r in range(indptr.size - 1):
        t = 0.0
        for k in range(indptr[r], indptr[r + 1]):
            t += data[k] * x[indices[k]]
        if t != 0.0:
            for k in range(indptr[r], indptr[r + 1]):
                out[indices[k]] += data[k] * t


@nb.njit(cache=True)
def csr_transpose_apply(indptr, indices, data, y, n_cols):
    """G^T y for G in CSR form; y has G's row count."""
    out = np.zeros(n_cols)
    for r in range(indptr.size - 1):
        if y[r] != 0.0:
            for k in range(indptr[r], indptr[r + 1]):
                out[indices[k]] += data[k] * y[r]
    return out


@nb.njit(cache=True)
def pressure_apply_flat_into(vec, out, shape, c0, c1, c2, walls):
    """``pressure_apply_2d`` / ``_3d`` into ``out`` (vec's size, not vec) with the face classes
    flattened (1D, C order) and the grid shape as a tuple of 3 (nz = 0 for 2D), so that one
    compiled solver (``qp_kernels.mprgp_pressure``) serves both dimensions; no allocation."""
    nx, ny, nz = shape
    if nz == 0:
        pressure_apply_2d_into(vec, out, c0.reshape((nx + 1, ny)), c1.reshape((nx, ny + 1)),
                               walls)
    else:
        pressure_apply_3d_into(vec, out, c0.reshape((nx + 1, ny, nz)),
                               c1.reshape((nx, ny + 1, nz)), c2.reshape((nx, ny, nz + 1)), walls)


# --------------------------------------------------------------------------------------------
# The cone yield set's change of variables (``friction_cone``): T maps the cone unknowns v
# (each cell's deviator in an orthonormal basis, then the wall edges' own shear unknowns) to
# the box layout w above (diagonal stresses at cells, off-diagonals on edges):
#   2D: s_xx = -s_yy = m0 / sqrt 2;
#   3D: (s_xx, s_yy, s_zz) = m0 (1, -1, 0) / sqrt 2 + m1 (1, 1, -2) / sqrt 6;
#   off-diagonal s_ab on an interior edge (its 4 cells fluid) = the mean of those cells' m_ab,
#   divided by sqrt 2; on any other edge = its own unknown t'_ab / sqrt 2.
# The cone's A2 is T^T A2_box T. ``interior``: int8 per edge entry, in the packing's order of
# the edge arrays. The shape is (nx, ny, nz), nz = 0 in 2D.
# --------------------------------------------------------------------------------------------

_R2 = 1.0 / np.sqrt(2.0)
_R6 = 1.0 / np.sqrt(6.0)
_Q = 0.25 / np.sqrt(2.0)


@nb.njit(cache=True)
def _cone_to_box_2d(m0, m1, t, inner, u, e):
    nx, ny = m0.shape
    for i in range(nx):
        for j in range(ny):
            u[i, j] = _R2 * m0[i, j]
    for i in range(nx + 1):
        for j in range(ny + 1):
            if inner[i, j]:
                e[i, j] = _Q * ((m1[i, j] + m1[i - 1, j]) + (m1[i, j - 1] + m1[i - 1, j - 1]))
            else:
                e[i, j] = _R2 * t[i, j]


@nb.njit(cache=True)
def _box_to_cone_2d(gu, ge, inner, o0, o1, ot):
    nx, ny = gu.shape
    for i in range(nx):
        for j in range(ny):
            o0[i, j] = _R2 * gu[i, j]
    for i in range(nx + 1):
        for j in range(ny + 1):
            ot[i, j] = 0.0 if inner[i, j] else _R2 * ge[i, j]
    # each cell's share of its 4 interior edges, gathered and added in the edges' index order:
    # the sums the scatter over the edges made, bit for bit
    for i in range(nx):
        for j in range(ny):
            v = 0.0
            if inner[i, j]:
                v += _Q * ge[i, j]
            if inner[i, j + 1]:
                v += _Q * ge[i, j + 1]
            if inner[i + 1, j]:
                v += _Q * ge[i + 1, j]
            if inner[i + 1, j + 1]:
                v += _Q * ge[i + 1, j + 1]
            o1[i, j] = v


_STEPS = (((1, 0, 0), (0, 1, 0)), ((1, 0, 0), (0, 0, 1)), ((0, 1, 0), (0, 0, 1)))
"""Per edge pair (0, 1), (0, 2), (1, 2): the unit index steps along its two axes."""


def _edge_pair_maps(s1, s2):
    """The pair's two maps between its cells' shear and its edges (3D), compiled with the unit
    index steps s1, s2 along its two axes as constants (Numba freezes a closure's variables;
    they are part of its cache key): 5x faster than passing the steps as arguments, which
    left every index computed at run time (109 against 22 us on a 24 x 24 x 44 region). The
    edge (i, j, k) is surrounded by the cells (i, j, k) - a s1 - b s2, a, b in {0, 1}."""
    a0, a1, a2 = s1
    b0, b1, b2 = s2

    @nb.njit(cache=True)
    def shear_to_edges(m, t, inner, e):
        """e = the mean of the 4 cells' m around each interior edge / sqrt 2, t / sqrt 2
        elsewhere."""
        ex, ey, ez = e.shape
        for i in range(ex):
            for j in range(ey):
                for k in range(ez):
                    if inner[i, j, k]:
                        a = m[i, j, k] + m[i - a0, j - a1, k - a2]
                        b = m[i - b0, j - b1, k - b2] + m[i - a0 - b0, j - a1 - b1, k - a2 - b2]
                        e[i, j, k] = _Q * (a + b)
                    else:
                        e[i, j, k] = _R2 * t[i, j, k]

    @nb.njit(cache=True)
    def edges_to_shear(g, inner, o, ot):
        """The adjoint of ``shear_to_edges``: o = each cell's share of its interior edges, ot =
        the wall edges' part. A gather per cell (a scatter over the edges cost 2.5x as much),
        adding the shares of the edges c, c + s2, c + s1, c + s1 + s2 in that (the edges'
        index) order, as the scatter did: the same sums bit for bit."""
        ex, ey, ez = g.shape
        for i in range(ex):
            for j in range(ey):
                for k in range(ez):
                    ot[i, j, k] = 0.0 if inner[i, j, k] else _R2 * g[i, j, k]
        cx, cy, cz = o.shape
        for i in range(cx):
            for j in range(cy):
                for k in range(cz):
                    v = 0.0
                    if inner[i, j, k]:
                        v += _Q * g[i, j, k]
                    if inner[i + b0, j + b1, k + b2]:
                        v += _Q * g[i + b0, j + b1, k + b2]
                    if inner[i + a0, j + a1, k + a2]:
                        v += _Q * g[i + a0, j + a1, k + a2]
                    if inner[i + a0 + b0, j + a1 + b1, k + a2 + b2]:
                        v += _Q * g[i + a0 + b0, j + a1 + b1, k + a2 + b2]
                    o[i, j, k] = v

    return shear_to_edges, edges_to_shear


_shear_to_edges_01, _edges_to_shear_01 = _edge_pair_maps(*_STEPS[0])
_shear_to_edges_02, _edges_to_shear_02 = _edge_pair_maps(*_STEPS[1])
_shear_to_edges_12, _edges_to_shear_12 = _edge_pair_maps(*_STEPS[2])


@nb.njit(cache=True)
def cone_to_box(v, nx, ny, nz, interior):
    """w = T v (see above); returns a new array in the box layout."""
    n = nx * ny * max(nz, 1)
    w = np.empty(v.size - (1 if nz == 0 else 2) * n)
    cone_to_box_into(v, w, nx, ny, nz, interior)
    return w


@nb.njit(cache=True)
def cone_to_box_into(v, w, nx, ny, nz, interior):
    """w = T v into a given array of the box layout's size."""
    if nz == 0:
        n = nx * ny
        _cone_to_box_2d(v[:n].reshape((nx, ny)), v[n:2 * n].reshape((nx, ny)),
                        v[2 * n:].reshape((nx + 1, ny + 1)),
                        interior.reshape((nx + 1, ny + 1)), w[:n].reshape((nx, ny)),
                        w[n:].reshape((nx + 1, ny + 1)))
        return
    n = nx * ny * nz
    for c in range(n):
        a = _R2 * v[c]
        b = _R6 * v[n + c]
        w[c] = a + b
        w[n + c] = b - a
        w[2 * n + c] = -2.0 * b
    s01, s02, s12 = (nx + 1, ny + 1, nz), (nx + 1, ny, nz + 1), (nx, ny + 1, nz + 1)
    m01, m02, m12 = s01[0] * s01[1] * s01[2], s02[0] * s02[1] * s02[2], s12[0] * s12[1] * s12[2]
    e02, e12 = m01, m01 + m02           # the pairs' offsets among the edges
    cells = (nx, ny, nz)
    _shear_to_edges_01(v[2 * n:3 * n].reshape(cells), v[5 * n:5 * n + m01].reshape(s01),
                       interior[:m01].reshape(s01), w[3 * n:3 * n + m01].reshape(s01))
    _shear_to_edges_02(v[3 * n:4 * n].reshape(cells),
                       v[5 * n + e02:5 * n + e02 + m02].reshape(s02),
                       interior[e02:e02 + m02].reshape(s02),
                       w[3 * n + e02:3 * n + e02 + m02].reshape(s02))
    _shear_to_edges_12(v[4 * n:5 * n].reshape(cells),
                       v[5 * n + e12:5 * n + e12 + m12].reshape(s12),
                       interior[e12:e12 + m12].reshape(s12),
                       w[3 * n + e12:3 * n + e12 + m12].reshape(s12))


@nb.njit(cache=True)
def box_to_cone(g, nx, ny, nz, interior):
    """T^T g for a vector g in the box layout; returns a new array in the cone layout."""
    n = nx * ny * max(nz, 1)
    out = np.empty(g.size + (1 if nz == 0 else 2) * n)
    box_to_cone_into(g, out, nx, ny, nz, interior)
    return out


@nb.njit(cache=True)
def box_to_cone_into(g, out, nx, ny, nz, interior):
    """out = T^T g into a given array of the cone layout's size."""
    if nz == 0:
        n = nx * ny
        _box_to_cone_2d(g[:n].reshape((nx, ny)), g[n:].reshape((nx + 1, ny + 1)),
                        interior.reshape((nx + 1, ny + 1)), out[:n].reshape((nx, ny)),
                        out[n:2 * n].reshape((nx, ny)), out[2 * n:].reshape((nx + 1, ny + 1)))
        return
    n = nx * ny * nz
    for c in range(n):
        out[c] = _R2 * (g[c] - g[n + c])
        out[n + c] = _R6 * ((g[c] + g[n + c]) - 2.0 * g[2 * n + c])
    s01, s02, s12 = (nx + 1, ny + 1, nz), (nx + 1, ny, nz + 1), (nx, ny + 1, nz + 1)
    m01, m02, m12 = s01[0] * s01[1] * s01[2], s02[0] * s02[1] * s02[2], s12[0] * s12[1] * s12[2]
    e02, e12 = m01, m01 + m02           # the pairs' offsets among the edges
    cells = (nx, ny, nz)
    _edges_to_shear_01(g[3 * n:3 * n + m01].reshape(s01), interior[:m01].reshape(s01),
                       out[2 * n:3 * n].reshape(cells), out[5 * n:5 * n + m01].reshape(s01))
    _edges_to_shear_02(g[3 * n + e02:3 * n + e02 + m02].reshape(s02),
                       interior[e02:e02 + m02].reshape(s02), out[3 * n:4 * n].reshape(cells),
                       out[5 * n + e02:5 * n + e02 + m02].reshape(s02))
    _edges_to_shear_12(g[3 * n + e12:3 * n + e12 + m12].reshape(s12),
                       interior[e12:e12 + m12].reshape(s12), out[4 * n:5 * n].reshape(cells),
                       out[5 * n + e12:5 * n + e12 + m12].reshape(s12))


# --------------------------------------------------------------------------------------------
# The rigid bodies' coupling term D^T E D of a QP (``coupling.CoupledTerm``), for the compiled
# solvers of ``qp_kernels``.
# --------------------------------------------------------------------------------------------

@nb.njit(cache=True)
def coupled_apply(v, out, cols, coefs, w, ptr, pos, phi, rows, minv, y, z):
    """out += D_F^T (diag(w) + K) D_F v, fused: D_F (rows ``cols``, ``coefs``) is D restricted
    to the faces F the bodies touch, w the face weight W^k - 1 on them, and
    K = sum_b B_b minv_b B_b^T with body b's entries ptr[b]:ptr[b + 1] of (pos: position in F,
    phi: fraction phi_s,f, rows: velocity row); minv already carries the factor rho h^d.
    y, z: work arrays of len(F)."""
    nf, k = cols.shape
    for f in range(nf):
        s = 0.0
        for j in range(k):
            s += coefs[f, j] * v[cols[f, j]]
        y[f] = s
        z[f] = w[f] * s
    nd = rows.shape[1]
    g = np.empty(nd)
    dv = np.empty(nd)
    for b in range(ptr.size - 1):
        g[:] = 0.0
        for t in range(ptr[b], ptr[b + 1]):
            c = phi[t] * y[pos[t]]
            for j in range(nd):
                g[j] += c * rows[t, j]
        for i in range(nd):
            s = 0.0
            for j in range(nd):
                s += minv[b, i, j] * g[j]
            dv[i] = s
        for t in range(ptr[b], ptr[b + 1]):
            u = 0.0
            for j in range(nd):
                u += rows[t, j] * dv[j]
            z[pos[t]] += phi[t] * u
    for f in range(nf):
        for j in range(k):
            out[cols[f, j]] += coefs[f, j] * z[f]


# --------------------------------------------------------------------------------------------
# The friction bounds' loads on the grid (``friction.edge_pressure``, ``friction_cone.
# surface_load``): 3-axis views (a 2D grid's with a trailing axis of 1), one pass each.
# --------------------------------------------------------------------------------------------

@nb.njit(cache=True)
def edge_pressure_pair(p_cell, fluid, pw_i, pw_j, wf_i, wf_j, out):
    """The bounding pressure of one edge pair's off-diagonal stresses (``friction.
    edge_pressure``), the pair's two axes first (views moved so; the third axis last): at edge
    (a, b, c), between cells a - 1, a along the first axis and b - 1, b along the second, the
    mean of the wall pressures of the wall faces on it where there are any,
        (((0 + pw_i[a, b - 1]) + pw_i[a, b]) + pw_j[a - 1, b]) + pw_j[a, b]  over the same
        sum of the wall flags wf,
    else the mean of the fluid cells' pressures, ((((0 + p[a-1, b-1]) + p[a-1, b]) + p[a, b-1])
    + p[a, b]) over the same sum of the fluid flags, each count at least 1; out of range counts
    0. The same additions in the same order as the NumPy formula, so bit for bit its value."""
    n0, n1, n2 = p_cell.shape
    for a in range(n0 + 1):
        for b in range(n1 + 1):
            for c in range(n2):
                cs = 0.0
                cc = 0.0
                for da in (-1, 0):
                    for db in (-1, 0):
                        ia, ib = a + da, b + db
                        if 0 <= ia < n0 and 0 <= ib < n1:
                            cs = cs + p_cell[ia, ib, c]
                            cc = cc + fluid[ia, ib, c]
                        else:
                            cs = cs + 0.0
                            cc = cc + 0.0
                ws = 0.0
                wc = 0.0
                for db in (-1, 0):          # the faces normal to the first axis
                    ib = b + db
                    if 0 <= ib < n1:
                        ws = ws + pw_i[a, ib, c]
                        wc = wc + wf_i[a, ib, c]
                    else:
                        ws = ws + 0.0
                        wc = wc + 0.0
                for da in (-1, 0):          # the faces normal to the second axis
                    ia = a + da
                    if 0 <= ia < n0:
                        ws = ws + pw_j[ia, b, c]
                        wc = wc + wf_j[ia, b, c]
                    else:
                        ws = ws + 0.0
                        wc = wc + 0.0
                if wc > 0:
                    out[a, b, c] = ws / max(wc, 1.0)
                else:
                    out[a, b, c] = cs / max(cc, 1.0)


@nb.njit(cache=True)
def surface_load_kernel(p_cell, fluid, phi, phi_min, use_phi, dim, out):
    """``friction_cone.surface_load`` on 3-axis views (a 2D grid's with a trailing axis of 1;
    dim the grid's): p = p_cell in fluid cells, 0 elsewhere; per axis a in order the rise
    max(0, max(lo, hi) - p), lo / hi the low / high neighbour's p where fluid, else 2 p - the
    other neighbour's where that one is fluid, else -inf; out = p + 0.5 sqrt(sum of the rises'
    squares, added in axis order from 0) where fluid (and phi >= phi_min when use_phi), p
    elsewhere. The NumPy formula's operations in its order, so bit for bit its value."""
    n0, n1, n2 = p_cell.shape
    for i in range(n0):
        for j in range(n1):
            for k in range(n2):
                if not fluid[i, j, k]:
                    out[i, j, k] = 0.0
                    continue
                p = p_cell[i, j, k]
                rise_sq = 0.0
                for a in range(dim):
                    di = 1 if a == 0 else 0
                    dj = 1 if a == 1 else 0
                    dk = 1 if a == 2 else 0
                    il, jl, kl = i - di, j - dj, k - dk
                    ih, jh, kh = i + di, j + dj, k + dk
                    f_lo = il >= 0 and jl >= 0 and kl >= 0 and fluid[il, jl, kl]
                    f_hi = ih < n0 and jh < n1 and kh < n2 and fluid[ih, jh, kh]
                    p_lo = p_cell[il, jl, kl] if f_lo else 0.0
                    p_hi = p_cell[ih, jh, kh] if f_hi else 0.0
                    lo = p_lo if f_lo else (2.0 * p - p_hi if f_hi else -np.inf)
                    hi = p_hi if f_hi else (2.0 * p - p_lo if f_lo else -np.inf)
                    rise = max(max(lo, hi) - p, 0.0)
                    rise_sq = rise_sq + rise * rise
                keep = (phi[i, j, k] >= phi_min) if use_phi else True
                out[i, j, k] = p + 0.5 * np.sqrt(rise_sq) if keep else p


# --------------------------------------------------------------------------------------------
# D1 and D1^T one axis at a time (``PressureProblem.grad`` / ``grad_adjoint``), on views with the
# axis first: cells (n, B, C), faces (n + 1, B, C); face f lies between cells f - 1 and f.
# --------------------------------------------------------------------------------------------

@nb.njit(cache=True)
def pressure_grad_axis(p, w, c, walls, out):
    """``operators.grad`` along one axis: out = (r - l) on interior faces (class 1), plus, with
    walls, (w - l) on wall_plus (2) and (r - w) on wall_minus (3) faces, each added as the NumPy
    formula adds them (0 elsewhere); l, r the cell pressures below and above (0 outside)."""
    n, nb_, nc = p.shape
    for f in range(n + 1):
        for b in range(nb_):
            for k in range(nc):
                cl = c[f, b, k]
                left = p[f - 1, b, k] if f > 0 else 0.0
                right = p[f, b, k] if f < n else 0.0
                v = (right - left) if cl == 1 else 0.0
                if walls:
                    v = v + ((w[f, b, k] - left) if cl == 2 else 0.0)
                    v = v + ((right - w[f, b, k]) if cl == 3 else 0.0)
                out[f, b, k] = v


@nb.njit(cache=True)
def pressure_grad_adjoint_axis(g, c, walls, cell, wall):
    """``operators.grad_adjoint``'s share of one axis: cell += g_low fr - g_high fl, with fr =
    [interior or wall_minus], fl = [interior or wall_plus] (both [interior] without walls) as
    0 / 1 factors; with walls, wall = g [wall_plus] - g [wall_minus]."""
    n, nb_, nc = cell.shape
    for i in range(n):
        for b in range(nb_):
            for k in range(nc):
                lo = c[i, b, k]
                hi = c[i + 1, b, k]
                if walls:
                    fr = 1.0 if (lo == 1 or lo == 3) else 0.0
                    fl = 1.0 if (hi == 1 or hi == 2) else 0.0
                else:
                    fr = 1.0 if lo == 1 else 0.0
                    fl = 1.0 if hi == 1 else 0.0
                cell[i, b, k] = cell[i, b, k] + (g[i, b, k] * fr - g[i + 1, b, k] * fl)
    if walls:
        for f in range(n + 1):
            for b in range(nb_):
                for k in range(nc):
                    cl = c[f, b, k]
                    gv = g[f, b, k]
                    wall[f, b, k] = gv * (1.0 if cl == 2 else 0.0) - gv * (1.0 if cl == 3 else 0.0)
