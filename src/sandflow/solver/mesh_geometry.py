"""Closed triangle meshes (3D) and sampled signed-distance grids (2D and 3D).

A mesh is (V, F): vertices (n, 3) [m] and triangles (m, 3) of vertex indices. ``check_mesh``
is the validity a scene needs, in NumPy only (the scene parser calls it; no Numba):

- every vertex finite, every index in range, at least 4 triangles;
- watertight: exact duplicate vertices are merged first (STL stores a triangle soup) and
  triangles that repeat a vertex dropped; then every edge must be shared by exactly two
  triangles that traverse it in opposite directions (a closed, consistently oriented,
  edge-manifold surface: the condition under which the ray-parity inside test below is the
  winding number, 0 or 1). A hole, a dangling or a flipped triangle, or a non-manifold edge
  (three triangles on one edge) fails it, naming one such edge;
- enclosed volume > 0 (a flat or zero-area mesh fails); a mesh wound inwards (negative volume)
  is turned around.

Inside test (``mesh_kernels.lattice_parity``): the parity of the crossings of a ray in +z with
the triangles, counted for whole lattice columns at once; the rays are offset by a tiny
irrational fraction of the lattice spacing so that they never pass exactly through an edge or
a vertex of the mesh. For a watertight mesh (as checked) this is the winding number.

``SDFGrid`` holds a signed distance (negative inside) sampled on the nodes of a regular grid
in the shape's own frame, interpolated multilinearly; outside the grid, the value at the
nearest grid point plus the distance to it (the grid extends past the shape, so positive).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_FACES = 2_000_000
"""Largest mesh accepted (triangles)."""


def quaternion_matrix(q) -> np.ndarray:
    """Rotation matrix of the quaternion (w, x, y, z) (normalised here)."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def place(vertices: np.ndarray, scale=1.0, rotation=(1.0, 0.0, 0.0, 0.0),
          translate=(0.0, 0.0, 0.0)) -> np.ndarray:
    """x_world = R(rotation) (scale * x) + translate; scale a number or a 3-vector [-]."""
    v = np.asarray(vertices, float) * np.asarray(scale, float)
    return v @ quaternion_matrix(rotation).T + np.asarray(translate, float)


def signed_volume(V: np.ndarray, F: np.ndarray) -> float:
    """Enclosed volume [m^3] by the divergence theorem (> 0 for outward-wound triangles)."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.sum(a * np.cross(b, c)) / 6.0)


def closed_mesh(V, F) -> tuple[np.ndarray, np.ndarray, str | None]:
    """(V, F, problem): the mesh with exact duplicate vertices merged, faces repeating a vertex
    dropped and wound outwards, and what makes it unusable (None if nothing); see the module
    docstring."""
    V = np.asarray(V, float)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) == 0:
        return V, F, "it has no vertices"
    if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        return V, F, "it has no triangles"
    if len(F) > MAX_FACES:
        return V, F, f"it has {len(F):,} triangles; at most {MAX_FACES:,} are accepted"
    if not np.isfinite(V).all():
        i = int(np.argmax(~np.isfinite(V).all(axis=1)))
        return V, F, f"vertex {i + 1} is not finite ({V[i].tolist()})"
    if not np.issubdtype(F.dtype, np.integer) or F.min() < 0 or F.max() >= len(V):
        return V, F, "a triangle names a vertex that does not exist"
    V, inverse = np.unique(V, axis=0, return_inverse=True)
    F = inverse.reshape(-1)[F].astype(np.int64)
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    if len(F) < 4:
        return V, F, "it has fewer than 4 non-degenerate triangles (not a closed surface)"
    n = np.int64(len(V))
    heads, tails = F.reshape(-1), np.roll(F, -1, axis=1).reshape(-1)
    directed = heads * n + tails
    uniq, counts = np.unique(directed, return_counts=True)
    if np.any(counts > 1):
        e = int(uniq[np.argmax(counts > 1)])
        return V, F, (f"it is not a closed, consistently oriented surface: edge "
                      f"{V[e // n].round(6).tolist()} - {V[e % n].round(6).tolist()} is traversed "
                      f"twice the same way (a flipped or repeated triangle, or a non-manifold edge)")
    reverse = tails * n + heads
    missing = ~np.isin(reverse, uniq)
    if missing.any():
        k = int(np.argmax(missing))
        return V, F, (f"it is not closed (not watertight): edge {V[heads[k]].round(6).tolist()} - "
                      f"{V[tails[k]].round(6).tolist()} belongs to one triangle only (a hole)")
    vol = signed_volume(V, F)
    extent = float(np.ptp(V, axis=0).max())
    if not abs(vol) > 1e-12 * extent**3 or extent == 0:
        return V, F, "it encloses no volume (a flat or degenerate mesh)"
    if vol < 0:
        F = F[:, ::-1].copy()
    return V, np.ascontiguousarray(F), None


@dataclass
class SDFGrid:
    """A signed distance [m] sampled on grid nodes origin + i * spacing (values: one entry per
    node, shape n_1 x ... x n_d), negative inside; multilinear between the nodes."""

    origin: np.ndarray
    spacing: float
    values: np.ndarray

    @property
    def dim(self) -> int:
        return self.values.ndim

    def sample(self, points: np.ndarray) -> np.ndarray:
        """The interpolated signed distance at points (N, d) [m]."""
        p = np.asarray(points, float).reshape(-1, self.dim)
        shape = np.asarray(self.values.shape)
        top = self.origin + (shape - 1) * self.spacing
        q = np.clip(p, self.origin, top)
        beyond = np.linalg.norm(p - q, axis=1)
        u = (q - self.origin) / self.spacing
        i = np.clip(np.floor(u).astype(np.int64), 0, shape - 2)
        f = u - i
        out = np.zeros(len(p))
        for corner in range(1 << self.dim):
            bits = [(corner >> a) & 1 for a in range(self.dim)]
            w = np.ones(len(p))
            idx = []
            for a, bit in enumerate(bits):
                w *= f[:, a] if bit else 1.0 - f[:, a]
                idx.append(i[:, a] + bit)
            out += w * self.values[tuple(idx)]
        return out + beyond

    def gradient(self, points: np.ndarray) -> np.ndarray:
        """Central differences of ``sample`` (step: half a node spacing), (N, d)."""
        p = np.asarray(points, float).reshape(-1, self.dim)
        eps = 0.5 * self.spacing
        out = np.empty_like(p)
        for a in range(self.dim):
            e = np.zeros(self.dim)
            e[a] = eps
            out[:, a] = (self.sample(p + e) - self.sample(p - e)) / (2 * eps)
        return out


def node_grid(lo, hi, spacing: float, pad: int):
    """Origin and node counts of a grid of the given spacing covering [lo, hi] with ``pad``
    extra nodes on every side."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    origin = lo - pad * spacing
    n = np.ceil((hi - lo) / spacing).astype(int) + 2 * pad + 1
    return origin, tuple(int(k) for k in n)
