"""Sand blocks and colliders of arbitrary shape: 2D polygons (``solver.polygon``) and closed 3D
triangle meshes (``solver.mesh_geometry``).

A ``ShapeGeometry`` is the shape in its own frame: the origin at the centre of its bounding box
as placed in the scene at t = 0 (``centre``, world [m]), axes parallel to the world's. It holds
the exact description (loops, or vertices and triangles, in that frame) and, built once on
first use, a signed-distance grid (``mesh_geometry.SDFGrid``) over its bounding box and
``SDF_PAD`` nodes around it, node spacing ``SDF_SPACING`` cells: polygons from the exact
distance to their edges, meshes by ``mesh_kernels.signed_distance_grid``.

Colliders of these shapes (``ShapeCollider``) are kinematic, as sphere colliders are, moving or
not: a ``ShapeBody`` (a rigid body of infinite mass) per step, whose signed distance is the grid
sampled at the points taken into the shape's frame, p_local = R^T (p - x) (R the body's
rotation, the identity for now: the geometry is ready for a rigid motion). The coupling
(``coupling``) takes the sand's volume fraction on the cells and faces from it,
clamp(1/2 - sdf / h, 0, 1), grains are pushed out along its gradient
(``bodies.push_particles_out``), and sand touching it is held by the friction stresses up to
the friction bound, as at sphere colliders.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import polygon
from .bodies import Shape
from .colliders import MovingCollider
from .kinematics import PathBody, rotation_matrix
from .mesh_geometry import SDFGrid, node_grid

SDF_SPACING = 0.5
"""Node spacing of the signed-distance grids [cells]."""

SDF_PAD = 6
"""Nodes of the signed-distance grid beyond the shape's bounding box on every side (3 cells:
the volume fraction reaches h/2 outside the surface)."""

MAX_SDF_NODES = 8_000_000
"""Largest signed-distance grid; a larger shape gets a coarser node spacing."""


class ShapeGeometry:
    """A polygon (``loops``, 2D) or a closed triangle mesh (``vertices``, ``triangles``, 3D),
    given in world coordinates at t = 0 and kept in its own frame (see the module docstring).
    cell_size: the grid's cell size h [m] (sets the node spacing of the distance grid)."""

    def __init__(self, cell_size: float, *, loops=None, vertices=None, triangles=None):
        self.cell_size = float(cell_size)
        if loops is not None:
            self.kind = Shape.POLYGON
            pts = np.concatenate(loops)
        else:
            self.kind = Shape.MESH
            pts = np.asarray(vertices, float)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        self.centre = 0.5 * (lo + hi)
        self.lo, self.hi = lo - self.centre, hi - self.centre
        if loops is not None:
            self.loops = [np.asarray(lp, float) - self.centre for lp in loops]
            self.volume = polygon.area(self.loops)
        else:
            from .mesh_geometry import signed_volume
            self.vertices = pts - self.centre
            self.triangles = np.asarray(triangles, np.int64)
            self.volume = signed_volume(self.vertices, self.triangles)
        self.extent = float(np.linalg.norm(np.maximum(-self.lo, self.hi)))
        self._sdf = None

    @property
    def dim(self) -> int:
        return len(self.centre)

    @property
    def hull(self) -> np.ndarray:
        """The vertices of the convex hull of the shape's points (its own frame) [m]: what its
        turned bounding box depends on (built on first use)."""
        if getattr(self, "_hull", None) is None:
            pts = np.concatenate(self.loops) if self.kind == Shape.POLYGON else self.vertices
            try:
                from scipy.spatial import ConvexHull
                self._hull = pts[ConvexHull(pts).vertices]
            except Exception:                       # noqa: BLE001 - a flat set: all points
                self._hull = pts
        return self._hull

    @property
    def sdf(self) -> SDFGrid:
        """The signed-distance grid in the shape's frame (built on first use)."""
        if self._sdf is None:
            spacing = SDF_SPACING * self.cell_size
            origin, shape = node_grid(self.lo, self.hi, spacing, SDF_PAD)
            while np.prod(shape, dtype=float) > MAX_SDF_NODES:
                spacing *= 1.5
                origin, shape = node_grid(self.lo, self.hi, spacing, SDF_PAD)
            if self.kind == Shape.POLYGON:
                axes = [origin[a] + np.arange(n) * spacing for a, n in enumerate(shape)]
                nodes = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
                values = polygon.signed_distance(self.loops, nodes).reshape(shape)
            else:
                from .mesh_kernels import signed_distance_grid
                values = signed_distance_grid(self.vertices, self.triangles, origin, spacing,
                                              shape)
            self._sdf = SDFGrid(origin, spacing, values)
        return self._sdf

    def signed_distance(self, local: np.ndarray) -> np.ndarray:
        """Signed distance [m] at points (N, d) of the shape's frame, negative inside."""
        return self.sdf.sample(local)

    def normal(self, local: np.ndarray) -> np.ndarray:
        """Outward unit normal (the distance's gradient) at points of the shape's frame."""
        g = self.sdf.gradient(local)
        norm = np.linalg.norm(g, axis=1, keepdims=True)
        fallback = np.zeros_like(g)
        fallback[:, -1] = 1.0
        return np.where(norm > 1e-12, g / np.maximum(norm, 1e-300), fallback)

    def inside_lattice(self, points: np.ndarray, spacing: float) -> np.ndarray:
        """Exact inside test (even-odd for polygons, ray parity for meshes) at the points of
        a lattice of the given spacing (``particles.lattice_in_box`` order), world [m]."""
        if len(points) == 0:
            return np.zeros(0, bool)
        if self.kind == Shape.POLYGON:
            return polygon.inside(self.loops, points - self.centre)
        from .mesh_kernels import inside_lattice
        first = points[0] - self.centre
        counts = np.rint((points.max(axis=0) - points.min(axis=0)) / spacing).astype(int) + 1
        return inside_lattice(self.vertices, self.triangles, first, spacing, counts).reshape(-1)


@dataclass
class ShapeBody(PathBody):
    """The kinematic rigid body of a ``ShapeCollider`` in one step: infinite mass, at x
    (the shape's centre) with its orientation (the identity for one that does not turn),
    geometry in its own frame; a turning one lands on its path's pose at the step's end
    (``kinematics.PathBody``)."""

    geometry: ShapeGeometry | None = None

    def local(self, p: np.ndarray) -> np.ndarray:
        """Points (N, d) in the shape's frame: R^T (p - x)."""
        return (np.asarray(p, float) - self.x) @ self.rotation()

    def signed_distance(self, p: np.ndarray) -> np.ndarray:
        return self.geometry.signed_distance(self.local(p))

    def normal(self, p: np.ndarray) -> np.ndarray:
        return self.geometry.normal(self.local(p)) @ self.rotation().T

    def extent(self) -> float:
        return self.geometry.extent

    def copy(self) -> "ShapeBody":
        out = ShapeBody(self.shape, self.mass, self.x.copy(), self.v.copy(),
                        orientation=np.copy(self.orientation) if self.dim == 3 else self.orientation,
                        omega=np.copy(self.omega) if self.dim == 3 else self.omega,
                        geometry=self.geometry)
        out.end = self.end
        return out


@dataclass(frozen=True)
class ShapeCollider(MovingCollider):
    """A polygon or mesh collider: kinematic (a ``ShapeBody`` each step), static or on a path
    like ``MovingCollider`` (its centre c(t), the centre of its bounding box at t = 0 as
    written, follows the velocity or keyframes). description: its scene keys (for the run's
    record)."""

    geometry: ShapeGeometry | None = None
    description: dict = field(default_factory=dict)

    def extent(self) -> float:
        return self.geometry.extent

    @property
    def lo(self) -> tuple[float, ...]:
        return tuple(self.centre(0.0) + self.geometry.lo)

    @property
    def hi(self) -> tuple[float, ...]:
        return tuple(self.centre(0.0) + self.geometry.hi)

    def reach(self, t: float = 0.0) -> np.ndarray:
        """Half extents [m] (per axis) of a box about its centre that holds it at t: its own
        bounding box's, or when it turns the largest |coordinate| of its turned hull."""
        if not self.rotates:
            return np.maximum(-self.geometry.lo, self.geometry.hi)
        turned = self.geometry.hull @ rotation_matrix(self.orientation(t), self.dim).T
        return np.abs(turned).max(axis=0)

    def body(self, t: float, dt: float) -> ShapeBody:
        """The kinematic body for the step [t, t + dt], as ``MovingCollider.body``: the pose at
        t, the chord velocity, and when it turns the mean angular velocity and the exact pose
        at the step's end."""
        return self.path_body(t, dt, ShapeBody, ShapeBody, geometry=self.geometry)

    def record(self) -> dict:
        return {"shape": self.shape, "start": self.start, **self.description,
                **self.path_record()}
