"""Rigid bodies: shapes, signed distances, mass properties and time integration.

A body's generalized velocity is V = (v, w): the velocity of its centre of mass and its angular
velocity (a scalar in 2D, a 3-vector in 3D, world frame), so 3 dofs in 2D and 6 in 3D. Its
generalized mass matrix is M = diag(m I_d, I_world) with I_world = R I_body R^T.

Orientation: an angle [rad] in 2D, a unit quaternion (w, x, y, z) in 3D. The angular update
ignores the gyroscopic term w x (I w) (exact for discs and spheres, and for boxes at rest).
In 2D masses and inertias are per unit depth, like the particles'.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np


def quat_to_matrix(q):
    """The rotation matrix of the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quat_mul(a, b):
    """The Hamilton product a b of quaternions (w, x, y, z)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def cross(omega, r):
    """omega x r for points r (N, d): 2D omega scalar, 3D omega 3-vector."""
    if r.shape[-1] == 2:
        return omega * np.stack([-r[..., 1], r[..., 0]], axis=-1)
    return np.cross(omega, r)


class Shape(StrEnum):
    """The shapes of rigid bodies, colliders and sand blocks (the scene's ``shape`` key); the
    values are the scene file's strings."""

    SPHERE = "sphere"
    """a ball of ``radius`` [m] (a disc in 2D)"""
    BOX = "box"
    """a box of half extents ``half`` [m] (the scene gives ``size`` or ``min``/``max``)"""
    POLYGON = "polygon"
    """2D: closed loops filled by the even-odd rule (``polygon``; sand blocks and colliders)"""
    MESH = "mesh"
    """3D: a closed triangle mesh read from a file (``mesh_geometry``; sand blocks and colliders)"""


@dataclass
class RigidBody:
    """shape: "sphere" (disc in 2D) or "box". radius [m] for spheres; half: half extents [m]
    (body frame) for boxes. mass [kg] (per unit depth in 2D). x: centre [m]; v: velocity [m/s];
    orientation: angle [rad] (2D) or quaternion (3D); omega: angular velocity [rad/s]."""

    shape: str
    mass: float
    x: np.ndarray
    v: np.ndarray
    radius: float = 0.0
    half: np.ndarray | None = None
    orientation: np.ndarray | float = 0.0
    omega: np.ndarray | float = 0.0
    inertia_body: np.ndarray = field(init=False)

    def __post_init__(self):
        self.shape = Shape(self.shape)
        self.x = np.asarray(self.x, float).copy()
        self.v = np.asarray(self.v, float).copy()
        d = self.dim
        if d == 3:
            self.orientation = (np.array([1.0, 0, 0, 0]) if np.ndim(self.orientation) == 0
                                else np.asarray(self.orientation, float) / np.linalg.norm(self.orientation))
            self.omega = np.zeros(3) + np.asarray(self.omega, float)
        else:
            self.orientation = float(self.orientation)
            self.omega = float(self.omega)
        m = self.mass
        if self.shape == Shape.SPHERE:
            r2 = self.radius**2
            self.inertia_body = np.array(0.5 * m * r2) if d == 2 else np.full(3, 0.4 * m * r2)
        elif self.shape == Shape.BOX:
            self.half = np.asarray(self.half, float)
            h2 = self.half**2
            self.inertia_body = (np.array(m * (h2[0] + h2[1]) / 3) if d == 2 else
                                 m / 3 * np.array([h2[1] + h2[2], h2[0] + h2[2], h2[0] + h2[1]]))
        else:       # a polygon or a mesh: kinematic only (``shaped.ShapeBody``), no inertia
            self.inertia_body = np.zeros(()) if d == 2 else np.zeros(3)

    @property
    def dim(self) -> int:
        return len(self.x)

    @property
    def kinematic(self) -> bool:
        """A body of infinite mass (a moving collider): its velocity is prescribed."""
        return not np.isfinite(self.mass)

    @property
    def dofs(self) -> int:
        return 3 if self.dim == 2 else 6

    def rotation(self) -> np.ndarray:
        if self.dim == 2:
            c, s = np.cos(self.orientation), np.sin(self.orientation)
            return np.array([[c, -s], [s, c]])
        return quat_to_matrix(self.orientation)

    def extent(self) -> float:
        """Radius of a sphere bounding the body [m]."""
        return self.radius if self.shape == Shape.SPHERE else float(np.linalg.norm(self.half))

    @property
    def velocity(self) -> np.ndarray:
        """Generalized velocity (v, omega)."""
        return np.concatenate([self.v, np.atleast_1d(self.omega)])

    @velocity.setter
    def velocity(self, V):
        d = self.dim
        self.v = np.array(V[:d], float)
        self.omega = float(V[d]) if d == 2 else np.array(V[d:], float)

    def mass_matrix_inverse(self) -> np.ndarray:
        """M^-1 (dofs x dofs); 0 for a kinematic body."""
        d = self.dim
        inv = np.zeros((self.dofs, self.dofs))
        if self.kinematic:
            return inv
        inv[:d, :d] = np.eye(d) / self.mass
        if d == 2:
            inv[2, 2] = 1.0 / self.inertia_body
        else:
            R = self.rotation()
            inv[3:, 3:] = R @ np.diag(1.0 / self.inertia_body) @ R.T
        return inv

    def signed_distance(self, p: np.ndarray) -> np.ndarray:
        """Signed distance of points (N, d) [m], negative inside."""
        r = p - self.x
        if self.shape == Shape.SPHERE:
            return np.linalg.norm(r, axis=-1) - self.radius
        q = np.abs(r @ self.rotation()) - self.half
        return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(axis=-1), 0)

    def normal(self, p: np.ndarray) -> np.ndarray:
        """Outward unit normal (gradient of the signed distance) at points (N, d)."""
        r = p - self.x
        if self.shape == Shape.SPHERE:
            n = r
        else:
            R = self.rotation()
            local = r @ R
            q = np.abs(local) - self.half
            outside = np.maximum(q, 0) * np.sign(local)
            inside_axis = np.argmax(q, axis=-1)
            inside = np.zeros_like(local)
            inside[np.arange(len(local)), inside_axis] = np.sign(local[np.arange(len(local)), inside_axis])
            n_local = np.where((q.max(axis=-1) > 0)[:, None], outside, inside)
            n = n_local @ R.T
        norm = np.linalg.norm(n, axis=-1, keepdims=True)
        fallback = np.zeros_like(n)
        fallback[:, -1] = 1.0
        return np.where(norm > 1e-12, n / np.maximum(norm, 1e-300), fallback)

    def point_velocity(self, p: np.ndarray) -> np.ndarray:
        return self.v + cross(self.omega, p - self.x)

    def integrate(self, dt: float) -> None:
        """Move with the current velocity for dt."""
        self.displace(dt * self.velocity)

    def displace(self, dX: np.ndarray) -> None:
        """Move by the generalized displacement dX = (dx, rotation angle or vector)."""
        d = self.dim
        self.x = self.x + dX[:d]
        if d == 2:
            self.orientation += float(dX[d])
        else:
            w = np.concatenate([[0.0], dX[d:]])
            q = self.orientation + 0.5 * quat_mul(w, self.orientation)
            self.orientation = q / np.linalg.norm(q)

    def copy(self) -> "RigidBody":
        b = RigidBody(self.shape, self.mass, self.x.copy(), self.v.copy(), self.radius,
                      None if self.half is None else self.half.copy(),
                      np.copy(self.orientation) if self.dim == 3 else self.orientation,
                      np.copy(self.omega) if self.dim == 3 else self.omega)
        return b


def push_particles_out(bodies, x: np.ndarray, v: np.ndarray, margin: float, before=None,
                       x_before: np.ndarray | None = None, m: np.ndarray | None = None) -> None:
    """Move particles inside a body (closer than ``margin`` [m] to its surface) out of it, and
    remove the part of their velocity, relative to the body, that points into it (in place).

    Where they go out: with ``before`` (the bodies at the start of the step, same order) and
    ``x_before`` (the particles then), a particle that was outside the body then is put back,
    in the body's frame, on its own relative path, where that path crossed the surface (at
    distance ``margin``; bisection on the signed distance): it leaves on the side it came in
    from, so it cannot tunnel through a thin body or be pushed through the face that touches a
    wall. Other particles (inside already, e.g. at the start of the step) go to the nearest
    surface point.

    With the particle masses ``m``, a dynamic body takes the opposite of the impulse given to
    the particles, sum_i m_i dv_i (force and moment about its centre): the push-out is an
    inelastic contact that conserves linear and angular momentum."""
    for k, body in enumerate(bodies):
        lo = body.x - body.extent() - margin
        hi = body.x + body.extent() + margin
        near = np.all((x > lo) & (x < hi), axis=1)
        if not near.any():
            continue
        idx = np.nonzero(near)[0]
        sd = body.signed_distance(x[idx])
        inside = sd < margin
        if not inside.any():
            continue
        idx, sd = idx[inside], sd[inside]
        pos = x[idx]
        if before is not None:
            old = before[k]
            rel = (x_before[idx] - old.x) @ old.rotation()          # body frame, at the start
            p_old = body.x + rel @ body.rotation().T                 # ... placed on the new pose
            came_in = body.signed_distance(p_old) > margin
            if came_in.any():
                a, b = p_old[came_in], pos[came_in]
                s_out, s_in = np.zeros(len(a)), np.ones(len(a))
                for _ in range(40):
                    mid = 0.5 * (s_out + s_in)
                    out = body.signed_distance(a + mid[:, None] * (b - a)) >= margin
                    s_out, s_in = np.where(out, mid, s_out), np.where(out, s_in, mid)
                pos[came_in] = a + s_out[:, None] * (b - a)
            rest = ~came_in
        else:
            rest = np.ones(len(idx), bool)
        if rest.any():
            n = body.normal(pos[rest])
            pos[rest] += (margin - sd[rest])[:, None] * n
        x[idx] = pos
        n = body.normal(pos)
        vel = v[idx]
        vn = np.sum((vel - body.point_velocity(pos)) * n, axis=1)
        dv = -np.minimum(vn, 0)[:, None] * n
        v[idx] = vel + dv
        if m is not None and not body.kinematic:
            dp = m[idx, None] * dv
            r = pos - body.x
            moment = (np.sum(r[:, 0] * dp[:, 1] - r[:, 1] * dp[:, 0]) if body.dim == 2
                      else np.cross(r, dp).sum(axis=0))
            impulse = np.concatenate([dp.sum(axis=0), np.atleast_1d(moment)])
            body.velocity = body.velocity - body.mass_matrix_inverse() @ impulse


def box_corners(centre, half, rotation) -> np.ndarray:
    """The 2^d corners (2^d x d) of the box of half extents ``half`` turned by ``rotation``
    about ``centre``."""
    d = len(centre)
    signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * d, indexing="ij")).reshape(d, -1).T
    return np.asarray(centre, float) + (signs * np.asarray(half, float)) @ rotation.T


def _box_normal(lo: np.ndarray, hi: np.ndarray, p: np.ndarray):
    """Outward normal and signed distance of the axis-aligned box [lo, hi] at the point p."""
    q = np.maximum(lo - p, 0) + np.maximum(p - hi, 0)
    out = np.linalg.norm(q)
    if out > 0:
        return (p - np.clip(p, lo, hi)) / out, out
    dist = np.concatenate([p - lo, hi - p])          # to each of the 2d faces, inside
    face = int(np.argmin(dist))
    n = np.zeros(len(p))
    n[face % len(p)] = 1.0 if face >= len(p) else -1.0
    return n, -float(dist[face])


def wall_contacts(body: RigidBody, size: np.ndarray, boxes=(), slop: float = 0.0) -> list:
    """Where the body overlaps the domain walls (the box [0, size]) and the static boxes
    (``colliders.BoxCollider``, snapped): a list of (point, normal into the open side, depth
    [m] > -slop). A sphere touches each wall at one point; a box body at its corners (the corners
    of a collider inside a box body are not detected)."""
    d = body.dim
    out = []
    if body.shape == Shape.SPHERE:
        r = body.radius
        for a in range(d):
            e = np.zeros(d)
            e[a] = 1.0
            if body.x[a] - r < slop:
                out.append((body.x - r * e, e, r - body.x[a]))
            if body.x[a] + r > size[a] - slop:
                out.append((body.x + r * e, -e, body.x[a] + r - size[a]))
        for box in boxes:
            n, sd = _box_normal(np.asarray(box.lo), np.asarray(box.hi), body.x)
            if sd < r + slop:
                out.append((body.x - r * n, n, r - sd))
        return out
    for c in box_corners(body.x, body.half, body.rotation()):
        for a in range(d):
            e = np.zeros(d)
            e[a] = 1.0
            if c[a] < slop:
                out.append((c, e, -c[a]))
            if c[a] > size[a] - slop:
                out.append((c, -e, c[a] - size[a]))
        for box in boxes:
            n, sd = _box_normal(np.asarray(box.lo), np.asarray(box.hi), c)
            if sd < slop:
                out.append((c, n, -sd))
    return out


def _contact_rows(body: RigidBody, contacts) -> np.ndarray:
    """Rows J_i with J_i V = the normal velocity of contact point i (n_i, r_i x n_i)."""
    return np.array([_point_row(body, p, n) for p, n, _ in contacts])


def _point_row(body: RigidBody, p: np.ndarray, e: np.ndarray) -> np.ndarray:
    """The row g with g . V = the velocity of the body's point p along e: (e, r x e)."""
    r = p - body.x
    ang = r[0] * e[1] - r[1] * e[0] if body.dim == 2 else np.cross(r, e)
    return np.concatenate([e, np.atleast_1d(ang)])


def _tangents(n: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the plane normal to the unit vector n: (d - 1, d)."""
    if len(n) == 2:
        return np.array([[-n[1], n[0]]])
    a = np.zeros(3)
    a[int(np.argmin(np.abs(n)))] = 1.0
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return np.array([t1, np.cross(n, t1)])


def _pgs(J: np.ndarray, minv: np.ndarray, target: np.ndarray, X: np.ndarray, sweeps: int):
    """Projected Gauss-Seidel: X + M^-1 J^T lam with lam >= 0 and J_i X >= target_i where
    lam_i > 0 (the mass-weighted smallest change that meets the targets)."""
    k = np.einsum("ij,jk,ik->i", J, minv, J)
    lam = np.zeros(len(J))
    for _ in range(sweeps):
        for i in range(len(J)):
            new = max(lam[i] + (target[i] - J[i] @ X) / k[i], 0.0)
            X = X + minv @ J[i] * (new - lam[i])
            lam[i] = new
    return X


def _contact_impulses(J: np.ndarray, T: np.ndarray, minv: np.ndarray, X: np.ndarray, mu: float,
                      tol: float = 1e-12, cap: int = 5000):
    """Inelastic contact with Coulomb friction on the generalized velocity X, all contacts
    solved together to convergence. Returns (the new velocity, normal impulses lam (n,),
    tangential impulses tau (n, d - 1)).

    Impulses gamma_i = (lam_i, tau_i) act along the rows G_i = (J[i], T[i]) (normal, then the
    d - 1 tangents): X' = X + M^-1 G^T gamma, contact velocities u = G X' = W gamma + G X with
    the Delassus matrix W = G M^-1 G^T (n d x n d for n contacts; rank at most the body's 3
    or 6 dofs: the impulses need not be unique where the velocity is). Sought:
    the Coulomb conditions at every contact: lam_i >= 0, u_n,i >= 0, lam_i u_n,i = 0 (the
    motion into the wall stopped, no pull), ||tau_i|| <= mu lam_i, and u_t,i = 0 inside the
    disc (stick) or tau_i = -mu lam_i u_t,i / ||u_t,i|| on its edge (slip, friction opposite to
    the sliding after the impulse: maximal dissipation). These are the fixed points of
    gamma -> P(gamma - s u(gamma)), s = 1 / lambda_max(W), P the Euclidean projection of
    lam_i onto [0, inf) and of tau_i onto the disc of radius mu lam_i (with the new lam_i).
    With the radii held fixed this is the projected gradient of
    0.5 gamma^T W gamma + gamma^T G X = 0.5 X'^T M X' - 0.5 X^T M X (the kinetic energy the
    impulses add) over lam >= 0 and the discs; the radii follow lam, so it is a fixed point,
    not one minimisation (the convex one over the cone ||tau_i|| <= mu lam_i would make a
    sliding contact lift off at mu times its slip). Iterated from gamma = 0 with Nesterov's momentum (restarted when it points against the
    step), all contacts at once (Jacobi-like: no contact is visited first, so symmetric
    contacts get symmetric impulses; from 0 the iterates have no part in the null space of
    W, the load shares that do not change the motion, beyond what the projections put there).
    Stops when the largest change of an impulse in one iteration, max |gamma^(k+1) - gamma^k|
    (max norm over all components), is at most ``tol`` times max |gamma^(k+1)| (both in the
    impulse units of G), or after ``cap`` iterations.

    (``_pgs``-style Gauss-Seidel over the contacts, which this replaced, projected each
    contact's stopping impulse -K^-1 u_t (K = T_i M^-1 T_i^T) radially onto the disc: where K
    is not isotropic (a box's corners) its friction was not opposite to the slip, and a box
    sliding obliquely on four corners turned and spun: docs/method.md, Rigid bodies.)"""
    n, d = len(J), T.shape[1] + 1
    G = np.concatenate([J[:, None, :], T], axis=1).reshape(n * d, -1)
    W = G @ minv @ G.T
    c = G @ X
    step = 1.0 / max(np.linalg.eigvalsh(W)[-1], 1e-300)
    gamma = np.zeros((n, d))
    y, theta = gamma, 1.0
    for _ in range(cap):
        z = y - step * (W @ y.ravel() + c).reshape(n, d)
        lam = np.maximum(z[:, 0], 0.0)
        tau = z[:, 1:]
        size = np.linalg.norm(tau, axis=1)
        tau = tau * np.minimum(1.0, mu * lam / np.maximum(size, 1e-300))[:, None]
        new = np.column_stack([lam, tau])
        change = np.abs(new - gamma).max()
        if change <= tol * np.abs(new).max():
            gamma = new
            break
        if np.sum((y - new) * (new - gamma)) > 0:           # momentum against the step: restart
            y, theta = new, 1.0
        else:
            theta_next = 0.5 * (1 + np.sqrt(1 + 4 * theta * theta))
            y = new + (theta - 1) / theta_next * (new - gamma)
            theta = theta_next
        gamma = new
    return X + minv @ G.T @ gamma.ravel(), gamma[:, 0], gamma[:, 1:]


def resolve_wall_contact(body: RigidBody, size: np.ndarray, boxes=(), slop: float = 0.0,
                         sweeps: int = 10, friction: float = 0.0) -> None:
    """Inelastic contact of a dynamic body with the domain walls and static colliders (in
    place). Position: the body gets the mass-weighted smallest generalized displacement
    (translation and rotation, M^-1 J^T lam, lam >= 0) that lifts every contact point out of
    the wall (linearised; projected Gauss-Seidel, ``sweeps`` passes, repeated with the new
    contacts up to 3 times; a sphere only translates). Velocity: at every contact point closer
    than ``slop`` [m] to a wall the velocity into it is removed by non-negative impulses lam_i,
    and its sliding along the wall by tangential impulses in the Coulomb cone
    ||tau_i|| <= ``friction`` lam_i (``_contact_impulses``: the normal and tangential impulses
    of all the contacts solved together, to convergence, none visited first; without friction
    ``_pgs`` with target 0, ``sweeps`` passes). ``step`` passes the material's alpha, the
    Coulomb coefficient the QP's wall friction gives the sand, and the body through it, on a
    wall face: the contact's friction acts where the contact, not the wall pressure, carries
    the body's load. The slop makes all the corners of a box lying almost flat on a wall take
    part (with only the touching one it pivoted about it and rocked); a body approaching a wall
    may stop up to ``slop`` short of it. The wall's impulse is external to sand and body."""
    if body.kinematic:
        return
    contacts = wall_contacts(body, size, boxes, slop)
    if not contacts:
        return
    minv = body.mass_matrix_inverse()
    for _ in range(3):
        depth = np.array([c[2] for c in contacts])
        if depth.max() <= 0:
            break
        J = _contact_rows(body, contacts)
        body.displace(_pgs(J, minv, depth, np.zeros(body.dofs), sweeps))
        contacts = wall_contacts(body, size, boxes, slop)
        if not contacts:
            return
    J = _contact_rows(body, contacts)
    if friction > 0:
        T = np.array([[_point_row(body, p, t) for t in _tangents(n)] for p, n, _ in contacts])
        body.velocity = _contact_impulses(J, T, minv, body.velocity, friction)[0]
    else:
        body.velocity = _pgs(J, minv, np.zeros(len(J)), body.velocity, sweeps)
