"""The rasterisers of the 3D and 2D views (Numba loops into a depth buffer and an index buffer)
and the screen-space ambient occlusion computed from the depth buffer alone (unsharp masking at
chosen scales: grain crevices and contact shadows)."""
from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def splat_spheres(px, py, pz, pr, rw, depth, index):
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
def rasterise_triangles(tx, ty, tz, tid, depth, index):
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
def draw_lines(lx, ly, lz, depth, mask, bias):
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
