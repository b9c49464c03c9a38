"""Emitters: regions where packed sand appears during a run, at a prescribed rate.

An emitter (``Emitter``) has a region (``BoxRegion``, ``SphereRegion``: anything with
``bounds()`` and ``contains(points)``, so a mesh's inside test can serve later), a velocity
[m/s] its grains start with, a rate [m^3/s of packed sand; m^2/s per unit depth in 2D] and a
time window [start, stop] [s].

Its sites are the points of the seeding lattice (``particles``: (k + 1/2) h / per_axis on
every axis, the lattice the [[sand]] blocks are filled on) that lie in the region; one grain
stands for a lattice cell of volume (h / per_axis)^d of packed sand. At the end of every step
(``emit``) the emitter has owed floor(rate (min(t, stop) - start) / (h / per_axis)^d) grains
since it started; it places the ones it still owes on free sites, where a site is free when no
grain lies in its lattice cell (the cube of side h / per_axis about it) and it is outside the
static colliders and the bodies. Where it owes fewer grains than there are free sites, it takes
them at random; where more, it fills every free site and owes the rest until room frees (a
buried emitter falls behind its rate, then catches up as the sand moves away). The chosen sites
are jittered like the [[sand]] blocks' (``particles.jitter_points``), and the grains get ids
that continue the numbering (``State.append``).

Determinism: the random choice and the jitter of an emission draw from a generator seeded by
([particles] seed, the emitter's index, the grains it has emitted so far), and those counts are
part of the state (``State.emitted``, checkpointed), so a resumed run emits the same grains.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .bodies import Shape
from .particles import jitter_points, lattice_in_box, particle_mass


@dataclass(frozen=True)
class BoxRegion:
    """The axis-aligned box [lo, hi] [m]."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    shape = Shape.BOX

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.lo, float), np.asarray(self.hi, float)

    def contains(self, p: np.ndarray, spacing: float | None = None) -> np.ndarray:
        lo, hi = self.bounds()
        return np.all((p >= lo) & (p <= hi), axis=-1)

    def volume(self) -> float:
        """[m^3] (area [m^2] in 2D)."""
        return float(np.prod(np.subtract(self.hi, self.lo)))

    def record(self) -> dict:
        return {"shape": self.shape, "min": self.lo, "max": self.hi}


@dataclass(frozen=True)
class SphereRegion:
    """The ball of ``radius`` [m] about ``center`` [m] (a disc in 2D)."""

    center: tuple[float, ...]
    radius: float
    shape = Shape.SPHERE

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        c = np.asarray(self.center, float)
        return c - self.radius, c + self.radius

    def contains(self, p: np.ndarray, spacing: float | None = None) -> np.ndarray:
        return np.linalg.norm(p - np.asarray(self.center, float), axis=-1) <= self.radius

    def volume(self) -> float:
        r, d = self.radius, len(self.center)
        return math.pi * r * r if d == 2 else 4.0 / 3.0 * math.pi * r ** 3

    def record(self) -> dict:
        return {"shape": self.shape, "center": self.center, "radius": self.radius}


@dataclass(frozen=True)
class ShapeRegion:
    """The inside of a polygon (2D) or closed mesh (3D) (``shaped.ShapeGeometry``, placed in
    the scene); ``description``: its scene keys (file, placement or loops), for the record."""

    geometry: object
    description: dict = field(default_factory=dict)

    @property
    def shape(self) -> Shape:
        return self.geometry.kind

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        c = np.asarray(self.geometry.centre, float)
        return c + self.geometry.lo, c + self.geometry.hi

    def contains(self, p: np.ndarray, spacing: float | None = None) -> np.ndarray:
        """Inside test: exact (even-odd or ray parity) at the points of a lattice of
        ``spacing`` (``particles.lattice_in_box`` order, as ``Emitter.sites`` gives them), else
        from the shape's signed-distance grid."""
        if spacing is not None:
            return self.geometry.inside_lattice(p, spacing)
        return self.geometry.signed_distance(p - self.geometry.centre) < 0

    def volume(self) -> float:
        """[m^3] (area [m^2] in 2D)."""
        return float(self.geometry.volume)

    def record(self) -> dict:
        return {"shape": self.shape, **self.description}


@dataclass(frozen=True)
class Seeding:
    """The [[sand]] seeding rule the emitters share: per_axis lattice points per cell along each
    axis [-], jitter (fraction of the lattice spacing) [-], the random seed, and the cell size
    h [m] and packed density rho_max [kg/m^3] that give a grain's mass rho_max (h / per_axis)^d
    (per unit depth in 2D)."""

    cell_size: float
    density: float
    per_axis: int = 2
    jitter: float = 0.25
    seed: int = 0
    first_source: int = 0
    """``State.source`` of the first emitter's grains (the number of [[sand]] entries)."""

    @property
    def spacing(self) -> float:
        """The lattice spacing h / per_axis [m]."""
        return self.cell_size / self.per_axis


@dataclass(frozen=True)
class Emitter:
    """region: where grains appear; velocity [m/s]; rate: packed volume per time [m^3/s]
    (area per time [m^2/s] in 2D); start, stop: the window [s] in which it emits."""

    region: BoxRegion | SphereRegion | ShapeRegion
    velocity: tuple[float, ...]
    rate: float
    start: float
    stop: float
    _sites: dict = field(default_factory=dict, compare=False, repr=False)

    def volume_due(self, t: float) -> float:
        """Packed volume [m^3] (area in 2D) it has owed by time t [s]."""
        return self.rate * (min(max(t, self.start), self.stop) - self.start)

    def grains_due(self, t: float, spacing: float) -> int:
        """Grains owed by time t: floor(volume_due / spacing^d), to rounding."""
        d = len(self.velocity)
        return int(math.floor(self.volume_due(t) / spacing ** d + 1e-9))

    def sites(self, spacing: float) -> np.ndarray:
        """The lattice points of spacing ``spacing`` [m] in the region (cached)."""
        if spacing not in self._sites:
            lo, hi = self.region.bounds()
            pts = lattice_in_box(lo, hi, spacing)
            self._sites[spacing] = np.ascontiguousarray(pts[self.region.contains(pts, spacing)])
        return self._sites[spacing]

    def record(self) -> dict:
        """The emitter's scene keys, for the run's effective scene record."""
        return {**self.region.record(), "velocity": self.velocity, "rate": self.rate,
                "start": self.start, "stop": self.stop}


def occupied_sites(sites: np.ndarray, x: np.ndarray, spacing: float) -> np.ndarray:
    """Whether a grain of x (N, d) lies in each site's lattice cell (the cube of side
    ``spacing`` centred on the site, sites on the lattice (k + 1/2) spacing)."""
    if len(sites) == 0 or len(x) == 0:
        return np.zeros(len(sites), bool)
    k_sites = np.floor(sites / spacing).astype(np.int64)
    lo, hi = k_sites.min(axis=0), k_sites.max(axis=0)
    k = np.floor(x / spacing).astype(np.int64)
    near = np.all((k >= lo) & (k <= hi), axis=1)
    dims = hi - lo + 1
    grid = np.zeros(int(np.prod(dims)), bool)
    grid[np.ravel_multi_index((k[near] - lo).T, dims)] = True
    return grid[np.ravel_multi_index((k_sites - lo).T, dims)]


def emit(emitters, seeding: Seeding, state, t: float, blocked=None) -> int:
    """Place the grains the emitters owe at time t [s] (module docstring) into ``state`` (in
    place: ``State.append`` and ``State.emitted``). ``blocked``: a function of points (M, d)
    that is True where a grain must not appear (inside the static colliders and the bodies).
    Returns the number of grains added."""
    spacing = seeding.spacing
    added = 0
    for e, emitter in enumerate(emitters):
        owed = emitter.grains_due(t, spacing) - int(state.emitted[e])
        if owed <= 0:
            continue
        sites = emitter.sites(spacing)
        free = ~occupied_sites(sites, state.x, spacing)
        if blocked is not None and free.any():
            free[free] = ~blocked(sites[free])
        candidates = sites[free]
        if len(candidates) == 0:
            continue
        rng = np.random.default_rng([seeding.seed, e, int(state.emitted[e])])
        if owed < len(candidates):
            candidates = candidates[np.sort(rng.choice(len(candidates), owed, replace=False))]
        pts = jitter_points(candidates, spacing, seeding.jitter, rng)
        d = pts.shape[1]
        v = np.broadcast_to(np.asarray(emitter.velocity, float), pts.shape).copy()
        m = np.full(len(pts), particle_mass(seeding.density, seeding.cell_size, d,
                                            seeding.per_axis))
        state.append(pts, v, m, source=seeding.first_source + e)
        state.emitted[e] += len(pts)
        added += len(pts)
    return added
