"""A finished run's record: the scene it was made from (from its summary.json) and the rigid
bodies and colliders posed as each frame puts them (``body_x`` / ``body_q``, ``collider_x``;
docs/output-format.md). ``render`` and ``preview`` draw from it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..solver.grid import Grid
from .frames import RunError, read_summary
from .folder import summary_path
from ..scene import SceneError, apply_overrides, parse_scene
from ..solver.bodies import Shape


NOT_BOXES = (Shape.SPHERE, Shape.POLYGON, Shape.MESH)
"""Collider shapes not drawn as boxes (spheres and polygons are drawn as bodies; meshes are not
drawn yet)."""

AS_BODIES = (Shape.SPHERE, Shape.POLYGON)
"""Collider shapes drawn as bodies (``frame_bodies``)."""


class RenderError(RunError):
    """A run that cannot be drawn (a bad option, scene record or frame key): one line naming
    the problem. ``render`` raises it too."""


def run_scene(run_dir: str | Path, overrides=()):
    """The scene a run was made from (from its summary.json), with ``output.*`` overrides, and
    its collider boxes as the simulation sees them (snapped to the grid; a list of (lo, hi)).
    Raises RunError (no summary) or RenderError (an override other than output.*, no valid
    scene record, a scene error)."""
    summary = read_summary(run_dir)
    for item in overrides:
        if not str(item).startswith("output."):
            raise RenderError(f"--set {item}: sandflow render takes only output.* keys "
                              f"(color, resolution, camera); the run itself is done")
    try:
        data = summary["scene"]
        if not isinstance(data, dict):
            raise TypeError("not a table")
    except (KeyError, TypeError) as exc:
        raise RenderError(f"{summary_path(run_dir)}: no valid scene record ({exc})") from None
    try:
        scene = parse_scene(apply_overrides(data, overrides))
    except SceneError as exc:
        raise RenderError(f"{exc}") from None
    grid = Grid(tuple(round(c / scene.cell_size) for c in scene.size), scene.cell_size)
    boxes = []
    for col in scene.colliders:
        if not _drawn_as_box(col):
            continue            # drawn as a body (``frame_bodies``), or a mesh: not drawn
        s = col.snapped(grid)
        boxes.append((np.asarray(s.lo), np.asarray(s.hi)))
    return scene, boxes


def _drawn_as_body(col) -> bool:
    """Sphere, polygon and turning box colliders are drawn as (kinematic) bodies, at their
    frame poses; the other boxes as axis-aligned collider boxes; meshes not at all (yet)."""
    shape = getattr(col, "shape", Shape.BOX)
    return shape in AS_BODIES or (shape == Shape.BOX and getattr(col, "rotates", False))


def _drawn_as_box(col) -> bool:
    """Box colliders that do not turn (axis-aligned boxes)."""
    return getattr(col, "shape", Shape.BOX) not in NOT_BOXES and not _drawn_as_body(col)


def _sphere_colliders(scene, frame: dict) -> list:
    """Sphere, polygon and turning box colliders as bodies to draw, at their frame centres
    (collider_x) and orientations (collider_q) or, without those keys, where the scene puts
    them at t = 0."""
    cx, cq = frame.get("collider_x"), frame.get("collider_q")
    n = len(scene.colliders)
    out = []
    for k, col in enumerate(scene.colliders):
        if _drawn_as_body(col):
            body = col.body(0.0, 0.0)
            if cx is not None and len(cx) == n:
                body.x = np.asarray(cx[k], float)
            if cq is not None and len(cq) == n:
                q = np.asarray(cq[k], float)
                body.orientation = float(q) if scene.dim == 2 else q / np.linalg.norm(q)
            out.append(body)
    return out


def frame_bodies(scene, frame: dict) -> list:
    """The scene's rigid bodies placed where the frame has them (body_x, body_q), and its
    sphere colliders."""
    if not scene.bodies or "body_x" not in frame:
        return _sphere_colliders(scene, frame)
    out = _sphere_colliders(scene, frame)
    for body, x, q in zip(scene.bodies, frame["body_x"], frame["body_q"]):
        placed = body.copy()
        placed.x = np.asarray(x, float)
        if scene.dim == 2:
            placed.orientation = float(q)
        else:
            q = np.asarray(q, float)
            placed.orientation = q / np.linalg.norm(q)
        out.append(placed)
    return out


def frame_colliders(scene, boxes, frame: dict):
    """The collider boxes where the frame has them: with a frame key ``collider_x`` (C x d
    centres of the [[collider]] entries, in scene order) each drawn box is moved by its
    centre's offset from the scene's; without it None (the boxes do not move)."""
    if "collider_x" not in frame:
        return None
    cx = np.asarray(frame["collider_x"], float)
    n = len(scene.colliders)
    if cx.shape != (n, scene.dim):
        raise RenderError(f"frame key collider_x has shape {cx.shape}: the scene has "
                          f"{n} [[collider]] entries in {scene.dim}D, so it must be "
                          f"({n}, {scene.dim})")
    cols = [(col, c) for col, c in zip(scene.colliders, cx)
            if _drawn_as_box(col)]        # spheres, polygons, turning boxes: ``frame_bodies``
    out = []
    for (col, c), (lo, hi) in zip(cols, boxes):
        shift = c - 0.5 * (np.asarray(col.lo, float) + np.asarray(col.hi, float))
        out.append((lo + shift, hi + shift))
    return out
