"""Reading triangle meshes from files (OBJ, STL, PLY) for the scene parser.

The files are read by trimesh (MIT; the optional extra ``sandflow[mesh]``), imported only when a
scene names a mesh file, without its processing (``process=False``: the vertices and triangles
as stored). What is done with them (merging duplicate vertices, the watertightness check, the
inside test and the signed distance) is sandflow's own (``solver.mesh_geometry``).
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

EXTENSIONS = ("obj", "stl", "ply")
"""The file types read: a file's (case-insensitive) extension names its type."""

MAX_BYTES = 512 * 1024 * 1024
"""Largest mesh file read [bytes]."""


class MeshFileError(ValueError):
    """A mesh file that cannot be read; the message is one line (without the key)."""


def read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray, str]:
    """(vertices (n, 3) float64, triangles (m, 3) int64, sha256 of the file) of an OBJ, STL or
    PLY file; polygons with more than 3 corners are split into triangles by the reader."""
    path = Path(path)
    kind = path.suffix.lower()[1:]
    if kind not in EXTENSIONS:
        raise MeshFileError(f"unsupported file type {path.suffix or '(none)'!r}; allowed: "
                            f"{', '.join(EXTENSIONS)}")
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise MeshFileError(f"the file has {size:,} bytes; at most {MAX_BYTES:,} are read")
        data = path.read_bytes()
    except IsADirectoryError:
        raise MeshFileError("is a directory, not a file") from None
    except OSError as exc:
        raise MeshFileError(f"cannot read it: {exc.strerror or exc}") from None
    try:
        import trimesh
    except ImportError:
        raise MeshFileError("reading mesh files needs trimesh: pip install 'sandflow[mesh]'") \
            from None
    import io
    import logging
    logging.getLogger("trimesh").setLevel(logging.ERROR)
    try:
        mesh = trimesh.load(io.BytesIO(data), file_type=kind, force="mesh", process=False)
        V = np.asarray(mesh.vertices, dtype=np.float64)
        F = np.asarray(mesh.faces, dtype=np.int64)
    except Exception as exc:        # the reader's errors are many and untyped
        text = " ".join(str(exc).split())[:160] or type(exc).__name__
        if isinstance(exc, ImportError):        # trimesh guessing a text file's encoding
            text = f"neither binary nor UTF-8 text {kind.upper()}"
        raise MeshFileError(f"not a readable {kind.upper()} mesh ({text})") from None
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise MeshFileError(f"no triangles in it (read as {kind.upper()})")
    return V, F, hashlib.sha256(data).hexdigest()
