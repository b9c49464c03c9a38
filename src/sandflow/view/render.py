"""Images and movies of a run, by a small software renderer (no display, no GPU).

2D: an orthographic view of the whole domain; particles are discs coloured by a quantity
(speed, height, a velocity component, or plain sand colour); colliders are drawn as filled,
outlined boxes (snapped to the grid, as the simulation sees them) and rigid bodies as filled,
outlined shapes.

3D: a pinhole camera (``[output] camera``, else a fixed view of the whole domain). Particles are
splatted into a z-buffer as sphere impostors (each pixel of a splat gets the depth and normal
of the sphere it belongs to); the floor and the collider boxes are rasterised as triangles into
the same buffer; rigid bodies (spheres, oriented boxes) are ray-cast into it per pixel of their
screen rectangle; and the domain's, colliders' and box bodies' edges are drawn as depth-tested
lines. Shading is Lambert lighting from a fixed light, a screen-space ambient occlusion computed
from the depth buffer alone (unsharp masking of the depth buffer at two scales: grain crevices
and contact shadows), and depth fog. The rasterisers are Numba loops; everything else is
vectorised NumPy.

Bodies and colliders are posed per frame from the frame's data (``run_record``): ``body_x`` /
``body_q`` place the scene's bodies, and ``collider_x`` (when a frame has it) moves each collider
box by its centre's offset from the scene position.

The concerns live in their own modules: ``raster`` (the Numba rasterisers and the ambient
occlusion), ``color`` (fixed colours, the particles' colouring), ``camera``, ``view2d`` and
``view3d`` (the two views); this module labels the images and drives a run's rendering.

``render_run`` writes DIR/render/NNNNN.png for the frames and DIR/movie.mp4 (H.264 through the
ffmpeg binary that the imageio-ffmpeg wheel carries; optional extra ``sandflow[render]``).
"""
from __future__ import annotations

import io
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io.frames import atomic_write_bytes, list_frames, read_frame
from ..io.folder import IMAGE_SUFFIX, MOVIE_NAME, MOVIE_TMP_NAME, RENDER_DIR, image_path
# RenderError lives in run_record (its checks raise it too) and stays importable from here
from ..io.run_record import RenderError, frame_bodies, frame_colliders, run_scene
from .camera import camera_from_options
from .color import Coloring, coloring_for_run, colormap
from .view2d import View2D
from .view3d import DEFAULT_3D, View3D


# ------------------------------------------------------------------------------ annotation

def annotate(img: np.ndarray, text: str, coloring: Coloring | None) -> np.ndarray:
    """Time label at the top left; a colour bar with its range at the top right."""
    from PIL import Image, ImageDraw, ImageFont
    im = Image.fromarray(img)
    draw = ImageDraw.Draw(im)
    try:
        font = ImageFont.load_default(size=14)
    except TypeError:                                        # Pillow < 10.1
        font = ImageFont.load_default()
    draw.text((8, 6), text, fill=(30, 30, 30), font=font)
    if coloring is not None and coloring.name != "sand":
        w = im.width
        bar_w, bar_h = min(160, w // 4), 10
        x1 = w - 8 - bar_w - 40
        y1 = 8
        ramp = colormap(coloring.cmap, np.linspace(0, 1, bar_w), 0, 1)
        bar = (np.broadcast_to(ramp, (bar_h, bar_w, 3)) * 255).astype(np.uint8)
        im.paste(Image.fromarray(bar), (x1, y1))
        draw.rectangle([x1 - 1, y1 - 1, x1 + bar_w, y1 + bar_h], outline=(60, 60, 60))
        draw.text((x1 - 6 - draw.textlength(f"{coloring.lo:.3g}", font=font), y1 - 3),
                  f"{coloring.lo:.3g}", fill=(30, 30, 30), font=font)
        draw.text((x1 + bar_w + 6, y1 - 3), f"{coloring.hi:.3g}", fill=(30, 30, 30), font=font)
        draw.text((x1, y1 + bar_h + 2), coloring.label, fill=(30, 30, 30), font=font)
    return np.asarray(im)


def png_bytes(img: np.ndarray) -> bytes:
    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG", compress_level=3)
    return buf.getvalue()


# ------------------------------------------------------------------------------ a run

@dataclass
class RenderResult:
    images: list[Path]
    image_dir: Path
    movie: Path | None
    coloring: Coloring


def make_view(scene, boxes, size=None):
    """The View2D / View3D of a scene; ``size`` (width, height) or None for the defaults."""
    radius = 0.5 * scene.cell_size / scene.per_cell
    size = size or scene.output.resolution
    if size is not None:                    # H.264 (yuv420p) needs even sizes
        size = (size[0] + size[0] % 2, size[1] + size[1] % 2)
    if scene.dim == 2:
        if size is None:
            return View2D(scene.size, boxes, radius * 1.3)
        return View2D(scene.size, boxes, radius * 1.3, width=size[0], height=size[1])
    w, h = size or DEFAULT_3D
    cam = camera_from_options(scene.output.camera, scene.size, w, h)
    return View3D(scene.size, boxes, radius * 1.45, width=w, height=h, camera=cam)


def _movie_writer():
    try:
        import imageio_ffmpeg
    except ImportError:
        raise RenderError("the movie needs imageio-ffmpeg, which is not installed: "
                          "pip install 'sandflow[render]' (or pass --no-movie)") from None
    return imageio_ffmpeg


def render_run(run_dir: str | Path, color: str | None = None, size=None, every: int = 1,
               movie: bool = True, progress: bool | None = None, overrides=()) -> RenderResult:
    """Render a run's frames to DIR/render/NNNNN.png and (``movie``) DIR/movie.mp4.
    ``overrides``: ``output.KEY=VALUE`` strings changing the recorded [output] options."""
    run_dir = Path(run_dir)
    frames = list_frames(run_dir)
    scene, boxes = run_scene(run_dir, overrides)
    ffmpeg = _movie_writer() if movie else None
    picked = frames[::every]
    if picked[-1] != frames[-1]:
        picked.append(frames[-1])
    coloring = coloring_for_run(color or scene.output.color, picked, scene.dim, scene.size)
    view = make_view(scene, boxes, size)
    img_dir = run_dir / RENDER_DIR
    img_dir.mkdir(exist_ok=True)
    for old in img_dir.glob(f"*{IMAGE_SUFFIX}"):
        old.unlink()
    writer = None
    movie_path = run_dir / MOVIE_NAME
    tmp_movie = run_dir / MOVIE_TMP_NAME
    if progress is None:
        progress = sys.stderr.isatty()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(picked), unit="image", desc="render", file=sys.stderr)
    images = []
    try:
        if ffmpeg is not None:
            writer = ffmpeg.write_frames(str(tmp_movie), (view.width, view.height),
                                         fps=scene.fps / every, codec="libx264",
                                         pix_fmt_out="yuv420p", quality=7, macro_block_size=2,
                                         ffmpeg_log_level="error")
            writer.send(None)
        for k, path in picked:
            d = read_frame(path)
            x, v = d["x"], d["v"]
            img = view.render(x, coloring.rgb(x, v), frame_bodies(scene, d),
                              frame_colliders(scene, boxes, d))
            img = annotate(img, f"t = {float(d['t']):.3f} s   frame {k}", coloring)
            out = image_path(run_dir, k)
            atomic_write_bytes(out, png_bytes(img))
            images.append(out)
            if writer is not None:
                writer.send(np.ascontiguousarray(img))
            if bar:
                bar.update(1)
        if writer is not None:
            writer.close()
            writer = None
            os.replace(tmp_movie, movie_path)
    finally:
        if bar:
            bar.close()
        if writer is not None:
            writer.close()
        tmp_movie.unlink(missing_ok=True)
    return RenderResult(images, img_dir, movie_path if movie else None, coloring)
