"""Active region: the box of cells around the sand on which a step's grid work is done.

Cells far from any particle have phi = 0, and there the pressure and friction QPs have the
trivial solution p = 0, s = 0 (an empty cell cannot be filled past phi = 1 in one step when no
particle travels more than half a cell). A step therefore works on the bounding box of the
particles' cells grown by ``margin`` cells, clipped to the domain. The cost of a step then grows with the
sand, not with the domain. The box is closed (walls all round, like the domain): inside the
margin nothing reaches its walls during the step (particles move at most half a cell, their
transfer stencils reach one cell), so the walls of the box carry no stress and the solution is
that of the whole domain (tested: positions agree to the QP tolerance). Box corners are rounded to multiples of ``quantum`` cells so that
consecutive steps usually reuse the same region (its operators are cached).

Warm starts are kept between steps as ``RegionArrays``: the arrays of the region the step
worked on, with the box they cover, so that they cost memory for the sand and not for the
domain (issue 14). ``Region.keep`` stores a problem's packed unknowns, ``Region.take`` gives the
next region's problem its start: the stored values where the two boxes overlap, zero elsewhere
(exactly what pasting into a whole-domain array of zeros and cropping it would give, which is
how the warm starts were carried before; ``RegionArrays.whole`` still gives that array, for
readers of a state). Each problem's ``layouts`` say where its parts lie. A state from a
checkpoint written before the region arrays holds whole-domain arrays: ``Model.warm_start``
keeps them as the whole domain's ``RegionArrays``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import YieldSet
from .density_correction import DensityCorrection
from .friction import FrictionProblem
from .friction_cone import ConeFrictionProblem
from .grid import Grid, SolidMask
from .pressure import PressureProblem
from .state import RegionArrays, overlap_into


@dataclass
class Region:
    lo: tuple[int, ...]
    hi: tuple[int, ...]
    grid: Grid
    mask: SolidMask
    pressure: PressureProblem
    friction: FrictionProblem
    density: DensityCorrection

    @classmethod
    def build(cls, domain: SolidMask, lo, hi, yield_set: YieldSet = YieldSet.BOX) -> "Region":
        lo, hi = tuple(int(v) for v in lo), tuple(int(v) for v in hi)
        g = domain.grid
        grid = Grid(tuple(b - a for a, b in zip(lo, hi)), g.cell_size)
        solid = domain.solid[tuple(slice(a, b) for a, b in zip(lo, hi))]
        mask = SolidMask(grid, solid)
        friction = (ConeFrictionProblem(mask) if YieldSet(yield_set) == YieldSet.CONE
                    else FrictionProblem(mask))
        return cls(lo, hi, grid, mask, PressureProblem(mask), friction, DensityCorrection(mask))

    @property
    def origin(self) -> np.ndarray:
        """Position of the region's low corner [m]."""
        return np.asarray(self.lo, float) * self.grid.cell_size

    def _slices(self, extra=()):
        return tuple(slice(a, b + (1 if k in extra else 0))
                     for k, (a, b) in enumerate(zip(self.lo, self.hi)))

    def crop(self, arrays, layouts):
        """Cut whole-domain arrays down to the region. layouts: per array, the axes on which the
        array is node-aligned (() for cells, (a,) for faces normal to a, (i, j) for edges);
        arrays may carry leading component axes."""
        out = []
        for arr, extra in zip(arrays, layouts):
            lead = (slice(None),) * (arr.ndim - self.grid.dim)
            out.append(arr[lead + self._slices(extra)])
        return out

    def paste(self, arrays, layouts, full_shapes):
        """Whole-domain arrays, zero outside the region, holding ``arrays`` inside it."""
        out = []
        for arr, extra, shape in zip(arrays, layouts, full_shapes):
            full = np.zeros(shape)
            lead = (slice(None),) * (arr.ndim - self.grid.dim)
            full[lead + self._slices(extra)] = arr
            out.append(full)
        return out

    def keep(self, vec: np.ndarray, local, kind: str) -> RegionArrays:
        """The packed unknowns ``vec`` of this region's problem ``local`` (``self.pressure``,
        ``self.friction``; for ``kind="cells"`` a cell array) as ``RegionArrays`` (copies)."""
        if kind == "cells":
            parts, layouts = [np.array(vec, float).reshape(self.grid.shape)], [()]
        else:
            parts = [np.array(p) for p in local.packing.unpack(vec)]
            layouts = [tuple(x) for x in local.layouts]
        return RegionArrays(kind, tuple(self.lo), tuple(self.hi), layouts, parts)

    def take(self, kept: RegionArrays, local) -> np.ndarray:
        """The start of this region's problem ``local`` from arrays kept over another box: the
        kept values where the boxes overlap, zero elsewhere, packed as ``local`` packs (a cell
        array of the region's shape for ``kept.kind == "cells"``)."""
        shapes = [self.grid.shape] if kept.kind == "cells" else local.packing.shapes
        layouts = [()] if kept.kind == "cells" else local.layouts
        out = [overlap_into(arr, extra, kept.lo, kept.hi, self.lo, self.hi, shape)
               for arr, extra, shape in zip(kept.parts, layouts, shapes)]
        return out[0] if kept.kind == "cells" else np.concatenate([p.ravel() for p in out])


class RegionCache:
    """Chooses the active region for a set of particle positions and caches the regions."""

    def __init__(self, domain: SolidMask, margin: int = 3, quantum: int = 4, size: int = 4,
                 yield_set: YieldSet = YieldSet.BOX):
        self.domain = domain
        self.yield_set = yield_set
        self.margin, self.quantum, self.size = max(int(margin), 2), quantum, size
        self._cache: dict = {}

    def box(self, x: np.ndarray):
        """Cell box [lo, hi) around the points x (particles, and corners of bodies' bounds)."""
        g = self.domain.grid
        n = np.asarray(g.shape)
        cells = np.clip(np.floor(x / g.cell_size).astype(np.int64), 0, n - 1)
        lo = cells.min(axis=0) - self.margin
        hi = cells.max(axis=0) + 1 + self.margin
        q = self.quantum
        lo = np.clip((lo // q) * q, 0, n)
        hi = np.clip(-((-hi) // q) * q, 0, n)
        return tuple(lo.tolist()), tuple(hi.tolist())

    def region(self, x: np.ndarray) -> Region:
        key = self.box(x)
        reg = self._cache.pop(key, None)
        if reg is None:
            reg = Region.build(self.domain, *key, yield_set=self.yield_set)
            if len(self._cache) >= self.size:
                self._cache.pop(next(iter(self._cache)))
        self._cache[key] = reg
        return reg
