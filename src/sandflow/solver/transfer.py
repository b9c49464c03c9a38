"""Particle <-> grid transfer with multilinear (bilinear / trilinear) weights.

Every staggered array is described by its shape and, per axis, whether its samples sit on
grid nodes (x = i h, faces normal to that axis) or at cell centres (x = (i + 1/2) h).
Weights that would fall on samples outside the array are folded back onto the nearest sample
inside it, so splatting conserves mass exactly and a uniformly filled cell next to a wall gets
phi = 1; gathering uses the same weights (constant extrapolation at the walls).

The kernels are Numba-compiled (cache=True) and generic in the dimension d = pos.shape[1].
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .grid import Grid


@nb.njit(cache=True)
def _stencil(x, inv_h, shape, node, base, frac):
    d = x.shape[0]
    for a in range(d):
        s = x[a] * inv_h - (0.0 if node[a] else 0.5)
        i = int(np.floor(s))
        f = s - i
        if node[a]:
            if i < 0:
                i, f = 0, 0.0
            elif i > shape[a] - 2:
                i, f = shape[a] - 2, 1.0
        base[a] = i
        frac[a] = f


@nb.njit(cache=True)
def _corner(corner, base, frac, shape, strides):
    w = 1.0
    idx = 0
    for a in range(base.shape[0]):
        bit = (corner >> a) & 1
        ia = base[a] + bit
        w *= frac[a] if bit else 1.0 - frac[a]
        if ia < 0:
            ia = 0
        elif ia >= shape[a]:
            ia = shape[a] - 1
        idx += ia * strides[a]
    return w, idx


@nb.njit(cache=True)
def _strides(shape):
    d = shape.shape[0]
    strides = np.empty(d, np.int64)
    acc = 1
    for a in range(d - 1, -1, -1):
        strides[a] = acc
        acc *= shape[a]
    return strides, acc


@nb.njit(cache=True, inline="always")
def _axis_stencil(x, inv_h, n, node):
    """Low and high sample index along one axis (folded into [0, n - 1]) and the high weight."""
    s = x * inv_h - (0.0 if node else 0.5)
    i = int(np.floor(s))
    f = s - i
    if node:
        if i < 0:
            i, f = 0, 0.0
        elif i > n - 2:
            i, f = n - 2, 1.0
    lo = min(max(i, 0), n - 1)
    hi = min(max(i + 1, 0), n - 1)
    return lo, hi, f


@nb.njit(cache=True, inline="always")
def _weights(x, inv_h, shape, node, idx, w):
    """The 2^d samples of one particle: flat indices (C order) and multilinear weights, corner
    by corner with the lowest axis varying fastest, w = w_0 w_1 ... in axis order (d = 2, 3)."""
    x0, x1, fx = _axis_stencil(x[0], inv_h, shape[0], node[0])
    y0, y1, fy = _axis_stencil(x[1], inv_h, shape[1], node[1])
    if x.shape[0] == 2:
        return _corners_2d(x0, x1, fx, y0, y1, fy, shape, idx, w)
    z0, z1, fz = _axis_stencil(x[2], inv_h, shape[2], node[2])
    return _corners_3d(x0, x1, fx, y0, y1, fy, z0, z1, fz, shape, idx, w)


@nb.njit(cache=True, inline="always")
def _corners_2d(x0, x1, fx, y0, y1, fy, shape, idx, w):
    ny = shape[1]
    idx[0], w[0] = x0 * ny + y0, (1.0 - fx) * (1.0 - fy)
    idx[1], w[1] = x1 * ny + y0, fx * (1.0 - fy)
    idx[2], w[2] = x0 * ny + y1, (1.0 - fx) * fy
    idx[3], w[3] = x1 * ny + y1, fx * fy
    return 4


@nb.njit(cache=True, inline="always")
def _corners_3d(x0, x1, fx, y0, y1, fy, z0, z1, fz, shape, idx, w):
    ny, nz = shape[1], shape[2]
    c = 0
    for bz in range(2):
        iz, wz = (z1, fz) if bz else (z0, 1.0 - fz)
        for by in range(2):
            iy, wy = (y1, fy) if by else (y0, 1.0 - fy)
            idx[c], w[c] = (x0 * ny + iy) * nz + iz, (1.0 - fx) * wy * wz
            idx[c + 1], w[c + 1] = (x1 * ny + iy) * nz + iz, fx * wy * wz
            c += 2
    return 8


@nb.njit(cache=True, inline="always")
def _layout_corners(stencils, layout, shapes, idx, w):
    """Corners of layout ``layout`` (0: cells, 1 + a: faces normal to axis a) from the per-axis
    stencils (lo, hi, f) of the cell-centred (row 0) and node (row 1) samples."""
    d = stencils.shape[1]
    k0 = 1 if layout == 1 else 0
    k1 = 1 if layout == 2 else 0
    shape = shapes[layout]
    x0, x1, fx = int(stencils[k0, 0, 0]), int(stencils[k0, 0, 1]), stencils[k0, 0, 2]
    y0, y1, fy = int(stencils[k1, 1, 0]), int(stencils[k1, 1, 1]), stencils[k1, 1, 2]
    if d == 2:
        return _corners_2d(x0, x1, fx, y0, y1, fy, shape, idx, w)
    k2 = 1 if layout == 3 else 0
    z0, z1, fz = int(stencils[k2, 2, 0]), int(stencils[k2, 2, 1]), stencils[k2, 2, 2]
    return _corners_3d(x0, x1, fx, y0, y1, fy, z0, z1, fz, shape, idx, w)


@nb.njit(cache=True, inline="always")
def _particle_stencils(x, inv_h, shapes, stencils):
    """Per axis a the cell-centred (stencils[0, a]) and node (stencils[1, a]) samples (lo, hi,
    f) of the position x, for ``_layout_corners`` (shapes: cells, then the faces per axis)."""
    for a in range(x.shape[0]):
        lo, hi, f = _axis_stencil(x[a], inv_h, shapes[0, a], False)
        stencils[0, a, 0], stencils[0, a, 1], stencils[0, a, 2] = lo, hi, f
        lo, hi, f = _axis_stencil(x[a], inv_h, shapes[1 + a, a], True)
        stencils[1, a, 0], stencils[1, a, 1], stencils[1, a, 2] = lo, hi, f


@nb.njit(cache=True)
def splat_kernel(pos, mass, vel, inv_h, shapes, cell_out, face_out):
    """All of a particle-to-grid transfer in one pass over the particles: cell mass
    cell_out[cell] += w m, and per axis a face mass and momentum face_out[a, 0 / 1, face] +=
    w m / w (m v_a) (faces normal to a, C order, padded to the largest face count). The same
    weights and order of additions as ``scatter_kernel`` per layout, so the same sums."""
    d = pos.shape[1]
    stencils = np.empty((2, d, 3))
    idx = np.empty(8, np.int64)
    w = np.empty(8)
    for p in range(pos.shape[0]):
        _particle_stencils(pos[p], inv_h, shapes, stencils)
        m = mass[p]
        for c in range(_layout_corners(stencils, 0, shapes, idx, w)):
            cell_out[idx[c]] += w[c] * m
        for a in range(d):
            mv = m * vel[p, a]
            for c in range(_layout_corners(stencils, 1 + a, shapes, idx, w)):
                face_out[a, 0, idx[c]] += w[c] * m
                face_out[a, 1, idx[c]] += w[c] * mv


@nb.njit(cache=True)
def scatter_kernel(pos, values, inv_h, shape, node):
    """out[k, cell] = sum_p w_p(cell) values[p, k] (cells in C order; weights ``_weights``)."""
    nk = values.shape[1]
    out = np.zeros((nk, np.prod(shape)))
    idx = np.empty(8, np.int64)
    w = np.empty(8)
    for p in range(pos.shape[0]):
        for c in range(_weights(pos[p], inv_h, shape, node, idx, w)):
            for k in range(nk):
                out[k, idx[c]] += w[c] * values[p, k]
    return out


@nb.njit(cache=True)
def gather_kernel(pos, fields, inv_h, shape, node):
    """out[p, k] = sum_cell w_p(cell) fields[k, cell] (weights ``_weights``)."""
    nk = fields.shape[0]
    out = np.zeros((pos.shape[0], nk))
    idx = np.empty(8, np.int64)
    w = np.empty(8)
    for p in range(pos.shape[0]):
        for c in range(_weights(pos[p], inv_h, shape, node, idx, w)):
            for k in range(nk):
                out[p, k] += w[c] * fields[k, idx[c]]
    return out


@nb.njit(cache=True)
def gather_faces_kernel(pos, fields, inv_h, shapes, out):
    """out[a, p, k] = sum_face w_p(face) fields[a, k, face] for the faces normal to each axis a
    (C order, padded to the largest face count), in one pass over the particles: each
    particle's cell-centred and node stencils are computed once per axis (as ``splat_kernel``
    does) and serve all d layouts. The same weights and order of additions as
    ``gather_kernel`` per layout, so the same values bit for bit."""
    d = pos.shape[1]
    nk = fields.shape[1]
    stencils = np.empty((2, d, 3))
    idx = np.empty(8, np.int64)
    w = np.empty(8)
    for p in range(pos.shape[0]):
        _particle_stencils(pos[p], inv_h, shapes, stencils)
        for a in range(d):
            for k in range(nk):
                out[a, p, k] = 0.0
            for c in range(_layout_corners(stencils, 1 + a, shapes, idx, w)):
                for k in range(nk):
                    out[a, p, k] += w[c] * fields[a, k, idx[c]]


def _layout(grid: Grid, face_axis: int | None):
    shape = np.array(grid.shape if face_axis is None else grid.face_shape(face_axis), np.int64)
    node = np.zeros(grid.dim, np.bool_)
    if face_axis is not None:
        node[face_axis] = True
    return shape, node


def scatter(grid: Grid, pos: np.ndarray, values: np.ndarray, face_axis: int | None = None):
    """Splat per-particle values (N,) or (N, k) to cells (face_axis=None) or to faces normal to
    ``face_axis``. Returns an array of the target shape (with a leading k axis for 2-D values)."""
    shape, node = _layout(grid, face_axis)
    vals = values.reshape(len(values), -1).astype(np.float64, copy=False)
    out = scatter_kernel(pos, vals, 1.0 / grid.cell_size, shape, node)
    out = out.reshape((vals.shape[1], *shape))
    return out[0] if values.ndim == 1 else out


def gather(grid: Grid, pos: np.ndarray, fields, face_axis: int | None = None) -> np.ndarray:
    """Interpolate one field, or a list of fields of one layout, to the particles: (N,) or (N, k)."""
    single = isinstance(fields, np.ndarray)
    stack = np.stack([fields] if single else list(fields)).reshape(1 if single else len(fields), -1)
    shape, node = _layout(grid, face_axis)
    out = gather_kernel(pos, np.ascontiguousarray(stack), 1.0 / grid.cell_size, shape, node)
    return out[:, 0] if single else out


def gather_face_vector(grid: Grid, pos: np.ndarray, face_fields: list[np.ndarray]) -> np.ndarray:
    """Interpolate a face-staggered vector field (one array per axis) to particles: (N, d)."""
    return gather_face_vectors(grid, pos, face_fields)[0]


def gather_face_vectors(grid: Grid, pos: np.ndarray, *face_vectors: list[np.ndarray]):
    """``gather_face_vector`` of several face-staggered vector fields at once, in one pass over
    the particles (``gather_faces_kernel``: each particle's weights computed once per axis): a
    tuple of (N, d) arrays, equal bit for bit to ``gather`` of each component."""
    d = grid.dim
    shapes = np.array([grid.shape] + [grid.face_shape(a) for a in range(d)], np.int64)
    n_faces = [int(np.prod(grid.face_shape(a))) for a in range(d)]
    fields = np.zeros((d, len(face_vectors), max(n_faces)))
    for k, fv in enumerate(face_vectors):
        for a in range(d):
            fields[a, k, :n_faces[a]] = np.asarray(fv[a], dtype=np.float64).ravel()
    out = np.empty((d, len(pos), len(face_vectors)))
    gather_faces_kernel(np.ascontiguousarray(pos, dtype=np.float64), fields,
                        1.0 / grid.cell_size, shapes, out)
    return tuple(np.ascontiguousarray(out[:, :, k].T) for k in range(len(face_vectors)))


def splat(grid: Grid, pos: np.ndarray, mass: np.ndarray, vel: np.ndarray):
    """Cell mass and, per axis, face mass and face momentum of the particles in one pass
    (``splat_kernel``): (cell mass array, [face mass per axis], [face momentum per axis]); the
    same values as ``scatter(grid, pos, mass)`` and ``scatter(grid, pos, [m, m v_a], a)``."""
    d = grid.dim
    shapes = np.array([grid.shape] + [grid.face_shape(a) for a in range(d)], np.int64)
    n_faces = [int(np.prod(grid.face_shape(a))) for a in range(d)]
    cell = np.zeros(int(np.prod(grid.shape)))
    faces = np.zeros((d, 2, max(n_faces)))
    as_f64 = [np.ascontiguousarray(a, dtype=np.float64) for a in (pos, mass, vel)]
    splat_kernel(*as_f64, 1.0 / grid.cell_size, shapes, cell, faces)
    mass_f = [faces[a, 0, :n_faces[a]].reshape(grid.face_shape(a)) for a in range(d)]
    mom_f = [faces[a, 1, :n_faces[a]].reshape(grid.face_shape(a)) for a in range(d)]
    return cell.reshape(grid.shape), mass_f, mom_f
