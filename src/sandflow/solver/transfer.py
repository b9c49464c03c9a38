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
def _square(x0, x1, fx, y0, y1, fy, ny):
    """The 4 samples of one 2D particle (per-axis stencils from ``_axis_stencil``, ny the
    layout's second extent): (flat indices in C order, multilinear weights), x varying fastest,
    w = w_x w_y."""
    return ((x0 * ny + y0, x1 * ny + y0, x0 * ny + y1, x1 * ny + y1),
            ((1.0 - fx) * (1.0 - fy), fx * (1.0 - fy), (1.0 - fx) * fy, fx * fy))


@nb.njit(cache=True, inline="always")
def _cube(x0, x1, fx, y0, y1, fy, z0, z1, fz, ny, nz):
    """``_square`` in 3D: the 8 samples, x fastest, then y, then z, w = (w_x w_y) w_z."""
    a, b = (x0 * ny + y0) * nz, (x1 * ny + y0) * nz
    c, d = (x0 * ny + y1) * nz, (x1 * ny + y1) * nz
    gx, gy, gz = 1.0 - fx, 1.0 - fy, 1.0 - fz
    return ((a + z0, b + z0, c + z0, d + z0, a + z1, b + z1, c + z1, d + z1),
            (gx * gy * gz, fx * gy * gz, gx * fy * gz, fx * fy * gz,
             gx * gy * fz, fx * gy * fz, gx * fy * fz, fx * fy * fz))


@nb.njit(cache=True, inline="always")
def _dot4(samples, field, v=0.0):
    """v + sum_c w_c field[i_c] over ``_square``'s samples, added in their order (from 0.0 as
    ``gather_kernel``)."""
    idx, w = samples
    v += w[0] * field[idx[0]]
    v += w[1] * field[idx[1]]
    v += w[2] * field[idx[2]]
    v += w[3] * field[idx[3]]
    return v


@nb.njit(cache=True, inline="always")
def _dot8(samples, field):
    """``_dot4`` over ``_cube``'s samples: its first four, then the other four."""
    idx, w = samples
    return _dot4((idx[4:], w[4:]), field, _dot4((idx[:4], w[:4]), field))


@nb.njit(cache=True, inline="always")
def _add4(samples, out, value):
    """out[i_c] += w_c value over ``_square``'s samples in their order (as ``scatter_kernel``)."""
    idx, w = samples
    out[idx[0]] += w[0] * value
    out[idx[1]] += w[1] * value
    out[idx[2]] += w[2] * value
    out[idx[3]] += w[3] * value


@nb.njit(cache=True, inline="always")
def _add8(samples, out, value):
    """``_add4`` over ``_cube``'s samples: its first four, then the other four."""
    idx, w = samples
    _add4((idx[:4], w[:4]), out, value)
    _add4((idx[4:], w[4:]), out, value)


@nb.njit(cache=True, inline="always")
def _samples_2d(x, inv_h, shapes):
    """One 2D particle's samples on the cells and on the faces normal to x and to y (shapes:
    cells, then the faces per axis): the cell-centred and node stencils per axis once."""
    cx0, cx1, cfx = _axis_stencil(x[0], inv_h, shapes[0, 0], False)
    cy0, cy1, cfy = _axis_stencil(x[1], inv_h, shapes[0, 1], False)
    nx0, nx1, nfx = _axis_stencil(x[0], inv_h, shapes[1, 0], True)
    ny0, ny1, nfy = _axis_stencil(x[1], inv_h, shapes[2, 1], True)
    return (_square(cx0, cx1, cfx, cy0, cy1, cfy, shapes[0, 1]),
            _square(nx0, nx1, nfx, cy0, cy1, cfy, shapes[1, 1]),
            _square(cx0, cx1, cfx, ny0, ny1, nfy, shapes[2, 1]))


@nb.njit(cache=True, inline="always")
def _samples_3d(x, inv_h, shapes):
    """``_samples_2d`` in 3D: the samples on the cells and on the faces normal to x, y, z."""
    cx0, cx1, cfx = _axis_stencil(x[0], inv_h, shapes[0, 0], False)
    cy0, cy1, cfy = _axis_stencil(x[1], inv_h, shapes[0, 1], False)
    cz0, cz1, cfz = _axis_stencil(x[2], inv_h, shapes[0, 2], False)
    nx0, nx1, nfx = _axis_stencil(x[0], inv_h, shapes[1, 0], True)
    ny0, ny1, nfy = _axis_stencil(x[1], inv_h, shapes[2, 1], True)
    nz0, nz1, nfz = _axis_stencil(x[2], inv_h, shapes[3, 2], True)
    return (_cube(cx0, cx1, cfx, cy0, cy1, cfy, cz0, cz1, cfz, shapes[0, 1], shapes[0, 2]),
            _cube(nx0, nx1, nfx, cy0, cy1, cfy, cz0, cz1, cfz, shapes[1, 1], shapes[1, 2]),
            _cube(cx0, cx1, cfx, ny0, ny1, nfy, cz0, cz1, cfz, shapes[2, 1], shapes[2, 2]),
            _cube(cx0, cx1, cfx, cy0, cy1, cfy, nz0, nz1, nfz, shapes[3, 1], shapes[3, 2]))


@nb.njit(cache=True)
def splat_kernel_2d(pos, mass, vel, inv_h, shapes, cell, m0, m1, p0, p1):
    """All of a 2D particle-to-grid transfer in one pass over the particles: cell mass
    cell[i] += w m, face mass m_a[i] += w m and momentum p_a[i] += w m v_a on the faces normal
    to axis a (flat, C order). The same weights and order of additions as ``scatter_kernel``
    per layout, so the same sums bit for bit."""
    for p in range(pos.shape[0]):
        cells, fx, fy = _samples_2d(pos[p], inv_h, shapes)
        m = mass[p]
        _add4(cells, cell, m)
        _add4(fx, m0, m)
        _add4(fx, p0, m * vel[p, 0])
        _add4(fy, m1, m)
        _add4(fy, p1, m * vel[p, 1])


@nb.njit(cache=True)
def splat_kernel_3d(pos, mass, vel, inv_h, shapes, cell, m0, m1, m2, p0, p1, p2):
    """``splat_kernel_2d`` in 3D."""
    for p in range(pos.shape[0]):
        cells, fx, fy, fz = _samples_3d(pos[p], inv_h, shapes)
        m = mass[p]
        _add8(cells, cell, m)
        _add8(fx, m0, m)
        _add8(fx, p0, m * vel[p, 0])
        _add8(fy, m1, m)
        _add8(fy, p1, m * vel[p, 1])
        _add8(fz, m2, m)
        _add8(fz, p2, m * vel[p, 2])


@nb.njit(cache=True)
def gather_faces_kernel_2d(pos, f0, f1, inv_h, shapes, out):
    """out[p, a] = sum_face w_p(face) f_a[face] for the faces normal to each axis a (flat, C
    order), one pass over the particles with each particle's stencils computed once per axis.
    The same weights and order of additions as ``gather_kernel`` per layout, so the same values
    bit for bit."""
    for p in range(pos.shape[0]):
        _, fx, fy = _samples_2d(pos[p], inv_h, shapes)
        out[p, 0] = _dot4(fx, f0)
        out[p, 1] = _dot4(fy, f1)


@nb.njit(cache=True)
def gather_faces_kernel_3d(pos, f0, f1, f2, inv_h, shapes, out):
    """``gather_faces_kernel_2d`` in 3D."""
    for p in range(pos.shape[0]):
        _, fx, fy, fz = _samples_3d(pos[p], inv_h, shapes)
        out[p, 0] = _dot8(fx, f0)
        out[p, 1] = _dot8(fy, f1)
        out[p, 2] = _dot8(fz, f2)


@nb.njit(cache=True, inline="always")
def _samples_one(x, inv_h, shape, node):
    """The per-axis stencils of one layout (node flags per axis; z repeats y in 2D): the
    arguments of ``_square`` / ``_cube``."""
    x0, x1, fx = _axis_stencil(x[0], inv_h, shape[0], node[0])
    y0, y1, fy = _axis_stencil(x[1], inv_h, shape[1], node[1])
    z0, z1, fz = _axis_stencil(x[-1], inv_h, shape[-1], node[-1])
    return x0, x1, fx, y0, y1, fy, z0, z1, fz


@nb.njit(cache=True)
def scatter_one_kernel(pos, values, inv_h, shape, node, out):
    """``scatter_kernel`` of one value per particle into the flat array out (+=): the same
    weights and order of additions, so the same sums bit for bit."""
    three = pos.shape[1] == 3
    for p in range(pos.shape[0]):
        x0, x1, fx, y0, y1, fy, z0, z1, fz = _samples_one(pos[p], inv_h, shape, node)
        if three:
            _add8(_cube(x0, x1, fx, y0, y1, fy, z0, z1, fz, shape[1], shape[-1]), out, values[p])
        else:
            _add4(_square(x0, x1, fx, y0, y1, fy, shape[1]), out, values[p])


@nb.njit(cache=True)
def gather_one_kernel(pos, field, inv_h, shape, node, out):
    """``gather_kernel`` of one flat field: out[p] = sum_cell w_p(cell) field[cell], the same
    weights and order of additions, so the same values bit for bit."""
    three = pos.shape[1] == 3
    for p in range(pos.shape[0]):
        x0, x1, fx, y0, y1, fy, z0, z1, fz = _samples_one(pos[p], inv_h, shape, node)
        if three:
            out[p] = _dot8(_cube(x0, x1, fx, y0, y1, fy, z0, z1, fz, shape[1], shape[-1]), field)
        else:
            out[p] = _dot4(_square(x0, x1, fx, y0, y1, fy, shape[1]), field)


@nb.njit(cache=True, inline="always")
def _add_columns(samples, out, values, p):
    """out[k, i_c] += w_c values[p, k], corner by corner, then column by column."""
    idx, w = samples
    for c in range(len(idx)):
        for k in range(out.shape[0]):
            out[k, idx[c]] += w[c] * values[p, k]


@nb.njit(cache=True, inline="always")
def _dot_columns(samples, fields, out, p):
    """out[p, k] += w_c fields[k, i_c], corner by corner, then column by column."""
    idx, w = samples
    for c in range(len(idx)):
        for k in range(fields.shape[0]):
            out[p, k] += w[c] * fields[k, idx[c]]


@nb.njit(cache=True)
def scatter_kernel(pos, values, inv_h, shape, node):
    """out[k, cell] = sum_p w_p(cell) values[p, k] (cells in C order; the samples of
    ``_square`` / ``_cube`` on the layout of shape ``shape`` and node flags ``node``)."""
    out = np.zeros((values.shape[1], np.prod(shape)))
    three = pos.shape[1] == 3
    for p in range(pos.shape[0]):
        x0, x1, fx, y0, y1, fy, z0, z1, fz = _samples_one(pos[p], inv_h, shape, node)
        if three:
            _add_columns(_cube(x0, x1, fx, y0, y1, fy, z0, z1, fz, shape[1], shape[-1]), out,
                         values, p)
        else:
            _add_columns(_square(x0, x1, fx, y0, y1, fy, shape[1]), out, values, p)
    return out


@nb.njit(cache=True)
def gather_kernel(pos, fields, inv_h, shape, node):
    """out[p, k] = sum_cell w_p(cell) fields[k, cell] (the samples of ``scatter_kernel``)."""
    out = np.zeros((pos.shape[0], fields.shape[0]))
    three = pos.shape[1] == 3
    for p in range(pos.shape[0]):
        x0, x1, fx, y0, y1, fy, z0, z1, fz = _samples_one(pos[p], inv_h, shape, node)
        if three:
            _dot_columns(_cube(x0, x1, fx, y0, y1, fy, z0, z1, fz, shape[1], shape[-1]), fields,
                         out, p)
        else:
            _dot_columns(_square(x0, x1, fx, y0, y1, fy, shape[1]), fields, out, p)
    return out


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
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    if values.ndim == 1:
        out = np.zeros(tuple(shape))
        scatter_one_kernel(pos, np.ascontiguousarray(values, dtype=np.float64),
                           1.0 / grid.cell_size, shape, node, out.reshape(-1))
        return out
    vals = values.reshape(len(values), -1).astype(np.float64, copy=False)
    out = scatter_kernel(pos, vals, 1.0 / grid.cell_size, shape, node)
    return out.reshape((vals.shape[1], *shape))


def gather(grid: Grid, pos: np.ndarray, fields, face_axis: int | None = None) -> np.ndarray:
    """Interpolate one field, or a list of fields of one layout, to the particles: (N,) or (N, k)."""
    single = isinstance(fields, np.ndarray)
    shape, node = _layout(grid, face_axis)
    if single:
        out = np.empty(len(pos))
        gather_one_kernel(np.ascontiguousarray(pos, dtype=np.float64),
                          np.ascontiguousarray(fields, dtype=np.float64).reshape(-1),
                          1.0 / grid.cell_size, shape, node, out)
        return out
    stack = np.stack(list(fields)).reshape(len(fields), -1)
    return gather_kernel(pos, np.ascontiguousarray(stack), 1.0 / grid.cell_size, shape, node)


def gather_face_vector(grid: Grid, pos: np.ndarray, face_fields: list[np.ndarray]) -> np.ndarray:
    """Interpolate a face-staggered vector field (one array per axis) to particles: (N, d)."""
    return gather_face_vectors(grid, pos, face_fields)[0]


def gather_face_vectors(grid: Grid, pos: np.ndarray, *face_vectors: list[np.ndarray]):
    """``gather_face_vector`` of several face-staggered vector fields: a tuple of (N, d) arrays,
    equal bit for bit to ``gather`` of each component (``gather_faces_kernel_2d`` / ``_3d``,
    one pass over the particles per field)."""
    d = grid.dim
    shapes = _layout_shapes(grid)
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    kernel = gather_faces_kernel_2d if d == 2 else gather_faces_kernel_3d
    out = []
    for fv in face_vectors:
        flat = [np.ascontiguousarray(fv[a], dtype=np.float64).ravel() for a in range(d)]
        vec = np.empty((len(pos), d))
        kernel(pos, *flat, 1.0 / grid.cell_size, shapes, vec)
        out.append(vec)
    return tuple(out)


def _layout_shapes(grid: Grid) -> np.ndarray:
    """The cells' shape, then the faces' per axis: the ``shapes`` of the one-pass kernels."""
    return np.array([grid.shape] + [grid.face_shape(a) for a in range(grid.dim)], np.int64)


def splat(grid: Grid, pos: np.ndarray, mass: np.ndarray, vel: np.ndarray):
    """Cell mass and, per axis, face mass and face momentum of the particles in one pass
    (``splat_kernel_2d`` / ``_3d``): (cell mass array, [face mass per axis], [face momentum per
    axis]); the same values as ``scatter(grid, pos, mass)`` and ``scatter(grid, pos, [m, m v_a],
    a)``."""
    d = grid.dim
    cell = np.zeros(grid.shape)
    mass_f = [np.zeros(grid.face_shape(a)) for a in range(d)]
    mom_f = [np.zeros(grid.face_shape(a)) for a in range(d)]
    as_f64 = [np.ascontiguousarray(a, dtype=np.float64) for a in (pos, mass, vel)]
    kernel = splat_kernel_2d if d == 2 else splat_kernel_3d
    kernel(*as_f64, 1.0 / grid.cell_size, _layout_shapes(grid), cell.reshape(-1),
           *[f.reshape(-1) for f in mass_f], *[f.reshape(-1) for f in mom_f])
    return cell, mass_f, mom_f
