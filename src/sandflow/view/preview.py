"""Preview images of a run (matplotlib, no display needed)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.frames import RunError, read_frame
from ..io.folder import FRAME_SUFFIX, FRAMES_DIR, PREVIEW_NAME
from ..io.run_record import frame_bodies, frame_colliders, run_scene
from ..solver.bodies import Shape
from ..solver.polygon import bridged


def _box_outline(centre, rotation, half) -> np.ndarray:
    """The outline, projected on the plane of the first and last axes, of a box body: its
    corners' convex hull, counter-clockwise (k x 2)."""
    from ..solver.bodies import box_corners
    return _hull(box_corners(centre, half, rotation)[:, [0, len(centre) - 1]])


def _hull(pts: np.ndarray) -> np.ndarray:
    """Convex hull of a few points (monotone chain), counter-clockwise, without repeats."""
    pts = np.unique(np.round(pts, 12), axis=0)
    if len(pts) < 3:
        return pts

    def turn(o, a, b):          # z of (a - o) x (b - o): > 0 for a left turn
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half_hull(points):
        out = []
        for p in points:
            while len(out) >= 2 and turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out
    lower, upper = half_hull(pts), half_hull(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def outlines(bodies) -> list[np.ndarray]:
    """Closed outlines (k x 2, in the plane of the first and last axes) of rigid bodies: a
    sphere's circle (48 points), a box's projected hull, a polygon collider's loops."""
    out = []
    for body in bodies:
        c = np.asarray(body.x, float)
        if body.shape == Shape.SPHERE:
            a = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
            out.append(np.stack([c[0] + body.radius * np.cos(a),
                                 c[-1] + body.radius * np.sin(a)], axis=1))
        elif body.shape == Shape.POLYGON:       # a polygon collider: its loops, placed
            out.append(c + bridged(body.geometry.loops) @ body.rotation().T)
        else:
            out.append(_box_outline(c, body.rotation(), np.asarray(body.half, float)))
    return out


def _scene_drawing(run_dir: Path):
    """(scene, collider boxes) of the run for drawing its bodies, or None where the run's
    summary holds no readable scene (the particles are drawn all the same)."""
    try:
        return run_scene(run_dir)
    except RunError:                # RenderError is a RunError
        return None


def _frame_outlines(drawing, frame) -> list[np.ndarray]:
    """Outlines of the frame's rigid bodies, sphere colliders and collider boxes."""
    if drawing is None:
        return []
    scene, boxes = drawing
    polys = outlines(frame_bodies(scene, frame))
    moved = frame_colliders(scene, boxes, frame)
    for lo, hi in (boxes if moved is None else moved):
        d = len(lo)
        polys.append(_box_outline(0.5 * (lo + hi), np.eye(d), 0.5 * (hi - lo)))
    return polys


def preview(run_dir: str | Path, out_path: str | Path | None = None, frames: int = 4) -> Path:
    """A strip of ``frames`` evenly spaced frames: particles coloured by speed, rigid bodies
    and colliders outlined. 3D runs are shown projected on the x-z plane (the last axis up)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    paths = sorted((run_dir / FRAMES_DIR).glob(f"*{FRAME_SUFFIX}"))
    if not paths:
        raise FileNotFoundError(f"no frames in {run_dir / FRAMES_DIR}")
    pick = [paths[i] for i in np.unique(np.linspace(0, len(paths) - 1, frames).round().astype(int))]
    data = [read_frame(p) for p in pick]
    drawing = _scene_drawing(run_dir)
    polys = [_frame_outlines(drawing, d) for d in data]
    ax_h = -1
    points = [d["x"][:, [0, ax_h]] for d in data] + [p for ps in polys for p in ps]
    lo = np.min([p.min(axis=0) for p in points if len(p)], axis=0)
    hi = np.max([p.max(axis=0) for p in points if len(p)], axis=0)
    if drawing is not None:         # keep to the domain (colliders may reach past it)
        size = np.asarray(drawing[0].size, float)[[0, -1]]
        lo, hi = np.maximum(lo, 0.0), np.minimum(hi, size)
    fig, axes = plt.subplots(1, len(data), figsize=(4 * len(data), 3.2), squeeze=False)
    vmax = max((float(np.linalg.norm(d["v"], axis=1).max()) for d in data if len(d["v"])),
               default=0.0) or 1.0      # frames of a run with emitters may hold no particle
    for ax, d, ps in zip(axes[0], data, polys):
        speed = np.linalg.norm(d["v"], axis=1)
        ax.scatter(d["x"][:, 0], d["x"][:, ax_h], c=speed, s=0.5, cmap="viridis", vmin=0, vmax=vmax,
                   linewidths=0)
        for p in ps:
            ax.fill(p[:, 0], p[:, 1], facecolor="0.75", edgecolor="0.2", linewidth=0.8,
                    alpha=0.8)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(min(lo[1], 0), hi[1])
        ax.set_aspect("equal")
        ax.set_title(f"t = {float(d['t']):.2f} s")
    fig.tight_layout()
    out_path = Path(out_path) if out_path else run_dir / PREVIEW_NAME
    fig.savefig(out_path, dpi=120)
    plt.close(fig)
    return out_path
