"""The 2D view: an orthographic image of the whole domain, particles as shaded discs, colliders
as filled, outlined boxes and rigid bodies as filled, outlined shapes (see ``render``)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .color import BACKGROUND, BODY_RGB, COLLIDER_RGB, EDGE_RGB
from .raster import splat_spheres

DEFAULT_2D_WIDTH = 1280
TEXT_BAND = 28          # pixels above the 2D domain for the time label and the colour bar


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
            splat_spheres(px, py, zeros, pr, zeros, depth, index)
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
