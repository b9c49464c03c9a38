"""Colliders: static boxes (signed distance and grid voxelisation), moving (kinematic)
colliders, and particle push-out.

Static box colliders are snapped to the cell faces nearest to their corners: the cells inside
the snapped box are solid, and particles are pushed out of the same snapped box, so the
grid's walls and the particles' walls coincide.

Moving colliders (``MovingCollider``: a box or a sphere on a prescribed path) are kinematic
rigid bodies: bodies of infinite mass (M^-1 = 0) whose velocity is prescribed, not integrated
from forces. In the coupling (``coupling``) they add nothing to K = rho h^d B M^-1 B^T, but their
volume-fraction flux (dt/h) B V enters the constraint phi + phi_s <= 1 and the friction energy,
so they push and drag the sand, and the sand cannot push them back. Sphere colliders are always
handled this way (a sphere is not voxelised), moving or not.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bodies import RigidBody, Shape
from .grid import Grid


@dataclass(frozen=True)
class BoxCollider:
    """Axis-aligned static box [min, max] [m]."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]

    def snapped(self, grid: Grid) -> "BoxCollider":
        h = grid.cell_size
        lo = np.clip(np.round(np.asarray(self.lo) / h), 0, grid.shape) * h
        hi = np.clip(np.round(np.asarray(self.hi) / h), 0, grid.shape) * h
        return BoxCollider(tuple(lo), tuple(hi))

    def signed_distance(self, x: np.ndarray) -> np.ndarray:
        """Signed distance [m], negative inside."""
        lo, hi = np.asarray(self.lo), np.asarray(self.hi)
        c, half = (lo + hi) / 2, (hi - lo) / 2
        q = np.abs(x - c) - half
        outside = np.linalg.norm(np.maximum(q, 0), axis=-1)
        inside = np.minimum(q.max(axis=-1), 0)
        return outside + inside

    def centre(self, t: float = 0.0) -> np.ndarray:
        """Centre of the box as written in the scene [m] (it does not move)."""
        return 0.5 * (np.asarray(self.lo, float) + np.asarray(self.hi, float))

    moves = False

    def record(self) -> dict:
        """The collider's scene keys, for the run's effective scene record."""
        return {"min": self.lo, "max": self.hi}


@dataclass(frozen=True)
class MovingCollider:
    """A kinematic box or sphere whose centre follows a prescribed path (no rotation).

    shape: "box" or "sphere". half: half extents [m] (box); radius [m] (sphere).
    Path, one of:
    - constant velocity: c(t) = start + velocity t, velocity [m/s];
    - keyframes: rows (t_k, c_k) [s, m], t_k strictly increasing; c(t) is piecewise linear
      between them and holds the first position before t_0 and the last one after t_K.
    """

    shape: Shape
    start: tuple[float, ...]
    half: tuple[float, ...] | None = None
    radius: float = 0.0
    velocity: tuple[float, ...] | None = None
    keyframes: tuple[tuple[float, ...], ...] | None = None

    def __post_init__(self):
        object.__setattr__(self, "shape", Shape(self.shape))

    @property
    def dim(self) -> int:
        return len(self.start)

    @property
    def moves(self) -> bool:
        if self.keyframes is not None:
            pos = np.asarray(self.keyframes, float)[:, 1:]
            return bool(np.any(pos != pos[0]))
        return self.velocity is not None and any(c != 0 for c in self.velocity)

    def centre(self, t: float) -> np.ndarray:
        """Prescribed centre c(t) [m]."""
        if self.keyframes is not None:
            k = np.asarray(self.keyframes, float)
            return np.array([np.interp(t, k[:, 0], k[:, 1 + a]) for a in range(self.dim)])
        c = np.asarray(self.start, float)
        if self.velocity is None:
            return c
        return c + np.asarray(self.velocity, float) * t

    def max_speed(self, t0: float, t1: float) -> float:
        """Largest L1 speed |c'|_1 [m/s] on the path between t0 and t1."""
        if self.keyframes is None:
            return float(np.abs(self.velocity).sum()) if self.velocity is not None else 0.0
        k = np.asarray(self.keyframes, float)
        speed = 0.0
        for a, b in zip(k[:-1], k[1:]):
            if b[0] > t0 and a[0] < t1:
                speed = max(speed, float(np.abs(b[1:] - a[1:]).sum() / (b[0] - a[0])))
        return speed

    def extent(self) -> float:
        """Radius of a sphere bounding the collider [m]."""
        return self.radius if self.shape == Shape.SPHERE else float(np.linalg.norm(self.half))

    @property
    def lo(self) -> tuple[float, ...]:
        """Low corner of its bounding box at t = 0 [m]."""
        half = self.radius if self.shape == Shape.SPHERE else np.asarray(self.half)
        return tuple(self.centre(0.0) - half)

    @property
    def hi(self) -> tuple[float, ...]:
        """High corner of its bounding box at t = 0 [m]."""
        half = self.radius if self.shape == Shape.SPHERE else np.asarray(self.half)
        return tuple(self.centre(0.0) + half)

    def snapped(self, grid: Grid) -> BoxCollider:
        """Its bounding box at t = 0 (moving colliders are not snapped to the grid)."""
        return BoxCollider(self.lo, self.hi)

    def body(self, t: float, dt: float) -> RigidBody:
        """The kinematic rigid body for the step [t, t + dt]: at c(t), with the step's mean
        velocity (c(t + dt) - c(t)) / dt, so that integrating it over the step lands exactly on
        the path; infinite mass (M^-1 = 0)."""
        c0, c1 = self.centre(t), self.centre(t + dt)
        v = (c1 - c0) / dt if dt > 0 else np.zeros(self.dim)
        half = None if self.half is None else np.asarray(self.half, float)
        return RigidBody(self.shape, np.inf, c0, v, radius=self.radius, half=half)

    def record(self) -> dict:
        """The collider's scene keys, for the run's effective scene record."""
        rec = {"shape": self.shape, "start": self.start}
        if self.shape == Shape.BOX:
            rec["size"] = tuple(2 * h for h in self.half)
        else:
            rec["radius"] = self.radius
        if self.velocity is not None:
            rec["velocity"] = self.velocity
        if self.keyframes is not None:
            rec["keyframes"] = self.keyframes
        return rec


def solid_cells(grid: Grid, colliders) -> np.ndarray:
    """Cells whose centre lies inside a (snapped) static collider."""
    centres = grid.cell_centres().reshape(-1, grid.dim)
    solid = np.zeros(len(centres), bool)
    for col in colliders:
        solid |= col.snapped(grid).signed_distance(centres) < 0
    return solid.reshape(grid.shape)


def push_out(grid: Grid, colliders, x: np.ndarray, v: np.ndarray, margin: float = 1e-6):
    """Move particles that are inside a collider or outside the domain back to the nearest
    surface (in place), and remove the velocity component pointing into it."""
    h = grid.cell_size
    eps = margin * h
    size = grid.size
    low, high = x < eps, x > size - eps
    x[:] = np.clip(x, eps, size - eps)
    v[low & (v < 0)] = 0.0
    v[high & (v > 0)] = 0.0
    for col in colliders:
        box = col.snapped(grid)
        lo, hi = np.asarray(box.lo), np.asarray(box.hi)
        inside = np.all((x > lo) & (x < hi), axis=1)
        if not inside.any():
            continue
        xi = x[inside]
        dist = np.concatenate([xi - lo, hi - xi], axis=1)      # to each of the 2d faces
        face = np.argmin(dist, axis=1)
        axis = face % grid.dim
        to_high = face >= grid.dim
        rows = np.arange(len(xi))
        xi[rows, axis] = np.where(to_high, hi[axis] + eps, lo[axis] - eps)
        vi = v[inside]
        vn = vi[rows, axis]
        vi[rows, axis] = np.where(to_high, np.maximum(vn, 0), np.minimum(vn, 0))
        x[inside], v[inside] = xi, vi
