"""Full-precision checkpoints of a run (DIR/checkpoint.npz) for ``sandflow run --resume``.

A checkpoint holds every field of ``state.State`` (positions, velocities, masses, time, step
count, the solvers' warm starts and any other field, e.g. a list of dataclasses such as rigid
bodies, restored field by field exactly as saved; arrays keep their dtype, float64 as in memory), the index of the last complete
frame, and a JSON record (``meta``) with the resolved scene and the run's running totals. The
step is deterministic given the State, so a run resumed from a checkpoint writes the same
frames, bit for bit, as one that was never interrupted (on the same machine and software).

It is written with ``output.atomic_write_bytes`` (temporary file, fsync, rename) after all the
other files of a frame, so the checkpoint on disk always names a frame that is complete.
"""
from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np

from .frames import atomic_write_bytes
# the name lives in run_folder; CHECKPOINT_NAME and checkpoint_path stay importable from here
from .folder import CHECKPOINT_NAME, checkpoint_path
from ..solver.bodies import RigidBody
from ..solver.state import RegionArrays, State

CHECKPOINT_FORMAT = 3
"""Format 3 (issue 14): the solvers' warm starts are ``region.RegionArrays`` (the arrays of the
region the last step worked on, with their box) instead of whole-domain arrays. Format 2 (since
issue 16): the record carries a SHA-256 over the record and every array (``_checksum``)."""
LEGACY_FORMATS = (1, 2)
"""Older formats still read, so that a run folder written before them resumes: format 2 is
format 3 with whole-domain warm-start arrays (the step converts them, ``Model.warm_start``);
format 1 (up to 621abda) is format 2 without the checksum, its classes named by their module
paths before the ``solver/`` subpackage (``CHECKPOINT_TYPES`` keeps those names)."""

CHECKPOINT_TYPES: dict[str, type] = {
    "sandflow.solver.bodies:RigidBody": RigidBody,
    "sandflow.bodies:RigidBody": RigidBody,     # written before the solver/ subpackage (issue 15)
    "sandflow.solver.state:RegionArrays": RegionArrays,    # the warm starts, since format 3
}
"""The only classes a checkpoint may name (``module:qualname`` as written, old names included).
A checkpoint is data: a name outside this table is refused, never imported (issue 16)."""


LATER_FIELDS = frozenset({"id", "emitted", "source"})
"""State fields added after format 2 (issue 17: particle ids, emitter counts; issue 18: grain
sources): a checkpoint written without them restores their defaults (ids 0..N-1, no emitter
counts, sources unknown), which is what the run that wrote it had."""


class CheckpointError(ValueError):
    """No usable checkpoint (missing, unreadable or of another format)."""


@dataclasses.dataclass
class Checkpoint:
    frame: int
    state: State
    meta: dict


def _encode(value, name: str, arrays: dict):
    """Store one value: arrays and numbers in ``arrays`` under ``name``; returns its kind
    (a string, or for a dataclass a dict with its class and fields' kinds)."""
    if value is None:
        return "none"
    if isinstance(value, np.ndarray):
        arrays[name] = value
        return "array"
    if isinstance(value, (bool, np.bool_)):
        arrays[name] = np.asarray(value)
        return "bool"
    if isinstance(value, (int, np.integer)):
        arrays[name] = np.asarray(value, dtype=np.int64)
        return "int"
    if isinstance(value, (float, np.floating)):
        arrays[name] = np.asarray(value, dtype=np.float64)
        return "float"
    if isinstance(value, str):
        return {"str": value}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        cls = type(value)
        if CHECKPOINT_TYPES.get(f"{cls.__module__}:{cls.__qualname__}") is not cls:
            raise TypeError(f"State {name.replace('__', '.')} cannot be checkpointed "
                            f"({cls.__qualname__} is not in checkpoint.CHECKPOINT_TYPES)")
        return {"class": f"{cls.__module__}:{cls.__qualname__}",
                "fields": {f.name: _encode(getattr(value, f.name), f"{name}__{f.name}", arrays)
                           for f in dataclasses.fields(value)}}
    if isinstance(value, (list, tuple)):
        return {"list": [_encode(v, f"{name}__{i}", arrays) for i, v in enumerate(value)]}
    raise TypeError(f"State {name.replace('__', '.')} cannot be checkpointed "
                    f"({type(value).__name__})")


def _decode(kind, name: str, arrays: dict):
    if kind == "none":
        return None
    if kind == "array":             # as saved, shape included (ascontiguousarray makes 0-d 1-d)
        arr = arrays[name]
        return arr.copy() if arr.ndim == 0 else np.ascontiguousarray(arr)
    if kind == "int":
        return int(arrays[name])
    if kind == "float":
        return float(arrays[name])
    if kind == "bool":
        return bool(arrays[name])
    if "str" in kind:
        return kind["str"]
    if "list" in kind:
        return [_decode(k, f"{name}__{i}", arrays) for i, k in enumerate(kind["list"])]
    cls = CHECKPOINT_TYPES.get(kind["class"])
    if cls is None:
        raise ValueError(f"class {kind['class']!r} is not one a sandflow checkpoint holds")
    obj = cls.__new__(cls)                  # every field restored as saved: no __post_init__
    names = {f.name for f in dataclasses.fields(cls)}
    if set(kind["fields"]) != names:
        raise ValueError(f"{kind['class']} fields {sorted(kind['fields'])}, expected {sorted(names)}")
    for fname, fkind in kind["fields"].items():
        object.__setattr__(obj, fname, _decode(fkind, f"{name}__{fname}", arrays))
    return obj


def _checksum(arrays: dict, record: dict) -> str:
    """SHA-256 over the record (JSON, sorted keys, its "checksum" left out) and the arrays in
    name order (each one's name, dtype, shape and bytes). It finds damage and edits; it is not
    a signature (anyone can recompute it), so what a file may name stays limited by
    CHECKPOINT_TYPES."""
    digest = hashlib.sha256()
    digest.update(json.dumps({k: v for k, v in record.items() if k != "checksum"},
                             sort_keys=True).encode())
    for name in sorted(arrays):
        arr = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{arr.dtype.str}|{arr.shape}|".encode())
        digest.update(arr.tobytes())
    return digest.hexdigest()


def save_checkpoint(out_dir: Path, frame: int, state: State, meta: dict) -> Path:
    arrays: dict[str, np.ndarray] = {}
    kinds: dict = {}
    for f in dataclasses.fields(State):
        value = getattr(state, f.name)
        if f.name == "extras":
            for key, val in value.items():
                arr = np.asarray(val)
                if arr.dtype == object:
                    raise TypeError(f"State.extras[{key!r}] cannot be checkpointed "
                                    f"({type(val).__name__})")
                arrays[f"extras__{key}"] = arr
            kinds["extras"] = "dict"
        else:
            kinds[f.name] = _encode(value, f.name, arrays)
    record = {"format": CHECKPOINT_FORMAT, "frame": int(frame), "fields": kinds, **meta}
    record["checksum"] = _checksum(arrays, record)
    arrays["meta"] = np.frombuffer(json.dumps(record).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path = checkpoint_path(out_dir)
    atomic_write_bytes(path, buf.getvalue())
    return path


def load_checkpoint(out_dir: Path) -> Checkpoint:
    path = checkpoint_path(out_dir)
    if not path.exists():
        raise CheckpointError(f"{path} does not exist: nothing to resume (run without --resume "
                              f"to start the run)")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        meta = json.loads(arrays.pop("meta").tobytes().decode())
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise CheckpointError(f"{path}: not a readable sandflow checkpoint ({exc})") from None
    found = meta.get("format") if isinstance(meta, dict) else None
    if type(found) is not int or found not in (CHECKPOINT_FORMAT, *LEGACY_FORMATS):
        raise CheckpointError(f"{path}: checkpoint format {found!r}; this sandflow "
                              f"reads formats {', '.join(map(str, (*LEGACY_FORMATS, CHECKPOINT_FORMAT)))}"
                              " (start the run again without --resume)")
    if found >= 2 and meta.get("checksum") != _checksum(arrays, meta):
        raise CheckpointError(f"{path}: the checkpoint's arrays do not match its checksum "
                              "(damaged or edited); start the run again without --resume")
    if not isinstance(meta.get("fields"), dict) or not isinstance(meta.get("frame"), int):
        raise CheckpointError(f"{path}: not a sandflow checkpoint record")
    kwargs = {}
    known = {f.name for f in dataclasses.fields(State)}
    for name, kind in meta["fields"].items():
        if name not in known:
            raise CheckpointError(f"{path}: field {name!r} is not a State field of this sandflow")
        if kind == "dict":
            prefix = "extras__"
            kwargs[name] = {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
        else:
            try:
                kwargs[name] = _decode(kind, name, arrays)
            except (KeyError, TypeError, ValueError) as exc:
                raise CheckpointError(f"{path}: cannot restore State.{name} ({exc})") from None
    missing = known - set(kwargs) - LATER_FIELDS
    if missing:
        raise CheckpointError(f"{path}: lacks State fields {sorted(missing)} (written by another "
                              f"sandflow version)")
    return Checkpoint(frame=int(meta["frame"]), state=State(**kwargs), meta=meta)
