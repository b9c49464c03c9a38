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

``render_run`` writes DIR/render/NNNNN.png for the frames and DIR/movie.mp4 (H.264 through the
ffmpeg binary that the imageio-ffmpeg wheel carries; optional extra ``sandflow[render]``).
"""
from __future__ import annotations

import io
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numba as nb
import numpy as np

from ..io.frames import atomic_write_bytes, list_frames, read_frame
from ..io.folder import IMAGE_SUFFIX, MOVIE_NAME, MOVIE_TMP_NAME, RENDER_DIR, image_path
# RenderError lives in run_record (its checks raise it too) and stays importable from here
from ..io.run_record import RenderError, frame_bodies, frame_colliders, run_scene

BACKGROUND = np.array([246, 246, 244], dtype=np.uint8)
SAND_RGB = np.array([0.86, 0.70, 0.45])
COLLIDER_RGB = np.array([0.55, 0.60, 0.68])
BODY_RGB = np.array([0.55, 0.27, 0.2])      # rigid bodies
FLOOR_RGB = np.array([0.80, 0.79, 0.76])
EDGE_RGB = np.array([0.25, 0.25, 0.28])
DEFAULT_3D = (1280, 720)
DEFAULT_2D_WIDTH = 1280
TEXT_BAND = 28          # pixels above the 2D domain for the time label and the colour bar


# ------------------------------------------------------------------------------ rasterisers

@nb.njit(cache=True)
def _splat(px, py, pz, pr, rw, depth, index):
    """Sphere impostors: particle i covers the pixels within pr[i] of (px[i], py[i]); a pixel's
    depth is that of the sphere of radius rw[i] at camera depth pz[i]. Nearest wins."""
    h, w = depth.shape
    for i in range(px.size):
        r = pr[i]
        cx, cy = px[i], py[i]
        x0, x1 = max(int(math.floor(cx - r)), 0), min(int(math.floor(cx + r)), w - 1)
        y0, y1 = max(int(math.floor(cy - r)), 0), min(int(math.floor(cy + r)), h - 1)
        r2 = r * r
        for yy in range(y0, y1 + 1):
            dy = yy + 0.5 - cy
            for xx in range(x0, x1 + 1):
                dx = xx + 0.5 - cx
                d2 = dx * dx + dy * dy
                if d2 < r2:
                    z = pz[i] - rw[i] * math.sqrt(1.0 - d2 / r2)
                    if z < depth[yy, xx]:
                        depth[yy, xx] = z
                        index[yy, xx] = i


@nb.njit(cache=True)
def _triangles(tx, ty, tz, tid, depth, index):
    """Rasterise triangles (pixel coordinates tx, ty, camera depth tz > 0, shape (T, 3)) with
    perspective-correct depth; a covered pixel gets index tid[t] (negative ids)."""
    h, w = depth.shape
    for t in range(tx.shape[0]):
        x0, x1, x2 = tx[t, 0], tx[t, 1], tx[t, 2]
        y0, y1, y2 = ty[t, 0], ty[t, 1], ty[t, 2]
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if abs(area) < 1e-12:
            continue
        iz0, iz1, iz2 = 1.0 / tz[t, 0], 1.0 / tz[t, 1], 1.0 / tz[t, 2]
        xa = max(int(math.floor(min(x0, x1, x2))), 0)
        xb = min(int(math.ceil(max(x0, x1, x2))), w - 1)
        ya = max(int(math.floor(min(y0, y1, y2))), 0)
        yb = min(int(math.ceil(max(y0, y1, y2))), h - 1)
        for yy in range(ya, yb + 1):
            py = yy + 0.5
            for xx in range(xa, xb + 1):
                px = xx + 0.5
                w0 = ((x1 - px) * (y2 - py) - (x2 - px) * (y1 - py)) / area
                w1 = ((x2 - px) * (y0 - py) - (x0 - px) * (y2 - py)) / area
                w2 = 1.0 - w0 - w1
                if w0 < 0 or w1 < 0 or w2 < 0:
                    continue
                z = 1.0 / (w0 * iz0 + w1 * iz1 + w2 * iz2)
                if z < depth[yy, xx]:
                    depth[yy, xx] = z
                    index[yy, xx] = tid[t]


@nb.njit(cache=True)
def _lines(lx, ly, lz, depth, mask, bias):
    """Mark pixels of segments (lx, ly pixel coordinates, lz camera depth, shape (L, 2)) that are
    not hidden (depth <= buffer * (1 + bias))."""
    h, w = depth.shape
    for s in range(lx.shape[0]):
        xa, xb, ya, yb = lx[s, 0], lx[s, 1], ly[s, 0], ly[s, 1]
        n = int(max(abs(xb - xa), abs(yb - ya))) + 1
        iza, izb = 1.0 / lz[s, 0], 1.0 / lz[s, 1]
        for k in range(n + 1):
            f = k / n
            xx, yy = int(math.floor(xa + f * (xb - xa))), int(math.floor(ya + f * (yb - ya)))
            if xx < 0 or yy < 0 or xx >= w or yy >= h:
                continue
            z = 1.0 / (iza + f * (izb - iza))
            if z <= depth[yy, xx] * (1.0 + bias):
                mask[yy, xx] = True


# ------------------------------------------------------------------------------ helpers

@nb.njit(cache=True)
def _ssao(depth, ox, oy, rng, strength, ao):
    """Subtract from ``ao`` (per pixel) the occlusion by the depth samples at offsets (ox, oy):
    a sample nearer to the camera by delta counts delta / rng (at most 1), one farther counts
    negatively (so a plane, whose samples cancel in pairs, is not occluded), and one nearer by
    more than 3 rng is something in front rather than a neighbour and does not count."""
    h, w = depth.shape
    k = ox.size
    for yy in range(h):
        for xx in range(w):
            d = depth[yy, xx]
            if not np.isfinite(d):
                continue
            occ = 0.0
            for s in range(k):
                sx, sy = xx + ox[s], yy + oy[s]
                if sx < 0 or sy < 0 or sx >= w or sy >= h:
                    continue
                delta = d - depth[sy, sx]          # > 0: the sample is nearer
                if delta > 3.0 * rng:
                    continue
                occ += min(max(delta / rng, -1.0), 1.0)
            if occ > 0:
                ao[yy, xx] -= strength * occ / k


def ambient_occlusion(depth: np.ndarray, scales, samples: int = 12) -> np.ndarray:
    """Screen-space ambient occlusion from a depth buffer alone (inf = background).
    ``scales`` is a list of (radius [pixels], depth range [m], strength): at each scale the
    depths of ``samples`` pixels on a spiral of that radius are compared with the pixel's own
    (``_ssao``). Returns a factor in (0, 1] per pixel (1 on the background)."""
    ao = np.ones(depth.shape)
    k = np.arange(samples // 2)
    for radius, rng, strength in scales:
        # a spiral of half the samples and their mirror images: the offsets sum to zero, so a
        # plane (depth linear in the offset) is not occluded
        rad = max(radius, 1.0) * np.sqrt((k + 0.5) / len(k))
        ang = k * 2.399963                                  # golden angle
        ox = np.round(rad * np.cos(ang)).astype(np.int64)
        oy = np.round(rad * np.sin(ang)).astype(np.int64)
        ox, oy = np.concatenate([ox, -ox]), np.concatenate([oy, -oy])
        _ssao(depth, ox, oy, float(rng), float(strength), ao)
    return np.clip(ao, 0.05, 1.0)


def _colormap(name: str, values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    from matplotlib import colormaps
    lut = colormaps[name](np.linspace(0, 1, 256))[:, :3]
    span = hi - lo if hi > lo else 1.0
    idx = np.clip(((values - lo) / span * 255).astype(np.int64), 0, 255)
    return lut[idx]


@dataclass
class Coloring:
    """How particles are coloured: quantity, range and colour map."""

    name: str = "speed"
    lo: float = 0.0
    hi: float = 1.0

    @property
    def cmap(self) -> str:
        return "coolwarm" if self.name in ("vx", "vy", "vz") else "viridis"

    @property
    def label(self) -> str:
        return {"speed": "speed [m/s]", "height": "height [m]", "vx": "vx [m/s]",
                "vy": "vy [m/s]", "vz": "vz [m/s]"}.get(self.name, "")

    def values(self, x: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        if self.name == "speed":
            return np.sqrt((np.asarray(v, np.float64) ** 2).sum(axis=1))
        if self.name == "height":
            return np.asarray(x[:, -1], np.float64)
        if self.name in ("vx", "vy", "vz"):
            return np.asarray(v[:, "xyz".index(self.name[1])], np.float64)
        return None

    def rgb(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        vals = self.values(x, v)
        if vals is None:
            return np.broadcast_to(SAND_RGB, (len(x), 3))
        return _colormap(self.cmap, vals, self.lo, self.hi)


def coloring_for_run(name: str, frames, dim: int, size) -> Coloring:
    """A colour range fixed over the run (so colours mean the same in every image)."""
    if name not in ("speed", "height", "vx", "vy", "vz", "sand"):
        raise RenderError(f"--color {name!r}: must be one of speed, height, vx, vy, "
                          f"{'vz, ' if dim == 3 else ''}sand")
    if name == "vz" and dim != 3:
        raise RenderError("--color 'vz': a 2D run has no vz; allowed: speed, height, vx, vy, sand")
    col = Coloring(name)
    if name == "height":
        col.lo, col.hi = 0.0, float(size[-1])
    elif name != "sand":
        hi = 0.0
        for _, path in frames:
            with np.load(path) as data:
                vals = col.values(None, data["v"])
            if vals.size:
                hi = max(hi, float(np.quantile(np.abs(vals), 0.995)))
        hi = hi if hi > 0 else 1.0
        col.lo, col.hi = (0.0, hi) if name == "speed" else (-hi, hi)
    return col


# ------------------------------------------------------------------------------ camera

@dataclass
class Camera:
    """Pinhole camera: position and target [m], vertical field of view [deg], up = +z."""

    position: np.ndarray
    target: np.ndarray
    fov: float = 40.0

    def basis(self):
        f = np.asarray(self.target, float) - np.asarray(self.position, float)
        f /= np.linalg.norm(f)
        up = np.array([0.0, 0.0, 1.0])
        if abs(f @ up) > 0.999:
            up = np.array([0.0, 1.0, 0.0])
        r = np.cross(f, up)
        r /= np.linalg.norm(r)
        return r, np.cross(r, f), f

    def focal(self, height: int) -> float:
        return 0.5 * height / math.tan(math.radians(self.fov) / 2)

    def project(self, p: np.ndarray, width: int, height: int):
        """World points (..., 3) -> pixel x, pixel y (down), camera depth."""
        r, u, f = self.basis()
        d = np.asarray(p, np.float64) - np.asarray(self.position, float)
        xc, yc, zc = d @ r, d @ u, d @ f
        fl = self.focal(height)
        with np.errstate(divide="ignore", invalid="ignore"):
            px = width / 2 + fl * xc / zc
            py = height / 2 - fl * yc / zc
        return px, py, zc


def default_camera(size, width: int, height: int, fov: float = 40.0) -> Camera:
    """A view from the front right, above, that fits the whole domain box in the image."""
    size = np.asarray(size, float)
    target = size * np.array([0.5, 0.5, 0.4])
    direction = np.array([0.55, -1.0, 0.62])
    direction /= np.linalg.norm(direction)
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)]) * size
    dist = 3.0 * float(np.linalg.norm(size))
    for _ in range(200):
        cam = Camera(target + direction * dist * 0.97, target, fov)
        px, py, pz = cam.project(corners, width, height)
        ok = (pz > 0).all() and (px > 0.04 * width).all() and (px < 0.96 * width).all() \
            and (py > 0.06 * height).all() and (py < 0.96 * height).all()
        if not ok:
            break
        dist *= 0.97
    return Camera(target + direction * dist, target, fov)


def camera_from_options(opts: dict | None, size, width, height) -> Camera:
    if not opts:
        return default_camera(size, width, height)
    return Camera(np.asarray(opts["position"], float), np.asarray(opts["target"], float),
                  float(opts.get("fov", 40.0)))


# ------------------------------------------------------------------------------ geometry

_BOX_FACES = [  # corner indices (bit 0: x, bit 1: y, bit 2: z) of each face, outward normal
    ((0, 2, 6, 4), (-1, 0, 0)), ((1, 5, 7, 3), (1, 0, 0)),
    ((0, 4, 5, 1), (0, -1, 0)), ((2, 3, 7, 6), (0, 1, 0)),
    ((0, 1, 3, 2), (0, 0, -1)), ((4, 6, 7, 5), (0, 0, 1)),
]
_BOX_EDGES = [(a, b) for a in range(8) for b in range(8) if a < b and bin(a ^ b).count("1") == 1]


def _box_corners(lo, hi) -> np.ndarray:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return np.array([[hi[0] if c & 1 else lo[0], hi[1] if c & 2 else lo[1],
                      hi[2] if c & 4 else lo[2]] for c in range(8)])


@dataclass
class Surfaces:
    """Triangles (world), one id per triangle, and the colour and normal of each id."""

    tris: list = field(default_factory=list)
    ids: list = field(default_factory=list)
    rgb: list = field(default_factory=list)
    normals: list = field(default_factory=list)

    def add_quad(self, quad, normal, rgb, subdivide: int = 1):
        sid = len(self.rgb)
        self.rgb.append(np.asarray(rgb, float))
        self.normals.append(np.asarray(normal, float))
        a, b, c, d = (np.asarray(p, float) for p in quad)
        n = subdivide
        for i in range(n):
            for j in range(n):
                def at(s, t):
                    return (1 - s) * ((1 - t) * a + t * d) + s * ((1 - t) * b + t * c)
                p00, p10 = at(i / n, j / n), at((i + 1) / n, j / n)
                p11, p01 = at((i + 1) / n, (j + 1) / n), at(i / n, (j + 1) / n)
                self.tris += [(p00, p10, p11), (p00, p11, p01)]
                self.ids += [sid, sid]


# ------------------------------------------------------------------------------ 3D

@dataclass
class _Geometry:
    """A view's projected surfaces: triangles (pixel x, y, depth, id) and edge segments (pixel
    x, y, depth) or None, and per surface id its colour and camera-frame normal."""

    surfaces: Surfaces
    tri: tuple | None
    seg: tuple | None
    rgb: np.ndarray
    ncam: np.ndarray


@dataclass
class View3D:
    """Everything about a 3D image that does not change from frame to frame."""

    size: np.ndarray
    colliders: list
    radius: float                   # particle radius [m]
    width: int = DEFAULT_3D[0]
    height: int = DEFAULT_3D[1]
    camera: Camera | None = None
    floor: bool = True
    edges: bool = True

    def __post_init__(self):
        self.size = np.asarray(self.size, float)
        if self.camera is None:
            self.camera = default_camera(self.size, self.width, self.height)
        w, h, L = self.width, self.height, self.size
        _, _, cz = self.camera.project(_box_corners((0, 0, 0), L), w, h)
        _, _, tz = self.camera.project(np.asarray(self.camera.target, float), w, h)
        near = max(float(cz.min()), 1e-3)
        self._depth_range = (near, max(float(cz.max()), near * 1.01), max(float(tz), near))
        r, u, f = self.camera.basis()
        self._to_cam = np.stack([r, u, f], axis=1)          # world vector @ _to_cam: camera
        light = np.array([-0.45, 0.75, -0.5])
        self.light = light / np.linalg.norm(light)
        self._cache = (None, None)
        self._static = self._geometry(self.colliders)
        self.surfaces = self._static.surfaces

    def _project_segments(self, segs):
        """World segments (S, 2, 3) -> pixel x, y and depth (S, 2) of those in front."""
        if not len(segs):
            return None
        sx, sy, sz = self.camera.project(np.asarray(segs, float), self.width, self.height)
        front = (sz > 1e-6).all(axis=1)
        return tuple(np.ascontiguousarray(a[front]) for a in (sx, sy, sz))

    def _geometry(self, boxes) -> _Geometry:
        """The floor, the domain's edges and the collider boxes ``boxes`` [(lo, hi), ...],
        projected: triangles, edge segments, and the colour and camera-frame normal per id."""
        surf = Surfaces()
        L = self.size
        if self.floor:
            surf.add_quad([(0, 0, 0), (L[0], 0, 0), (L[0], L[1], 0), (0, L[1], 0)], (0, 0, 1),
                          FLOOR_RGB, subdivide=8)
        segs = []
        if self.edges:
            c = _box_corners((0, 0, 0), L)
            segs += [(c[a], c[b]) for a, b in _BOX_EDGES]
        for lo, hi in boxes:
            c = _box_corners(lo, hi)
            for idx, normal in _BOX_FACES:
                surf.add_quad([c[i] for i in idx], normal, COLLIDER_RGB)
            segs += [(c[a], c[b]) for a, b in _BOX_EDGES]
        tri = None
        if surf.tris:
            tx, ty, tz = self.camera.project(np.asarray(surf.tris), self.width, self.height)
            front = (tz > 1e-6).all(axis=1)                     # drop triangles behind the camera
            tri = (np.ascontiguousarray(tx[front]), np.ascontiguousarray(ty[front]),
                   np.ascontiguousarray(tz[front]), -2 - np.asarray(surf.ids, np.int64)[front])
        ncam = np.asarray(surf.normals, float).reshape(-1, 3) @ self._to_cam
        ncam *= np.where(ncam[:, 2:] > 0, -1.0, 1.0)           # face the camera
        return _Geometry(surf, tri, self._project_segments(segs),
                         np.asarray(surf.rgb, float).reshape(-1, 3), ncam)

    def _geometry_for(self, boxes) -> _Geometry:
        """``_geometry`` of per-frame collider boxes (the last one is kept: static between
        frames costs nothing)."""
        key = np.asarray([np.concatenate([lo, hi]) for lo, hi in boxes], float).tobytes()
        if self._cache[0] != key:
            self._cache = (key, self._geometry(boxes))
        return self._cache[1]

    def _ray_cast(self, body):
        """Ray-cast one rigid body (sphere or oriented box) over the pixels its bounding box
        projects to. Returns (row0, col0, depth, normal): camera depth (inf where the body is
        missed) and the camera-frame unit normal of its nearest surface, per pixel of that
        rectangle; None when the rectangle is empty."""
        w, h, cam = self.width, self.height, self.camera
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        rot = body.rotation()
        if body.shape == "sphere":
            corners = body.x + body.radius * signs
        else:
            corners = body.x + (signs * body.half) @ rot.T
        px, py, pz = cam.project(corners, w, h)
        if (pz > 1e-6).all():
            c0, c1 = max(int(np.floor(px.min())), 0), min(int(np.ceil(px.max())) + 1, w)
            r0, r1 = max(int(np.floor(py.min())), 0), min(int(np.ceil(py.max())) + 1, h)
        else:                                           # reaches behind the camera: all pixels
            c0, c1, r0, r1 = 0, w, 0, h
        if c0 >= c1 or r0 >= r1:
            return None
        fl = cam.focal(h)
        dx = (np.arange(c0, c1) + 0.5 - w / 2) / fl
        dy = -(np.arange(r0, r1) + 0.5 - h / 2) / fl
        # ray directions (world) with unit camera depth: the hit's t is its camera depth
        d = (dy[:, None, None] * self._to_cam[:, 1] + dx[None, :, None] * self._to_cam[:, 0]
             + self._to_cam[:, 2])
        o = np.asarray(cam.position, float) - body.x
        with np.errstate(invalid="ignore", divide="ignore"):
            if body.shape == "sphere":
                a = (d * d).sum(axis=-1)
                b = d @ o
                disc = b * b - a * (o @ o - body.radius ** 2)
                t = (-b - np.sqrt(disc)) / a
                hit = (disc >= 0) & (t > 0)
                n = (o + t[..., None] * d) / body.radius
            else:
                ol, dl = o @ rot, d @ rot                       # in the body frame
                dl = np.where(np.abs(dl) < 1e-300, 1e-300, dl)
                t1, t2 = (-body.half - ol) / dl, (body.half - ol) / dl
                tmin = np.minimum(t1, t2)
                axis = tmin.argmax(axis=-1)
                t = np.take_along_axis(tmin, axis[..., None], -1)[..., 0]
                hit = (t <= np.maximum(t1, t2).min(axis=-1)) & (t > 0)
                sign = -np.sign(np.take_along_axis(dl, axis[..., None], -1)[..., 0])
                n = rot[:, axis].transpose(1, 2, 0) * sign[..., None]
        depth = np.where(hit, t, np.inf)
        return r0, c0, depth, n @ self._to_cam

    def _draw_bodies(self, bodies, depth, index, first_id):
        """Depth-test the bodies into the buffers (body k gets index first_id - k). Returns
        [(id, rows, cols, camera normals), ...] of the pixels each one won."""
        out = []
        for k, body in enumerate(bodies):
            cast = self._ray_cast(body)
            if cast is None:
                continue
            r0, c0, z, n = cast
            hh, ww = z.shape
            sub, isub = depth[r0:r0 + hh, c0:c0 + ww], index[r0:r0 + hh, c0:c0 + ww]
            win = z < sub
            sub[win] = z[win]
            isub[win] = first_id - k
            rows, cols = np.nonzero(win)
            out.append((first_id - k, rows + r0, cols + c0, n[rows, cols]))
        return out

    def render(self, x: np.ndarray, rgb: np.ndarray, bodies=(), colliders=None) -> np.ndarray:
        """An (height, width, 3) uint8 image of particles at x (N, 3) with colours rgb (N, 3).
        bodies: rigid bodies (``bodies.RigidBody``, spheres and boxes) at their frame poses;
        colliders: this frame's collider boxes [(lo, hi), ...], else the view's own."""
        w, h, cam = self.width, self.height, self.camera
        geom = self._static if colliders is None else self._geometry_for(colliders)
        depth = np.full((h, w), np.inf)
        index = np.full((h, w), -1, np.int64)
        fl = cam.focal(h)
        px = py = pz = pr = None
        if len(x):
            px, py, pz = cam.project(x, w, h)
            keep = (pz > 1e-6) & (px > -50) & (px < w + 50) & (py > -50) & (py < h + 50)
            sel = np.nonzero(keep)[0]
            px, py, pz = px[sel], py[sel], pz[sel]
            pr = np.clip(fl * self.radius / pz, 0.75, 24.0)
            rw = np.full(len(sel), self.radius)
            _splat(px, py, pz, pr, rw, depth, index)
            rgb = np.asarray(rgb, float)[sel]
        if geom.tri is not None:
            _triangles(*geom.tri, depth, index)
        nsurf = len(geom.rgb)
        won = self._draw_bodies(bodies, depth, index, -2 - nsurf)

        img = np.empty((h, w, 3))
        img[:] = BACKGROUND / 255.0
        ys, xs = np.nonzero(index >= 0)
        if len(ys):
            i = index[ys, xs]
            nx = (xs + 0.5 - px[i]) / pr[i]
            ny = -(ys + 0.5 - py[i]) / pr[i]
            nz = -np.sqrt(np.clip(1.0 - nx * nx - ny * ny, 0.0, 1.0))
            lam = np.clip(nx * self.light[0] + ny * self.light[1] + nz * self.light[2], 0, 1)
            img[ys, xs] = rgb[i] * (0.45 + 0.55 * lam)[:, None]
        ys, xs = np.nonzero((index <= -2) & (index > -2 - nsurf))
        if len(ys):
            sid = -2 - index[ys, xs]
            lam = np.clip(geom.ncam[sid] @ self.light, 0, 1)
            img[ys, xs] = geom.rgb[sid] * (0.55 + 0.45 * lam)[:, None]
        for bid, ys, xs, n in won:
            mine = index[ys, xs] == bid                 # not overwritten by a later body
            lam = np.clip(n[mine] @ self.light, 0, 1)
            img[ys[mine], xs[mine]] = BODY_RGB * (0.45 + 0.55 * lam)[:, None]
        segs = geom.seg
        box_edges = []
        for body in bodies:
            if body.shape == "box":
                c = body.x + _box_corners(-body.half, body.half) @ body.rotation().T
                box_edges += [(c[a], c[b]) for a, b in _BOX_EDGES]
        if box_edges:
            extra = self._project_segments(box_edges)
            segs = extra if segs is None else tuple(np.concatenate(ab) for ab in zip(segs, extra))

        hit = np.isfinite(depth)
        if hit.any():
            # scales fixed per view (not per frame), so that a movie does not flicker
            zmin, zmax, zmid = self._depth_range
            grain_px = max(1.0, fl * self.radius / zmid)
            extent = float(np.linalg.norm(self.size))
            ao = ambient_occlusion(depth, [(2.5 * grain_px, 1.5 * self.radius, 0.5),
                                           (0.03 * h, 0.03 * extent, 0.6)])
            img *= ao[:, :, None]
            fog = 0.3 * np.clip((depth - zmin) / max(zmax - zmin, 1e-12), 0.0, 1.0)
            fog = np.where(hit, fog, 0.0)[:, :, None]
            img = img * (1 - fog) + (BACKGROUND / 255.0) * fog
        if segs is not None and len(segs[0]):
            mask = np.zeros((h, w), bool)
            _lines(*segs, depth, mask, 0.01)
            img[mask] = img[mask] * 0.3 + EDGE_RGB * 0.7
        return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)


# ------------------------------------------------------------------------------ 2D

@dataclass
class View2D:
    """Orthographic image of the whole 2D domain [0, size]."""

    size: np.ndarray
    colliders: list
    radius: float
    width: int = DEFAULT_2D_WIDTH
    height: int | None = None

    def __post_init__(self):
        self.size = np.asarray(self.size, float)
        margin = 12
        if self.height is None:
            scale = (self.width - 2 * margin) / self.size[0]
            self.height = int(math.ceil((self.size[1] * scale + 2 * margin + TEXT_BAND) / 16) * 16)
        avail_w, avail_h = self.width - 2 * margin, self.height - 2 * margin - TEXT_BAND
        self.scale = min(avail_w / self.size[0], avail_h / self.size[1])
        self.x0 = (self.width - self.size[0] * self.scale) / 2
        self.y0 = TEXT_BAND + margin + (avail_h - self.size[1] * self.scale) / 2 \
            + self.size[1] * self.scale                        # pixel row of y = 0

    def to_pixels(self, p):
        p = np.asarray(p, float)
        return self.x0 + p[..., 0] * self.scale, self.y0 - p[..., 1] * self.scale

    def render(self, x: np.ndarray, rgb: np.ndarray, bodies=(), colliders=None) -> np.ndarray:
        """An (height, width, 3) uint8 image of particles at x (N, 2) with colours rgb (N, 3).
        bodies: rigid bodies (``bodies.RigidBody``) at their frame poses, drawn filled;
        colliders: this frame's collider boxes [(lo, hi), ...], else the view's own."""
        w, h = self.width, self.height
        depth = np.full((h, w), np.inf)
        index = np.full((h, w), -1, np.int64)
        img = np.empty((h, w, 3))
        img[:] = BACKGROUND / 255.0
        if len(x):
            px, py = self.to_pixels(x)
            pr = np.full(len(x), max(0.75, self.radius * self.scale))
            zeros = np.zeros(len(x))
            _splat(px, py, zeros, pr, zeros, depth, index)
            ys, xs = np.nonzero(index >= 0)
            i = index[ys, xs]
            nx = (xs + 0.5 - px[i]) / pr[i]
            ny = -(ys + 0.5 - py[i]) / pr[i]
            shade = 0.82 + 0.18 * np.clip(-0.5 * nx + 0.8 * ny + 0.35, 0, 1)
            img[ys, xs] = np.asarray(rgb, float)[i] * shade[:, None]
        for lo, hi in (self.colliders if colliders is None else colliders):
            (xa, ya), (xb, yb) = self.to_pixels(np.asarray(lo)), self.to_pixels(np.asarray(hi))
            c0, c1 = int(np.clip(round(xa), 0, w)), int(np.clip(round(xb), 0, w))
            r0, r1 = int(np.clip(round(yb), 0, h)), int(np.clip(round(ya), 0, h))
            img[r0:r1, c0:c1] = COLLIDER_RGB
            self._outline(img, xa, yb, xb, ya)
        for body in bodies:
            self._draw_body(img, body)
        (xa, ya), (xb, yb) = self.to_pixels(np.zeros(2)), self.to_pixels(self.size)
        self._outline(img, xa, yb, xb, ya, thick=2)
        return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)

    def _draw_body(self, img, body):
        """Fill the pixels inside the body (its signed distance < 0), outline its edge."""
        h, w = img.shape[:2]
        r = body.extent()
        (xa, ya), (xb, yb) = self.to_pixels(body.x - r), self.to_pixels(body.x + r)
        c0, c1 = int(max(np.floor(xa), 0)), int(min(np.ceil(xb) + 1, w))
        r0, r1 = int(max(np.floor(yb), 0)), int(min(np.ceil(ya) + 1, h))
        if c0 >= c1 or r0 >= r1:
            return
        cols, rows = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
        world = np.stack([(cols - self.x0) / self.scale, (self.y0 - rows) / self.scale], axis=-1)
        sd = body.signed_distance(world.reshape(-1, 2)).reshape(rows.shape) * self.scale
        patch = img[r0:r1, c0:c1]
        patch[sd < 0] = BODY_RGB
        patch[np.abs(sd) < 1.0] = EDGE_RGB

    @staticmethod
    def _outline(img, xa, ya, xb, yb, thick=1):
        h, w = img.shape[:2]
        xa, xb = int(round(xa)), int(round(xb))
        ya, yb = int(round(ya)), int(round(yb))
        xa, xb, ya, yb = max(xa, 0), min(xb, w - 1), max(ya, 0), min(yb, h - 1)
        for k in range(thick):
            img[max(ya - k, 0), xa:xb + 1] = EDGE_RGB
            img[min(yb + k, h - 1), xa:xb + 1] = EDGE_RGB
            img[ya:yb + 1, max(xa - k, 0)] = EDGE_RGB
            img[ya:yb + 1, min(xb + k, w - 1)] = EDGE_RGB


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
        ramp = _colormap(coloring.cmap, np.linspace(0, 1, bar_w), 0, 1)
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
