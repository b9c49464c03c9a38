"""Shared machinery of the validation cases: scenes and timed runs with a history (the measures
of a deposit, column heights, flank fits, are in sandflow.measures)."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sandflow.scene import Scene, load_scene

from sandflow.simulation import advance, build
from sandflow.solver.step import Model, State

SCENES = Path(__file__).resolve().parent / "scenes"


def scene(name: str, overrides=()) -> Scene:
    """The validation scene ``validation/scenes/NAME.toml`` with ``--set``-style overrides."""
    return load_scene(SCENES / f"{name}.toml", overrides=list(overrides))


@dataclass
class Run:
    """A finished run: the model, the final state, what it cost and a sampled history."""

    model: Model
    state: State
    wall: float                       # wall-clock seconds of the stepping
    steps: int
    t: np.ndarray                     # sample times [s]
    ke: np.ndarray                    # kinetic energy (per unit depth in 2D) [J or J/m]
    vmax: np.ndarray                  # largest particle speed [m/s]
    v99: np.ndarray                   # 99% quantile of particle speed [m/s]
    extra: dict = field(default_factory=dict)

    @property
    def cells(self) -> tuple[int, ...]:
        return tuple(self.model.grid.shape)

    @property
    def h(self) -> float:
        return self.model.grid.cell_size


def simulate(sc: Scene, sample_dt: float = 0.02, settle_speed: float | None = None,
             settle_time: float = 0.2, min_time: float = 0.0, model_state=None,
             on_sample=None) -> Run:
    """Run ``sc`` to its [time] end, sampling every ``sample_dt``.

    With ``settle_speed`` [m/s] the run stops early once the 99% quantile of the particle speed
    has stayed below it for ``settle_time`` seconds (and t >= min_time): a settled deposit does
    not change afterwards, and the cost of a case is then the time it needs."""
    model, state = model_state if model_state is not None else build(sc)
    ts, kes, vmaxs, v99s = [], [], [], []

    def sample():
        speed = np.linalg.norm(state.v, axis=1)
        ts.append(state.t)
        kes.append(0.5 * float(np.sum(state.m * speed**2)))
        vmaxs.append(float(speed.max()))
        v99s.append(float(np.quantile(speed, 0.99)))
        if on_sample:
            on_sample(model, state)

    sample()
    t0 = time.perf_counter()
    quiet_since = None
    n = max(1, int(math.ceil(sc.end / sample_dt - 1e-9)))
    for k in range(1, n + 1):
        advance(model, state, min(k * sample_dt, sc.end))
        sample()
        if settle_speed is not None:
            if v99s[-1] < settle_speed:
                quiet_since = state.t if quiet_since is None else quiet_since
                if state.t - quiet_since >= settle_time and state.t >= min_time:
                    break
            else:
                quiet_since = None
    wall = time.perf_counter() - t0
    return Run(model, state, wall, state.steps, np.array(ts), np.array(kes), np.array(vmaxs),
               np.array(v99s))


def stop_time(t: np.ndarray, v: np.ndarray, threshold: float) -> float:
    """First sample time after which the speed measure ``v`` stays below ``threshold``."""
    above = np.nonzero(v >= threshold)[0]
    if len(above) == 0:
        return float(t[0])
    last = above[-1]
    return float(t[min(last + 1, len(t) - 1)])


def fmt_cells(cells) -> str:
    return " x ".join(str(c) for c in cells)
