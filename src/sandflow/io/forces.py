"""DIR/forces.csv: the sand's force and torque on the domain walls, the colliders and the
bodies, one row per object and frame (``[output] forces = true``; docs/output-format.md,
Forces). The rows come from the frame keys ``wall_force``, ``collider_force``, ``body_force``
and their ``*_torque``; the file is rewritten whole (temporary name, rename) at each frame.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .folder import FORCES_NAME
from .frames import atomic_write_bytes

FORCE_KEYS = ("wall_force", "wall_torque", "collider_force", "collider_torque", "body_force",
              "body_torque")
"""The frame keys of the forces (frame means over the frame's steps)."""


def wall_names(dim: int) -> list[str]:
    """The domain walls in ``wall_force`` order: x-, x+, y-, y+ (, z-, z+); the low wall of the
    last axis (gravity's) is the floor."""
    names = [f"wall_{'xyz'[a]}{s}" for a in range(dim) for s in "-+"]
    names[2 * (dim - 1)] = "floor"
    return names


def header(dim: int) -> str:
    force = ",".join(f"f{c}" for c in "xyz"[:dim])
    torque = "tz" if dim == 2 else "tx,ty,tz"
    return f"frame,t,object,{force},{torque}"


def csv_rows(index: int, frame: dict, dim: int) -> list[str]:
    """The rows of one frame: the walls, then collider_K and body_K (K from 1, scene order)."""
    t = float(frame["t"])
    objects = []
    for kind, names in (("wall", wall_names(dim)),
                        ("collider", [f"collider_{k + 1}" for k in
                                      range(len(frame.get("collider_force", [])))]),
                        ("body", [f"body_{k + 1}" for k in range(len(frame.get("body_force", [])))])):
        if f"{kind}_force" not in frame:
            continue
        if not names:
            continue
        f = np.asarray(frame[f"{kind}_force"], float).reshape(len(names), dim)
        tq = np.asarray(frame[f"{kind}_torque"], float).reshape(len(names), -1)
        objects += [(n, fi, ti) for n, fi, ti in zip(names, f, tq)]
    return [f"{index},{t!r},{name}," + ",".join(repr(float(c)) for c in (*fi, *ti))
            for name, fi, ti in objects]


def read_rows(out_dir: str | Path, upto: int) -> list[str]:
    """The rows of DIR/forces.csv for frames 0..upto (for a resumed run)."""
    path = Path(out_dir) / FORCES_NAME
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines()[1:]:
        head = line.split(",", 1)[0]
        if head.isdigit() and int(head) <= upto:
            rows.append(line)
    return rows


def write_csv(out_dir: str | Path, dim: int, rows: list[str]) -> Path:
    path = Path(out_dir) / FORCES_NAME
    atomic_write_bytes(path, ("\n".join([header(dim), *rows]) + "\n").encode())
    return path
