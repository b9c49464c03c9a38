"""Build an animated Blender scene from a sandflow run folder.

    blender --background --python tools/blender_import.py -- DIR --out scene.blend

Reads DIR/summary.json and DIR/frames/*.npz with NumPy alone (Blender's Python has no
sandflow), and makes: the sand, a mesh with one vertex per grain animated by one shape key per
frame, drawn by a Geometry Nodes modifier as points of the grain radius (the ``radius`` point
attribute); each [[body]] and [[collider]] as an object (sphere / cube; a 2D disc a cylinder
along y) keyframed at every frame (location, and the rotation of the bodies and of the turning
colliders). Polygon and mesh colliders are not imported (it would need their files read in
Blender): the USD stage (``formats = ["usd"]``) carries them as meshes. Frame k is Blender
frame k + 1, the scene's fps the run's. A 2D run is stood upright in the x-z plane, as in the
USD stage (docs/output-format.md): (x, y) -> (x, 0, y), 2D angles about -y.

Only the pure-Python part (``read_run``, ``parse_args``) runs without Blender; ``bpy`` is
imported in ``build_scene``.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

SLAB_CELLS = 2
"""Depth along y of a 2D run's bodies and colliders [cells] (as the USD stage's)."""


def parse_args(argv):
    """The arguments after ``--`` (Blender's own come before it)."""
    argv = argv[argv.index("--") + 1:] if "--" in argv else argv
    p = argparse.ArgumentParser(prog="blender_import.py")
    p.add_argument("dir", type=Path, help="a sandflow run folder")
    p.add_argument("--out", type=Path, required=True, help="the .blend file to write")
    return p.parse_args(argv)


def lift(a, dim):
    """(N, d) -> (N, 3): 2D upright, (x, y) -> (x, 0, y)."""
    a = np.atleast_2d(np.asarray(a, float))
    if dim == 3:
        return a
    return np.stack([a[:, 0], np.zeros(len(a)), a[:, 1]], axis=1)


def quaternion(q, dim):
    """(w, x, y, z): 3D as it is, a 2D angle as the turn about -y."""
    if dim == 3:
        q = np.asarray(q, float)
        return tuple(q / np.linalg.norm(q))
    return (math.cos(q / 2), 0.0, -math.sin(q / 2), 0.0)


def _shape(item, dim, cell):
    """(kind, radius, size (3,)) of a [[body]] / [[collider]] record."""
    if item.get("shape") == "sphere":
        r = float(item["radius"])
        if dim == 2:
            return "cylinder", r, np.array([2 * r, SLAB_CELLS * cell, 2 * r])
        return "sphere", r, None
    if "size" in item:
        size = np.asarray(item["size"], float)
    else:
        size = np.asarray(item["max"], float) - np.asarray(item["min"], float)
    return "cube", 0.0, (size if dim == 3 else np.array([size[0], SLAB_CELLS * cell, size[1]]))


def _centre(item):
    if "center" in item:
        return np.asarray(item["center"], float)
    if "keyframes" in item:
        return np.asarray(item["keyframes"][0][1:], float)
    return 0.5 * (np.asarray(item["min"], float) + np.asarray(item["max"], float))


def read_run(run_dir):
    """The run as plain data: fps, dim, grain radius, the sand's (F, N, 3) positions, times,
    and per body / collider its shape and (F, 3) locations ((F, 4) quaternions for bodies)."""
    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    scene = summary["scene"]
    dim, cell = int(summary["dim"]), float(summary["cell_size"])
    per_cell = int(scene.get("particles", {}).get("per_cell", 2))
    paths = sorted(p for p in (run_dir / "frames").glob("*.npz") if p.stem.isdigit())
    if not paths:
        raise SystemExit(f"{run_dir}: no frames")
    frames = []
    for p in paths:
        with np.load(p) as d:
            frames.append({k: d[k] for k in d.files})
    out = {"fps": float(scene.get("time", {}).get("fps", 30)), "dim": dim,
           "radius": 0.5 * cell / per_cell, "times": [float(f["t"]) for f in frames],
           "points": np.stack([lift(f["x"], dim) for f in frames]), "objects": []}
    for k, item in enumerate(scene.get("body", [])):
        kind, r, size = _shape(item, dim, cell)
        loc = np.stack([lift(f["body_x"][k], dim)[0] for f in frames])
        rot = np.array([quaternion(f["body_q"][k], dim) for f in frames])
        out["objects"].append({"name": f"body_{k + 1}", "kind": kind, "radius": r, "size": size,
                               "location": loc, "rotation": rot})
    out["skipped"] = []
    for k, item in enumerate(scene.get("collider", [])):
        if item.get("shape") in ("polygon", "mesh"):
            out["skipped"].append(f"collider_{k + 1}")      # the USD stage has them
            continue
        kind, r, size = _shape(item, dim, cell)
        centres = [f["collider_x"][k] if "collider_x" in f else _centre(item) for f in frames]
        turns = all("collider_q" in f for f in frames) and bool(frames)
        rot = (np.array([quaternion(f["collider_q"][k], dim) for f in frames]) if turns
               else None)
        out["objects"].append({"name": f"collider_{k + 1}", "kind": kind, "radius": r,
                               "size": size, "location": np.stack([lift(c, dim)[0]
                                                                   for c in centres]),
                               "rotation": rot})
    return out


def build_scene(run, out_path):
    """Make the Blender scene of ``read_run``'s data and save it to ``out_path``."""
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    sc.render.fps = max(1, round(run["fps"]))
    sc.frame_start, sc.frame_end = 1, len(run["times"])
    pts = run["points"]
    mesh = bpy.data.meshes.new("Sand")
    mesh.from_pydata([tuple(p) for p in pts[0]], [], [])
    radius = mesh.attributes.new("radius", "FLOAT", "POINT")
    radius.data.foreach_set("value", np.full(len(pts[0]), run["radius"], np.float32))
    sand = bpy.data.objects.new("Sand", mesh)
    sc.collection.objects.link(sand)
    sand.shape_key_add(name="frame_0")
    for k in range(1, len(pts)):                # one shape key per frame, on for its frame
        key = sand.shape_key_add(name=f"frame_{k}", from_mix=False)
        key.data.foreach_set("co", pts[k].astype(np.float32).ravel())
        for frame, value in ((k, 0.0), (k + 1, 1.0), (k + 2, 0.0)):
            key.value = value
            key.keyframe_insert("value", frame=frame)
    mod = sand.modifiers.new("Grains", "NODES")
    tree = bpy.data.node_groups.new("Grains", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    n_in, n_out = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    to_points = tree.nodes.new("GeometryNodeMeshToPoints")
    attr = tree.nodes.new("GeometryNodeInputNamedAttribute")
    attr.data_type = "FLOAT"
    attr.inputs["Name"].default_value = "radius"
    tree.links.new(n_in.outputs[0], to_points.inputs["Mesh"])
    tree.links.new(attr.outputs["Attribute"], to_points.inputs["Radius"])
    tree.links.new(to_points.outputs["Points"], n_out.inputs[0])
    mod.node_group = tree
    for item in run["objects"]:
        if item["kind"] == "sphere":
            bpy.ops.mesh.primitive_uv_sphere_add(radius=item["radius"])
        elif item["kind"] == "cylinder":
            bpy.ops.mesh.primitive_cylinder_add(radius=item["radius"], depth=item["size"][1],
                                                rotation=(math.pi / 2, 0, 0))
            bpy.ops.object.transform_apply(rotation=True)
        else:
            bpy.ops.mesh.primitive_cube_add(size=1.0)
            bpy.context.object.scale = tuple(item["size"])
            bpy.ops.object.transform_apply(scale=True)
        obj = bpy.context.object
        obj.name = item["name"]
        obj.rotation_mode = "QUATERNION"
        for k, loc in enumerate(item["location"]):
            obj.location = tuple(loc)
            obj.keyframe_insert("location", frame=k + 1)
            if item["rotation"] is not None:
                obj.rotation_quaternion = tuple(item["rotation"][k])
                obj.keyframe_insert("rotation_quaternion", frame=k + 1)
    bpy.ops.wm.save_as_mainfile(filepath=str(Path(out_path).resolve()))


def main(argv=None):
    args = parse_args(sys.argv if argv is None else argv)
    run = read_run(args.dir)
    build_scene(run, args.out)
    print(f"blender_import: {args.out}")
    if run["skipped"]:
        print(f"blender_import: not imported (polygon / mesh colliders; the run's USD stage has "
              f"them): {', '.join(run['skipped'])}")


if __name__ == "__main__":
    main()
