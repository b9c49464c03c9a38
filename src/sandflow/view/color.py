"""Colours of the pictures: the fixed colours of the background, sand, colliders, bodies, floor
and edges, and the particles' colouring by a quantity (``Coloring``, its range fixed over a run
by ``coloring_for_run``)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..io.run_record import RenderError

BACKGROUND = np.array([246, 246, 244], dtype=np.uint8)
SAND_RGB = np.array([0.86, 0.70, 0.45])
COLLIDER_RGB = np.array([0.55, 0.60, 0.68])
BODY_RGB = np.array([0.55, 0.27, 0.2])      # rigid bodies
FLOOR_RGB = np.array([0.80, 0.79, 0.76])
EDGE_RGB = np.array([0.25, 0.25, 0.28])


def colormap(name: str, values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    from matplotlib import colormaps
    lut = colormaps[name](np.linspace(0, 1, 256))[:, :3]
    span = hi - lo if hi > lo else 1.0
    idx = np.clip(((values - lo) / span * 255).astype(np.int64), 0, 255)
    return lut[idx]


@dataclass
class Coloring:
    """How particles are coloured: quantity, range and colour map."""

    name: str = "speed"
    lo: float = 0.0
    hi: float = 1.0

    @property
    def cmap(self) -> str:
        return "coolwarm" if self.name in ("vx", "vy", "vz") else "viridis"

    @property
    def label(self) -> str:
        return {"speed": "speed [m/s]", "height": "height [m]", "vx": "vx [m/s]",
                "vy": "vy [m/s]", "vz": "vz [m/s]"}.get(self.name, "")

    def values(self, x: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        if self.name == "speed":
            return np.sqrt((np.asarray(v, np.float64) ** 2).sum(axis=1))
        if self.name == "height":
            return np.asarray(x[:, -1], np.float64)
        if self.name in ("vx", "vy", "vz"):
            return np.asarray(v[:, "xyz".index(self.name[1])], np.float64)
        return None

    def rgb(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        vals = self.values(x, v)
        if vals is None:
            return np.broadcast_to(SAND_RGB, (len(x), 3))
        return colormap(self.cmap, vals, self.lo, self.hi)


def coloring_for_run(name: str, frames, dim: int, size) -> Coloring:
    """A colour range fixed over the run (so colours mean the same in every image)."""
    if name not in ("speed", "height", "vx", "vy", "vz", "sand"):
        raise RenderError(f"--color {name!r}: must be one of speed, height, vx, vy, "
                          f"{'vz, ' if dim == 3 else ''}sand")
    if name == "vz" and dim != 3:
        raise RenderError("--color 'vz': a 2D run has no vz; allowed: speed, height, vx, vy, sand")
    col = Coloring(name)
    if name == "height":
        col.lo, col.hi = 0.0, float(size[-1])
    elif name != "sand":
        hi = 0.0
        for _, path in frames:
            with np.load(path) as data:
                vals = col.values(None, data["v"])
            if vals.size:
                hi = max(hi, float(np.quantile(np.abs(vals), 0.995)))
        hi = hi if hi > 0 else 1.0
        col.lo, col.hi = (0.0, hi) if name == "speed" else (-hi, hi)
    return col
