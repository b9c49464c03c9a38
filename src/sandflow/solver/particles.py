"""Seeding particles in shapes of packed sand (phi = 1).

Particles are placed on a lattice of ``per_axis`` points per cell along each axis, aligned with
the grid so that a region filled this way splats to phi = 1, then jittered uniformly by up to
``jitter`` of the lattice spacing (seeded RNG). Mass per particle is rho_max h^d / per_axis^d.
"""
from __future__ import annotations

import numpy as np


def lattice_in_box(lo, hi, spacing: float) -> np.ndarray:
    """Lattice points (k + 1/2) * spacing that lie inside [lo, hi]."""
    axes = []
    for a, b in zip(lo, hi):
        k0, k1 = int(np.ceil(a / spacing - 0.5 - 1e-9)), int(np.floor(b / spacing - 0.5 + 1e-9))
        axes.append((np.arange(k0, k1 + 1) + 0.5) * spacing)
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def seed_box(lo, hi, cell_size, per_axis=2, jitter=0.25, rng=None) -> np.ndarray:
    spacing = cell_size / per_axis
    pts = lattice_in_box(np.asarray(lo, float), np.asarray(hi, float), spacing)
    return jitter_points(pts, spacing, jitter, rng)


def seed_sphere(center, radius, cell_size, per_axis=2, jitter=0.25, rng=None) -> np.ndarray:
    c = np.asarray(center, float)
    spacing = cell_size / per_axis
    pts = lattice_in_box(c - radius, c + radius, spacing)
    pts = pts[np.linalg.norm(pts - c, axis=1) <= radius]
    return jitter_points(pts, spacing, jitter, rng)


def seed_inside(lo, hi, inside, cell_size, per_axis=2, jitter=0.25, rng=None) -> np.ndarray:
    """The lattice points in the box [lo, hi] [m] for which ``inside(points, spacing)`` (a
    vectorised test on the lattice) is True, jittered: a shape filled like a sphere or a box."""
    spacing = cell_size / per_axis
    pts = lattice_in_box(np.asarray(lo, float), np.asarray(hi, float), spacing)
    pts = pts[inside(pts, spacing)]
    return jitter_points(pts, spacing, jitter, rng)


def jitter_points(pts, spacing, jitter, rng):
    """The lattice points pts moved by uniform offsets of up to +-jitter/2 of the spacing (the
    same draws whichever shape they fill; rng: a NumPy Generator, default seed 0)."""
    if jitter > 0 and len(pts):
        rng = np.random.default_rng(0) if rng is None else rng
        pts = pts + rng.uniform(-0.5, 0.5, pts.shape) * jitter * spacing
    return pts


def particle_mass(density: float, cell_size: float, dim: int, per_axis: int) -> float:
    """Mass of one particle [kg] (per unit depth in 2D)."""
    return density * cell_size**dim / per_axis**dim
