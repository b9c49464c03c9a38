"""Frame and summary writers (contract: DESIGN.md §4, docs/output-format.md).

Every file is written to a temporary name in the same folder and renamed into place, so an
interrupted run never leaves a half-written frame.
"""
from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np

from .folder import FRAME_SUFFIX, FRAMES_DIR, frame_path, summary_path, temporary_path


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    tmp = temporary_path(path)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:               # a failed write (disk full) leaves no partial file
        tmp.unlink(missing_ok=True)
        raise


def write_frame(out_dir: Path, index: int, **arrays) -> Path:
    """Write DIR/frames/NNNNN.npz with the given arrays (t, x, v, ...)."""
    path = frame_path(out_dir, index)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())
    return path


def read_frame(path: Path) -> dict:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def write_json(path: Path, obj) -> None:
    atomic_write_bytes(Path(path), (json.dumps(obj, indent=2, default=_jsonable) + "\n").encode())


def _jsonable(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


class RunError(ValueError):
    """A run folder that cannot be read (no frames, no summary): one line naming the path."""


def list_frames(run_dir: Path) -> list[tuple[int, Path]]:
    """(index, path) of the complete frames DIR/frames/NNNNN.npz, in order."""
    frames_dir = Path(run_dir) / FRAMES_DIR
    out = sorted((int(p.stem), p) for p in frames_dir.glob(f"*{FRAME_SUFFIX}")
                 if p.stem.isdigit())
    if not out:
        raise RunError(f"{frames_dir}: no frames (NNNNN.npz) there; run a scene first: "
                       f"sandflow run SCENE.toml --out {run_dir}")
    return out


def read_summary(run_dir: Path) -> dict:
    path = summary_path(run_dir)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise RunError(f"{path}: missing; it is written by sandflow run") from None
    except (OSError, ValueError) as exc:
        raise RunError(f"{path}: unreadable ({exc})") from None


class Run:
    """A run folder read back (the notebook reader): ``summary`` (summary.json as a dict),
    ``len(run)`` frames, ``run[k]`` frame k as a dict of arrays (read when asked), ``times``
    [s], and ``run.stack(key)`` one key of every frame stacked, e.g. ``run.stack("x")`` (F, N, d).
    Raises RunError for a folder without frames or summary."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.summary = read_summary(self.path)
        self.paths = [p for _, p in list_frames(self.path)]

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, k: int) -> dict:
        return read_frame(self.paths[k])

    @property
    def times(self) -> list[float]:
        return [float(self[k]["t"]) for k in range(len(self))]

    def stack(self, key: str) -> np.ndarray:
        return np.stack([self[k][key] for k in range(len(self))])
