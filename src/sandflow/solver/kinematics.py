"""Prescribed rigid motion (translation and rotation) of kinematic colliders.

A pose is a centre c [m] and an orientation: an angle [rad] in 2D, a unit quaternion
(w, x, y, z) in 3D, the rotation from the shape's own frame (its axes) to the world's. Two kinds
of path (``Path``):

- constant rates: the shape turns at the angular velocity w [rad/s] (a scalar in 2D, a world
  vector in 3D) about a pivot p(t) = p0 + v t that moves with the velocity v [m/s]:
  R(t) = exp(t [w]x), c(t) = p(t) + R(t) (c0 - p0), orientation R(t) (from the axes at t = 0);
  without a pivot p0 = c0 and the shape turns about its own centre;
- keyframes: rows (t_k, c_k[, o_k]); the centre is piecewise linear in t, the orientation is
  interpolated by slerp (in 2D: the angle, linearly) between rows, and both hold their first
  value before t_0 and their last after t_K. Rows without an orientation keep the axes.

The step's rigid velocity field (``Path.step_motion``): the chord velocity of the centre
(c(t + dt) - c(t)) / dt and the angular velocity that turns the orientation at t into the one at
t + dt in dt (in 3D the rotation vector of q(t + dt) q(t)^-1, divided by dt); the sand feels
v + w x (x - c) on the faces the shape covers. A body moved by them lands on the path's pose
at t + dt (``PathBody`` sets it exactly, so rotation errors never accumulate).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bodies import RigidBody, quat_mul, quat_to_matrix

IDENTITY = (1.0, 0.0, 0.0, 0.0)
"""The quaternion of no rotation (w, x, y, z)."""


def quat_from_rotvec(r) -> np.ndarray:
    """The unit quaternion of the rotation by |r| [rad] about r / |r|."""
    r = np.asarray(r, float)
    angle = float(np.linalg.norm(r))
    if angle == 0.0:
        return np.array(IDENTITY)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * r / angle])


def rotvec_from_quat(q) -> np.ndarray:
    """The rotation vector (axis times angle in [0, pi] [rad]) of the unit quaternion q."""
    q = np.asarray(q, float)
    if q[0] < 0:
        q = -q
    s = float(np.linalg.norm(q[1:]))
    if s == 0.0:
        return np.zeros(3)
    return 2.0 * np.arctan2(s, q[0]) * q[1:] / s


def quat_conj(q) -> np.ndarray:
    """The inverse of a unit quaternion."""
    q = np.asarray(q, float)
    return np.array([q[0], -q[1], -q[2], -q[3]])


def slerp(q0, q1, s: float) -> np.ndarray:
    """Spherical linear interpolation from q0 (s = 0) to q1 (s = 1) along the shorter arc."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    dot = float(q0 @ q1)
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 1.0 - 1e-12:
        q = q0 + s * (q1 - q0)
    else:
        theta = np.arccos(min(dot, 1.0))
        q = (np.sin((1 - s) * theta) * q0 + np.sin(s * theta) * q1) / np.sin(theta)
    return q / np.linalg.norm(q)


def rotation_matrix(orientation, dim: int) -> np.ndarray:
    """The d x d rotation of an orientation (angle [rad] in 2D, quaternion in 3D)."""
    if dim == 2:
        c, s = np.cos(orientation), np.sin(orientation)
        return np.array([[c, -s], [s, c]])
    return quat_to_matrix(orientation)


def orientation_columns(dim: int) -> int:
    """Orientation entries of a keyframe row: 1 in 2D (angle [deg]), 4 in 3D (quaternion)."""
    return 1 if dim == 2 else 4


@dataclass(frozen=True)
class Path:
    """A prescribed rigid motion (module docstring).

    start: centre at t = 0 [m] (constant rates); velocity [m/s] or None; angular_velocity:
    [rad/s] (2D: a number; 3D: a 3-vector) or None; pivot: the point [m] at t = 0 it turns
    about, or None (the centre); keyframes: rows [t, c..., orientation...] (t [s], c [m], the
    orientation 2D: angle [deg], 3D: quaternion (w, x, y, z), optional in every row alike)."""

    start: tuple[float, ...]
    velocity: tuple[float, ...] | None = None
    angular_velocity: float | tuple[float, ...] | None = None
    pivot: tuple[float, ...] | None = None
    keyframes: tuple[tuple[float, ...], ...] | None = None

    @property
    def dim(self) -> int:
        return len(self.start)

    def _spin(self) -> np.ndarray | float | None:
        w = self.angular_velocity
        if w is None or not np.any(np.asarray(w, float) != 0):
            return None
        return float(w) if self.dim == 2 else np.asarray(w, float)

    @property
    def keyed_orientation(self) -> bool:
        """Keyframe rows that carry an orientation."""
        return (self.keyframes is not None
                and len(self.keyframes[0]) == 1 + self.dim + orientation_columns(self.dim))

    @property
    def rotates(self) -> bool:
        """Whether the orientation ever differs from the shape's axes."""
        if self._spin() is not None:
            return True
        if not self.keyed_orientation:
            return False
        o = np.asarray(self.keyframes, float)[:, 1 + self.dim:]
        if self.dim == 2:
            return bool(np.any(o != 0))
        return bool(np.any(np.abs(o[:, 0]) != np.linalg.norm(o, axis=1)))

    @property
    def moves(self) -> bool:
        """Whether the pose changes with time."""
        if self.keyframes is not None:
            k = np.asarray(self.keyframes, float)[:, 1:]
            return bool(np.any(k != k[0]))
        moving = self.velocity is not None and any(c != 0 for c in self.velocity)
        return moving or self._spin() is not None

    def centre(self, t: float) -> np.ndarray:
        """The centre c(t) [m]."""
        d = self.dim
        if self.keyframes is not None:
            k = np.asarray(self.keyframes, float)
            return np.array([np.interp(t, k[:, 0], k[:, 1 + a]) for a in range(d)])
        c = np.asarray(self.start, float)
        w = self._spin()
        if w is not None:
            p0 = c if self.pivot is None else np.asarray(self.pivot, float)
            rot = rotation_matrix(self.orientation(t), d)
            c = p0 + rot @ (c - p0)
        if self.velocity is None:
            return c
        return c + np.asarray(self.velocity, float) * t

    def orientation(self, t: float):
        """The orientation at t: angle [rad] (2D) or unit quaternion (3D)."""
        d = self.dim
        w = self._spin()
        if w is not None:
            return w * t if d == 2 else quat_from_rotvec(w * t)
        if not self.keyed_orientation:
            return 0.0 if d == 2 else np.array(IDENTITY)
        k = np.asarray(self.keyframes, float)
        times, o = k[:, 0], k[:, 1 + d:]
        if d == 2:
            return float(np.radians(np.interp(t, times, o[:, 0])))
        quats = o / np.linalg.norm(o, axis=1, keepdims=True)
        if t <= times[0]:
            return quats[0]
        if t >= times[-1]:
            return quats[-1]
        i = int(np.searchsorted(times, t, side="right")) - 1
        return slerp(quats[i], quats[i + 1], (t - times[i]) / (times[i + 1] - times[i]))

    def angular_speed(self, t0: float, t1: float) -> float:
        """Largest angular speed |w| [rad/s] on the path between t0 and t1."""
        w = self._spin()
        if w is not None:
            return float(np.linalg.norm(np.atleast_1d(w)))
        if not self.keyed_orientation:
            return 0.0
        out = 0.0
        k = self.keyframes
        for a, b in zip(k[:-1], k[1:]):
            if b[0] > t0 and a[0] < t1:
                qa, qb = self.orientation(a[0]), self.orientation(b[0])
                turn = (abs(qb - qa) if self.dim == 2 else
                        float(np.linalg.norm(rotvec_from_quat(quat_mul(qb, quat_conj(qa))))))
                out = max(out, turn / (b[0] - a[0]))
        return out

    def max_speed(self, t0: float, t1: float, reach: float) -> float:
        """An upper bound of the L1 speed [m/s] of the shape's points within ``reach`` [m] of
        its centre between t0 and t1 (the centre's chord speed plus sqrt(d) |w| reach; with a
        pivot, |v|_1 + sqrt(d) |w| (|c - p| + reach))."""
        d = self.dim
        spin = np.sqrt(d) * self.angular_speed(t0, t1)
        if self.keyframes is not None:
            k = np.asarray(self.keyframes, float)
            speed = 0.0
            for a, b in zip(k[:-1], k[1:]):
                if b[0] > t0 and a[0] < t1:
                    speed = max(speed, float(np.abs(b[1:1 + d] - a[1:1 + d]).sum() / (b[0] - a[0])))
            return speed + spin * reach
        lin = float(np.abs(self.velocity).sum()) if self.velocity is not None else 0.0
        arm = 0.0
        if self.pivot is not None:
            arm = float(np.linalg.norm(np.subtract(self.start, self.pivot)))
        return lin + spin * (arm + reach)

    def step_motion(self, t: float, dt: float):
        """(centre, orientation at t; the chord velocity, the mean angular velocity over
        [t, t + dt]; the centre and orientation at t + dt)."""
        d = self.dim
        c0, c1 = self.centre(t), self.centre(t + dt)
        o0, o1 = self.orientation(t), self.orientation(t + dt)
        if dt <= 0:
            return c0, o0, np.zeros(d), (0.0 if d == 2 else np.zeros(3)), c1, o1
        v = (c1 - c0) / dt
        if d == 2:
            w = (o1 - o0) / dt
        else:
            w = rotvec_from_quat(quat_mul(o1, quat_conj(o0))) / dt
        return c0, o0, v, w, c1, o1


class PathBody(RigidBody):
    """A kinematic rigid body of a rotating collider for one step: ``integrate`` puts it on the
    path's pose at the step's end (``end``: centre, orientation) instead of a first-order turn."""

    end: tuple | None = None

    def integrate(self, dt: float) -> None:
        if self.end is None:
            super().integrate(dt)
            return
        c1, o1 = self.end
        self.x = np.asarray(c1, float).copy()
        self.orientation = float(o1) if self.dim == 2 else np.asarray(o1, float) / np.linalg.norm(o1)
