"""The force and torque the sand exerts on the domain walls, the static colliders, the moving
colliders and the rigid bodies in one step, from the step's constraint stresses (a diagnostic
of ``[output] forces``: computed after the projections, it changes nothing;
docs/output-format.md, Forces).

Walls and static colliders. The step changes the sand's momentum on its open faces (those
touching a fluid cell, wall faces included) by dt h^(d-1) (-D1 p + D2 s) (p, s in Pa, unit
differences: ``operators``). Summed over the faces of each axis the interior unknowns cancel
and only the boundary's terms are left, each on a face (or an edge) where the sand meets a
solid: the pressure sum telescopes to the wall unknowns, +p_w on a wall face whose solid is on
the low side, -p_w on the high side (the wall's normal stress: the whole normal force, the
diagonal s_aa telescoping to 0); the stress sum over the open faces is the sum over all faces
(which telescopes to the off-diagonal s_ab on the domain's boundary planes: the walls'
friction) less the sum over the closed faces, inside the solids (a collider's friction: the
s_ab on the edges of its surface). Each term is given to the solid it touches
(a domain wall by its plane; a closed face inside the domain by its solid cell's collider), the
sand's force on the solid being minus the force on the sand; torques are about the wall's
centre (the middle of its side of the domain) or the collider box's centre.

Bodies and moving colliders: their generalized impulse J = (rho h^(d+1) / dt)(B_p^T f_p +
B_s^T f_s) of the step (``Coupling.impulses``; kinematic ones included), over dt: force, then
torque about the body's centre.

All in N (per unit depth in 2D) and N m; 2D torques are about the out-of-plane axis.
"""
from __future__ import annotations

import numpy as np

from .colliders import solid_cells
from .operators import stress_div


def _torque(r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """r x f for (n, d) arrays: (n,) in 2D, (n, 3) in 3D."""
    if r.shape[1] == 2:
        return r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]
    return np.cross(r, f)


def _positions(shape, h: float, nodes) -> np.ndarray:
    """(prod(shape), d) coordinates of an array node-aligned on the axes ``nodes``."""
    axes = [(np.arange(n) + (0.0 if a in nodes else 0.5)) * h for a, n in enumerate(shape)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(shape))


class BoundaryOwners:
    """Which solid each boundary face of the grid touches: 0 .. 2d-1 the domain walls (2a: the
    low side of axis a, 2a + 1 the high side), 2d + k static collider k; -1 elsewhere.
    ``walls[a]``: on the wall faces (a fluid and a solid cell; the pressure's wall unknowns),
    the solid side; ``closed[a]``: on the faces that are not open (two solid cells), the low
    one. ``centres``: the reference point of each (torques)."""

    def __init__(self, model):
        grid, mask = model.grid, model.mask
        d = grid.dim
        cells = np.full(grid.shape, -1)
        for k, col in enumerate(model.colliders):
            cells[solid_cells(grid, [col]) & (cells < 0)] = 2 * d + k
        self.walls, self.closed = [], []
        for a in range(d):
            pad = [(1, 1) if b == a else (0, 0) for b in range(d)]
            low_pad = np.pad(cells, pad, constant_values=2 * a)
            high_pad = np.pad(cells, pad, constant_values=2 * a + 1)
            low = np.take(low_pad, np.arange(grid.shape[a] + 1), axis=a)
            high = np.take(high_pad, np.arange(1, grid.shape[a] + 2), axis=a)
            self.walls.append(np.where(mask.wall_minus[a], low,
                                       np.where(mask.wall_plus[a], high, -1)))
            self.closed.append(np.where(mask.open_face[a], -1, low))
        size = np.asarray(grid.size, float)
        centres = []
        for a in range(d):
            for side in (0.0, 1.0):
                c = size / 2
                c[a] = side * size[a]
                centres.append(c)
        for col in model.colliders:
            box = col.snapped(grid)
            centres.append(0.5 * (np.asarray(box.lo, float) + np.asarray(box.hi, float)))
        self.centres = np.array(centres)
        self.count = len(centres)


def wall_forces(model, state, owners: BoundaryOwners, held=None,
                dt: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(force (n, d), torque (n,) or (n, 3)) the sand exerts on each of ``owners``' solids,
    from the state's pressure and stress (the step's, in Pa), and ``held``: per axis the
    momentum [kg m/s] of the sand on the closed faces, which the step sets to 0 (the solid
    takes it: held / dt)."""
    grid, mask = model.grid, model.mask
    d, h = grid.dim, grid.cell_size
    area = h ** (d - 1)
    n = owners.count
    force = np.zeros((n, d))
    torque = np.zeros((n,) if d == 2 else (n, 3))
    if held is not None:
        for a in range(d):
            pos = _positions(grid.face_shape(a), h, (a,))
            add_raw = -np.asarray(held[a]).ravel() / dt     # minus: ``add`` takes the sand's
            keep = (owners.closed[a].ravel() >= 0) & (add_raw != 0)
            ids = owners.closed[a].ravel()[keep]
            f = np.zeros((len(ids), d))
            f[:, a] = -add_raw[keep]
            np.add.at(force, ids, f)
            np.add.at(torque, ids, _torque(pos[keep] - owners.centres[ids], f))
    pressure = model.whole(state.pressure, "pressure")
    if pressure is None:
        return force, torque
    _, p_wall = model.pressure.unpack(pressure)
    stress = model.whole(state.stress, model.friction_kind)
    has_stress = model.material.alpha > 0 and stress is not None
    if has_stress:
        s_diag, s_off = model.friction.stresses(stress)
        div_all = stress_div(mask, s_diag, s_off, masked=False)

    def add(ids, pos, axis, values):
        """Force ``values`` along ``axis`` on the sand at ``pos`` from solids ``ids``."""
        keep = (ids >= 0) & (values != 0)
        ids, pos, values = ids[keep], pos[keep], values[keep]
        f = np.zeros((len(values), d))
        f[:, axis] = -values                            # the sand's force on the solid
        np.add.at(force, ids, f)
        np.add.at(torque, ids, _torque(pos - owners.centres[ids], f))

    for a in range(d):
        pos = _positions(grid.face_shape(a), h, (a,))
        on_sand = area * (np.where(mask.wall_minus[a], p_wall[a], 0.0)
                          - np.where(mask.wall_plus[a], p_wall[a], 0.0))
        add(owners.walls[a].ravel(), pos, a, on_sand.ravel())
        if has_stress:
            closed = -area * np.where(mask.open_face[a], 0.0, div_all[a])
            add(owners.closed[a].ravel(), pos, a, closed.ravel())
    if has_stress:
        # the sum over all faces: the off-diagonal s_ab on the domain's boundary planes
        for (i, j), edge in zip(grid.edge_pairs, s_off):
            pos = _positions(edge.shape, h, (i, j))
            for a, b in ((i, j), (j, i)):       # faces normal to a get d_b s_ab
                for side, sign in ((0, -1.0), (-1, 1.0)):
                    sel = [slice(None)] * d
                    sel[b] = side
                    vals = np.zeros(edge.shape)
                    vals[tuple(sel)] = sign * area * edge[tuple(sel)]
                    ids = np.full(edge.shape, 2 * b + (side == -1))
                    add(ids.ravel(), pos, a, vals.ravel())
    return force, torque


def step_forces(model, state, impulses, movers, dt: float, held=None) -> dict:
    """The sand's force and torque on everything in one step: ``walls`` (2d, d) and
    ``wall_torque``, ``static`` / ``static_torque`` (model.colliders), ``movers`` /
    ``mover_torque`` (model.movers; zero where a mover did not reach the step's region),
    ``bodies`` / ``body_torque`` (state.bodies). ``impulses``: ``Coupling.impulses`` of the
    step (dynamic bodies first, then the kinematic ones of ``movers``, their indices)."""
    owners = model.boundary_owners
    d = model.grid.dim
    force, torque = wall_forces(model, state, owners, held, dt)
    na = 1 if d == 2 else 3
    n_b, n_m = len(state.bodies), len(model.movers)
    bodies, movers_f = np.zeros((n_b, d + na)), np.zeros((n_m, d + na))
    for k, J in enumerate(impulses):
        if k < n_b:
            bodies[k] = np.asarray(J) / dt
        else:
            movers_f[movers[k - n_b]] = np.asarray(J) / dt
    ang = (lambda a: a[:, d]) if d == 2 else (lambda a: a[:, d:])
    w = 2 * d
    return {"walls": force[:w], "wall_torque": torque[:w],
            "static": force[w:], "static_torque": torque[w:],
            "movers": movers_f[:, :d], "mover_torque": ang(movers_f),
            "bodies": bodies[:, :d], "body_torque": ang(bodies)}
