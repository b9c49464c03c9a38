"""The 3D view: particles splatted as sphere impostors into a z-buffer, the floor and collider
boxes rasterised as triangles into the same buffer, rigid bodies (spheres, oriented boxes)
ray-cast into it, edges drawn as depth-tested lines; Lambert lighting, ambient occlusion and
depth fog (see ``render``)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..solver.bodies import Shape
from .camera import Camera, default_camera
from .color import BACKGROUND, BODY_RGB, COLLIDER_RGB, EDGE_RGB, FLOOR_RGB
from .raster import ambient_occlusion, draw_lines, rasterise_triangles, splat_spheres

DEFAULT_3D = (1280, 720)


BOX_FACES = [  # corner indices (bit 0: x, bit 1: y, bit 2: z) of each face, outward normal
    ((0, 2, 6, 4), (-1, 0, 0)), ((1, 5, 7, 3), (1, 0, 0)),
    ((0, 4, 5, 1), (0, -1, 0)), ((2, 3, 7, 6), (0, 1, 0)),
    ((0, 1, 3, 2), (0, 0, -1)), ((4, 6, 7, 5), (0, 0, 1)),
]
BOX_EDGES = [(a, b) for a in range(8) for b in range(8) if a < b and bin(a ^ b).count("1") == 1]


def box_corners(lo, hi) -> np.ndarray:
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
        _, _, cz = self.camera.project(box_corners((0, 0, 0), L), w, h)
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
            c = box_corners((0, 0, 0), L)
            segs += [(c[a], c[b]) for a, b in BOX_EDGES]
        for lo, hi in boxes:
            c = box_corners(lo, hi)
            for idx, normal in BOX_FACES:
                surf.add_quad([c[i] for i in idx], normal, COLLIDER_RGB)
            segs += [(c[a], c[b]) for a, b in BOX_EDGES]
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
        if body.shape == Shape.SPHERE:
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
            if body.shape == Shape.SPHERE:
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
            splat_spheres(px, py, pz, pr, rw, depth, index)
            rgb = np.asarray(rgb, float)[sel]
        if geom.tri is not None:
            rasterise_triangles(*geom.tri, depth, index)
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
            if body.shape == Shape.BOX:
                c = body.x + box_corners(-body.half, body.half) @ body.rotation().T
                box_edges += [(c[a], c[b]) for a, b in BOX_EDGES]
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
            draw_lines(*segs, depth, mask, 0.01)
            img[mask] = img[mask] * 0.3 + EDGE_RGB * 0.7
        return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)
