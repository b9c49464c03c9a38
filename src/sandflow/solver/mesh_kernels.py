"""Numba kernels of the mesh geometry (``mesh_geometry``): the ray-parity inside test on a
lattice and the signed-distance grid of a closed triangle mesh.

Signed distance on the nodes of a grid (in the manner of Bridson's makelevelset3): the exact
distance to the nearest triangle for the nodes within ``band`` nodes of a triangle's bounding
box: exact for the nodes within ``band`` node spacings of the surface (the band); every other
node takes the exact distance to the nearest triangle of its nearest band node (a Euclidean distance transform, scipy.ndimage, finds that node), which is
exact or very nearly so; the sign from the lattice parity. The work is
O(triangles x band^3 + nodes), not triangles x nodes.
"""
from __future__ import annotations

import numba as nb
import numpy as np

RAY_OFFSET = (1.1415926535e-6, 0.7182818284e-6)
"""Offsets of the parity rays from the lattice columns (fractions of the spacing in x, y):
irrational-looking, so that no ray passes exactly through a mesh edge or vertex."""


@nb.njit(cache=True)
def _orient2(ax, ay, bx, by, px, py):
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)


@nb.njit(cache=True)
def lattice_parity(V, F, origin, spacing, shape, dx, dy):
    """Inside (bool, shape) for the lattice nodes origin + (i, j, k) spacing: parity of the
    crossings of the ray from each node in -z (x, y offset by dx, dy) with the triangles (for a
    closed surface the same as in +z); counted per column: a crossing toggles every node above it."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    flip = np.zeros((nx, ny, nz + 1), np.uint8)
    for t in range(F.shape[0]):
        a, b, c = F[t, 0], F[t, 1], F[t, 2]
        ax, ay, az = V[a, 0], V[a, 1], V[a, 2]
        bx, by, bz = V[b, 0], V[b, 1], V[b, 2]
        cx, cy, cz = V[c, 0], V[c, 1], V[c, 2]
        i0 = max(0, int(np.ceil((min(ax, bx, cx) - origin[0]) / spacing - dx)))
        i1 = min(nx - 1, int(np.floor((max(ax, bx, cx) - origin[0]) / spacing - dx)))
        j0 = max(0, int(np.ceil((min(ay, by, cy) - origin[1]) / spacing - dy)))
        j1 = min(ny - 1, int(np.floor((max(ay, by, cy) - origin[1]) / spacing - dy)))
        for i in range(i0, i1 + 1):
            px = origin[0] + (i + dx) * spacing
            for j in range(j0, j1 + 1):
                py = origin[1] + (j + dy) * spacing
                w0 = _orient2(bx, by, cx, cy, px, py)
                w1 = _orient2(cx, cy, ax, ay, px, py)
                w2 = _orient2(ax, ay, bx, by, px, py)
                if not ((w0 > 0 and w1 > 0 and w2 > 0) or (w0 < 0 and w1 < 0 and w2 < 0)):
                    continue
                z = (w0 * az + w1 * bz + w2 * cz) / (w0 + w1 + w2)
                k = int(np.ceil((z - origin[2]) / spacing))
                if k < 0:
                    k = 0
                if k <= nz:
                    flip[i, j, k] ^= 1
    out = np.zeros((nx, ny, nz), np.bool_)
    for i in range(nx):
        for j in range(ny):
            s = 0
            for k in range(nz):
                s ^= flip[i, j, k]
                out[i, j, k] = s == 1
    return out


@nb.njit(cache=True)
def point_triangle_distance(px, py, pz, V, F, t):
    """Distance from the point to triangle t (closest point by Voronoi regions)."""
    a, b, c = F[t, 0], F[t, 1], F[t, 2]
    abx, aby, abz = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1], V[b, 2] - V[a, 2]
    acx, acy, acz = V[c, 0] - V[a, 0], V[c, 1] - V[a, 1], V[c, 2] - V[a, 2]
    apx, apy, apz = px - V[a, 0], py - V[a, 1], pz - V[a, 2]
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0 and d2 <= 0:
        qx, qy, qz = V[a, 0], V[a, 1], V[a, 2]
    else:
        bpx, bpy, bpz = px - V[b, 0], py - V[b, 1], pz - V[b, 2]
        d3 = abx * bpx + aby * bpy + abz * bpz
        d4 = acx * bpx + acy * bpy + acz * bpz
        cpx, cpy, cpz = px - V[c, 0], py - V[c, 1], pz - V[c, 2]
        d5 = abx * cpx + aby * cpy + abz * cpz
        d6 = acx * cpx + acy * cpy + acz * cpz
        vc = d1 * d4 - d3 * d2
        vb = d5 * d2 - d1 * d6
        va = d3 * d6 - d5 * d4
        if d3 >= 0 and d4 <= d3:
            qx, qy, qz = V[b, 0], V[b, 1], V[b, 2]
        elif d6 >= 0 and d5 <= d6:
            qx, qy, qz = V[c, 0], V[c, 1], V[c, 2]
        elif vc <= 0 and d1 >= 0 and d3 <= 0:
            s = d1 / (d1 - d3)
            qx, qy, qz = V[a, 0] + s * abx, V[a, 1] + s * aby, V[a, 2] + s * abz
        elif vb <= 0 and d2 >= 0 and d6 <= 0:
            s = d2 / (d2 - d6)
            qx, qy, qz = V[a, 0] + s * acx, V[a, 1] + s * acy, V[a, 2] + s * acz
        elif va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
            s = (d4 - d3) / ((d4 - d3) + (d5 - d6))
            qx = V[b, 0] + s * (V[c, 0] - V[b, 0])
            qy = V[b, 1] + s * (V[c, 1] - V[b, 1])
            qz = V[b, 2] + s * (V[c, 2] - V[b, 2])
        else:
            den = va + vb + vc
            v, w = vb / den, vc / den
            qx = V[a, 0] + v * abx + w * acx
            qy = V[a, 1] + v * aby + w * acy
            qz = V[a, 2] + v * abz + w * acz
    return np.sqrt((px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2)


@nb.njit(cache=True)
def _from_nearest(dist, closest, far_idx, near_idx, V, F, origin, spacing):
    """Each far node (flat index) takes the exact distance to the nearest triangle of its
    nearest band node (flat index)."""
    nx, ny, nz = dist.shape
    flat_d = dist.reshape(-1)
    flat_c = closest.reshape(-1)
    for n in range(far_idx.shape[0]):
        f = far_idx[n]
        t = flat_c[near_idx[n]]
        i, rem = f // (ny * nz), f % (ny * nz)
        j, k = rem // nz, rem % nz
        flat_d[f] = point_triangle_distance(origin[0] + i * spacing, origin[1] + j * spacing,
                                            origin[2] + k * spacing, V, F, t)
        flat_c[f] = t


@nb.njit(cache=True)
def unsigned_distance(V, F, origin, spacing, shape, band):
    """Distance [m] from each node origin + (i, j, k) spacing to the mesh (see the module)."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    dist = np.full((nx, ny, nz), np.inf)
    closest = np.full((nx, ny, nz), -1, np.int64)
    for t in range(F.shape[0]):
        lo = np.empty(3, np.int64)
        hi = np.empty(3, np.int64)
        for a in range(3):
            m0 = min(V[F[t, 0], a], V[F[t, 1], a], V[F[t, 2], a])
            m1 = max(V[F[t, 0], a], V[F[t, 1], a], V[F[t, 2], a])
            lo[a] = max(0, int(np.floor((m0 - origin[a]) / spacing)) - band)
            hi[a] = min(shape[a] - 1, int(np.ceil((m1 - origin[a]) / spacing)) + band)
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for k in range(lo[2], hi[2] + 1):
                    d = point_triangle_distance(origin[0] + i * spacing, origin[1] + j * spacing,
                                                origin[2] + k * spacing, V, F, t)
                    if d < dist[i, j, k]:
                        dist[i, j, k] = d
                        closest[i, j, k] = t
    return dist, closest


def inside_lattice(V, F, origin, spacing, shape) -> np.ndarray:
    """``lattice_parity`` with the standard ray offsets (bool array of ``shape``)."""
    return lattice_parity(np.ascontiguousarray(V, np.float64), np.ascontiguousarray(F, np.int64),
                          np.asarray(origin, np.float64), float(spacing),
                          np.asarray(shape, np.int64), *RAY_OFFSET)


def signed_distance_grid(V, F, origin, spacing, shape, band: int = 4) -> np.ndarray:
    """Signed distance [m] on the nodes (negative inside), (shape)."""
    V = np.ascontiguousarray(V, np.float64)
    F = np.ascontiguousarray(F, np.int64)
    origin = np.asarray(origin, np.float64)
    shp = np.asarray(shape, np.int64)
    dist, closest = unsigned_distance(V, F, origin, float(spacing), shp, int(band))
    # a node within band spacings of the surface lies within band nodes of the bounding box of
    # the triangle nearest to it, so its distance is exact; the others may have met only a
    # farther triangle
    far = dist > band * spacing
    if far.any() and (~far).any():
        from scipy.ndimage import distance_transform_edt
        near = distance_transform_edt(far, return_distances=False, return_indices=True)
        far_idx = np.flatnonzero(far)
        near_idx = np.ravel_multi_index(tuple(a.reshape(-1)[far_idx] for a in near), far.shape)
        _from_nearest(dist, closest, far_idx, near_idx.astype(np.int64), V, F, origin,
                      float(spacing))
    inside = lattice_parity(V, F, origin, float(spacing), shp, *RAY_OFFSET)
    return np.where(inside, -dist, dist)
