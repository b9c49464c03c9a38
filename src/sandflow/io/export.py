"""Point-cloud exports of frames: binary PLY and VTK XML PolyData (.vtp) with a .pvd series.

Both hold the particle positions as float32 x, y, z (2D runs get z = 0) and the velocities as
float32 vx, vy, vz (vz = 0 in 2D): the same float32 values as the npz frame. Files are written
to a temporary name and renamed (``output.atomic_write_bytes``). Formats: docs/output-format.md.
"""
from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .frames import atomic_write_bytes
# the names live in run_folder; PLY_DIR, VTK_DIR, PVD_NAME, ply_path and vtp_path stay
# importable from here as well
from .folder import PLY_DIR, PVD_NAME, VTK_DIR, VTP_SUFFIX, numbered, ply_path, vtp_path


def _xyz(a: np.ndarray) -> np.ndarray:
    """(N, d) -> (N, 3) float32, zero-padded in 2D."""
    a = np.asarray(a, dtype=np.float32)
    out = np.zeros((len(a), 3), dtype="<f4")
    out[:, :a.shape[1]] = a
    return out


def ply_bytes(x: np.ndarray, v: np.ndarray, comment: str = "") -> bytes:
    """Binary little-endian PLY: one ``vertex`` element with float x y z vx vy vz."""
    n = len(x)
    rec = np.empty(n, dtype=[(k, "<f4") for k in ("x", "y", "z", "vx", "vy", "vz")])
    px, pv = _xyz(x), _xyz(v)
    for i, k in enumerate("xyz"):
        rec[k] = px[:, i]
        rec["v" + k] = pv[:, i]
    lines = ["ply", "format binary_little_endian 1.0"]
    if comment:
        lines.append(f"comment {comment}")
    lines += [f"element vertex {n}"] + [f"property float {k}" for k in rec.dtype.names]
    lines.append("end_header")
    return ("\n".join(lines) + "\n").encode("ascii") + rec.tobytes()


def vtp_bytes(x: np.ndarray, v: np.ndarray, t: float | None = None) -> bytes:
    """VTK XML PolyData, one vertex cell per particle, raw binary appended data (UInt64
    headers, little endian). Point data: ``velocity`` (3 components) and ``speed``."""
    n = len(x)
    px, pv = _xyz(x), _xyz(v)
    speed = np.linalg.norm(pv.astype(np.float64), axis=1).astype("<f4")
    blocks = [px, pv, speed, np.arange(n, dtype="<i8"), np.arange(1, n + 1, dtype="<i8")]
    offsets, pos = [], 0
    for b in blocks:
        offsets.append(pos)
        pos += 8 + b.nbytes
    time_field = ""
    if t is not None:
        time_field = (f'<FieldData><DataArray type="Float64" Name="TimeValue" '
                      f'NumberOfTuples="1" format="ascii">{float(t)!r}</DataArray></FieldData>')
    head = (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n'
        f'<PolyData>{time_field}\n'
        f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" NumberOfStrips="0" '
        'NumberOfPolys="0">\n'
        '<PointData Vectors="velocity" Scalars="speed">\n'
        f'<DataArray type="Float32" Name="velocity" NumberOfComponents="3" format="appended" '
        f'offset="{offsets[1]}"/>\n'
        f'<DataArray type="Float32" Name="speed" format="appended" offset="{offsets[2]}"/>\n'
        '</PointData>\n'
        '<Points>\n'
        f'<DataArray type="Float32" Name="Points" NumberOfComponents="3" format="appended" '
        f'offset="{offsets[0]}"/>\n'
        '</Points>\n'
        '<Verts>\n'
        f'<DataArray type="Int64" Name="connectivity" format="appended" offset="{offsets[3]}"/>\n'
        f'<DataArray type="Int64" Name="offsets" format="appended" offset="{offsets[4]}"/>\n'
        '</Verts>\n'
        '</Piece>\n'
        '</PolyData>\n'
        '<AppendedData encoding="raw">\n_'
    ).encode("ascii")
    body = b"".join(np.uint64(b.nbytes).astype("<u8").tobytes() + b.tobytes() for b in blocks)
    return head + body + b"\n</AppendedData>\n</VTKFile>\n"


def pvd_bytes(entries) -> bytes:
    """ParaView collection: ``entries`` is a list of (time [s], file path relative to the .pvd)."""
    rows = "".join(f'<DataSet timestep="{float(t)!r}" group="" part="0" file={quoteattr(f)}/>\n'
                   for t, f in entries)
    return ('<?xml version="1.0"?>\n'
            '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
            f'<Collection>\n{rows}</Collection>\n</VTKFile>\n').encode("ascii")


def write_exports(out_dir: Path, index: int, formats, t: float, x, v) -> list[Path]:
    """Write frame ``index`` in the non-npz ``formats`` ("ply", "vtk"). Returns the paths."""
    written = []
    if "ply" in formats:
        path = ply_path(out_dir, index)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, ply_bytes(x, v, comment=f"sandflow frame {index} t {float(t)!r}"))
        written.append(path)
    if "vtk" in formats:
        path = vtp_path(out_dir, index)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, vtp_bytes(x, v, t))
        written.append(path)
    return written


def write_pvd(out_dir: Path, frames) -> Path:
    """DIR/sand.pvd listing ``frames``, a list of (index, time [s])."""
    path = Path(out_dir) / PVD_NAME
    atomic_write_bytes(path, pvd_bytes([(t, f"{VTK_DIR}/{numbered(k, VTP_SUFFIX)}")
                                        for k, t in frames]))
    return path


def export_run(run_dir: Path, formats) -> list[Path]:
    """Write ply / vtk files (and the .pvd) for every npz frame of an existing run, and with
    "usd" its stage (DIR/sand.usdc; the scene from the run's summary)."""
    from .frames import list_frames, read_frame
    frames = list_frames(run_dir)
    scene = None
    if "usd" in formats:
        from .run_record import run_scene
        from .usd import load_pxr, write_usd_run
        load_pxr()
        scene, _ = run_scene(run_dir)
    written, times = [], []
    for k, path in frames:
        d = read_frame(path)
        times.append((k, float(d["t"])))
        written += write_exports(run_dir, k, formats, float(d["t"]), d["x"], d["v"])
    if "vtk" in formats:
        written.append(write_pvd(run_dir, times))
    if "usd" in formats:
        written.append(write_usd_run(run_dir, scene))
    return written
