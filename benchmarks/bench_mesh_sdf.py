"""Signed-distance grid of a large mesh (issue 17, "Speed").

    python benchmarks/bench_mesh_sdf.py [--segments 316] [--cell 0.01] [--no-save]

A UV sphere of radius 0.45 m (scenes/meshes/make_meshes.sphere; 316 segments: about 100k
triangles) as a collider geometry at h = 0.01 m: its signed-distance grid (node spacing h/2,
the 0.9 m box and 3 cells around it) is built once (``ShapeGeometry.sdf``; the Numba kernels
compiled before timing), and the ray-parity inside test of a sand lattice of 2 points per cell
over the same box. Printed: triangles, nodes, seconds, and the largest error of the grid
against the exact distance |x| - r at random points within 2 cells of the surface (the
polyhedron's own gap, at most 2 r (1 - cos(pi / segments)), subtracted). Appended to
benchmarks/results.jsonl (benchmark "mesh_sdf").
"""
from __future__ import annotations

import argparse
import importlib.util
import time

import _common as C
import numpy as np

from sandflow.solver.mesh_geometry import closed_mesh
from sandflow.solver.shaped import ShapeGeometry

_spec = importlib.util.spec_from_file_location("make_meshes",
                                               C.ROOT / "scenes/meshes/make_meshes.py")
meshes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(meshes)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--segments", type=int, default=316)
    ap.add_argument("--cell", type=float, default=0.01)
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args()
    r = 0.45
    small = ShapeGeometry(args.cell, vertices=meshes.sphere(0.05, 8)[0],
                          triangles=meshes.sphere(0.05, 8)[1])
    small.sdf                                                   # compile the kernels
    small.inside_lattice(np.zeros((8, 3)) + np.arange(8)[:, None] * 0.01 * [0, 0, 1], 0.01)
    V, F = meshes.sphere(r, args.segments)
    V, F, problem = closed_mesh(V + 0.5, F)
    assert problem is None, problem
    t0, c0 = time.perf_counter(), time.process_time()
    geom = ShapeGeometry(args.cell, vertices=V, triangles=F)
    sdf = geom.sdf
    t_sdf, c_sdf = time.perf_counter() - t0, time.process_time() - c0
    spacing = args.cell / 2
    axes = [np.arange(0.05, 0.95, spacing) + spacing / 2] * 3
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    t0 = time.perf_counter()
    inside = geom.inside_lattice(pts, spacing)
    t_inside = time.perf_counter() - t0
    rad = np.linalg.norm(pts - 0.5, axis=1)
    gap = 2 * r * (1 - np.cos(np.pi / args.segments))      # a facet's gap to the sphere, at most
    wrong = int(np.sum((inside != (rad < r)) & ((rad < r - gap) | (rad > r))))
    rng = np.random.default_rng(0)
    d = rng.normal(size=(20000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    p = d * (r + rng.uniform(-2, 2, (20000, 1)) * args.cell)
    err = geom.signed_distance(p) - (np.linalg.norm(p, axis=1) - r)
    err = np.where(err > 0, np.maximum(err - gap, 0), err)
    rec = {"triangles": int(len(F)), "cell_size": args.cell, "nodes": int(sdf.values.size),
           "node_spacing": sdf.spacing, "sdf_seconds": t_sdf, "sdf_cpu_seconds": c_sdf, "lattice_points": int(len(pts)),
           "inside_seconds": t_inside, "inside_wrong_beyond_facets": wrong,
           "max_abs_error_near_surface_cells": float(np.abs(err).max() / args.cell),
           "peak_rss_bytes": C.peak_rss_bytes()}
    print(f"{rec['triangles']:,} triangles, {rec['nodes']:,} nodes: SDF grid {t_sdf:.1f} s "
          f"({c_sdf:.1f} s CPU); "
          f"inside test of {len(pts):,} lattice points {t_inside:.2f} s ({wrong} wrong beyond "
          f"the facets); error near the surface {rec['max_abs_error_near_surface_cells']:.3f} cells")
    if not args.no_save:
        C.append_result(C.stamp(rec, "mesh_sdf"))


if __name__ == "__main__":
    main()
