"""A run as one USD stage, ``DIR/sand.usdc`` (docs/output-format.md, USD), written with Pixar's
``usd-core`` (``pip install sandflow[usd]``; imported only here, and only when a stage is
written).

Layout: ``/World`` (the default prim, an Xform); ``/World/Sand``, a ``UsdGeom.Points`` with
time-sampled ``points``, ``velocities``, ``widths`` (2 x the grain radius) and ``ids``, and one
vertex primvar per grain attribute (``source``; the ``[output] fields``); ``/World/Bodies/body_K``
and ``/World/Colliders/collider_K`` (K from 1, scene order), Xforms (``translate``, ``orient``)
over a ``Geom`` gprim: a Sphere (3D) or a Cylinder along y (a 2D disc), or a unit Cube scaled to
the box. Time code = t x fps (frame k at time code k), ``timeCodesPerSecond`` = fps; stage
metadata ``metersPerUnit`` = 1, ``upAxis`` = Z. Static colliders and bodies get one time sample.

A 2D run is stood upright in the x-z plane: (x, y) -> (x, 0, y), its 2D rotations turn about
-y (so they stay counter-clockwise seen from -y, the camera of a z-up tool), its discs and boxes
are SLAB_CELLS cells deep along y.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..scene import SceneError
from ..solver.bodies import Shape
from .folder import USD_NAME, USD_TMP_NAME
from .frames import RunError, list_frames, read_frame
from .grains import grain_attributes, grain_radius

SLAB_CELLS = 2
"""Depth along y of a 2D run's bodies and colliders in the stage [cells]."""

EXTRA = "pip install sandflow[usd]"
"""How to get usd-core: the ``usd`` extra."""


class UsdUnavailable(SceneError, RunError):
    """usd-core is not installed: one line naming the fix (exit status 2)."""


def load_pxr():
    """The pxr modules (Usd, UsdGeom, Sdf, Gf, Vt), or UsdUnavailable."""
    try:
        from pxr import Gf, Sdf, Usd, UsdGeom, Vt
    except ImportError as exc:
        raise UsdUnavailable(f"[output] formats: \"usd\" needs Pixar's usd-core, which is not "
                             f"installed ({exc}); {EXTRA}") from None
    return Usd, UsdGeom, Sdf, Gf, Vt


def lift(a, dim: int) -> np.ndarray:
    """(N, d) -> (N, 3) float64: 3D as it is, 2D upright, (x, y) -> (x, 0, y)."""
    a = np.asarray(a, float)
    if a.ndim == 1:
        a = a[None, :]
    if dim == 3:
        return a
    out = np.zeros((len(a), 3))
    out[:, 0], out[:, 2] = a[:, 0], a[:, 1]
    return out


def lift_tensor(s, dim: int) -> np.ndarray:
    """(N, d, d) -> (N, 3, 3) float32, 2D in the x-z block."""
    s = np.asarray(s, np.float32)
    if dim == 3:
        return s
    out = np.zeros((len(s), 3, 3), np.float32)
    idx = np.array([0, 2])
    out[:, idx[:, None], idx[None, :]] = s
    return out


def orientation(q, dim: int) -> tuple[float, float, float, float]:
    """A body's orientation as a unit quaternion (w, x, y, z) of the stage: 3D as it is; a 2D
    angle theta as the turn by theta about -y."""
    if dim == 3:
        q = np.asarray(q, float)
        q = q / np.linalg.norm(q)
        return tuple(float(c) for c in q)
    th = float(q)
    return (float(np.cos(th / 2)), 0.0, float(-np.sin(th / 2)), 0.0)


class _Shape:
    """A body or collider: its prim path, gprim and extent."""

    def __init__(self, path: str, shape: Shape, dim: int, radius=0.0, size=None, geometry=None):
        self.path, self.shape, self.dim = path, Shape(shape), dim
        self.radius, self.size = float(radius), None if size is None else np.asarray(size, float)
        self.geometry = geometry        # a polygon's or mesh's ``ShapeGeometry`` (own frame)


def _define_shape(stage, UsdGeom, Gf, item: _Shape, cell_size: float):
    xf = UsdGeom.Xform.Define(stage, item.path)
    depth = SLAB_CELLS * cell_size
    if item.shape == Shape.SPHERE:
        if item.dim == 3:
            g = UsdGeom.Sphere.Define(stage, item.path + "/Geom")
            g.CreateRadiusAttr(item.radius)
            r = item.radius
            g.CreateExtentAttr([Gf.Vec3f(-r, -r, -r), Gf.Vec3f(r, r, r)])
        else:
            g = UsdGeom.Cylinder.Define(stage, item.path + "/Geom")
            g.CreateRadiusAttr(item.radius)
            g.CreateHeightAttr(depth)
            g.CreateAxisAttr(UsdGeom.Tokens.y)
            r, d2 = item.radius, depth / 2
            g.CreateExtentAttr([Gf.Vec3f(-r, -d2, -r), Gf.Vec3f(r, d2, r)])
    elif item.shape in (Shape.MESH, Shape.POLYGON):
        # the shape in its own frame (the Xform's ops place and turn it): a mesh's triangles;
        # a polygon (2D, stood in the x-z plane) as one face through all its loops (the
        # even-odd fill bridged into one path)
        geom = item.geometry
        g = UsdGeom.Mesh.Define(stage, item.path + "/Geom")
        if item.shape == Shape.MESH:
            points = np.asarray(geom.vertices, float)
            counts = np.full(len(geom.triangles), 3)
            indices = np.asarray(geom.triangles).ravel()
        else:
            from ..solver.polygon import bridged
            path = bridged(geom.loops)
            points = lift(path, 2)
            counts, indices = np.array([len(path)]), np.arange(len(path))
        from pxr import Vt          # loaded by load_pxr already
        g.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(points, np.float32)))
        g.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.asarray(counts, np.int32)))
        g.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(indices, np.int32)))
        g.CreateExtentAttr([Gf.Vec3f(*map(float, points.min(axis=0))),
                            Gf.Vec3f(*map(float, points.max(axis=0)))])
        g.CreateDoubleSidedAttr(item.shape == Shape.POLYGON)
    else:
        g = UsdGeom.Cube.Define(stage, item.path + "/Geom")
        g.CreateSizeAttr(1.0)
        g.CreateExtentAttr([Gf.Vec3f(-0.5, -0.5, -0.5), Gf.Vec3f(0.5, 0.5, 0.5)])
        full = item.size if item.dim == 3 else np.array([item.size[0], depth, item.size[1]])
        g.AddScaleOp().Set(Gf.Vec3f(*(float(c) for c in full)))
    translate = xf.AddTranslateOp()
    orient = xf.AddOrientOp(UsdGeom.XformOp.PrecisionDouble)
    return translate, orient


def scene_shapes(scene):
    """(bodies, colliders) of a scene as _Shape, in scene order."""
    d = scene.dim
    bodies = [_Shape(f"/World/Bodies/body_{k + 1}", b.shape, d, b.radius,
                     None if b.half is None else 2 * np.asarray(b.half))
              for k, b in enumerate(scene.bodies)]
    cols = []
    for k, c in enumerate(scene.colliders):
        shape = getattr(c, "shape", Shape.BOX)
        size = None
        if shape == Shape.BOX:      # a kinematic box's own size (its bounding box turns)
            half = getattr(c, "half", None)
            size = (2 * np.asarray(half, float) if half is not None
                    else np.asarray(c.hi, float) - np.asarray(c.lo, float))
        cols.append(_Shape(f"/World/Colliders/collider_{k + 1}", shape, d,
                           getattr(c, "radius", 0.0), size, getattr(c, "geometry", None)))
    return bodies, cols


def write_usd(out_dir: str | Path, scene, frames, sources=None) -> Path:
    """Write DIR/sand.usdc from ``frames``, an iterable of (index, frame dict) in time order,
    of a run of ``scene``; ``sources``: the grains' [[sand]] indices (or None). Written to a
    temporary name and renamed into place. Returns the path."""
    Usd, UsdGeom, Sdf, Gf, Vt = load_pxr()
    out_dir = Path(out_dir)
    path, tmp = out_dir / USD_NAME, out_dir / USD_TMP_NAME
    d, fps, h = scene.dim, float(scene.fps), scene.cell_size
    radius = grain_radius(h, scene.per_cell)
    stage = Usd.Stage.CreateInMemory()
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    world.GetPrim().SetCustomDataByKey("sandflow:dim", d)
    pts = UsdGeom.Points.Define(stage, "/World/Sand")
    pv_api = UsdGeom.PrimvarsAPI(pts)
    body_shapes, col_shapes = scene_shapes(scene)
    body_ops = [_define_shape(stage, UsdGeom, Gf, b, h) for b in body_shapes]
    col_ops = [_define_shape(stage, UsdGeom, Gf, c, h) for c in col_shapes]
    primvars = {}
    first = last = None
    for count, (k, fr) in enumerate(frames):
        tc = Usd.TimeCode(float(fr["t"]) * fps)
        first = tc.GetValue() if first is None else first
        last = tc.GetValue()
        x, v = lift(fr["x"], d).astype(np.float32), lift(fr["v"], d).astype(np.float32)
        attrs = grain_attributes(fr, radius, sources)
        pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(x), tc)
        pts.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(v), tc)
        pts.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(2 * attrs.pop("radius")), tc)
        pts.GetIdsAttr().Set(Vt.Int64Array.FromNumpy(attrs.pop("id")), tc)
        lo, hi = (x.min(axis=0) - radius, x.max(axis=0) + radius) if len(x) else (0 * x[0],) * 2
        pts.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(np.stack([lo, hi]).astype(np.float32)), tc)
        for name, arr in attrs.items():
            if name == "stress":
                arr = lift_tensor(arr, d).reshape(len(arr), 9)
            if name not in primvars:
                if arr.dtype.kind == "i":
                    typ = Sdf.ValueTypeNames.IntArray
                else:
                    typ = Sdf.ValueTypeNames.FloatArray
                primvars[name] = pv_api.CreatePrimvar(name, typ, UsdGeom.Tokens.vertex,
                                                      arr.shape[1] if arr.ndim == 2 else 1)
            vt = Vt.IntArray if arr.dtype.kind == "i" else Vt.FloatArray
            primvars[name].Set(vt.FromNumpy(np.ascontiguousarray(arr).ravel()), tc)
        bx, bq = fr.get("body_x"), fr.get("body_q")
        for j, (translate, orient) in enumerate(body_ops):
            src = scene.bodies[j]
            xj = src.x if bx is None else bx[j]
            qj = src.orientation if bq is None else bq[j]
            translate.Set(Gf.Vec3d(*lift(xj, d)[0]), tc)
            orient.Set(Gf.Quatd(*orientation(qj, d)), tc)
        cx, cq = fr.get("collider_x"), fr.get("collider_q")
        for j, (translate, orient) in enumerate(col_ops):
            col = scene.colliders[j]
            if count and not col.moves:
                continue                        # static: one sample
            c = col.centre(0.0) if cx is None else cx[j]
            translate.Set(Gf.Vec3d(*lift(c, d)[0]), tc)
            rest = 0.0 if d == 2 else (1.0, 0.0, 0.0, 0.0)
            orient.Set(Gf.Quatd(*orientation(rest if cq is None else cq[j], d)), tc)
    if first is None:
        raise RunError(f"{out_dir}: no frames to write {USD_NAME} from")
    stage.SetStartTimeCode(first)
    stage.SetEndTimeCode(last)
    tmp.unlink(missing_ok=True)
    if not stage.GetRootLayer().Export(str(tmp)):
        raise OSError(f"{tmp}: usd-core could not write the stage")
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def write_usd_run(run_dir: str | Path, scene, sources=None) -> Path:
    """DIR/sand.usdc from every npz frame of the run in ``run_dir``."""
    frames = ((k, read_frame(p)) for k, p in list_frames(run_dir))
    return write_usd(run_dir, scene, frames, sources)
