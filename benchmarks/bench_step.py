"""Seconds per step by phase, QP iterations and KKT residuals for column collapses.

    python benchmarks/bench_step.py [--steps N] [--only 2d|3d]

Cases (issue 2): a 2D collapse at 256 x 128 cells and a 3D collapse at 64^3 cells, 2 particles
per cell per axis (4 per cell in 2D, 8 in 3D). Each case is stepped past the first few steps
(compilation, start-up transient) and then timed over N steps. Appends one JSON line per case to
benchmarks/results.jsonl with the commit and machine.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import time
from pathlib import Path

import sandflow  # noqa: F401  (first: it asks for single-threaded BLAS before NumPy loads)
import numpy as np

from sandflow.scene import parse_scene

from sandflow.simulation import build
from sandflow.solver.step import step, time_step

CASES = {
    "collapse_2d_256x128": {
        "domain": {"size": [2.56, 1.28], "cell_size": 0.01},
        "sand": [{"shape": "box", "min": [0.0, 0.0], "max": [0.5, 1.0]}],
    },
    "collapse_3d_64": {
        "domain": {"size": [0.64, 0.64, 0.64], "cell_size": 0.01},
        "sand": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.2, 0.2, 0.4]}],
    },
}


def run_case(name, spec, steps, warmup):
    data = {"material": {"alpha": 0.5}, "time": {"end": 10.0}, **spec}
    model, state = build(parse_scene(data))
    for _ in range(warmup):
        step(model, state, time_step(model, state, 1.0))
    rows = []
    t0 = time.perf_counter()
    for _ in range(steps):
        rows.append(step(model, state, time_step(model, state, 1.0)))
    wall = time.perf_counter() - t0
    phases = {k: sum(r.times[k] for r in rows) / steps for k in rows[0].times}
    return {
        "case": name, "cells": int(np.prod(model.grid.shape)), "grid": list(model.grid.shape),
        "particles": state.count, "steps": steps, "seconds_per_step": wall / steps,
        "phase_seconds_per_step": phases,
        "sim_seconds_per_wall_second": sum(r.dt for r in rows) / wall,
        "pressure_iterations_per_step": float(np.mean([r.pressure_iterations for r in rows])),
        "friction_iterations_per_step": float(np.mean([r.friction_iterations for r in rows])),
        "density_iterations_per_step": float(np.mean([r.density_iterations for r in rows])),
        "staggered_iterations": float(np.mean([r.staggered_iterations for r in rows])),
        "pressure_residual_max": max(r.pressure_residual for r in rows),
        "friction_residual_max": max(r.friction_residual for r in rows),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--only", choices=["2d", "3d"])
    args = ap.parse_args()
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True).stdout.strip()
    except OSError:
        commit = "unknown"
    machine = f"{platform.machine()} {os.cpu_count()} cpus {platform.processor() or ''}".strip()
    out = Path(__file__).with_name("results.jsonl")
    for name, spec in CASES.items():
        if args.only and not name.startswith(f"collapse_{args.only}"):
            continue
        res = run_case(name, spec, args.steps, args.warmup)
        res.update(commit=commit, machine=machine, date=time.strftime("%Y-%m-%d"))
        print(json.dumps(res, indent=1))
        with open(out, "a") as fh:
            fh.write(json.dumps(res) + "\n")


if __name__ == "__main__":
    main()
