"""Per-grain attributes of a frame, as the exports write them (docs/output-format.md).

Every export (PLY, VTP, USD) carries, besides the positions and velocities, the grain's
- ``id``: its particle id, ``frame["id"]`` where the frame has one, else its row (the particle
  order is the same in every frame, so the row is a stable id);
- ``radius`` [m]: half the seeding spacing, ``cell_size / per_cell / 2``;
- ``source``: the index (0-based, scene order) of the ``[[sand]]`` entry that made it;
and the grid fields of ``[output] fields`` the frame holds (``FIELDS``), interpolated to the
grains at the end of the step that ended the frame.
"""
from __future__ import annotations

import numpy as np

FIELDS = ("pressure", "phi", "stress", "yield_ratio")
"""Grid fields a frame may hold per grain ``[output] fields``): pressure [Pa], volume fraction
phi [-], deviatoric stress tensor (N, d, d) [Pa], yield ratio |s| / (mu p) [-] (1: flowing)."""


def grain_ids(frame: dict) -> np.ndarray:
    """(N,) int64 ids: the frame's ``id`` where it has one, else 0 .. N-1."""
    n = len(frame["x"])
    if "id" in frame:
        ids = np.asarray(frame["id"]).astype(np.int64)
        if ids.shape != (n,):
            raise ValueError(f"frame key id has shape {ids.shape}; the frame has {n} grains")
        return ids
    return np.arange(n, dtype=np.int64)


def grain_radius(cell_size: float, per_cell: int) -> float:
    """The grain radius of a scene [m]: half the seeding spacing."""
    return 0.5 * cell_size / per_cell


def grain_attributes(frame: dict, radius: float | None, source=None) -> dict:
    """name -> (N,) or (N, ...) array of the frame's grains: id (int64), radius (float32; the
    frame's own, else ``radius``, else left out), source (int32; the frame's own, else
    ``source``, else left out), and the ``FIELDS`` the frame holds (float32)."""
    n = len(frame["x"])
    out = {"id": grain_ids(frame)}
    if "radius" in frame:
        out["radius"] = np.asarray(frame["radius"], np.float32)
    elif radius is not None:
        out["radius"] = np.full(n, radius, np.float32)
    src = frame.get("source", source)
    if src is not None:
        src = np.asarray(src).astype(np.int32)
        if "source" not in frame and src.shape[0] < n:
            # the seeding's sources of a run whose emitters added grains later: look them up by
            # id (the seeded grains keep ids 0..n0-1); -1 for the others
            ids = out["id"]
            src = np.where(ids < len(src), src[np.minimum(ids, max(len(src) - 1, 0))]
                           if len(src) else -1, -1).astype(np.int32)
        if src.shape != (n,):
            raise ValueError(f"grain sources have shape {src.shape}; the frame has {n} grains")
        out["source"] = src
    for name in FIELDS:
        if name in frame:
            out[name] = np.asarray(frame[name], np.float32)
    return out


def stress3(s: np.ndarray) -> np.ndarray:
    """(N, d, d) tensors as (N, 3, 3), a 2D tensor in the x-y block."""
    s = np.asarray(s, np.float32)
    d = s.shape[1]
    out = np.zeros((len(s), 3, 3), np.float32)
    out[:, :d, :d] = s
    return out


def scalar_columns(attributes: dict) -> list[tuple[str, np.ndarray]]:
    """The attributes as named (N,) columns (PLY properties): the stress tensor as its six
    components stress_xx, stress_xy, stress_xz, stress_yy, stress_yz, stress_zz (z ones 0 in
    2D); the others as they are."""
    out = []
    for name, arr in attributes.items():
        if name == "stress":
            s = stress3(arr)
            for a in range(3):
                for b in range(a, 3):
                    out.append((f"stress_{'xyz'[a]}{'xyz'[b]}", s[:, a, b]))
        else:
            out.append((name, arr))
    return out
