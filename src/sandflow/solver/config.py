"""Static description of a simulation: material and solver settings (SI units).

These are immutable; the evolving arrays live in ``state.State``. The measured calibration
tables behind ``Material.alpha_for_pile_angle`` are in ``calibration``.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from . import calibration


class YieldSet(StrEnum):
    """How the yield condition is discretised (``Material.yield_set``, the scene's
    ``[material] yield``); the values are the scene file's strings."""

    CONE = "cone"
    """eq. 5.4 itself, sqrt(J2) <= mu p, one ball per cell (``friction_cone``; isotropic)."""
    BOX = "box"
    """the thesis's eq. 5.15, |s_ij| <= alpha p per component (``friction``; anisotropic)."""


class FlipBlend(StrEnum):
    """How the PIC/FLIP blend's ``flip_ratio`` is counted (``SolverSettings.flip_blend``, the
    scene's ``[solver] flip_blend``); the values are the scene file's strings."""

    STEP = "step"
    """the FLIP fraction flip_ratio kept per step."""
    TIME = "time"
    """the FLIP fraction flip_ratio kept per ``flip_time`` seconds."""


class PressureSolver(StrEnum):
    """How the pressure QP is solved (``SolverSettings.pressure_solver``, the scene's
    ``[solver] pressure_solver``); the values are the scene file's strings."""

    MPRGP = "mprgp"
    """MPRGP from the previous pass's pressure (``qp_kernels.mprgp_pressure``)."""
    MULTIGRID = "multigrid"
    """the active-set multigrid solve (``pressure_multigrid``) as MPRGP's warm start (the
    default)."""



@dataclass(frozen=True)
class Material:
    """Granular material (the scene's ``[material]``). Each field's docstring gives its meaning
    and unit ([-]: dimensionless)."""

    density: float = 1600.0
    """rho_max, the density of packed sand at rest [kg/m^3]."""
    alpha: float = 0.5
    """Friction coefficient of the method text's Drucker-Prager form ||s||_F <= sqrt(3) alpha p
    (eq. 5.4) [-]. alpha = 0 is a frictionless granular "liquid"."""
    yield_set: YieldSet = YieldSet.CONE
    """How the yield condition is discretised (a ``YieldSet``; scene key ``yield``; no unit).
    "cone": eq. 5.4 itself, sqrt(J2) <= mu p with mu = sqrt(3/2) alpha, one ball per cell
    (``friction_cone``; isotropic). "box": the thesis's eq. 5.15, |s_ij| <= alpha p per
    component (``friction``; anisotropic, weak in extension; kept for comparison)."""
    wall_friction: float | None = None
    """Coulomb coefficient of the domain walls and static colliders against the sand,
    |tau| <= wall_friction sigma_n [-]; None: the sand's own (``mu``)."""

    YIELD_SETS = tuple(YieldSet)

    def __post_init__(self):
        object.__setattr__(self, "yield_set", YieldSet(self.yield_set))

    @property
    def mu(self) -> float:
        """The internal friction coefficient tan(theta) of the yield set [-]: the cone's
        sqrt(J2) <= mu p holds a layer on a slope up to atan(mu); mu = sqrt(3/2) alpha (the box
        has no single one; the same value is returned for it)."""
        return float(np.sqrt(1.5) * self.alpha)

    @property
    def wall_mu(self) -> float:
        """The walls' Coulomb coefficient: wall_friction, or the sand's own (the cone's mu, the
        box's alpha, which is what the box always used)."""
        if self.wall_friction is not None:
            return float(self.wall_friction)
        return self.mu if self.yield_set == YieldSet.CONE else float(self.alpha)

    @staticmethod
    def alpha_for_friction_angle(angle_deg: float) -> float:
        """The cone's alpha for an internal friction angle theta [deg]: mu = tan(theta) (a layer
        on a slope steeper than theta flows, one flatter holds), alpha = sqrt(2/3) tan(theta).
        (The method text's alpha = sqrt(2/3) sin(theta) gives sqrt(J2) <= sin(theta) p, which
        arrests flowing sand at atan(sin theta): 26.6 deg for theta = 30 deg.)"""
        return float(np.sqrt(2.0 / 3.0) * np.tan(np.radians(angle_deg)))

    @staticmethod
    def alpha_for_pile_angle(angle_deg: float, flip_ratio: float | None = None,
                             dim: int = 2) -> float:
        """alpha that gives a pile of slope ``angle_deg`` [deg] in a ``dim``-D domain at
        ``flip_ratio`` (default: ``SolverSettings.flip_ratio``'s): the measured calibration
        ``calibration.alpha_for_pile_angle`` (its tables, their sources and limits there).
        Angles beyond the table raise a ``calibration.CalibrationRangeError``."""
        if flip_ratio is None:
            flip_ratio = SolverSettings.flip_ratio
        return calibration.alpha_for_pile_angle(angle_deg, flip_ratio, dim)


FLIP_BLENDS = tuple(FlipBlend)
"""The values of ``SolverSettings.flip_blend``."""

PRESSURE_SOLVERS = tuple(PressureSolver)
"""The values of ``SolverSettings.pressure_solver``."""

FLIP_TIME = 1.0 / 240.0
"""Default reference time t_ref of the per-unit-time FLIP blend [s] (``SolverSettings.flip_time``):
about the step of today's flowing scenes (h = 1-2 cm at cfl 0.5: median steps 2.5-6 ms in
scenes/*_2d.toml and collapse_3d), so flows behave about as with the per-step blend, while sand at
rest (steps of max_dt = 1/60 s) keeps 0.95^4 = 0.81 of FLIP per step instead of 0.95. The
default blend stays "step": docs/method.md, "Grid to particles", has the measurements."""


@dataclass(frozen=True)
class SolverSettings:
    """Numerical settings (the scene's ``[solver]``: its keys are these fields' names). Each
    field's docstring gives its meaning and unit ([-]: dimensionless)."""

    flip_ratio: float = 0.95
    """FLIP fraction of the PIC/FLIP blend, 0 = PIC, 1 = pure FLIP [-]. Its meaning depends on
    ``flip_blend``: the FLIP fraction kept per step ("step"), or per ``flip_time`` seconds
    ("time"); see ``flip_fraction``."""
    flip_blend: FlipBlend = FlipBlend.STEP
    """How flip_ratio is counted (a ``FlipBlend``; no unit). "step" (default): every step keeps
    the fraction flip_ratio of FLIP, so the PIC damping per second grows as dt shrinks (with h
    at a fixed cfl); "time": the FLIP fraction per step is flip_ratio ** (dt / flip_time), so
    the damping is a rate, (1 - r)/dt -> -ln(flip_ratio) / flip_time per second as dt -> 0, the
    same for every dt and h."""
    flip_time: float = FLIP_TIME
    """The reference time t_ref of the "time" blend: a step of dt = flip_time keeps flip_ratio
    of FLIP, as the "step" blend does at every dt [s]."""
    flip_loose_phi: float = 0.0
    """PIC where the sand is loose: a particle whose interpolated cell volume fraction phi is
    below flip_loose_phi - 0.2 takes the PIC velocity, above flip_loose_phi the blend's FLIP
    fraction, linear between; 0 turns it off [-]."""
    cfl: float = 0.5
    """Largest distance a particle may travel in one step (L1 norm of its velocity) [cells]."""
    max_dt: float = 1.0 / 60.0
    """Upper bound on the time step [s]."""
    pressure_tol: float = 1e-5
    """Natural KKT residual of the pressure QP, infinity norm, in volume fraction [-]."""
    friction_tol: float = 1e-4
    """Natural KKT residual of the friction QP, infinity norm, in scaled flux (volume fraction
    x cells per step) [-]. 1e-4: the face flux converges far more slowly than this residual (on
    a final-pass QP of the 1 m cube collapse the flux is 7.1e-4 from the solution at 1e-4 and
    still 3.3e-4 at 1e-5, for 5x the iterations), both below the staggered iteration's own
    change after its last pass (about 5e-3); the validation cases friction_angle, repose and
    lube2005_collapse gave the same results within their seed scatter at 1e-4 and 1e-5
    (docs/method.md, QP solvers)."""
    pressure_solver: PressureSolver = PressureSolver.MULTIGRID
    """How the pressure QP is solved (a ``PressureSolver``; no unit). "multigrid" (default):
    first the primal-dual active set method with multigrid-preconditioned conjugate gradients
    (``pressure_multigrid``), then MPRGP from its result to the same pressure_tol (so the same
    stopping rule and feasibility); with bodies plain MPRGP (their coupling term is not in the
    preconditioner). "mprgp": MPRGP warm-started with the previous pass's pressure (the only
    solver before issue 14's multigrid). The density correction's QP keeps MPRGP
    (docs/method.md, "Multigrid for the pressure")."""
    pressure_mg_sweeps: int = 2
    """Red-black Gauss-Seidel sweeps before and after each coarse correction of the pressure
    multigrid's V-cycle (``pressure_solver = "multigrid"``) [sweeps]. More sweeps: fewer CG
    iterations, each dearer; the stopping rule is the same pressure_tol. 2 (default since
    session 15): the pressure phase 27-38% shorter than with 1 (the only value before; runs
    recorded before this key resume with it), validated side by side (docs/method.md,
    "Multigrid for the pressure")."""
    friction_flux_stop: float = 0.0
    """The last staggered pass's friction QP stops also once its face flux moves, from one
    residual check to the next (5 iterations), by at most this fraction of what the staggered
    pass before it changed the flux (both 2-norms over the region's faces, scaled flux); the
    staggered loop's own change is the accuracy the step has anyway, and at rest it is small,
    so resting sand keeps the friction_tol stop. 0 turns it off: the KKT residual alone. 0.05
    cuts 3D friction iterations by 18-34% (side by side in docs/method.md) [-]."""
    friction_step_start: float = 1.0
    """Where the friction solver's FISTA step starts, as a multiple of the friction operator's
    largest eigenvalue on the infinite grid, L_int (the cone's 4 in 2D and 3D, the box's 8 /
    16): the step starts at 1 / min(L, friction_step_start L_int), L the proven bound (the
    cone's 4 / 8, the box's 8 / 16; with bodies the coupling term's norm is added to both),
    and a step d that fails the descent-lemma test d.A d <= d.d / step is redone with the step
    divided by 1.5, never below 1 / L (``qp.apgd``'s lipschitz_start), afresh in each solve.
    2 (or more) keeps the fixed step 1 / L everywhere (what runs did before this setting);
    1 (default) starts the 3D cone at L_int = 4, half its bound, which walls and solids raise
    to 4.8-6.7, and changes nothing where the bound is L_int itself (2D, the box): 28% fewer
    3D friction iterations, validated side by side (docs/method.md, "Friction step bound") [-]."""
    friction_inner_tol: float = 0.0
    """A floor on the friction QP's tolerance in the staggered passes before the last: each stops
    once its KKT residual is below max(friction_tol, friction_inner_tol, staggered_inner_reduction
    x its residual at the warm start) (same norm and units as friction_tol). Those passes only
    need the staggered iteration's own accuracy, and with a good warm start the relative
    reduction alone drives them to about 2 friction_tol. 0 (default): no floor, what runs did
    before this setting [-]."""
    friction_step_share: float = 0.5
    """A second cap on where the friction FISTA's step starts: at most 1 / (friction_step_share
    L_sand), L_sand the sand's step bound (the cone's 4 / 8, the box's 8 / 16; with bodies the
    coupling term's norm is added on top), so the step starts at 1 / min(L, friction_step_start
    L_int, friction_step_share L_sand) and backtracks as with friction_step_start. Unlike
    friction_step_start it reaches 2D and the box, whose bound is their L_int. 0.5 (default
    since session 15): every yield set starts at half its bound (the 3D cone at L_int = 4 as
    before), 13-21% fewer 2D friction iterations, validated side by side (docs/method.md,
    "Backtracking step"); 1: no cap beyond friction_step_start (what runs did before this
    setting, which they resume with) [-]."""
    max_qp_iterations: int = 3000
    """Cap on the iterations of each QP solve [iterations]."""
    staggered_iterations: int = 3
    """Cap on the friction/pressure staggered projections per step [passes]."""
    staggered_tol: float = 1e-5
    """Stop the staggered loop when the face flux changes less than this (infinity norm, volume
    fraction x cells per step) [-]."""
    staggered_inner_reduction: float = 0.01
    """In the staggered passes before the last, each QP stops once its KKT residual is below
    this fraction of its residual at the warm start (or below its tolerance); the last pass is
    solved to pressure_tol and friction_tol. 0 solves every pass to the full tolerances [-]."""
    density_correction: bool = True
    """Apply the method text's eq. 5.14 where phi > 1 + density_tol (a switch; no unit)."""
    density_tol: float = 1e-3
    """Over-fill that triggers the density correction, and that its passes aim for [-]."""
    density_tol_solve: float = 1e-4
    """KKT tolerance of the density-correction QP [-]."""
    max_correction: float = 0.25
    """Largest density-correction displacement of a particle per pass [cells]."""
    density_passes: int = 4
    """Cap on density-correction passes per step (each re-splats; they stop once the largest
    over-fill is at most density_tol) [passes]. 1 with a large pressure_overfill is the single
    pass of sandflow before issue 13."""
    density_relaxation: float = 2.0
    """The passes after the first move the particles by this multiple of the QP's displacement,
    in (0, 2] [-]: what the first pass leaves is over-fill at the scale of a cell, of which the
    particle transfer (face -> particle interpolation, then the splat) realises only about
    half; 2 removes 0.5-0.75 of it per pass, 1 0.25-0.5 (docs/method.md, Density correction)."""
    pressure_overfill: float = 1e-3
    """Largest over-fill the pressure QP sees: b1 = 1 - min(phi, 1 + pressure_overfill), so
    over-fill the correction left is not expanded away within the step as a velocity [-].
    Default: density_tol's default."""
    active_region: bool = True
    """Work only on the box of cells around the particles (``region``; a switch; no unit)."""
    region_margin: int = 3
    """Cells added around the particles' bounding box for the active region [cells]."""

    def __post_init__(self):
        object.__setattr__(self, "flip_blend", FlipBlend(self.flip_blend))
        object.__setattr__(self, "pressure_solver", PressureSolver(self.pressure_solver))

    def flip_fraction(self, dt: float) -> float:
        """FLIP fraction r of the step's blend v = r v_flip + (1 - r) v_pic.

        "step": r = flip_ratio whatever dt. "time": r = flip_ratio ** (dt / flip_time), so that
        n steps of dt / n keep the same FLIP share of the velocity history as one step of dt:
        r(dt/2)^2 = r(dt). Pure PIC (0) and pure FLIP (1) are the same in both modes."""
        r = float(self.flip_ratio)
        if self.flip_blend == FlipBlend.STEP or r <= 0.0 or r >= 1.0:
            return r
        return r ** (float(dt) / self.flip_time)
