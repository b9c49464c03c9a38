"""Two-way coupling of sand and rigid bodies (method text §5.3.4), matrix-free.

Each body b has a volume fraction phi_s on the cells, phi_s = clamp(1/2 - sdf / h, 0, 1), and on
each face a donor (upwind, by the body's own predicted velocity) fraction phi_s,f: the transport
of phi_s is then monotone (a centred fraction, from the signed distance at the face centre,
over-fills the cells behind a moving surface, and the pressure that removes it slowed a body
in free flight by 15% in 0.025 s). Where a face's Courant number |u| dt / h is below
UPWIND_COURANT (0.05) the fraction blends linearly into the mean of the two cells: the upwind
side of a body at rest flips with the sign of its tiny velocity, and the flipping W and B made
resting discs rock and roll. The blend over-fills a cell by at most UPWIND_COURANT / 4 per step
(a slight drag on slow bodies). Let B_b map the body's
generalized velocity V to the face field phi_s,f (V_lin + w x r)_a (r: face centre minus body
centre, a: the face's axis). In scaled units (see ``operators``):

- the body's volume-fraction flux is q_b = (dt/h) B_b V, so phi_s^{n+1} = phi_s - div(q_b);
- stresses act on sand and body in proportion to their volume fractions (the method text's
  modified velocity update): a face impulse field f (scaled, f = D2 s - D1 p) changes the sand
  flux by W f with W = 1 - sum_b phi_s,f, and the body's velocity by
  dV = M^-1 J with J = (rho h^(d+1) / dt) B_b^T f, so the body flux changes by K f with
  K = rho h^d sum_b B_b M_b^-1 B_b^T (rank <= 6 per body).

The pressure constraint becomes phi + phi_s <= 1 (method text eq. 5.24) and
    A1 = D1^T (W + K) D1,          b1 = 1 - phi - phi_s - D1^T (q_sand,known + q_body,known),
the friction energy gains the bodies' kinetic energy (eq. 5.26)
    A2 = D2^T (W^2 + K) D2,        b2 = D2^T (W q_sand,p + q_body,p).
Without bodies W = 1 and K = 0: the plain method. The wall pressures do not stop a dense body at
a domain wall or static collider (the W share of a wall face may carry flux out of the wall
while the body goes into it): ``bodies.resolve_wall_contact`` does, after the move.

Spheres: pressure acts along the normal, through the centre, and a sphere's rotation does not
change phi_s, so for spheres the pressure couples to the translation only (B_p: B without its
rotation columns; A1 = D1^T (W + K_p) D1, K_p = rho h^d B_p M^-1 B_p^T, J1 = B_p^T D1), while
friction couples to all dofs (B_s = B). On the grid the full B gave a disc a spurious pressure
torque that set a resting disc rolling. For boxes B_p = B_s = B.

Kinematic bodies (moving colliders, ``colliders.MovingCollider``) have M^-1 = 0: they add
nothing to K and their velocity is not changed, but their flux (dt/h) B V with the prescribed V
is in the constraint and in b2 (the friction does the work -s^T J2^T V on them: sand is dragged
along a moving wall up to the friction bound).

Cost. Only the faces a body touches (phi_s,f > 0) are stored, as flat indices with their
fractions and velocity rows; B, B^T and the coupling parts of the QP matrices
(``CoupledTerm``: D^T E D with D's rows on those faces) are Numba loops over them, so the work
per product is proportional to the bodies' surfaces and volumes, not the region, and the
solvers add it to their own fused products.
"""
from __future__ import annotations

from enum import StrEnum
from functools import cached_property

import numba as nb
import numpy as np

from .density_correction import occupied
from .bodies import Shape
from .grid import Grid, SolidMask
from .operator_kernels import coupled_apply
from .transfer import gather_face_vectors


class Rows(StrEnum):
    """Which velocity rows of B a product takes: the friction's (B_s = B, value "s") or the
    pressure's (B_p: a sphere's rotation columns zeroed, value "p"). Also names the QP whose
    coupling term a ``CoupledTerm`` is (friction: A2, pressure: A1)."""

    FRICTION = "s"
    PRESSURE = "p"

    @property
    def part(self) -> int:
        """The index of these rows in a ``Coupling.parts`` entry (idx, phi, rows_s, rows_p)."""
        return 2 if self is Rows.FRICTION else 3


def _velocity_rows(r: np.ndarray, axis: int) -> np.ndarray:
    """g such that (v + w x r)_axis = g . V for V = (v, w): shape r.shape[:-1] + (dofs,)."""
    d = r.shape[-1]
    n = 3 if d == 2 else 6
    rows = np.zeros(r.shape[:-1] + (n,))
    rows[..., axis] = 1.0
    if d == 2:          # (w x r) = w (-r_y, r_x)
        rows[..., 2] = r[..., 0] if axis == 1 else -r[..., 1]
    else:               # (w x r)_axis = w . (r x e_axis)
        e = np.zeros(3)
        e[axis] = 1.0
        rows[..., 3:] = np.cross(r, e)
    return rows


@nb.njit(cache=True)
def _gather(f, idx, phi, rows, g):
    """g += sum_k phi_k f[idx_k] rows_k (one body's B^T on one axis; f flat)."""
    for k in range(idx.size):
        w = phi[k] * f[idx[k]]
        for j in range(rows.shape[1]):
            g[j] += w * rows[k, j]


@nb.njit(cache=True)
def _scatter(out, idx, phi, rows, V):
    """out[idx_k] += phi_k (rows_k . V) (one body's B on one axis; out flat)."""
    for k in range(idx.size):
        u = 0.0
        for j in range(rows.shape[1]):
            u += rows[k, j] * V[j]
        out[idx[k]] += phi[k] * u


class CoupledTerm:
    """The coupling part D^T E D of one QP's matrix on its packed unknowns, E = (W^k - 1) + K
    (k = 1, K = K_p for the pressure; k = 2, K = K_s for the friction), for a problem whose D
    is given by ``problem.face_rows`` (``PressureProblem``: D1, ``FrictionProblem``: D2 B).

    E vanishes off the faces F the bodies touch (W = 1 and B = 0 there), so only D's rows on F
    are stored and ``apply_into`` costs O(|F| + the bodies' face entries x dofs), independent of
    the region's size.

    ``norm`` is lambda_max(D^T K D) = rho h^d lambda_max(M^-1 C^T C), C = D^T B (exact, from the
    small dofs x dofs matrix of all dynamic bodies together). With ``base`` an upper bound of
    lambda_max(D^T D), base + norm bounds the largest eigenvalue of the coupled matrix
    A = D^T (W^k + K) D: both terms are symmetric positive semi-definite, and for any x,
    x^T D^T W^k D x = sum_f W_f^k (D x)_f^2 <= ||D x||^2 <= base ||x||^2 because 0 <= W <= 1,
    while x^T D^T K D x <= norm ||x||^2; so x^T A x <= (base + norm) ||x||^2."""

    def __init__(self, coupling: "Coupling", problem, kind: Rows):
        grid = coupling.grid
        kind = Rows(kind)
        friction = kind is Rows.FRICTION
        r = kind.part
        weight = coupling._w2 if friction else coupling._w1
        faces = [np.unique(np.concatenate([parts[a][0] for parts in coupling.parts]))
                 for a in range(grid.dim)]
        start = np.concatenate([[0], np.cumsum([f.size for f in faces])])
        cols, coefs = zip(*[problem.face_rows(a, f) for a, f in enumerate(faces)])
        self.cols = np.ascontiguousarray(np.concatenate(cols))
        self.coefs = np.ascontiguousarray(np.concatenate(coefs))
        self.w = np.concatenate([weight[a].ravel()[f] for a, f in enumerate(faces)])
        pos, phi, rows, ptr, minv = [], [], [], [0], []
        for parts, m in zip(coupling.parts, coupling.minv):
            if not m.any():              # kinematic: nothing in K
                continue
            for a, part in enumerate(parts):
                pos.append(start[a] + np.searchsorted(faces[a], part[0]))
                phi.append(part[1])
                rows.append(part[r])
            ptr.append(ptr[-1] + sum(part[0].size for part in parts))
            minv.append(coupling.rho_hd * m)
        nd = coupling.parts[0][0][2].shape[1]
        self.ptr = np.asarray(ptr, dtype=np.int64)
        self.pos = (np.concatenate(pos) if pos else np.zeros(0)).astype(np.int64)
        self.phi = np.concatenate(phi) if phi else np.zeros(0)
        self.rows = np.ascontiguousarray(np.concatenate(rows) if rows else np.zeros((0, nd)))
        self.minv = np.ascontiguousarray(np.array(minv) if minv else np.zeros((0, nd, nd)))
        self._y = np.empty(self.w.size)
        self._z = np.empty(self.w.size)
        self.size = problem.packing.size
        touched, C = self.columns()
        self._touched, self._C = touched, C
        self.norm = self._norm(C)
        self.inert = self._inert(problem, touched, C) if friction else None
        self.faces = coupling.friction_extra if friction else coupling.pressure_extra
        """E f on full face fields (the NumPy operator; for the fluxes after a solve)."""

    def columns(self):
        """C = D^T B on the unknowns D_F^T reaches (the others' rows are 0): (those unknowns'
        indices, their rows of C: one column per dof of each dynamic body)."""
        nd = self.rows.shape[1]
        touched = np.unique(self.cols[self.coefs != 0.0])
        C = np.zeros((touched.size, nd * (self.ptr.size - 1)))
        for b in range(self.ptr.size - 1):
            t = slice(self.ptr[b], self.ptr[b + 1])
            where = self._position(touched, self.cols[self.pos[t]])
            coefs = self.coefs[self.pos[t]]
            field = self.phi[t, None] * self.rows[t]           # (B e_j) on the body's faces
            for j in range(nd):
                C[:, b * nd + j] = np.bincount(where, (coefs * field[:, j, None]).ravel(),
                                               minlength=touched.size)
        return touched, C

    @staticmethod
    def _position(touched, cols):
        """Positions of ``cols`` in the sorted ``touched``, flat; zero-coefficient placeholders
        may point outside it: clipped, they add 0."""
        return np.minimum(np.searchsorted(touched, cols), max(touched.size - 1, 0)).ravel()

    def _norm(self, C) -> float:
        if self.ptr.size == 1:
            return 0.0
        nd = self.rows.shape[1]
        n = C.shape[1]
        minv = np.zeros((n, n))
        for b, m in enumerate(self.minv):
            minv[b * nd:(b + 1) * nd, b * nd:(b + 1) * nd] = m
        return float(np.max(np.abs(np.linalg.eigvals(minv @ (C.T @ C)))))

    def norm_on(self, loaded: np.ndarray) -> float:
        """lambda_max of D^T K D restricted to the unknowns ``loaded`` (boolean, packed like the
        unknowns): rho h^d lambda_max(M^-1 C_L^T C_L), C_L the rows of C = D^T B of the loaded
        unknowns (exact, like ``norm``, and at most ``norm``: C_L^T C_L <= C^T C).

        A friction solve's iterates are 0 on the unknowns of bound 0 (the projection clamps
        them, and FISTA's extrapolation keeps the zeros), so on the subspace they live in
        x^T A x <= (base + norm_on(m > 0)) ||x||^2, and 1 / (base + norm_on(m > 0)) is a valid
        step. It is much larger than 1 / (base + norm) when the bodies' stiff modes (light bodies:
        K ~ M^-1) live on unloaded unknowns: on ``spheres_impact_2d`` (discs of 0.15-5 times the
        sand's density) norm is 18 against a plain bound of 8, norm_on(m > 0) 0.5-0.8 (the
        largest eigenvalue on the loaded unknowns, by power iteration, 7.96)."""
        if self.ptr.size == 1:
            return 0.0
        return self._norm(self._C[loaded[self._touched]])

    def _inert(self, problem, touched, C) -> np.ndarray:
        """The unknowns e along which the coupled QP is nearly flat (boolean, packed like the
        unknowns): e^T A e < INERT_CURVATURE e^T A_plain e, where A_plain = D^T D is the matrix
        without bodies and e^T A e = sum_f W_f^k (D e)_f^2 + rho h^d sum_b c_b^T M_b^-1 c_b,
        c_b = (D^T B_b)^T e (only unknowns that D_F^T reaches can be). See ``INERT_CURVATURE``."""
        where = self._position(touched, self.cols)
        loss = np.bincount(where, (self.coefs * self.coefs * -self.w[:, None]).ravel(),
                           minlength=touched.size)          # sum_f (1 - W_f^k) (D e)_f^2
        nd = self.rows.shape[1]
        body = np.zeros(touched.size)
        for b, m in enumerate(self.minv):
            Cb = C[:, b * nd:(b + 1) * nd]
            body += ((Cb @ m) * Cb).sum(axis=1)
        diag = problem.diagonal[touched]
        inert = np.zeros(self.size, dtype=bool)
        inert[touched] = (diag > 0) & (diag - loss + body < INERT_CURVATURE * diag)
        # an edge on a wall (bounded by the wall's normal stress) carries the wall's friction:
        # the wall takes the other side of its divergence, so on a body it is a net force
        mask = problem.mask
        on_wall = problem.bounds(1.0, np.zeros(mask.grid.shape),
                                 [w.astype(float) for w in mask.wall_face]) > 0
        inert &= ~on_wall
        k, n = problem.packing.shapes[0][0], problem.packing.sizes[0]
        if k > 1:       # 3D: a cell's diagonal triple is one feasible set, inert only as a whole
            triple = inert[:n].reshape(k, -1)
            triple[...] = triple.all(axis=0)
        return inert

    def kernel_arrays(self) -> tuple:
        """The arguments of ``operator_kernels.coupled_apply`` after (v, out), for compiled solvers that apply
        the term inside their loop (``qp_kernels.mprgp_pressure``)."""
        return (self.cols, self.coefs, self.w, self.ptr, self.pos, self.phi, self.rows,
                self.minv, self._y, self._z)

    def restricted(self, support: np.ndarray) -> tuple:
        """``kernel_arrays`` for vectors indexed by the sorted unknowns ``support`` (v_S, out_S)
        instead of all packed unknowns: each column of D_F's rows becomes its position in
        ``support``; entries whose column is off it get coefficient 0 (and the position of the
        next unknown of the support, so that they add 0 to different entries: all at one
        position, each add waits for the previous one's store, +50% on the term's cost). With
        v = 0 off the support (a QP's unknowns of bound 0), ``operator_kernels.coupled_apply`` on v_S then adds
        (D^T E D v)_S to out_S: the dropped entries multiply zeros, and only the support's
        rows of the product are kept. The rows of F stay (the bodies' entries index them)."""
        support = np.asarray(support, dtype=np.int64)
        if support.size == 0:
            raise ValueError("restricted: empty support")
        where = np.minimum(np.searchsorted(support, self.cols), support.size - 1)
        on = support[where] == self.cols
        cols = np.ascontiguousarray(where, dtype=np.int64)
        coefs = np.ascontiguousarray(np.where(on, self.coefs, 0.0))
        return (cols, coefs, self.w, self.ptr, self.pos, self.phi, self.rows, self.minv,
                self._y, self._z)

    def apply_into(self, v: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out += D^T E D v (v, out: packed, C-contiguous float64); returns out."""
        coupled_apply(v, out, *self.kernel_arrays())
        return out


INERT_CURVATURE = 1e-3
"""Unknowns along which a coupled QP is nearly flat are fixed to 0 (``CoupledTerm.inert``): those
whose curvature e^T A e is below INERT_CURVATURE times the plain method's e^T D^T D e. They lie
inside bodies (faces W <~ 0.03): such an unknown acts on the sand only through W, and on the body
through the variation of phi_s,f over its faces (the net force and torque of a stress, or of a
pressure, inside a rigid body vanish). Along them the QP's gradient is as small as the curvature,
so FISTA took up to 3000 iterations per friction solve creeping along them to meet the KKT
tolerance (spheres_impact_2d: 2980 -> 210 on one solve), and their arbitrary values reached the
sand smeared into the body through the velocity update. Only for the friction: fixing the
pressure there too (118 -> 102 pressure iterations per step) zeroed the friction bound of the
edges on a body's surface (the mean pressure of the 4 cells around them), and a disc resting
on sand rocked by a cell (test_friction_holds_a_dense_disc_at_rest...). Never on the edges on
walls: there the wall takes the other side of the stress's divergence, so on a body lying on
the wall it is the wall's friction, a net force; its curvature is the body's alone (W ~ 0 on
the faces the body covers), below the threshold for a heavy body, and fixed to 0 it let a box
32x as dense as the sand slide on a static collider almost freely (44 mm in 0.2 s from
0.3 m/s, instead of v^2 / (2 alpha g) = 9.2 mm)."""


UPWIND_COURANT = 0.05
"""Face Courant number |u| dt / h of a body's motion above which its face fractions are fully
upwind; below it they blend linearly into the mean of the two cells (see ``Coupling``). On the
faces normal to gravity they are fully upwind also once |u| >= GRAVITY_KICK_SHARE |g| dt: a body
at rest on sand is predicted to fall by g dt each step (the QP then holds it), and with the
Courant number alone shorter steps left those faces mostly centred (a resting body's
g dt^2 / h is 0.07 at the bodies' step cap, 0.01 at h = 2.5 cm and 5 ms), where partly centred
fractions let it creep: a 3D sphere 6 cells across, 4x as dense as the sand (h = 2.5 cm, alpha
0.5, 0.3-0.8 s, seeds 0-2), sank at 0.35-0.41 cell/s with 5 ms steps (0.014-0.094 with its 13 ms
ones). The horizontal faces keep the Courant blend: there the sign of a resting body's velocity
is noise, and without the blend resting discs rocked."""


GRAVITY_KICK_SHARE = 0.75
"""See ``UPWIND_COURANT``. 0.75 keeps steps at the bodies' cap (g dt^2 = BODY_GRAVITY_CFL h)
as they were: there 0.75 g dt exceeds UPWIND_COURANT h / dt, so the Courant rule governs; only
shorter steps (frame boundaries, a smaller max_dt, fast motion) take the gravity rule. With
5 ms steps the sphere above now sinks at 0.027 / 0.029 / 0.056 cell/s. (At its own 13 ms steps
the creep is chaotic: rewriting the blend's expression, the same arithmetic up to rounding,
moved seed 0 between 0.014, 0.045 and 0.236 cell/s.)"""


def _lattice(axes) -> np.ndarray:
    """The points of the tensor grid of the 1-D ``axes`` (C order), shape (prod len, d): what
    np.stack(np.meshgrid(*axes, indexing="ij"), -1) gives, without its per-call overhead."""
    shape = tuple(len(x) for x in axes)
    out = np.empty(shape + (len(axes),), dtype=np.result_type(*axes))
    for k, x in enumerate(axes):
        out[..., k] = x.reshape([-1 if j == k else 1 for j in range(len(axes))])
    return out.reshape(-1, len(axes))


def _box(lo_pos, hi_pos, h, shape, pad):
    """Index box [lo, hi) of the points with coordinates ``k h`` (k integer) within
    [lo_pos - pad h, hi_pos + pad h], clipped to ``shape``."""
    lo = np.clip(np.floor(lo_pos / h).astype(int) - pad, 0, shape)
    hi = np.clip(np.ceil(hi_pos / h).astype(int) + pad + 1, 0, shape)
    return lo, hi


class Coupling:
    """The coupling operators for one step on one region.

    parts[b][a] = (idx, phi, rows_s, rows_p): for body b and axis a the flat indices of the
    faces it touches, their fractions phi_s,f and velocity rows for friction (g_f: (B_s V)_f =
    phi_f g_f . V) and pressure (rotation columns zeroed for spheres)."""

    def __init__(self, grid: Grid, mask: SolidMask, origin: np.ndarray, bodies, dt: float,
                 density: float, gravity: np.ndarray):
        self.grid, self.mask, self.bodies, self.dt = grid, mask, bodies, dt
        # face speed above which a face's fraction is fully upwind (``UPWIND_COURANT``)
        self._blend_speed = [min(UPWIND_COURANT * grid.cell_size / dt,
                                 GRAVITY_KICK_SHARE * abs(float(g)) * dt if g != 0 else np.inf)
                             for g in np.asarray(gravity, float)]
        h = grid.cell_size
        d = grid.dim
        self.rho_hd = density * h**d
        self.impulse_scale = density * h ** (d + 1) / dt      # J = impulse_scale * B^T f
        self.minv = [b.mass_matrix_inverse() for b in bodies]
        # predicted velocities: gravity on dynamic bodies; kinematic ones keep their prescribed one
        self.v_pred = [b.velocity if b.kinematic else
                       b.velocity + np.concatenate([dt * gravity, np.zeros(b.dofs - d)])
                       for b in bodies]
        self.phi_solid = np.zeros(grid.shape)
        self.solid_face = [np.zeros(grid.face_shape(a)) for a in range(d)]
        self.parts = []
        origin = np.asarray(origin, float)
        for body, V in zip(bodies, self.v_pred):
            lo, phi_b = self._cells(body, origin)
            self.phi_solid[tuple(slice(l, l + n) for l, n in zip(lo, phi_b.shape))] += phi_b
            self.parts.append([self._face_part(body, V, lo, phi_b, a, origin) for a in range(d)])
            for a, (idx, phi, _, _) in enumerate(self.parts[-1]):
                self.solid_face[a].ravel()[idx] += phi
        np.minimum(self.phi_solid, 1.0, out=self.phi_solid)
        self.W = [np.clip(1.0 - sf, 0.0, 1.0) for sf in self.solid_face]
        self._kin_face = None        # faces that kinematic bodies touch (``sand_share``)
        for body, parts in zip(bodies, self.parts):
            if body.kinematic:
                if self._kin_face is None:
                    self._kin_face = [np.zeros(grid.face_shape(a)) for a in range(d)]
                for a, (idx, phi, _, _) in enumerate(parts):
                    self._kin_face[a].ravel()[idx] += phi
        self._w1 = [w - 1.0 for w in self.W]
        self._w2 = [w * w - 1.0 for w in self.W]
        self.K_norm = sum(self._k_norm(parts, m) for parts, m in zip(self.parts, self.minv))

    def _k_norm(self, parts, minv) -> float:
        """||rho h^d B M^-1 B^T|| = rho h^d lambda_max(M^-1 B^T B), from the small dofs x dofs
        Gram matrix B^T B = sum_f phi_f^2 g_f g_f^T (friction rows; the pressure's K_p is a
        compression of it)."""
        if not minv.any():
            return 0.0
        n = minv.shape[0]
        gram = np.zeros((n, n))
        for _, phi, rows, _ in parts:
            gram += rows.T @ (rows * (phi**2)[:, None])
        return float(self.rho_hd * np.max(np.abs(np.linalg.eigvals(minv @ gram)))) * 1.01

    def _cells(self, body, origin):
        """The body's cell fraction clamp(1/2 - sdf / h, 0, 1) on the cells of its bounding box
        (0 on solid cells): (low corner index, array)."""
        grid, h = self.grid, self.grid.cell_size
        e = body.extent()
        lo, hi = _box(body.x - origin - e - 0.5 * h, body.x - origin + e - 0.5 * h, h,
                      np.asarray(grid.shape), 1)
        axes = [(np.arange(a, b) + 0.5) * h + o for a, b, o in zip(lo, hi, origin)]
        phi = np.clip(0.5 - body.signed_distance(_lattice(axes)) / h, 0.0, 1.0)
        sl = tuple(slice(a, b) for a, b in zip(lo, hi))
        return lo, np.where(self.mask.solid[sl], 0.0, phi.reshape([len(x) for x in axes]))

    def _face_part(self, body, V, lo, phi_b, a, origin):
        """The faces of axis a with a fraction phi_s,f > 0 (0 on closed faces): the body's
        cell fraction on the upwind side by its predicted (pressure-row) velocity u, blended
        into the mean of the two sides where the face's Courant number |u| dt / h is below
        UPWIND_COURANT."""
        grid, h, d = self.grid, self.grid.cell_size, self.grid.dim
        shape = grid.face_shape(a)
        padded = np.pad(phi_b, [(1, 1) if k == a else (0, 0) for k in range(d)])
        n = phi_b.shape[a] + 1
        left = padded[tuple(slice(0, n) if k == a else slice(None) for k in range(d))]
        right = padded[tuple(slice(1, n + 1) if k == a else slice(None) for k in range(d))]
        # faces of the box (one more than its cells along a), cut at the grid's high side
        cut = tuple(slice(0, min(m, fs - l)) for m, fs, l in zip(left.shape, shape, lo))
        left, right = left[cut], right[cut]
        hi = [l + c.stop for l, c in zip(lo, cut)]
        axes = [np.arange(l, u) * h + (0.0 if k == a else 0.5 * h) + origin[k]
                for k, (l, u) in enumerate(zip(lo, hi))]
        rows_s = _velocity_rows(_lattice(axes) - body.x, a)
        rows_p = rows_s.copy()
        if body.shape == Shape.SPHERE:
            rows_p[:, d:] = 0.0
        u = rows_p @ np.asarray(V, float)
        sl = tuple(slice(l, u_) for l, u_ in zip(lo, hi))
        left, right = left.ravel(), right.ravel()
        theta = np.clip(np.abs(u) / self._blend_speed[a], 0.0, 1.0)
        phi = theta * np.where(u > 0, left, right) + (1.0 - theta) * 0.5 * (left + right)
        phi = phi * self.mask.open_face[a][sl].ravel()
        keep = phi > 0.0
        local = _lattice([np.arange(l, u_) for l, u_ in zip(lo, hi)])
        idx = np.ravel_multi_index(tuple(local[keep].T), shape).astype(np.int64)
        return (idx, np.ascontiguousarray(phi[keep]), np.ascontiguousarray(rows_s[keep]),
                np.ascontiguousarray(rows_p[keep]))

    def sand_share(self, denom: np.ndarray, face_phi: np.ndarray, axis: int) -> np.ndarray:
        """Denominator of the sand's velocity change dv = (h/dt) f / denom on the faces of
        ``axis``, given the plain method's ``denom`` (the donor volume fraction, floored).

        The QPs take the sand's flux through a face to be W phi_donor v, so they give it
        dv = (h/dt) f / phi_donor; its momentum change is then face_phi / (W phi_donor) times
        the QP's W f. On faces a moving collider covers in part, the splatted sand mass
        face_phi (sand smeared into it) is often much more than W phi_donor, and that layer was
        squirted along the blade's face at 3-10 times the blade's speed. There the sand gets at
        most the QP's momentum: denom = max(denom, face_phi / W). Not on the faces of dynamic
        bodies: there the donor denominator is what holds a resting body still (with this cap a
        disc resting on sand sank 0.7 cm further and rocked by a third of a cell)."""
        if self._kin_face is None:
            return denom
        covered = self._kin_face[axis] > 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            share = np.maximum(denom, face_phi / self.W[axis])
        return np.where(covered, share, denom)

    def gather(self, pos: np.ndarray, *face_vectors) -> tuple:
        """``transfer.gather_face_vectors`` of the face fields ``face_vectors`` to the particles
        at ``pos`` (region coordinates), each face weighted by the sand's share of the
        friction energy on it, (1 - sum of the dynamic bodies' phi_s,f)^2, and the weights
        normalised (a particle whose weights all but vanish, inside a body, gets the plain
        interpolation).

        Why: the QPs see the sand on a face a dynamic body covers only through its open share
        W (the pressure's flux W q, the friction's energy weight W^2), so its velocity change
        (h/dt) f / phi_donor there is set only as far as that share needs, and where W ~ 0 not
        at all: f then takes whatever values the stresses inside the body have. In 3D those
        reached 3 m/s (130 cells/s) on the bottom faces of a sphere at rest, 10 cells/s on faces
        a tenth open; the grains next to it, which interpolate these faces, were carried along
        its surface away from under it, and the sphere sank into the room they left at ~1
        cell/s (docs/method.md, Rigid bodies). Weighted by W the faces a tenth open still
        moved it at 0.2 cell/s; by W^2, 0.02. Faces of kinematic bodies keep their weight
        (``sand_share`` caps the sand's share there)."""
        plain = gather_face_vectors(self.grid, pos, *face_vectors)
        if not any(not b.kinematic for b in self.bodies):
            return plain
        weight = []
        for a in range(self.grid.dim):
            dyn = self.solid_face[a] - (0.0 if self._kin_face is None else self._kin_face[a])
            weight.append(np.ascontiguousarray(np.clip(1.0 - dyn, 0.0, 1.0) ** 2))
        weighted = [[w * f for w, f in zip(weight, fv)] for fv in face_vectors]
        *num, den = gather_face_vectors(self.grid, pos, *weighted, weight)
        ok = den > 1e-3
        safe = np.where(ok, den, 1.0)
        return tuple(np.where(ok, n / safe, p) for n, p in zip(num, plain))

    # ------------------------------------------------------------------ operators
    # kind: a ``Rows`` (or its value): Rows.FRICTION (B_s = B) or Rows.PRESSURE (B_p)
    def _bt(self, parts, faces, kind) -> np.ndarray:
        r = Rows(kind).part
        g = np.zeros(parts[0][2].shape[1])
        for part, f in zip(parts, faces):
            _gather(np.ascontiguousarray(f).ravel(), part[0], part[1], part[r], g)
        return g

    def _add_b(self, out, velocities, kind) -> list[np.ndarray]:
        """out[a] += (B V)_a for the bodies' velocities V (skipping None; out C-contiguous)."""
        r = Rows(kind).part
        for parts, V in zip(self.parts, velocities):
            if V is None:
                continue
            V = np.asarray(V, dtype=np.float64)
            for a, part in enumerate(parts):
                _scatter(out[a].ravel(), part[0], part[1], part[r], V)
        return out

    def _zeros(self):
        return [np.zeros(self.grid.face_shape(a)) for a in range(self.grid.dim)]

    def BT(self, faces, kind=Rows.FRICTION) -> list[np.ndarray]:
        """B_b^T f for each body: generalized sums sum_f phi_s,f f_f (e_a, r x e_a)."""
        return [self._bt(parts, faces, kind) for parts in self.parts]

    def B(self, velocities, kind=Rows.FRICTION) -> list[np.ndarray]:
        """Face field sum_b phi_s,f (v + w x r)_a."""
        return self._add_b(self._zeros(), velocities, kind)

    def _add_k(self, out, faces, kinds=(Rows.FRICTION, Rows.FRICTION)):
        """out += K faces with K = rho h^d B_x M^-1 B_y^T, kinds = (x, y), two ``Rows`` (or a
        string of their values, "sp"), skipping kinematic bodies (M^-1 = 0)."""
        dv = [self.rho_hd * (m @ self._bt(parts, faces, kinds[1])) if m.any() else None
              for parts, m in zip(self.parts, self.minv)]
        return self._add_b(out, dv, kinds[0])

    def K(self, faces, kinds=(Rows.FRICTION, Rows.FRICTION)) -> list[np.ndarray]:
        """rho h^d B_x M^-1 B_y^T faces (kinds (x, y), ``Rows``: friction-friction K_s,
        pressure-pressure K_p, and the cross terms K_sp, K_ps of the staggered projections)."""
        return self._add_k(self._zeros(), faces, kinds)

    def body_flux(self, velocities=None, kind=Rows.PRESSURE) -> list[np.ndarray]:
        """(dt/h) B V: the bodies' volume-fraction flux for the given (default: predicted)
        velocities; Rows.PRESSURE: what the constraint sees, Rows.FRICTION: the flux of the friction's energy
        term (eq. 5.26)."""
        vel = self.v_pred if velocities is None else velocities
        f = self.dt / self.grid.cell_size
        return [f * q for q in self.B(vel, kind)]

    def velocity_change(self, pressure_impulse, friction_impulse=None) -> list[np.ndarray]:
        """dV_b = M_b^-1 J_b for the scaled face impulses f_p = -D1 p and f_s = D2 s:
        J = (rho h^(d+1) / dt) (B_p^T f_p + B_s^T f_s)."""
        g = self.generalized_sums(pressure_impulse, friction_impulse)
        return [self.impulse_scale * (m @ x) for m, x in zip(self.minv, g)]

    def generalized_sums(self, pressure_impulse, friction_impulse=None) -> list[np.ndarray]:
        """B_p^T f_p + B_s^T f_s per body (``velocity_change``)."""
        g = self.BT(pressure_impulse, Rows.PRESSURE)
        if friction_impulse is not None:
            g = [a + b for a, b in zip(g, self.BT(friction_impulse, Rows.FRICTION))]
        return g

    def impulses(self, pressure_impulse, friction_impulse=None) -> list[np.ndarray]:
        """J_b = (rho h^(d+1) / dt) (B_p^T f_p + B_s^T f_s) [N s], per body (kinematic ones
        included): the generalized impulse (linear, then angular about the body's centre)
        the sand's constraint stresses give the body in the step (a diagnostic: the bodies
        move by ``velocity_change``)."""
        g = self.generalized_sums(pressure_impulse, friction_impulse)
        return [self.impulse_scale * x for x in g]

    def pressure_extra(self, faces):
        """(W - 1) f + K_p f (the coupling part of A1 between D1^T and D1)."""
        return self._add_k([w1 * f for w1, f in zip(self._w1, faces)], faces,
                           (Rows.PRESSURE, Rows.PRESSURE))

    def friction_extra(self, faces):
        """(W^2 - 1) f + K_s f (the coupling part of A2 between D2^T and D2)."""
        return self._add_k([w2 * f for w2, f in zip(self._w2, faces)], faces,
                           (Rows.FRICTION, Rows.FRICTION))

    def term(self, problem, kind: Rows) -> CoupledTerm:
        """The fused coupling part D^T E D of ``problem``'s QP matrix (Rows.PRESSURE: the
        pressure, E = (W - 1) + K_p; Rows.FRICTION: the friction, E = (W^2 - 1) + K_s), see
        ``CoupledTerm``."""
        return CoupledTerm(self, problem, kind)

    # ------------------------------------------------------------------ the step's algebra
    # what ``step`` asks of the coupling, the same methods as ``NeutralCoupling``'s
    def terms(self, pressure, friction, alpha: float) -> tuple:
        """The fused coupling parts of A1 and A2 (``term``) for the pressure and friction
        problems of the region, the friction's None without friction (alpha = 0)."""
        return (self.term(pressure, Rows.PRESSURE),
                self.term(friction, Rows.FRICTION) if alpha > 0 else None)

    def occupied(self, phi: np.ndarray) -> np.ndarray:
        """The occupied volume fraction the pressure constraint sees: phi + phi_s, the overlap
        already there tolerated (``density_correction.occupied``)."""
        return occupied(phi, self.phi_solid)

    @cached_property
    def _known_body_flux(self) -> list[np.ndarray]:
        return self.body_flux()

    @cached_property
    def _energy_body_flux(self) -> list[np.ndarray]:
        return self.body_flux(kind=Rows.FRICTION)

    def sand_flux(self, q) -> list[np.ndarray]:
        """W q: the sand's flux through a face is the open fraction W of it."""
        return [w * a for w, a in zip(self.W, q)]

    def friction_flux(self, q0, grad_p) -> list[np.ndarray]:
        """The flux of the friction's energy term with the pressure p fixed (b2's face field),
        W (q0 - W D1 p) + (B_s V - K_sp D1 p), for the sand's flux q0 (already W q0, from
        ``sand_flux``) and grad_p = D1 p."""
        return [w * (a - w * g) + qb - kg for w, a, g, qb, kg in
                zip(self.W, q0, grad_p, self._energy_body_flux,
                    self.K(grad_p, (Rows.FRICTION, Rows.PRESSURE)))]

    def known_flux(self, q0) -> list[np.ndarray]:
        """The known flux of the pressure constraint: the sand's q0 (W q0) and the bodies' B_p V."""
        return [a + b for a, b in zip(q0, self._known_body_flux)]

    def stress_flux(self, ds) -> list[np.ndarray]:
        """The flux change W D2 s + K_ps D2 s of a stress's divergence ds = D2 s."""
        return [w * d_ + e for w, d_, e in
                zip(self.W, ds, self.K(ds, (Rows.PRESSURE, Rows.FRICTION)))]

    def update_bodies(self, bodies, body_dv) -> None:
        """Set the dynamic ``bodies``' velocities to their predicted ones plus ``body_dv``
        (``velocity_change``)."""
        for body, V, dV in zip(bodies, self.v_pred, body_dv):
            body.velocity = V + dV


class NeutralCoupling:
    """The coupling of a step without bodies: W = 1, K = 0, no body flux, the plain method.
    It has ``Coupling``'s step methods (``step`` calls them unconditionally), each giving its
    input back or nothing to add, so the plain path costs no more than before."""

    phi_solid = None            # no body volume in the cells (``DensityCorrection``)

    def __init__(self, grid: Grid):
        self.grid = grid

    def terms(self, pressure, friction, alpha: float) -> tuple:
        return None, None

    def occupied(self, phi: np.ndarray) -> np.ndarray:
        return phi

    def sand_flux(self, q):
        return q

    def friction_flux(self, q0, grad_p) -> list[np.ndarray]:
        return [a - b for a, b in zip(q0, grad_p)]

    def known_flux(self, q0):
        return q0

    def stress_flux(self, ds):
        return ds

    def velocity_change(self, pressure_impulse, friction_impulse=None) -> list:
        return []

    def impulses(self, pressure_impulse, friction_impulse=None) -> list:
        return []

    def update_bodies(self, bodies, body_dv) -> None:
        pass

    def sand_share(self, denom: np.ndarray, face_phi: np.ndarray, axis: int) -> np.ndarray:
        return denom

    def gather(self, pos: np.ndarray, *face_vectors) -> tuple:
        return gather_face_vectors(self.grid, pos, *face_vectors)


def couple(grid: Grid, mask: SolidMask, origin: np.ndarray, bodies, dt: float, density: float,
           gravity: np.ndarray):
    """The coupling of one step on one region: ``Coupling`` with bodies (dynamic or kinematic),
    ``NeutralCoupling`` without."""
    if not bodies:
        return NeutralCoupling(grid)
    return Coupling(grid, mask, origin, bodies, dt, density, gravity)
