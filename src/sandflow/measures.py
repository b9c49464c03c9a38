"""Measures of a run: the quantities the validation suite, ``sandflow measure`` and
``sandflow sweep --measure`` compute, in one place.

Two levels:

- functions of a model and a state (``column_heights``, ``flank_fit``, ``deposit``,
  ``surface_height``, ...), which the validation cases call on their in-memory runs;
- ``MEASURES``, the registry of named measures of a finished run folder (its scene record and
  frames): each a ``Measure`` with a unit and a one-line description, computed by
  ``measure(run_dir, name)``.

The last axis is "up" (gravity's axis in the scenes): column heights sum the volume fraction
along it. This floor lies above ``simulation`` (it builds a run's model with
``simulation.model_of``) and below ``sweep`` and the command line.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .io.frames import RunError, list_frames, read_frame
from .io.run_record import frame_bodies, run_scene
from .simulation import model_of
from .solver.bodies import Shape
from .solver.particles import particle_mass
from .solver.state import State
from .solver.step import Model, particles_to_grid

RUNOUT_FRACTION = 0.1
"""A column thinner than this fraction of a cell lies beyond the deposit's front (``deposit``)."""


# ---------------------------------------------------------------------------- on a state

def column_heights(model: Model, state: State) -> np.ndarray:
    """phi-weighted height of sand above each column of cells [m] (2D: (nx,), 3D: (nx, ny))."""
    phi = particles_to_grid(model, state).phi
    return phi.sum(axis=-1) * model.grid.cell_size


def cell_centres(model: Model, axis: int = 0) -> np.ndarray:
    """Centres of the cells along ``axis`` [m]."""
    h = model.grid.cell_size
    return (np.arange(model.grid.shape[axis]) + 0.5) * h


def flank_fit(x, H, lo=0.2, hi=0.8):
    """Slopes of the two flanks of a heap of column heights ``H`` [m] at positions ``x`` [m]:
    a line fit on each flank over the columns with lo H_top <= H <= hi H_top, contiguous from
    the crest outwards (this leaves out the flat top or rounded crest and the thin toe).
    Returns {"left", "right", "mean" [deg], "top" [m], "n_left", "n_right", "lines": [(slope,
    intercept, x0, x1), ...]}; NaN where a flank has < 3 columns."""
    Hs = np.convolve(H, np.ones(3) / 3, mode="same")
    crest = int(np.argmax(Hs))
    top = float(Hs[crest])
    out = {"top": top, "lines": []}
    for side, step in (("left", -1), ("right", 1)):
        idx = []
        i = crest
        while 0 <= i < len(H) and H[i] >= lo * top:
            if H[i] <= hi * top:
                idx.append(i)
            i += step
        idx = np.array(sorted(idx), int)
        # keep only the outer contiguous run (a dip in the plateau is not the flank)
        if len(idx) >= 2:
            breaks = np.nonzero(np.diff(idx) > 1)[0]
            if len(breaks):
                idx = idx[breaks[-1] + 1:] if step > 0 else idx[:breaks[0] + 1]
        out[f"n_{side}"] = int(len(idx))
        if len(idx) >= 3:
            c = np.polyfit(x[idx], H[idx], 1)
            out[side] = math.degrees(math.atan(abs(c[0])))
            out["lines"].append((float(c[0]), float(c[1]), float(x[idx].min()), float(x[idx].max())))
        else:
            out[side] = float("nan")
    out["mean"] = float(np.nanmean([out["left"], out["right"]])) if any(
        np.isfinite([out["left"], out["right"]])) else float("nan")
    return out


def axis_and_diagonal_fits(Hxy, h):
    """``flank_fit`` of a 3D deposit's column heights (square grid of cell size h) along the x
    and y mid-lines ("x", "y") and the two diagonals ("diagonal", "anti-diagonal")."""
    n = Hxy.shape[0]
    c = n // 2
    x = (np.arange(n) + 0.5) * h
    s = (np.arange(n) + 0.5 - n / 2) * h * math.sqrt(2)
    fits = {"x": flank_fit(x, Hxy[:, c - 1:c + 1].mean(axis=1)),
            "y": flank_fit(x, Hxy[c - 1:c + 1, :].mean(axis=0))}
    fits.update({"diagonal": flank_fit(s, np.diag(Hxy)),
                 "anti-diagonal": flank_fit(s, np.diag(Hxy[:, ::-1]))})
    return fits


def axis_and_diagonal_angles(fits) -> tuple[float, float]:
    """The mean flank slope [deg] along the grid axes and along the diagonals of
    ``axis_and_diagonal_fits``."""
    return (float(np.nanmean([fits["x"]["mean"], fits["y"]["mean"]])),
            float(np.nanmean([fits["diagonal"]["mean"], fits["anti-diagonal"]["mean"]])))


def deposit(model: Model, state: State, fraction: float = RUNOUT_FRACTION) -> dict:
    """A deposit spreading from the wall at x = 0 along +x: "front" [m], where the column
    heights, followed from the wall, first drop below ``fraction`` of a cell (interpolated
    linearly); the 99.9% quantile ("q999") and largest ("farthest") particle x [m]; the
    highest column "H_inf" [m]; the profile ("x", "H") and whether it "touches_wall" (the far
    one)."""
    h = model.grid.cell_size
    x = cell_centres(model)
    Hc = column_heights(model, state)
    if Hc.ndim > 1:                         # 3D: the heights along x, averaged across
        Hc = Hc.mean(axis=tuple(range(1, Hc.ndim)))
    eps = fraction * h
    thin = np.nonzero(Hc < eps)[0]
    if len(thin) == 0:
        front = float(model.grid.size[0])
    elif thin[0] == 0:
        front = 0.0
    else:
        i = thin[0]
        front = float(x[i - 1] + (Hc[i - 1] - eps) / (Hc[i - 1] - Hc[i]) * h)
    xs = state.x[:, 0]
    return {"front": front, "q999": float(np.quantile(xs, 0.999)) if len(xs) else float("nan"),
            "farthest": float(xs.max()) if len(xs) else float("nan"), "H_inf": float(Hc.max()),
            "x": x, "H": Hc, "touches_wall": bool(Hc[-1] >= eps)}


def surface_height(model: Model, state: State, centre, radius: float, margin: float) -> float:
    """Mean phi-weighted surface height [m] of the columns whose centres lie farther than
    ``radius + margin`` [m] from ``centre`` across the up axis (a body's footprint and the
    crater or heap beside it left out)."""
    heights = column_heights(model, state)
    h = model.grid.cell_size
    c = [(np.arange(n) + 0.5) * h for n in heights.shape]
    if heights.ndim == 1:
        dist = np.abs(c[0] - centre[0])
    else:
        X, Y = np.meshgrid(c[0], c[1], indexing="ij")
        dist = np.hypot(X - centre[0], Y - centre[1])
    return float(heights[dist > radius + margin].mean())


def pile_angle(model: Model, state: State) -> float:
    """Slope of a heap [deg]: in 2D the mean of ``flank_fit``'s two flanks; in 3D the mean of
    the slopes along the grid axes and along the diagonals (``axis_and_diagonal_fits``, the
    angle ``calibration.PILE_ANGLE_TABLE_3D`` holds)."""
    heights = column_heights(model, state)
    if heights.ndim == 1:
        return flank_fit(cell_centres(model), heights)["mean"]
    axis, diagonal = axis_and_diagonal_angles(axis_and_diagonal_fits(heights,
                                                                      model.grid.cell_size))
    return float(np.nanmean([axis, diagonal]))


# ---------------------------------------------------------------------------- on a run folder

class MeasureError(RunError):
    """A measure that cannot be taken of this run (unknown name, no body, ...): one line."""


class RunFrames:
    """A finished run folder read for measuring: its scene (from the summary's record), the
    model, and the state of any frame (positions and velocities as the frame holds them,
    float32 widened to float64; the particle mass from the scene; bodies where the frame puts
    them)."""

    def __init__(self, run_dir: str | Path):
        self.dir = Path(run_dir)
        self.scene, _ = run_scene(self.dir)
        self.model = model_of(self.scene)
        self.frames = list_frames(self.dir)
        self._states: dict[int, State] = {}

    def state(self, position: int) -> State:
        """The state of the frame at ``position`` in the list of frames (0 the first, -1 the
        last)."""
        index, path = self.frames[position]
        if index not in self._states:
            frame = read_frame(path)
            x = np.ascontiguousarray(frame["x"], dtype=np.float64)
            v = np.ascontiguousarray(frame["v"], dtype=np.float64)
            sc = self.scene
            m = np.full(len(x), particle_mass(sc.material.density, sc.cell_size, sc.dim,
                                              sc.per_cell))
            bodies = [b for b in frame_bodies(sc, frame)] if sc.bodies else []
            if bodies and "body_v" in frame:
                for b, bv in zip(bodies[len(bodies) - len(sc.bodies):], frame["body_v"]):
                    b.v = np.asarray(bv, float)
            ids = np.asarray(frame["id"], np.int64) if "id" in frame else None
            self._states[index] = State(x=x, v=v, m=m, t=float(frame["t"]),
                                        bodies=bodies[len(bodies) - len(sc.bodies):], id=ids)
        return self._states[index]

    @property
    def first(self) -> State:
        return self.state(0)

    @property
    def last(self) -> State:
        return self.state(-1)


@dataclass(frozen=True)
class Measure:
    """A named quantity of a finished run: ``fn(run) -> float`` [unit]."""

    name: str
    unit: str
    doc: str
    fn: Callable[[RunFrames], float]


def _runout(run: RunFrames) -> float:
    return deposit(run.model, run.last)["front"] - deposit(run.model, run.first)["front"]


def _first_body(run: RunFrames, name: str):
    if not run.last.bodies:
        raise MeasureError(f"--measure {name}: {run.dir} has no [[body]] (rigid body)")
    return run.first.bodies[0], run.last.bodies[0]


def _body_depth(run: RunFrames) -> float:
    start, end = _first_body(run, "body_depth")
    if start.shape != Shape.SPHERE:
        raise MeasureError(f"--measure body_depth: the first [[body]] of {run.dir} is a "
                           f"{start.shape}; the depth is measured for a sphere (disc in 2D)")
    h = run.model.grid.cell_size
    surface0 = surface_height(run.model, run.first, start.x, start.radius, 2 * h)
    return float(surface0 - (end.x[-1] - end.radius))


def _mass_kept(run: RunFrames) -> float:
    """Mass of the last frame over the first frame's plus that of the grains emitted after it
    (ids the first frame lacks): 1 when no grain was lost; nan for a run without sand."""
    first, last = run.first, run.last
    emitted = last.m[~np.isin(last.id, first.id)].sum()
    total = first.m.sum() + emitted
    return float(last.m.sum() / total) if total > 0 else float("nan")


MEASURES: dict[str, Measure] = {m.name: m for m in (
    Measure("runout", "m", "advance of the deposit's front along +x from the wall at x = 0 "
            "(``deposit``), last frame minus first", _runout),
    Measure("pile_angle", "deg", "slope of the heap in the last frame (``pile_angle``: 2D "
            "flanks; 3D axes and diagonals)", lambda run: pile_angle(run.model, run.last)),
    Measure("final_height", "m", "highest phi-weighted column of sand in the last frame",
            lambda run: float(column_heights(run.model, run.last).max())),
    Measure("settled", "m/s", "largest particle speed in the last frame (small = settled)",
            lambda run: float(np.linalg.norm(run.last.v, axis=1).max())),
    Measure("body_depth", "m", "depth of the first body's bottom (a sphere) in the last frame "
            "below the first frame's sand surface away from it (``surface_height``)",
            _body_depth),
    Measure("mass_kept", "", "particle mass in the last frame over the first frame's and the "
            "emitted grains' (1: nothing lost)",
            _mass_kept),
)}
"""The measures of ``sandflow measure`` and ``sandflow sweep --measure``, by name."""


def check_names(names) -> list[str]:
    """``names`` if each is a measure, else MeasureError naming the unknown one and the known."""
    for name in names:
        if name not in MEASURES:
            raise MeasureError(f"--measure {name}: unknown; the measures are "
                               f"{', '.join(sorted(MEASURES))}")
    return list(names)


def measure(run_dir: str | Path, names, run: RunFrames | None = None) -> dict[str, float]:
    """The measures ``names`` of the run folder ``run_dir``, by name. Raises MeasureError (an
    unknown measure or one this run lacks what for) and RunError (not a finished run)."""
    check_names(names)
    run = run or RunFrames(run_dir)
    return {name: float(MEASURES[name].fn(run)) for name in names}
