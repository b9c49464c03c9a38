"""The 3D view's pinhole camera (``[output] camera``, else a fixed view of the whole domain)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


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
