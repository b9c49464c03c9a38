"""One time step of the method (DESIGN.md §2, thesis fig. 5.7), composed from the term modules.

``step`` calls the stages in order, each a function of this module:

1. particles -> grid (``particles_to_grid``): cell volume fraction phi, face mass and momentum;
2. density correction where phi > 1 (``correct_density``, ``density_correction``), re-splat;
3. external force v* = v + dt g (``external_force``);
4. staggered projections (``solve_stresses``): friction (``friction``) with p fixed, pressure
   (``pressure``) with s fixed, warm-started, until the face flux stops changing or the cap is hit;
5. velocity update on faces that carry mass (``update_face_velocity``);
6. grid -> particles, the PIC/FLIP blend (``grid_to_particles``), then advection and contact:
   bodies with walls, push-out from bodies and solids (``advect_and_contact``, ``colliders``).

One path with and without bodies: the step's coupling (``coupling.couple``) is a
``coupling.Coupling`` when there are bodies and the neutral ``coupling.NeutralCoupling``
(W = 1, K = 0: the plain method) when there are none, and the stages call its methods
unconditionally.

The grid work is done on the active region around the sand (``region``), so the cost follows
the sand, not the domain.

Volume-fraction fluxes. The face flux of volume fraction in cells per step is
q = phi_f v dt / h with phi_f the donor-cell (upwind) volume fraction, used alike in the flux,
the friction energy and the velocity update (DESIGN.md §2b); solids count as empty donors, so
nothing flows out of a wall. The velocity change of a face is dv = (h/dt) dq / phi_donor, which is
what the QPs assumed; faces whose donor is (nearly) empty get the change of their neighbour
across the material instead (``extrapolate_surface_change``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from . import transfer
from .bodies import push_particles_out, resolve_wall_contact
from .colliders import push_out, solid_cells
from .config import Material, PressureSolver, SolverSettings, YieldSet
from .coupling import Coupling, NeutralCoupling, couple
from .emitters import Seeding, emit
from .forces import BoundaryOwners, step_forces
from .grid import Grid, SolidMask, pad_axis, take
from .operators import divergence
from .region import Region, RegionArrays, RegionCache
from .state import State


SURFACE_PHI = 0.3
"""Donor volume fraction below which a face counts as a free-surface face (see
``extrapolate_surface_change``)."""


LOOSE_RAMP = 0.2
"""Width in phi of the ramp from PIC to the blend's FLIP fraction below
``SolverSettings.flip_loose_phi``."""


BODY_GRAVITY_CFL = 0.07
"""With dynamic bodies the time step also keeps g dt^2 <= BODY_GRAVITY_CFL h: the distance a body
resting on sand is predicted to fall in one step (before the pressure holds it) stays a small
fraction of a cell. At h = 1 cm and dt = 1/60 s (g dt^2 = 0.27 h) a disc at rest on alpha = 0.6
sand started to roll, the rolling doubling every 0.05 s; at dt <= 1/120 s it stays at rest."""


CONTACT_SLOP = 0.05
"""Dynamic bodies' points closer than CONTACT_SLOP h to a domain wall or a static collider are
in contact with it (``bodies.resolve_wall_contact``)."""


DENSITY_PASS_RTOL = 0.1
"""Each density-correction pass after the first solves its QP to density_tol_solve or to this
fraction of its residual at its start (``qp.mprgp``'s rtol), whichever is looser: a pass's
particle transfer realises only part of the grid's correction, and the next pass corrects the
rest. Measured with it on every pass, the first included (2D a = 2 collapse at L0/h = 10, PIC;
a = 8 at L0/h = 10, FLIP 0.95; 4 passes): correction QP iterations per step 105 -> 30 and
190 -> 32, over-fill left per step 0.0050 -> 0.0057 and 0.023 -> 0.027 (mean of the step maxima
over 0-3 tau), runout 1.51 -> 1.52 and 7.75 -> 7.64. The first pass is solved to
density_tol_solve (it seeds the next step's start): 54 and 79 iterations per step then."""


@dataclass
class Model:
    """Everything about a simulation that does not change during it."""

    grid: Grid
    material: Material = field(default_factory=Material)
    settings: SolverSettings = field(default_factory=SolverSettings)
    gravity: tuple[float, ...] | None = None
    colliders: tuple = ()       # static box colliders (``colliders.BoxCollider``), voxelised
    movers: tuple = ()          # kinematic colliders (``colliders.MovingCollider``)
    emitters: tuple = ()        # sand sources (``emitters.Emitter``), in scene order
    seeding: Seeding | None = None   # the lattice rule emitted grains follow (with emitters)
    record_forces: bool = False     # StepStats.forces: the sand's force on walls and solids

    def __post_init__(self):
        if self.gravity is None:
            self.gravity = tuple([0.0] * (self.grid.dim - 1) + [-9.81])
        self.gravity = np.asarray(self.gravity, float)
        self.mask = SolidMask(self.grid, solid_cells(self.grid, self.colliders))
        self.regions = RegionCache(self.mask, margin=self.settings.region_margin,
                                   yield_set=self.material.yield_set)

    @cached_property
    def full_region(self) -> Region:
        """The whole domain as one region: built only when a step works on all of it
        (active_region off), or to read or convert whole-domain arrays."""
        return Region.build(self.mask, (0,) * self.grid.dim, self.grid.shape,
                            yield_set=self.material.yield_set)

    @property
    def pressure(self):
        """The whole domain's pressure problem (its packing lays out ``whole_pressure``)."""
        return self.full_region.pressure

    @property
    def friction(self):
        """The whole domain's friction problem (its packing lays out ``whole_stress``)."""
        return self.full_region.friction

    @property
    def friction_kind(self) -> str:
        """The ``RegionArrays.kind`` of this yield set's stress unknowns."""
        return f"friction:{YieldSet(self.material.yield_set).value}"

    def warm_start(self, kept, kind: str):
        """A warm start as ``RegionArrays``: as kept, or converted from a whole-domain array (a
        state restored from a checkpoint written before the region arrays); None when there is
        none or it holds the unknowns of another problem (a run resumed with the other yield
        set)."""
        if kept is None or isinstance(kept, RegionArrays):
            return kept if kept is None or kept.kind == kind else None
        full = self.full_region
        if kind == "cells":
            return full.keep(kept, None, "cells") if kept.shape == full.grid.shape else None
        problem = full.pressure if kind == "pressure" else full.friction
        return full.keep(kept, problem, kind) if kept.size == problem.packing.size else None

    def whole(self, kept, kind: str) -> np.ndarray | None:
        """A warm start of ``state`` (``state.pressure``, ``state.stress``, with ``kind``
        "pressure" or ``self.friction_kind``) as the whole domain's packed vector, zero outside
        the region it was kept on (``self.pressure.unpack``, ``self.friction.stresses`` read
        it); for ``"cells"`` a whole-domain cell array."""
        kept = self.warm_start(kept, kind)
        if kept is None:
            return None
        parts = kept.whole(self.grid.shape)
        return parts[0] if kind == "cells" else np.concatenate([a.ravel() for a in parts])

    @cached_property
    def boundary_owners(self) -> BoundaryOwners:
        """Which solid each boundary face touches (``forces.BoundaryOwners``; for forces)."""
        return BoundaryOwners(self)

    @property
    def scale(self) -> float:
        """rho_max h^2: p_hat = p dt^2 / scale."""
        return self.material.density * self.grid.cell_size**2

    def region(self, state: State) -> Region:
        """The box of cells this step works on (the whole domain if active_region is off):
        around the particles, the bodies, and the moving colliders that come within the
        margin of the particles' box (whole, so that the region's walls never cut one)."""
        if not self.settings.active_region or state.count == 0:
            return self.full_region
        points = state.x
        corners = [b.x + s * b.extent() for b in state.bodies for s in (-1.0, 1.0)]
        if self.movers:
            reach = (self.settings.region_margin + 2) * self.grid.cell_size
            lo, hi = points.min(axis=0) - reach, points.max(axis=0) + reach
            for mover in self.movers:
                c, e = mover.centre(state.t), mover.extent()
                if np.all(c + e > lo) and np.all(c - e < hi):
                    corners += [c - e, c + e]
        if corners:
            points = np.concatenate([points, np.clip(corners, 0, self.grid.size)])
        return self.regions.region(points)

    def kinematic_bodies(self, t: float, dt: float, region: Region | None = None,
                         indexed: bool = False) -> list:
        """The moving colliders as kinematic bodies for the step [t, t + dt]; with ``region``
        only those that reach into it (the others cannot touch the sand in this step); with
        ``indexed`` (index in ``movers``, body) pairs."""
        out = []
        for k, mover in enumerate(self.movers):
            if region is not None:
                c, e = mover.centre(t), mover.extent() + self.grid.cell_size
                lo = region.origin
                if np.any(c + e < lo) or np.any(c - e > lo + region.grid.size):
                    continue
            out.append((k, mover.body(t, dt)) if indexed else mover.body(t, dt))
        return out


@dataclass
class GridFields:
    phi: np.ndarray                 # cell volume fraction
    face_phi: list[np.ndarray]      # splatted face volume fraction (face mass / (rho_max h^d))
    velocity: list[np.ndarray]      # face velocity [m/s], 0 where no mass


def particles_to_grid(model: Model, state: State, region: Region | None = None) -> GridFields:
    """Splat the particles onto the grid of ``region`` (default: the whole domain)."""
    region = model.full_region if region is None else region
    grid = region.grid
    unit = model.material.density * grid.cell_volume
    x = state.x - region.origin
    cell_mass, face_mass, face_momentum = transfer.splat(grid, x, state.m, state.v)
    phi = cell_mass / unit
    phi[region.mask.solid] = 0.0
    face_phi, vel = [], []
    for mass, momentum in zip(face_mass, face_momentum):
        face_phi.append(mass / unit)
        vel.append(np.where(mass > 0, momentum / np.where(mass > 0, mass, 1.0), 0.0))
    return GridFields(phi, face_phi, vel)


def donor_phi(mask: SolidMask, phi: np.ndarray, velocity: list[np.ndarray]) -> list[np.ndarray]:
    """Upwind cell volume fraction on each face (solids and the outside count as empty)."""
    out = []
    for a in range(mask.grid.dim):
        padded = pad_axis(phi, a)
        left, right = take(padded, a, None, -1), take(padded, a, 1, None)
        out.append(np.where(mask.open_face[a], np.where(velocity[a] > 0, left, right), 0.0))
    return out


def extrapolate_surface_change(phi, donor, dv, axis, empty=None):
    """Velocity change on faces whose donor cell is empty (a free surface with the flow pointing
    into the material): their flux is zero whatever their velocity, so the QPs cannot see them.
    They take the change of the face across the neighbouring cell that holds the material, so
    the surface layer moves with the layer below it (a pile at rest stays at rest, free fall
    stays exact)."""
    empty = SURFACE_PHI if empty is None else empty
    padded = pad_axis(phi, axis)
    left, right = take(padded, axis, None, -1), take(padded, axis, 1, None)
    surface = (donor < empty) & (np.maximum(left, right) >= empty)
    dv_pad = pad_axis(dv, axis)
    from_left = take(dv_pad, axis, None, -2)    # face f-1
    from_right = take(dv_pad, axis, 2, None)    # face f+1
    extrap = np.where(left >= right, from_left, from_right)
    return np.where(surface, extrap, dv)


def time_step(model: Model, state: State, remaining: float) -> float:
    """Largest dt <= remaining such that (v_max + |g| dt) dt <= cfl h, and dt <= max_dt (with
    bodies also |g| dt^2 <= BODY_GRAVITY_CFL h).

    Speeds are L1 norms (sum of |components|): the donor-cell volume-fraction prediction never
    overshoots phi = 1 when the Courant numbers of all axes sum to at most 1 (with cfl <= 1)."""
    s = model.settings
    vmax = float(np.abs(state.v).sum(axis=1).max()) if state.count else 0.0
    for body in state.bodies:
        spin = float(np.abs(body.omega).sum()) * body.extent()
        vmax = max(vmax, float(np.abs(body.v).sum()) + spin)
    for mover in model.movers:
        vmax = max(vmax, mover.max_speed(state.t, state.t + min(s.max_dt, remaining)))
    g = float(np.abs(model.gravity).sum())
    limit = s.cfl * model.grid.cell_size
    if g > 0:
        dt = (-vmax + np.sqrt(vmax * vmax + 4 * g * limit)) / (2 * g)
    else:
        dt = limit / max(vmax, 1e-12)
    if state.bodies and g > 0:      # see BODY_GRAVITY_CFL
        dt = min(dt, np.sqrt(BODY_GRAVITY_CFL * model.grid.cell_size / g))
    dt = min(dt, s.max_dt, remaining)
    # no sliver of a step before a frame boundary: the last two steps are made equal. The QP
    # tolerances are per step (scaled flux), so a step much shorter than its neighbours turns
    # the same residual into a much larger velocity error (h/dt): in scenes/collapse_2d.toml a
    # 0.15 ms step after 2.15 ms ones threw grains 5 cm up at friction_tol 1e-4
    if remaining - dt < 0.05 * dt:          # the last step may be up to 5% longer
        return remaining
    if remaining < 2.0 * dt:                 # the last two steps equal, not a step and a sliver
        return 0.5 * remaining
    return dt


@dataclass
class StepStats:
    dt: float = 0.0
    staggered_iterations: int = 0
    staggered_change: float = 0.0
    pressure_iterations: int = 0
    pressure_residual: float = 0.0
    friction_iterations: int = 0
    friction_residual: float = 0.0
    friction_flux_stop: bool = False    # the last friction QP stopped on its flux (friction_flux_stop)
    density_iterations: int = 0
    density_residual: float = 0.0
    max_phi: float = 0.0
    max_phi_predicted: float = 0.0
    yield_ratio: float = 0.0        # max |s| / bound against the final pressure (1: on the yield surface)
    density_passes: int = 0         # correction passes taken (0: no cell over 1 + density_tol)
    max_overfill: float = 0.0       # max(phi - 1, 0) over fluid cells after the correction
    region_cells: int = 0
    forces: dict | None = None      # with Model.record_forces: ``forces.step_forces``
    times: dict = field(default_factory=lambda: {"transfer": 0.0, "density": 0.0,
                                                 "friction": 0.0, "pressure": 0.0})


def correct_density(model: Model, region: Region, state: State, fields: GridFields,
                    stats: StepStats, coupling: Coupling | NeutralCoupling) -> GridFields:
    """Density correction (method text eq. 5.14) by up to ``density_passes`` passes, each one
    solving the correction QP on the current splat, moving the particles by its displacement
    (times density_relaxation after the first pass; clamped to max_correction cells) and
    re-splatting, until the largest
    over-fill of the fluid cells is at most density_tol (docs/method.md, Density correction).
    The first pass starts from the previous step's first-pass potential and leaves its own as
    the next step's start. Records max_phi (before), density_passes and max_overfill (after) in
    ``stats``."""
    s = model.settings
    grid, fluid = region.grid, region.mask.fluid_cell

    def overfill(phi: np.ndarray) -> float:
        # occupied(phi, phi_s) exceeds 1 exactly where phi does, by as much: the sand's phi alone
        # gives the over-fill the pressure QP sees
        v = phi[fluid]
        return float(v.max()) - 1.0 if v.size else -1.0
    over = overfill(fields.phi)
    stats.max_phi = over + 1.0 if fields.phi[fluid].size else 0.0
    passes = 0
    if s.density_correction and over > s.density_tol:
        y0 = (np.zeros(grid.shape) if state.density_potential is None else
              region.take(model.warm_start(state.density_potential, "cells"), None)).ravel()
        phi_solid = coupling.phi_solid
        unit = model.material.density * grid.cell_volume
        phi = fields.phi
        while passes < s.density_passes and over > s.density_tol:
            res, face_disp = region.density.face_displacement(
                phi, y0, tol=s.density_tol_solve, rtol=DENSITY_PASS_RTOL if passes else 0.0,
                max_iter=s.max_qp_iterations, phi_solid=phi_solid)
            if passes == 0:
                state.density_potential = region.keep(res.x, None, "cells")
            stats.density_iterations += res.iterations
            stats.density_residual = max(stats.density_residual, res.residual)
            # the first pass moves the particles by the QP's own displacement, which the
            # transfer realises in full where the over-fill is broad; the later ones only see
            # what the transfer missed, over-fill at the scale of a cell, of which it realises
            # about half: they move by density_relaxation times theirs
            w = 1.0 if passes == 0 else s.density_relaxation
            if w != 1.0:
                face_disp = [w * d for d in face_disp]
            # only the particles the displacement reaches move; phi changes by their splat at
            # the new place less their splat at the old (the same sums as a re-splat, to
            # rounding); the passes need phi only, the fields are splatted once after them
            pos = state.x - region.origin
            sel = region.density.moving(pos, face_disp)
            last = passes + 1 == s.density_passes
            if 2 * sel.size > state.count:      # most of them: move all, re-splat phi
                state.x += region.density.particle_displacement(pos, face_disp,
                                                                s.max_correction)
                push_out(model.grid, model.colliders, state.x, state.v)
                if last:
                    fields = particles_to_grid(model, state, region)
                    phi = fields.phi
                else:
                    phi = transfer.scatter(grid, state.x - region.origin, state.m) / unit
                    phi[region.mask.solid] = 0.0
                    fields = None
            else:
                fields = None
                x_old = state.x[sel]
                x_new = x_old + region.density.particle_displacement(
                    x_old - region.origin, face_disp, s.max_correction)
                v_sel = state.v[sel]
                push_out(model.grid, model.colliders, x_new, v_sel)
                state.x[sel], state.v[sel] = x_new, v_sel
                m = state.m[sel]
                phi = phi + (transfer.scatter(grid, x_new - region.origin, m)
                             - transfer.scatter(grid, x_old - region.origin, m)) / unit
                phi[region.mask.solid] = 0.0
            over = overfill(phi)
            passes += 1
            # a later pass starts from 0: its over-fill is what the transfer missed, smaller
            # than the first pass's, and measured cheaper from 0 than from the last potential
            y0 = np.zeros_like(res.x)
        if fields is None:
            fields = particles_to_grid(model, state, region)
            over = overfill(fields.phi)
    stats.density_passes = passes
    stats.max_overfill = max(over, 0.0)
    return fields


def solve_stresses(model: Model, region: Region, state: State, fields: GridFields, vstar, dt,
                   stats: StepStats, coupling: Coupling | NeutralCoupling):
    """Staggered projections on the region (friction with p fixed, then pressure with s fixed).

    Returns the scaled face impulse field f = D2 s - D1 p, the donor volume fractions and the
    bodies' velocity changes (empty without bodies). The sand's flux changes by W f and the
    bodies' by K_p (-D1 p) + K_s D2 s (``coupling``; without bodies W = 1, K = 0)."""
    grid, s, mask = region.grid, model.settings, region.mask
    pressure, friction = region.pressure, region.friction
    h = grid.cell_size
    donor = donor_phi(mask, fields.phi, vstar)
    # the sand's flux through a face is the open fraction W of it
    q0 = coupling.sand_flux([donor[a] * vstar[a] * (dt / h) for a in range(grid.dim)])
    # overlap of sand and body that is already there (splatting smears sand half a cell into
    # the body) is tolerated, not corrected: phi + phi_s must not grow past max(it, 1)
    phi_total = coupling.occupied(fields.phi)
    # the coupling parts D^T E D of A1 and A2 as fused kernels on the faces the bodies
    # touch, with the exact lambda_max(D^T K D) for the solvers' step bounds (None without)
    p_term, f_term = coupling.terms(pressure, friction, model.material.alpha)
    # over-fill the density correction left (at most density_tol once it converged) is not turned
    # into an expansion within the step (method text: eq. 5.14 avoids that spurious corrective
    # pressure; eq. 5.9 forbids bounce): the QP sees at most 1 + pressure_overfill
    phi_total = np.minimum(phi_total, 1.0 + s.pressure_overfill)
    to_hat = dt * dt / model.scale
    p = (np.zeros(pressure.packing.size) if state.pressure is None else
         region.take(model.warm_start(state.pressure, "pressure"), pressure) * to_hat)
    stress_start = model.warm_start(state.stress, model.friction_kind)
    u = (np.zeros(friction.packing.size) if stress_start is None else
         region.take(stress_start, friction) * to_hat)
    alpha = model.material.alpha
    wall_mu = model.material.wall_friction
    q_prev = None
    q = q0
    change_2 = None         # the last staggered pass's flux change, 2-norm (friction_flux_stop)
    # inexact staggered passes: before the last pass the QPs need only be as accurate as the
    # staggered iteration itself, so each stops once it has cut its KKT residual by the factor
    # staggered_inner_reduction (or reached its tolerance, for friction at least
    # friction_inner_tol); the last pass (cap reached, or the flux change below staggered_tol
    # after a pass) is solved to the full tolerances
    final = s.staggered_iterations <= 1 or alpha == 0
    for it in range(s.staggered_iterations):
        final = final or it == s.staggered_iterations - 1
        rtol = 0.0 if final else s.staggered_inner_reduction
        t0 = time.perf_counter()
        p_cell, p_wall = pressure.unpack(p)
        grad_p = pressure.grad(p)
        if alpha > 0:
            # W (W q0 - W D1 p) + (B_s V - K_sp D1 p), with q0 already W q0
            q_p = coupling.friction_flux(q0, grad_p)
            flux_tol = (s.friction_flux_stop * change_2 if final and change_2 is not None
                        else 0.0)
            f_tol = s.friction_tol if final else max(s.friction_tol, s.friction_inner_tol)
            fres, _ = friction.solve(q_p, alpha, p_cell, p_wall, u, tol=f_tol,
                                     rtol=rtol, max_iter=s.max_qp_iterations, coupled=f_term,
                                     phi=fields.phi, wall_mu=wall_mu, flux_tol=flux_tol,
                                     step_start=s.friction_step_start,
                                     step_share=s.friction_step_share)
            u = fres.x
            stats.friction_iterations += fres.iterations
            stats.friction_residual = fres.residual
            stats.friction_flux_stop = fres.flux_stop
        t1 = time.perf_counter()
        q_s = coupling.known_flux(q0)
        if alpha > 0:       # W D2 s + K_ps D2 s
            q_s = [a + b for a, b in zip(q_s, coupling.stress_flux(friction.div(u)))]
        pres, q = pressure.solve(phi_total, q_s, p, tol=s.pressure_tol, rtol=rtol,
                                 max_iter=s.max_qp_iterations, coupled=p_term,
                                 multigrid=s.pressure_solver == PressureSolver.MULTIGRID,
                                 mg_sweeps=s.pressure_mg_sweeps)
        p = pres.x
        stats.pressure_iterations += pres.iterations
        stats.pressure_residual = pres.residual
        t2 = time.perf_counter()
        stats.times["friction"] += t1 - t0
        stats.times["pressure"] += t2 - t1
        stats.staggered_iterations = it + 1
        if final:
            if q_prev is not None:
                stats.staggered_change = max(float(np.abs(a - b).max()) for a, b in zip(q, q_prev))
            break
        if q_prev is not None:
            stats.staggered_change = max(float(np.abs(a - b).max()) for a, b in zip(q, q_prev))
            if s.friction_flux_stop > 0:
                change_2 = float(np.sqrt(sum(float(np.sum((a - b) ** 2))
                                             for a, b in zip(q, q_prev))))
            if stats.staggered_change < s.staggered_tol:
                final = True        # converged: one more pass at the full tolerances
        q_prev = q
    if alpha > 0:
        # the stress was bounded by the previous pass's pressure: how far the final one moved it
        p_cell, p_wall = pressure.unpack(p)
        m_final = friction.bounds(alpha, p_cell, p_wall, phi=fields.phi, wall_mu=wall_mu)
        if f_term is not None:
            m_final[f_term.inert] = 0.0
        stats.yield_ratio = friction.yield_ratio(u, m_final)
    state.pressure = region.keep(p / to_hat, pressure, "pressure")
    state.stress = region.keep(u / to_hat, friction, model.friction_kind)
    phi_next = phi_total - divergence(mask, q)
    fluid = mask.fluid_cell
    stats.max_phi_predicted = float(phi_next[fluid].max()) if fluid.any() else 0.0
    impulse_p = [-g for g in pressure.grad(p)]
    impulse_s = friction.div(u) if alpha > 0 else None
    impulse = (impulse_p if impulse_s is None else
               [i + d_ for i, d_ in zip(impulse_p, impulse_s)])
    body_dv = coupling.velocity_change(impulse_p, impulse_s)
    if model.record_forces:             # a diagnostic: nothing above depends on it
        stats.forces = {"impulses": coupling.impulses(impulse_p, impulse_s)}
    return impulse, donor, body_dv


def external_force(model: Model, fields: GridFields, dt: float) -> tuple[list, list]:
    """v* = v + dt g on the faces that carry mass (0 elsewhere); returns (v*, the faces that
    carry mass)."""
    has_mass = [fp > 0 for fp in fields.face_phi]
    vstar = [np.where(has_mass[a], fields.velocity[a] + dt * model.gravity[a], 0.0)
             for a in range(len(has_mass))]
    return vstar, has_mass


def update_face_velocity(region: Region, fields: GridFields, vstar, has_mass, impulse, donor,
                         dt: float, coupling: Coupling | NeutralCoupling) -> list[np.ndarray]:
    """The new face velocities v* + (h/dt) f / phi_donor on the open faces that carry mass
    (surface faces by ``extrapolate_surface_change``), the domain walls' normal component
    kept from pointing into them.

    The sand's velocity changes by (h/dt) f / phi_donor also in partly covered faces: the
    force on its share W of the face volume acts on its share W of the mass (on the faces of
    moving colliders capped to the QP's momentum: ``Coupling.sand_share``)."""
    mask, h = region.mask, region.grid.cell_size
    v_new = []
    for a in range(region.grid.dim):
        denom = coupling.sand_share(np.maximum(donor[a], SURFACE_PHI), fields.face_phi[a], a)
        dv = impulse[a] * (h / dt) / denom
        dv = extrapolate_surface_change(fields.phi, donor[a], dv, a)
        va = np.where(has_mass[a] & mask.open_face[a], vstar[a] + dv, 0.0)
        va = np.where(mask.wall_plus[a], np.minimum(va, 0.0), va)
        va = np.where(mask.wall_minus[a], np.maximum(va, 0.0), va)
        v_new.append(va)
    return v_new


def grid_to_particles(model: Model, region: Region, state: State, fields: GridFields, v_new,
                      dt: float, coupling: Coupling | NeutralCoupling) -> np.ndarray:
    """Set the particles' velocities to the PIC/FLIP blend of the new face velocities (FLIP:
    their own plus the faces' change; ramped to PIC in loose sand, ``flip_loose_phi``);
    returns the PIC velocities, which move them."""
    s, grid = model.settings, region.grid
    dv_faces = [v_new[a] - fields.velocity[a] for a in range(grid.dim)]
    x_local = state.x - region.origin
    # with dynamic bodies each face counts by the sand's weight on it (``Coupling.gather``)
    v_pic, dv_particle = coupling.gather(x_local, v_new, dv_faces)
    v_flip = state.v + dv_particle
    r = s.flip_fraction(dt)         # per step or per unit time (``SolverSettings.flip_blend``)
    if s.flip_loose_phi > 0 and 0 < r:
        phi_p = transfer.gather(grid, x_local, fields.phi)
        ramp = np.clip((phi_p - (s.flip_loose_phi - LOOSE_RAMP)) / LOOSE_RAMP, 0.0, 1.0)
        r = (r * ramp)[:, None]
    state.v = r * v_flip + (1 - r) * v_pic
    return v_pic


def advect_and_contact(model: Model, state: State, bodies: list, v_pic: np.ndarray,
                       dt: float) -> None:
    """Move the particles by their PIC velocity and the bodies (dynamic and kinematic) by
    theirs, then resolve the contacts: the dynamic bodies with the domain walls and static
    colliders, the grains pushed out of the bodies and the colliders."""
    h = model.grid.cell_size
    x_before, before = state.x.copy(), [b.copy() for b in bodies]
    state.x += dt * v_pic
    for body in bodies:
        body.integrate(dt)
    # dynamic bodies meet the domain walls and static colliders by an inelastic contact after
    # the move (the pressure's wall unknowns do not stop them: see docs/method.md, Rigid bodies);
    # again after the grains' push-out, whose impulse on a body may point into a wall
    boxes = [c.snapped(model.grid) for c in model.colliders]
    mu = model.material.wall_mu    # Coulomb friction of the contact (``resolve_wall_contact``)
    for body in state.bodies:
        resolve_wall_contact(body, model.grid.size, boxes, CONTACT_SLOP * h, friction=mu)
    push_particles_out(bodies, state.x, state.v, 1e-3 * h, before, x_before, state.m)
    for body in state.bodies:
        resolve_wall_contact(body, model.grid.size, boxes, CONTACT_SLOP * h, friction=mu)
    push_out(model.grid, model.colliders, state.x, state.v)


def step(model: Model, state: State, dt: float) -> StepStats:
    """Advance ``state`` by dt in place; return per-step statistics. The stages of the module
    docstring, in order, on the region around the sand; without bodies the coupling is the
    neutral one (``coupling.NeutralCoupling``: the plain method)."""
    stats = StepStats(dt=dt)
    t0 = time.perf_counter()
    region = model.region(state)
    stats.region_cells = int(np.prod(region.grid.shape))
    fields = particles_to_grid(model, state, region)                        # 1
    stats.times["transfer"] += time.perf_counter() - t0
    bodies = state.bodies + model.kinematic_bodies(state.t, dt, region)
    coupling = couple(region.grid, region.mask, region.origin, bodies, dt,
                      model.material.density, model.gravity)
    t0 = time.perf_counter()
    fields = correct_density(model, region, state, fields, stats, coupling)  # 2
    stats.times["density"] += time.perf_counter() - t0
    vstar, has_mass = external_force(model, fields, dt)                      # 3
    impulse, donor, body_dv = solve_stresses(model, region, state, fields, vstar, dt, stats,
                                             coupling)                       # 4
    coupling.update_bodies(state.bodies, body_dv)
    t0 = time.perf_counter()
    v_new = update_face_velocity(region, fields, vstar, has_mass, impulse, donor, dt,
                                 coupling)                                   # 5
    v_pic = grid_to_particles(model, region, state, fields, v_new, dt, coupling)  # 6
    if model.record_forces:
        movers = [k for k, _ in model.kinematic_bodies(state.t, dt, region, indexed=True)]
        # the momentum of the sand on closed faces (mass splatted into a solid), which the
        # step sets to 0: the solid takes it
        unit = model.material.density * region.grid.cell_volume
        held = region.paste([np.where(region.mask.open_face[a], 0.0,
                                      unit * fields.face_phi[a] * vstar[a])
                             for a in range(model.grid.dim)],
                            [(a,) for a in range(model.grid.dim)],
                            [model.grid.face_shape(a) for a in range(model.grid.dim)])
        stats.forces = step_forces(model, state, stats.forces["impulses"], movers, dt, held)
    advect_and_contact(model, state, bodies, v_pic, dt)
    stats.times["transfer"] += time.perf_counter() - t0
    state.t += dt
    state.steps += 1
    if model.emitters:
        emit_sand(model, state)
    return stats


def emit_sand(model: Model, state: State) -> int:
    """The emitters' grains owed at the step's end (``emitters.emit``), kept out of the static
    colliders and of the bodies (dynamic, and the moving colliders at state.t); returns how many
    were added."""
    boxes = [c.snapped(model.grid) for c in model.colliders]
    bodies = state.bodies + model.kinematic_bodies(state.t, 0.0)

    def blocked(p: np.ndarray) -> np.ndarray:
        out = np.zeros(len(p), bool)
        for solid in boxes + bodies:
            out |= solid.signed_distance(p) < 0
        return out
    if state.emitted is None:
        state.emitted = np.zeros(len(model.emitters), np.int64)
    return emit(model.emitters, model.seeding, state, state.t, blocked)
