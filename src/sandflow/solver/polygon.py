"""2D polygons: closed loops filled by the even-odd rule (a ring is an outer and an inner loop).

All functions are vectorised NumPy over points and edges (chunked, so memory stays bounded):

- ``check_loops``: the validity a scene needs (at least 3 vertices per loop, finite, no
  zero-length edge, no two edges that cross or touch, the shape's area > 0), as a message;
- ``inside``: the even-odd rule (crossing number of a ray in +x: a point is inside when the
  ray crosses the loops' edges an odd number of times; an edge counts for the ray at height y
  when exactly one of its end points lies above y, so a vertex on the ray is counted once);
- ``distance``: the unsigned distance to the nearest edge; ``signed_distance``: negative inside;
- ``area``: the area of the even-odd fill of non-crossing loops.

No imports beyond NumPy (the scene parser validates polygons with it).
"""
from __future__ import annotations

import numpy as np

FAR = 1e9
"""Largest vertex coordinate accepted [m] (beyond it the crossing tests would overflow)."""

CHUNK = 1 << 21
"""Points x edges evaluated at once (bounds the temporaries to a few tens of MB)."""


def as_loops(loops) -> list[np.ndarray]:
    """The loops as float arrays (n_i, 2); a closing vertex equal to the first is dropped."""
    out = []
    for loop in loops:
        a = np.asarray(loop, float).reshape(-1, 2)
        if len(a) > 1 and np.array_equal(a[0], a[-1]):
            a = a[:-1]
        out.append(a)
    return out


def edges(loops) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points (E, 2) of all the loops' edges (each loop closed)."""
    a = np.concatenate([lp for lp in loops])
    b = np.concatenate([np.roll(lp, -1, axis=0) for lp in loops])
    return a, b


def _orient(p, q, r):
    """Twice the signed area of (p, q, r) (> 0 counter-clockwise), broadcast."""
    return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - \
        (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])


def check_loops(loops) -> str | None:
    """What makes these loops an invalid polygon, in words (for a scene error), or None."""
    for k, lp in enumerate(loops):
        if lp.ndim != 2 or lp.shape[1] != 2:
            return f"loop {k + 1} must be a list of [x, y] points"
        if len(lp) < 3:
            return f"loop {k + 1} has {len(lp)} vertices; a polygon needs at least 3"
        if not np.isfinite(lp).all():
            return f"loop {k + 1} has a vertex that is not finite"
        if np.abs(lp).max() > FAR:
            return f"loop {k + 1} has a vertex farther than {FAR:g} m from the origin"
    a, b = edges(loops)
    length = np.linalg.norm(b - a, axis=1)
    if np.any(length == 0):
        i = int(np.argmin(length))
        return f"two consecutive vertices are equal ({a[i].tolist()})"
    scale = float(np.abs(np.concatenate([a, b])).max()) or 1.0
    # edges i < j that share no vertex must not meet; consecutive edges of a loop share one, and
    # must not fold back onto each other (a spike: collinear, pointing back)
    n = len(a)
    nxt = np.arange(n) + 1
    start = 0
    for lp in loops:                        # the edge after the last of a loop is its first
        nxt[start + len(lp) - 1] = start
        start += len(lp)
    da, db = b - a, b[nxt] - a[nxt]
    spike = (np.abs(_orient(np.zeros(2), da, db)) <= 1e-12 * scale * scale) & \
        (np.sum(da * db, axis=1) < 0)
    if spike.any():
        i = int(np.argmax(spike))
        return f"the polygon folds back on itself at vertex {b[i].tolist()}"
    rows = max(1, CHUNK // max(n, 1))
    for i0 in range(0, n, rows):
        i = np.arange(i0, min(n, i0 + rows))[:, None]
        j = np.arange(n)[None, :]
        pa, pb, qa, qb = a[i], b[i], a[j], b[j]
        o1, o2 = _orient(pa, pb, qa), _orient(pa, pb, qb)
        o3, o4 = _orient(qa, qb, pa), _orient(qa, qb, pb)
        meet = (o1 * o2 <= 0) & (o3 * o4 <= 0)
        # all four zero: collinear; they meet only if their extents overlap
        col = (o1 == 0) & (o2 == 0)
        if col.any():
            lo_p, hi_p = np.minimum(pa, pb), np.maximum(pa, pb)
            lo_q, hi_q = np.minimum(qa, qb), np.maximum(qa, qb)
            overlap = np.all((lo_p <= hi_q) & (lo_q <= hi_p), axis=-1)
            meet = np.where(col, overlap, meet)
        adjacent = (j == i) | (j == nxt[i]) | (i == nxt[j])
        bad = meet & ~adjacent & (j > i)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            p, q = int(i[r, 0]), int(c)
            return (f"edges {a[p].tolist()}-{b[p].tolist()} and {a[q].tolist()}-{b[q].tolist()} "
                    f"cross or touch (the polygon must not cross itself)")
    if area(loops) <= 0:
        return "the polygon has zero area"
    return None


def _chunks(n_points: int, n_edges: int):
    rows = max(1, CHUNK // max(n_edges, 1))
    for s in range(0, n_points, rows):
        yield slice(s, min(n_points, s + rows))


def inside(loops, points: np.ndarray) -> np.ndarray:
    """Even-odd rule: True where points (N, 2) are inside the polygon."""
    a, b = edges(loops)
    points = np.asarray(points, float).reshape(-1, 2)
    out = np.zeros(len(points), bool)
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    dy = np.where(by == ay, 1.0, by - ay)
    for sl in _chunks(len(points), len(a)):
        px, py = points[sl, 0:1], points[sl, 1:2]
        straddle = (ay > py) != (by > py)
        x_cross = ax + (py - ay) * (bx - ax) / dy
        out[sl] = (np.count_nonzero(straddle & (px < x_cross), axis=1) % 2) == 1
    return out


def distance(loops, points: np.ndarray) -> np.ndarray:
    """Unsigned distance [m] of points (N, 2) to the nearest edge."""
    a, b = edges(loops)
    points = np.asarray(points, float).reshape(-1, 2)
    out = np.empty(len(points))
    ab = b - a
    ab2 = np.sum(ab * ab, axis=1)
    for sl in _chunks(len(points), len(a)):
        ap = points[sl, None, :] - a[None]
        t = np.clip(np.sum(ap * ab[None], axis=2) / ab2[None], 0.0, 1.0)
        d = ap - t[..., None] * ab[None]
        out[sl] = np.sqrt(np.min(np.sum(d * d, axis=2), axis=1))
    return out


def signed_distance(loops, points: np.ndarray) -> np.ndarray:
    """Signed distance [m] to the polygon's boundary, negative inside (even-odd)."""
    d = distance(loops, points)
    return np.where(inside(loops, points), -d, d)


def _depth(loops, k) -> int:
    """How many of the other loops lie around loop k (non-crossing loops)."""
    return sum(bool(inside([other], loops[k][:1])[0]) for m, other in enumerate(loops) if m != k)


def bridged(loops) -> np.ndarray:
    """One closed path (n, 2) through all the loops, each turned counter-clockwise where its
    depth is even and clockwise where odd, and joined through the first loop's first vertex:
    filled by the non-zero or the even-odd rule, it covers the even-odd fill of the loops
    (for drawing)."""
    parts = []
    for k, lp in enumerate(loops):
        ccw = float(np.sum(lp[:, 0] * np.roll(lp[:, 1], -1) - np.roll(lp[:, 0], -1) * lp[:, 1])) > 0
        lp = lp if ccw == (_depth(loops, k) % 2 == 0) else lp[::-1]
        parts += [lp, lp[:1], loops[0][:1]]
    return np.concatenate(parts)


def area(loops) -> float:
    """Area [m^2] of the even-odd fill of non-crossing loops: each loop's area counted with
    the sign (-1)^depth, depth the number of other loops around it."""
    total = 0.0
    for k, lp in enumerate(loops):
        x, y = lp[:, 0], lp[:, 1]
        a_k = 0.5 * abs(float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))
        total += a_k if _depth(loops, k) % 2 == 0 else -a_k
    return total
