"""Evolving state of a simulation: particle arrays and the solvers' warm starts."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class State:
    """x: positions (N, d) [m]; v: velocities (N, d) [m/s]; m: masses (N,) [kg] (per unit depth
    in 2D); t: time [s]. The warm starts are kept in physical units (Pa) so that they survive a
    change of time step: pressure (cell and wall-face pressures), friction stress unknowns, and the
    density-correction potential (scaled, dimensionless). bodies: the rigid bodies
    (``bodies.RigidBody``), which evolve with the sand.

    id: (N,) int64, a stable number per grain: 0..n-1 in seeding order at t = 0, and emitted
    grains (``emitters``) numbered on from the largest id so far; row i keeps its id for the whole
    run (no step reorders or removes particles). None (a State made without it) means 0..N-1.
    emitted: (E,) int64, the grains each ``[[emitter]]`` has made so far (None: no emitters)."""

    x: np.ndarray
    v: np.ndarray
    m: np.ndarray
    t: float = 0.0
    steps: int = 0
    pressure: np.ndarray | None = None
    stress: np.ndarray | None = None
    density_potential: np.ndarray | None = None
    bodies: list = field(default_factory=list)
    extras: dict = field(default_factory=dict)
    id: np.ndarray | None = None
    emitted: np.ndarray | None = None

    def __post_init__(self):
        if self.id is None:
            self.id = np.arange(len(self.x), dtype=np.int64)

    def append(self, x: np.ndarray, v: np.ndarray, m: np.ndarray) -> np.ndarray:
        """Add particles (positions [m], velocities [m/s], masses [kg]) after the others, with
        ids numbered on from the largest so far; returns their ids."""
        first = int(self.id.max()) + 1 if len(self.id) else 0
        ids = np.arange(first, first + len(x), dtype=np.int64)
        self.x = np.ascontiguousarray(np.concatenate([self.x, x]))
        self.v = np.ascontiguousarray(np.concatenate([self.v, v]))
        self.m = np.concatenate([self.m, m])
        self.id = np.concatenate([self.id, ids])
        return ids

    @property
    def count(self) -> int:
        return len(self.x)
