"""Colliders: static boxes (signed distance and grid voxelisation), moving (kinematic)
colliders, translating and turning (their paths: ``kinematics``), and particle push-out.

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
from .kinematics import Path, PathBody, rotation_matrix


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
    """A kinematic box or sphere on a prescribed path, translating and turning
    (``kinematics.Path``).

    shape: "box" or "sphere". half: half extents [m] (box, in its own axes); radius [m] (sphere).
    Path, one of:
    - constant rates: velocity [m/s] and / or angular_velocity [rad/s] (2D: a number; 3D: a
      world vector) about pivot [m] (default: the centre ``start``): c(t) = start + velocity t
      without rotation;
    - keyframes: rows (t_k, c_k[, orientation_k]) [s, m, deg (2D) or quaternion (3D)], t_k
      strictly increasing; the centre is piecewise linear between them, the orientation slerped,
      and both hold the first pose before t_0 and the last one after t_K.
    """

    shape: Shape
    start: tuple[float, ...]
    half: tuple[float, ...] | None = None
    radius: float = 0.0
    velocity: tuple[float, ...] | None = None
    keyframes: tuple[tuple[float, ...], ...] | None = None
    angular_velocity: float | tuple[float, ...] | None = None
    pivot: tuple[float, ...] | None = None

    def __post_init__(self):
        object.__setattr__(self, "shape", Shape(self.shape))

    @property
    def path(self) -> Path:
        return Path(self.start, self.velocity, self.angular_velocity, self.pivot, self.keyframes)

    @property
    def dim(self) -> int:
        return len(self.start)

    @property
    def moves(self) -> bool:
        return self.path.moves

    @property
    def rotates(self) -> bool:
        """Whether its orientation ever leaves the scene's axes (frames then hold collider_q)."""
        return self.path.rotates

    def centre(self, t: float) -> np.ndarray:
        """Prescribed centre c(t) [m]."""
        return self.path.centre(t)

    def orientation(self, t: float):
        """Prescribed orientation at t: angle [rad] (2D) or unit quaternion (w, x, y, z) (3D)."""
        return self.path.orientation(t)

    def max_speed(self, t0: float, t1: float) -> float:
        """Largest L1 speed [m/s] of its points on the path between t0 and t1 (the centre's,
        |c'|_1, when it does not turn)."""
        return self.path.max_speed(t0, t1, self.extent())

    def extent(self) -> float:
        """Radius of a sphere bounding the collider [m]."""
        return self.radius if self.shape == Shape.SPHERE else float(np.linalg.norm(self.half))

    def reach(self, t: float) -> np.ndarray:
        """Half extents [m] of its axis-aligned bounding box at t (a turned box: |R| half)."""
        if self.shape == Shape.SPHERE:
            return np.full(self.dim, self.radius)
        half = np.asarray(self.half, float)
        if not self.rotates:
            return half
        return np.abs(rotation_matrix(self.orientation(t), self.dim)) @ half

    @property
    def lo(self) -> tuple[float, ...]:
        """Low corner of its bounding box at t = 0 [m]."""
        return tuple(self.centre(0.0) - self.reach(0.0))

    @property
    def hi(self) -> tuple[float, ...]:
        """High corner of its bounding box at t = 0 [m]."""
        return tuple(self.centre(0.0) + self.reach(0.0))

    def snapped(self, grid: Grid) -> BoxCollider:
        """Its bounding box at t = 0 (moving colliders are not snapped to the grid)."""
        return BoxCollider(self.lo, self.hi)

    def body(self, t: float, dt: float) -> RigidBody:
        """The kinematic rigid body for the step [t, t + dt]: at its pose at t, with the step's
        mean velocity (c(t + dt) - c(t)) / dt and (turning) the mean angular velocity, so that
        the step lands on the path (a turning one exactly: ``kinematics.PathBody``); infinite
        mass (M^-1 = 0)."""
        half = None if self.half is None else np.asarray(self.half, float)
        return self.path_body(t, dt, RigidBody, PathBody, radius=self.radius, half=half)

    def path_body(self, t: float, dt: float, still, turning, **shape) -> RigidBody:
        """``body``'s motion for a body class: ``still(shape, inf, c(t), v, **shape)`` when it
        does not turn, else ``turning(...)`` (a ``PathBody``) with the orientation at t, the
        mean angular velocity and the exact pose at t + dt as its ``end``."""
        if not self.rotates:
            c0, c1 = self.centre(t), self.centre(t + dt)
            v = (c1 - c0) / dt if dt > 0 else np.zeros(self.dim)
            return still(self.shape, np.inf, c0, v, **shape)
        c0, o0, v, w, c1, o1 = self.path.step_motion(t, dt)
        body = turning(self.shape, np.inf, c0, v, orientation=o0, omega=w, **shape)
        body.end = (c1, o1)
        return body

    def path_record(self) -> dict:
        """The path's scene keys (those given), for the run's effective scene record."""
        keys = {"velocity": self.velocity, "keyframes": self.keyframes,
                "angular_velocity": self.angular_velocity, "pivot": self.pivot}
        return {k: v for k, v in keys.items() if v is not None}

    def record(self) -> dict:
        """The collider's scene keys, for the run's effective scene record."""
        rec = {"shape": self.shape, "start": self.start}
        if self.shape == Shape.BOX:
            rec["size"] = tuple(2 * h for h in self.half)
        else:
            rec["radius"] = self.radius
        return {**rec, **self.path_record()}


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
    if x.dtype == np.float64 and v.dtype == np.float64 and x.shape == v.shape and x.ndim == 2:
        from .contact_kernels import push_into_domain   # Numba: not at the parser's import
        push_into_domain(x, v, eps, np.asarray(grid.size, dtype=np.float64) - eps)
    else:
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
