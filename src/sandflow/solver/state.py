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
    (``bodies.RigidBody``), which evolve with the sand."""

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

    @property
    def count(self) -> int:
        return len(self.x)
