"""Cost of rigid bodies: seconds per step with and without the bodies, on the same states.

    python benchmarks/bench_bodies.py [--case 2d|3d] [--steps N] [--settle T]

Cases: 2d (default), the method text's figure 5.5 in 2D (``scenes/spheres_impact_2d.toml``:
100 x 50 cells, 4 discs of 0.3-10 kg striking a sand bed, settle 0.15 s, 30 steps); 3d, the
suite's ``bodies_3d`` (32 x 16 x 20 cells, two spheres of 500 and 3000 kg/m^3 dropped at 1 m/s
onto a 75 mm bed, settle 0.05 s, 10 steps). The scene is run with its bodies until they are in
the sand (``--settle`` seconds); from that state N steps are taken with the bodies, and N steps
with the same time steps from the same state with the bodies removed. Reported: CPU seconds per
step (process time: the machine may be shared) and wall seconds per step, by phase, QP
iterations, and the ratio with / without. Appends one JSON line to benchmarks/results.jsonl.
"""
from __future__ import annotations

import argparse
import copy
import json
import time
from pathlib import Path

import sandflow  # noqa: F401  (before NumPy: single-threaded BLAS, see sandflow/__init__.py)

import _common as C   # noqa: E402
import numpy as np    # noqa: E402

from sandflow.scene import load_scene, parse_scene     # noqa: E402

from sandflow.simulation import advance, build          # noqa: E402
from sandflow.solver.step import step, time_step        # noqa: E402

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "spheres_impact_2d.toml"
CASES = {"2d": ("bodies_2d_spheres_impact", 0.15, 30), "3d": ("bodies_3d", 0.05, 10)}


def scene(case):
    if case == "2d":
        return load_scene(SCENE)
    from suite import scene_data
    return parse_scene(scene_data("bodies_3d"))


def timed(model, state, dts):
    rows = []
    cpu, wall = time.process_time(), time.perf_counter()
    for dt in dts:
        rows.append(step(model, state, dt))
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    n = len(dts)
    return {"cpu_seconds_per_step": cpu / n, "wall_seconds_per_step": wall / n,
            "phase_wall_seconds_per_step": {k: sum(r.times[k] for r in rows) / n
                                            for k in rows[0].times},
            "pressure_iterations_per_step": float(np.mean([r.pressure_iterations for r in rows])),
            "friction_iterations_per_step": float(np.mean([r.friction_iterations for r in rows])),
            "region_cells": int(max(r.region_cells for r in rows))}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", choices=sorted(CASES), default="2d")
    ap.add_argument("--steps", type=int)
    ap.add_argument("--settle", type=float)
    args = ap.parse_args()
    name, settle, steps = CASES[args.case]
    args.settle = settle if args.settle is None else args.settle
    args.steps = steps if args.steps is None else args.steps
    model, state = build(scene(args.case))
    advance(model, state, args.settle)
    # the time steps the bodies' run takes, replayed for the run without them
    probe = copy.deepcopy(state)
    dts = []
    for _ in range(args.steps):
        dts.append(time_step(model, probe, 1.0))
        step(model, probe, dts[-1])
    bare = copy.deepcopy(state)
    bare.bodies = []
    step(model, copy.deepcopy(bare), dts[0])          # compile/cache anything bodies did not
    res = {"case": name, "grid": list(model.grid.shape),
           "particles": state.count, "bodies": len(state.bodies), "t_start": args.settle,
           "steps": args.steps,
           "with_bodies": timed(model, copy.deepcopy(state), dts),
           "without_bodies": timed(model, bare, dts)}
    res["ratio_cpu"] = (res["with_bodies"]["cpu_seconds_per_step"]
                        / res["without_bodies"]["cpu_seconds_per_step"])
    res = C.stamp(res, "bench_bodies")
    print(json.dumps(res, indent=1))
    C.append_result(res)


if __name__ == "__main__":
    main()
