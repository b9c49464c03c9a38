"""Evolving state of a simulation: particle arrays and the solvers' warm starts."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def overlap_into(arr, extra, src_lo, src_hi, dst_lo, dst_hi, dst_shape) -> np.ndarray:
    """An array of ``dst_shape`` over the cell box [dst_lo, dst_hi) holding ``arr`` (laid over
    [src_lo, src_hi)) where the two boxes overlap and zero elsewhere; ``extra``: the axes on
    which both are node-aligned (one more entry along them; boxes that only touch share their
    common nodes). Leading component axes are kept."""
    out = np.zeros(dst_shape)
    dst, src = [], []
    for k, (a, b, ka, kb) in enumerate(zip(dst_lo, dst_hi, src_lo, src_hi)):
        e = 1 if k in extra else 0
        lo, hi = max(a, ka), min(b, kb) + e
        if hi <= lo:
            return out
        dst.append(slice(lo - a, hi - a))
        src.append(slice(lo - ka, hi - ka))
    lead = (slice(None),) * (out.ndim - len(dst_lo))
    out[lead + tuple(dst)] = arr[lead + tuple(src)]
    return out


@dataclass
class RegionArrays:
    """Arrays laid out over the cell box [lo, hi) of the grid: ``parts[i]`` is node-aligned on
    the axes ``layouts[i]`` (``Region.crop``), so along such an axis it has hi - lo + 1 entries
    (with any leading component axes). ``kind`` names what they are (``"pressure"``,
    ``"friction:cone"``, ``"friction:box"``, ``"cells"``), so that a start is never taken from
    the unknowns of another problem. Values are in the units the caller stored (Pa for the
    warm starts)."""

    kind: str
    lo: tuple
    hi: tuple
    layouts: list
    parts: list

    def whole(self, shape) -> list[np.ndarray]:
        """The parts as arrays over the whole grid of cell shape ``shape``, zero outside the
        box."""
        whole_lo = (0,) * len(shape)
        return [overlap_into(arr, extra, self.lo, self.hi, whole_lo, tuple(shape),
                             arr.shape[:arr.ndim - len(shape)]
                             + tuple(n + (1 if k in extra else 0) for k, n in enumerate(shape)))
                for arr, extra in zip(self.parts, self.layouts)]

    def same(self, other: "RegionArrays | None") -> bool:
        """Bitwise equality (box, kind and every entry)."""
        return (other is not None and self.kind == other.kind
                and tuple(self.lo) == tuple(other.lo) and tuple(self.hi) == tuple(other.hi)
                and [tuple(x) for x in self.layouts] == [tuple(x) for x in other.layouts]
                and len(self.parts) == len(other.parts)
                and all(a.shape == b.shape and np.array_equal(a, b)
                        for a, b in zip(self.parts, other.parts)))


@dataclass
class State:
    """x: positions (N, d) [m]; v: velocities (N, d) [m/s]; m: masses (N,) [kg] (per unit depth
    in 2D); t: time [s]. The warm starts are kept in physical units (Pa) so that they survive a
    change of time step: pressure (cell and wall-face pressures), friction stress unknowns, and the
    density-correction potential (scaled, dimensionless), each a ``RegionArrays`` over the
    region of the step that left it (a whole-domain array in a state from an older
    checkpoint). bodies: the rigid bodies (``bodies.RigidBody``), which evolve with the sand.

    id: (N,) int64, a stable number per grain: 0..n-1 in seeding order at t = 0, and emitted
    grains (``emitters``) numbered on from the largest id so far; row i keeps its id for the whole
    run (no step reorders or removes particles). None (a State made without it) means 0..N-1.
    emitted: (E,) int64, the grains each ``[[emitter]]`` has made so far (None: no emitters).
    source: (N,) int32, what made each grain: the index of its ``[[sand]]`` entry (scene order,
    from 0), or for emitted grains the number of [[sand]] entries plus the emitter's index;
    None when not known (a state from a checkpoint written before it)."""

    x: np.ndarray
    v: np.ndarray
    m: np.ndarray
    t: float = 0.0
    steps: int = 0
    pressure: RegionArrays | np.ndarray | None = None
    stress: RegionArrays | np.ndarray | None = None
    density_potential: RegionArrays | np.ndarray | None = None
    bodies: list = field(default_factory=list)
    extras: dict = field(default_factory=dict)
    id: np.ndarray | None = None
    emitted: np.ndarray | None = None
    source: np.ndarray | None = None

    def __post_init__(self):
        if self.id is None:
            self.id = np.arange(len(self.x), dtype=np.int64)

    def append(self, x: np.ndarray, v: np.ndarray, m: np.ndarray, source: int = -1) -> np.ndarray:
        """Add particles (positions [m], velocities [m/s], masses [kg]) after the others, with
        ids numbered on from the largest so far and ``source`` (``State.source``; kept only if
        the state tracks sources); returns their ids."""
        first = int(self.id.max()) + 1 if len(self.id) else 0
        ids = np.arange(first, first + len(x), dtype=np.int64)
        self.x = np.ascontiguousarray(np.concatenate([self.x, x]))
        self.v = np.ascontiguousarray(np.concatenate([self.v, v]))
        self.m = np.concatenate([self.m, m])
        self.id = np.concatenate([self.id, ids])
        if self.source is not None:
            self.source = np.concatenate([self.source, np.full(len(x), source, np.int32)])
        return ids

    @property
    def count(self) -> int:
        return len(self.x)
