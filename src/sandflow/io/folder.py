"""The names of a run folder's files and folders, in one place (the contract:
docs/output-format.md), and the paths built from them.

``sandflow run SCENE.toml --out DIR`` writes the frames, the exports, the log, the checkpoint and
the summary; ``sandflow render DIR`` the images and the movie; ``sandflow preview DIR`` the
preview. A numbered file holds one frame: its name is the frame index in five digits and a
suffix (``00042.npz``). Every file is first written to a temporary name beside it
(``temporary_path``) and renamed into place.

This module imports nothing from sandflow, so any module may take the names from it.
"""
from __future__ import annotations

from pathlib import Path

FRAMES_DIR = "frames"
"""DIR/frames/: the frames NNNNN.npz, the contract (always written)."""
FRAME_SUFFIX = ".npz"
"""Suffix of a frame in DIR/frames/ (NumPy ``.npz``)."""
PLY_DIR = "ply"
"""DIR/ply/: the PLY point clouds NNNNN.ply (``[output] formats`` with "ply")."""
PLY_SUFFIX = ".ply"
"""Suffix of a point cloud in DIR/ply/."""
VTK_DIR = "vtk"
"""DIR/vtk/: the VTK PolyData files NNNNN.vtp (``[output] formats`` with "vtk")."""
VTP_SUFFIX = ".vtp"
"""Suffix of a PolyData file in DIR/vtk/."""
PVD_NAME = "sand.pvd"
"""DIR/sand.pvd: the ParaView series listing the .vtp files with their times."""
USD_NAME = "sand.usdc"
"""DIR/sand.usdc: the run as one USD stage, time-sampled per frame (``[output] formats`` with
"usd"; written when the run ends, and by ``sandflow export DIR --format usd``)."""
USD_TMP_NAME = ".sand.tmp.usdc"
"""DIR/.sand.tmp.usdc: the stage while usd-core writes it (it picks the file format by the
suffix; renamed to USD_NAME when done)."""
GRID_DIR = "grid"
"""DIR/grid/: the grid's cell fields NNNNN.vti (VTK ImageData; ``[output] grid = true``)."""
VTI_SUFFIX = ".vti"
"""Suffix of an ImageData file in DIR/grid/."""
GRID_PVD_NAME = "grid.pvd"
"""DIR/grid.pvd: the ParaView series listing the .vti files with their times."""
FORCES_NAME = "forces.csv"
"""DIR/forces.csv: the sand's force and torque on the walls, colliders and bodies per frame
(``[output] forces = true``)."""
LOG_NAME = "log.jsonl"
"""DIR/log.jsonl: one JSON line per frame."""
CHECKPOINT_NAME = "checkpoint.npz"
"""DIR/checkpoint.npz: the full state at the last complete frame (for ``--resume``)."""
SUMMARY_NAME = "summary.json"
"""DIR/summary.json: the run's scene, settings, status and totals."""
RENDER_DIR = "render"
"""DIR/render/: the images NNNNN.png of ``sandflow render``."""
IMAGE_SUFFIX = ".png"
"""Suffix of an image in DIR/render/."""
MOVIE_NAME = "movie.mp4"
"""DIR/movie.mp4: the images of ``sandflow render`` as an H.264 movie."""
MOVIE_TMP_NAME = ".movie.tmp.mp4"
"""DIR/.movie.tmp.mp4: the movie while ffmpeg writes it (renamed to MOVIE_NAME when done)."""
PREVIEW_NAME = "preview.png"
"""DIR/preview.png: the strip of frames of ``sandflow preview``."""
LOCK_NAME = ".sandflow.lock"
"""DIR/.sandflow.lock: held (an advisory ``flock``) by the run writing into DIR; a second
``sandflow run`` on the folder is refused while it is held. The file stays; the lock does not."""
RUN_MARKERS = (SUMMARY_NAME, CHECKPOINT_NAME, FRAMES_DIR, LOCK_NAME)
"""What makes a folder a sandflow run folder: ``--out`` on a non-empty folder holding none of
these is refused (it is someone else's folder)."""
SWEEP_CSV_NAME = "sweep.csv"
"""SWEEP/sweep.csv: ``sandflow sweep``'s table, one row per case (the case folders beside it)."""
SWEEP_JSON_NAME = "sweep.json"
"""SWEEP/sweep.json: the same table as JSON, with the sweep's command and parameters."""
CALIBRATION_JSON_NAME = "calibration.json"
"""CALIBRATE/calibration.json: ``sandflow calibrate``'s result and every case it ran (the
rounds' sweep folders beside it)."""
SWEEP_STATE_DIR = ".sweep"
"""SWEEP/.sweep/: one small file per case naming the sweep that last started it (a case that
finds its own sweep's name there is a retry after a lost worker, and resumes)."""
TMP_PATTERN = ".*.tmp"
"""Glob of the temporary files (``temporary_path``) a stopped write leaves behind."""


def numbered(index: int, suffix: str) -> str:
    """The name of frame ``index``'s file in a numbered folder: NNNNN and ``suffix``."""
    return f"{index:05d}{suffix}"


def frame_path(out_dir: str | Path, index: int) -> Path:
    """DIR/frames/NNNNN.npz."""
    return Path(out_dir) / FRAMES_DIR / numbered(index, FRAME_SUFFIX)


def ply_path(out_dir: str | Path, index: int) -> Path:
    """DIR/ply/NNNNN.ply."""
    return Path(out_dir) / PLY_DIR / numbered(index, PLY_SUFFIX)


def vtp_path(out_dir: str | Path, index: int) -> Path:
    """DIR/vtk/NNNNN.vtp."""
    return Path(out_dir) / VTK_DIR / numbered(index, VTP_SUFFIX)


def vti_path(out_dir: str | Path, index: int) -> Path:
    """DIR/grid/NNNNN.vti."""
    return Path(out_dir) / GRID_DIR / numbered(index, VTI_SUFFIX)


def image_path(out_dir: str | Path, index: int) -> Path:
    """DIR/render/NNNNN.png."""
    return Path(out_dir) / RENDER_DIR / numbered(index, IMAGE_SUFFIX)


def checkpoint_path(out_dir: str | Path) -> Path:
    """DIR/checkpoint.npz."""
    return Path(out_dir) / CHECKPOINT_NAME


def summary_path(out_dir: str | Path) -> Path:
    """DIR/summary.json."""
    return Path(out_dir) / SUMMARY_NAME


def temporary_path(path: str | Path) -> Path:
    """The temporary name a file is written to before it is renamed into place:
    ``.NAME.tmp`` in the same folder (matched by TMP_PATTERN)."""
    path = Path(path)
    return path.with_name(f".{path.name}.tmp")
