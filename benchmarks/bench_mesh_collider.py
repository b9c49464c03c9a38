"""A moving mesh collider's cost per step (issue 17, "Speed").

    python benchmarks/bench_mesh_collider.py [--steps 12] [--no-save]

scenes/blade_3d.toml (a kinematic blade pushing a sand bed, 32 x 16 x 16 cells, h = 2 cm) three
ways: without the blade, with its box collider, and with the same box as a mesh collider (a
12-triangle OBJ written to a scratch folder: its signed distance sampled from the grid of
``ShapeGeometry``). Each is stepped 2 warm-up steps and then ``--steps`` timed steps from the
same start; CPU seconds per step (time.process_time, less sensitive to a shared machine) and
the mesh's cost over the box's and over no blade. Appended to benchmarks/results.jsonl
(benchmark "mesh_collider").
"""
from __future__ import annotations

import argparse
import copy
import tempfile
import time
import tomllib
from pathlib import Path

import _common as C
import numpy as np

from sandflow.scene import parse_scene
from sandflow.simulation import build
from sandflow.solver.step import step, time_step

CUBE_V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
CUBE_F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                   [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])


def cpu_per_step(data, base, steps):
    model, state = build(parse_scene(copy.deepcopy(data), base=base))
    for _ in range(2):
        step(model, state, time_step(model, state, 1e9))
    c0 = time.process_time()
    for _ in range(steps):
        step(model, state, time_step(model, state, 1e9))
    return (time.process_time() - c0) / steps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args()
    C.compile_warmup(3, bodies=True)
    data = tomllib.loads((C.ROOT / "scenes/blade_3d.toml").read_text())
    box = data["collider"][0]
    lo, hi = np.asarray(box["min"]), np.asarray(box["max"])
    with tempfile.TemporaryDirectory() as tmp:
        lines = [f"v {x} {y} {z}" for x, y, z in CUBE_V] + [f"f {a + 1} {b + 1} {c + 1}"
                                                             for a, b, c in CUBE_F]
        Path(tmp, "blade.obj").write_text("\n".join(lines) + "\n")
        mesh = dict(data, collider=[{"shape": "mesh", "file": "blade.obj",
                                     "scale": (hi - lo).tolist(), "translate": lo.tolist(),
                                     "velocity": box["velocity"]}])
        none = {k: v for k, v in data.items() if k != "collider"}
        cpu_per_step(mesh, tmp, 1)                              # compile the mesh kernels
        rec = {"steps": args.steps, "cells": [32, 16, 16],
               "no_blade_cpu_per_step": cpu_per_step(none, tmp, args.steps),
               "box_blade_cpu_per_step": cpu_per_step(data, tmp, args.steps),
               "mesh_blade_cpu_per_step": cpu_per_step(mesh, tmp, args.steps)}
    rec["mesh_over_box"] = rec["mesh_blade_cpu_per_step"] / rec["box_blade_cpu_per_step"]
    rec["mesh_over_no_blade"] = rec["mesh_blade_cpu_per_step"] / rec["no_blade_cpu_per_step"]
    print(f"CPU per step: no blade {rec['no_blade_cpu_per_step']:.3f} s, box blade "
          f"{rec['box_blade_cpu_per_step']:.3f} s, mesh blade {rec['mesh_blade_cpu_per_step']:.3f} s"
          f" (x{rec['mesh_over_box']:.2f} the box's)")
    if not args.no_save:
        C.append_result(C.stamp(rec, "mesh_collider"))


if __name__ == "__main__":
    main()
