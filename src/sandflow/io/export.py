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
from .grains import grain_attributes, grain_radius, scalar_columns, stress3
# the names live in run_folder; PLY_DIR, VTK_DIR, PVD_NAME, ply_path and vtp_path stay
# importable from here as well
from .folder import (GRID_DIR, GRID_PVD_NAME, PLY_DIR, PVD_NAME, VTI_SUFFIX, VTK_DIR, VTP_SUFFIX,
                     numbered, ply_path, vti_path, vtp_path)


def _xyz(a: np.ndarray) -> np.ndarray:
    """(N, d) -> (N, 3) float32, zero-padded in 2D."""
    a = np.asarray(a, dtype=np.float32)
    out = np.zeros((len(a), 3), dtype="<f4")
    out[:, :a.shape[1]] = a
    return out


PLY_TYPES = {"f": ("<f4", "float"), "i": ("<i4", "int")}
"""numpy kind -> (stored dtype, PLY property type) of the attributes' columns."""


def ply_bytes(x: np.ndarray, v: np.ndarray, comment: str = "", attributes=None) -> bytes:
    """Binary little-endian PLY: one ``vertex`` element with float x y z vx vy vz, then one
    property per column of ``attributes`` (``grains.grain_attributes``: int id, float radius,
    int source, float fields; the stress as six float columns, ``grains.scalar_columns``)."""
    n = len(x)
    columns = scalar_columns(attributes or {})
    for name, arr in columns:
        if arr.dtype.kind in "iu" and len(arr) and (arr.max() > 2**31 - 1 or arr.min() < -2**31):
            raise ValueError(f"grain attribute {name}: values beyond PLY's 32-bit int")
    kinds = [PLY_TYPES["i" if arr.dtype.kind in "iu" else "f"] for _, arr in columns]
    rec = np.empty(n, dtype=[(k, "<f4") for k in ("x", "y", "z", "vx", "vy", "vz")]
                   + [(name, kind[0]) for (name, _), kind in zip(columns, kinds)])
    px, pv = _xyz(x), _xyz(v)
    for i, k in enumerate("xyz"):
        rec[k] = px[:, i]
        rec["v" + k] = pv[:, i]
    for name, arr in columns:
        rec[name] = arr
    lines = ["ply", "format binary_little_endian 1.0"]
    if comment:
        lines.append(f"comment {comment}")
    types = ["float"] * 6 + [kind[1] for kind in kinds]
    lines += [f"element vertex {n}"] + [f"property {t} {k}" for t, k in zip(types, rec.dtype.names)]
    lines.append("end_header")
    return ("\n".join(lines) + "\n").encode("ascii") + rec.tobytes()


VTK_TYPES = {"f": ("<f4", "Float32"), "i": ("<i4", "Int32"), "l": ("<i8", "Int64")}
"""Stored dtype and VTK type of the attributes' arrays (``l``: the ids)."""


def vtp_bytes(x: np.ndarray, v: np.ndarray, t: float | None = None, attributes=None) -> bytes:
    """VTK XML PolyData, one vertex cell per particle, raw binary appended data (UInt64
    headers, little endian). Point data: ``velocity`` (3 components), ``speed``, and one array
    per ``attributes`` entry (``grains.grain_attributes``: Int64 id, Float32 radius, Int32
    source, Float32 fields; the stress as a 9-component tensor, 2D in its x-y block)."""
    n = len(x)
    px, pv = _xyz(x), _xyz(v)
    speed = np.linalg.norm(pv.astype(np.float64), axis=1).astype("<f4")
    blocks = [px, pv, speed, np.arange(n, dtype="<i8"), np.arange(1, n + 1, dtype="<i8")]
    extra = ""
    for name, arr in (attributes or {}).items():
        kind = "l" if name == "id" else ("i" if arr.dtype.kind in "iu" else "f")
        dtype, vtk_type = VTK_TYPES[kind]
        comps = 1
        if name == "stress":
            arr, comps = stress3(arr).reshape(n, 9), 9
        extra += (f'<DataArray type="{vtk_type}" Name={quoteattr(name)} '
                  f'NumberOfComponents="{comps}" format="appended" '
                  f'offset="{sum(8 + b.nbytes for b in blocks)}"/>\n')
        blocks.append(np.ascontiguousarray(arr, dtype=dtype))
    offsets = appended_offsets(blocks)
    time_field = time_value(t)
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
        f'{extra}</PointData>\n'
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
    return head + appended_body(blocks)


def time_value(t: float | None) -> str:
    """The VTK field data ``TimeValue`` (t [s]) of a data set, or "" without a time."""
    if t is None:
        return ""
    return (f'<FieldData><DataArray type="Float64" Name="TimeValue" '
            f'NumberOfTuples="1" format="ascii">{float(t)!r}</DataArray></FieldData>')


def appended_offsets(blocks) -> list[int]:
    """The offsets of ``blocks`` (little-endian arrays) in raw appended data with UInt64
    headers."""
    offsets, pos = [], 0
    for b in blocks:
        offsets.append(pos)
        pos += 8 + b.nbytes
    return offsets


def appended_body(blocks) -> bytes:
    """The raw appended data of ``blocks`` (each its UInt64 byte count, then its bytes) and the
    file's closing tags."""
    body = b"".join(np.uint64(b.nbytes).astype("<u8").tobytes() + b.tobytes() for b in blocks)
    return body + b"\n</AppendedData>\n</VTKFile>\n"


def vti_bytes(cells: dict, cell_size: float, t: float | None = None) -> bytes:
    """VTK XML ImageData of the grid's cell fields (``solver.fields.cell_fields``): one point
    per cell centre (origin h/2, spacing h; a 2D grid one layer at z = h/2), point data
    ``pressure``, ``phi`` (Float32), ``velocity`` (3 components, the active vectors) and
    ``stress`` (9 components, 2D in its x-y block); raw binary appended data, UInt64 headers,
    x varying fastest."""
    p = np.asarray(cells["pressure"])
    d, shape = p.ndim, p.shape
    n3 = tuple(shape) + (1,) * (3 - d)

    def flat(a):                    # (*cells) -> x fastest
        return np.ascontiguousarray(np.asarray(a).reshape(n3).transpose(), dtype="<f4").ravel()

    vel = np.zeros((3, *n3))
    vel[:d] = np.asarray(cells["velocity"]).reshape((d, *n3))
    stress = np.zeros((3, 3, *n3))
    stress[:d, :d] = np.asarray(cells["stress"]).reshape((d, d, *n3))
    blocks = [flat(p), flat(cells["phi"]),
              np.stack([flat(c) for c in vel], axis=1),
              np.stack([flat(stress[a, b]) for a in range(3) for b in range(3)], axis=1)]
    off = appended_offsets(blocks)
    extent = " ".join(f"0 {n - 1}" for n in n3)
    h = float(cell_size)
    time_field = time_value(t)
    head = (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" '
        'header_type="UInt64">\n'
        f'<ImageData WholeExtent="{extent}" Origin="{h / 2!r} {h / 2!r} {h / 2!r}" '
        f'Spacing="{h!r} {h!r} {h!r}">{time_field}\n'
        f'<Piece Extent="{extent}">\n'
        '<PointData Scalars="pressure" Vectors="velocity">\n'
        f'<DataArray type="Float32" Name="pressure" format="appended" offset="{off[0]}"/>\n'
        f'<DataArray type="Float32" Name="phi" format="appended" offset="{off[1]}"/>\n'
        f'<DataArray type="Float32" Name="velocity" NumberOfComponents="3" format="appended" '
        f'offset="{off[2]}"/>\n'
        f'<DataArray type="Float32" Name="stress" NumberOfComponents="9" format="appended" '
        f'offset="{off[3]}"/>\n'
        '</PointData>\n<CellData/>\n</Piece>\n</ImageData>\n'
        '<AppendedData encoding="raw">\n_'
    ).encode("ascii")
    return head + appended_body(blocks)


def write_grid(out_dir: Path, index: int, cells: dict, cell_size: float, t: float,
               times) -> list[Path]:
    """DIR/grid/NNNNN.vti of frame ``index`` and DIR/grid.pvd listing ``times``, a list of
    (index, time [s]) of the frames so far. Returns the paths."""
    path = vti_path(out_dir, index)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, vti_bytes(cells, cell_size, t))
    series = Path(out_dir) / GRID_PVD_NAME
    atomic_write_bytes(series, pvd_bytes([(tk, f"{GRID_DIR}/{numbered(k, VTI_SUFFIX)}")
                                          for k, tk in times]))
    return [path, series]


def pvd_bytes(entries) -> bytes:
    """ParaView collection: ``entries`` is a list of (time [s], file path relative to the .pvd)."""
    rows = "".join(f'<DataSet timestep="{float(t)!r}" group="" part="0" file={quoteattr(f)}/>\n'
                   for t, f in entries)
    return ('<?xml version="1.0"?>\n'
            '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
            f'<Collection>\n{rows}</Collection>\n</VTKFile>\n').encode("ascii")


def write_exports(out_dir: Path, index: int, formats, t: float, x, v,
                  attributes=None) -> list[Path]:
    """Write frame ``index`` in the per-frame non-npz ``formats`` ("ply", "vtk"), with the
    grains' ``attributes`` (``grains.grain_attributes``) if given. Returns the paths."""
    written = []
    if "ply" in formats:
        path = ply_path(out_dir, index)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, ply_bytes(x, v, comment=f"sandflow frame {index} t {float(t)!r}",
                                           attributes=attributes))
        written.append(path)
    if "vtk" in formats:
        path = vtp_path(out_dir, index)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, vtp_bytes(x, v, t, attributes))
        written.append(path)
    return written


def write_pvd(out_dir: Path, frames) -> Path:
    """DIR/sand.pvd listing ``frames``, a list of (index, time [s])."""
    path = Path(out_dir) / PVD_NAME
    atomic_write_bytes(path, pvd_bytes([(t, f"{VTK_DIR}/{numbered(k, VTP_SUFFIX)}")
                                        for k, t in frames]))
    return path


def export_run(run_dir: Path, formats, sources=None) -> list[Path]:
    """Write ply / vtk files (and the .pvd) for every npz frame of an existing run, and with
    "usd" its stage (DIR/sand.usdc), with the grains' attributes (``grains``): the radius from
    the scene of the run's summary, ``sources`` (the grains' [[sand]] indices) if given (the
    frames' own ``radius`` and ``source`` where they hold them)."""
    from .frames import RunError, list_frames, read_frame
    from .run_record import run_scene
    frames = list_frames(run_dir)
    if "usd" in formats:
        from .usd import load_pxr, write_usd_run
        load_pxr()
        scene, _ = run_scene(run_dir)               # the stage needs the scene's shapes
    else:
        try:
            scene, _ = run_scene(run_dir)
        except RunError:                            # no summary: the frames' own attributes
            scene = None
    radius = None if scene is None else grain_radius(scene.cell_size, scene.per_cell)
    written, times = [], []
    for k, path in frames:
        d = read_frame(path)
        times.append((k, float(d["t"])))
        written += write_exports(run_dir, k, formats, float(d["t"]), d["x"], d["v"],
                                 grain_attributes(d, radius, sources))
    if "vtk" in formats:
        written.append(write_pvd(run_dir, times))
    if "usd" in formats:
        written.append(write_usd_run(run_dir, scene, sources))
    return written
