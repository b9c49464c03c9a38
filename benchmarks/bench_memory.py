"""Peak memory per particle of a 3D scene at increasing particle counts (issue 6: < 1 KB per
particle at 1M particles).

    python benchmarks/bench_memory.py [--blocks 10 20 32 40 50] [--mode capped|full|transfer]
                                      [--steps 2] [--domain-factor 1.5] [--full-max N]
                                      [--no-save]

The scene: a cube of packed sand of n^3 cells (h = 10 mm, 8 particles per cell: 8 n^3
particles; n = 50 gives 1M) in the corner of a cubic domain --domain-factor (default 1.5)
times as wide, alpha 0.5. (The empty domain costs its solid mask only, ~17 B per cell, since
the warm starts are kept over the active region; --domain-factor 2.56 puts 1M particles in a
128^3 domain.)
Each count runs in its own process, which first steps a tiny scene (so that Numba's compiled
code is loaded and counted in the baseline), then resets the kernel's peak-RSS counter
(/proc/self/clear_refs; Linux), builds the scene and takes --steps steps (default 2: the
second one starts from the first one's warm starts, which a real run always has):

  capped    whole steps with every QP capped at 10 iterations (the 3 staggered projections
            kept): the same arrays as a real step (the solvers allocate per solve, not per
            iteration) at a fraction of its time; the default, since 3D steps are slow today;
  full      real steps (only for counts <= --full-max, default 8000; the rest are capped);
  transfer  the setup and one particle -> grid transfer only.

Printed per count: the baseline RSS, the peak RSS while building and stepping, and bytes per
particle as (peak - baseline) / N (what the simulation adds) and peak / N (the whole process,
interpreter and libraries included); then the marginal bytes per particle between the counts
(least-squares slope of peak against N).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import sandflow  # noqa: F401  (first: it asks for single-threaded BLAS before NumPy loads)
import numpy as np

import _common as C

H = 0.01


def scene(n: int, mode: str, factor: float = 1.5) -> dict:
    side = int(np.ceil(factor * n)) * H
    data = {"domain": {"size": [side, side, side], "cell_size": H},
            "material": {"alpha": 0.5}, "time": {"end": 100.0},
            "sand": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [n * H] * 3}]}
    if mode == "capped":
        data["solver"] = {"max_qp_iterations": 10}
    return data


def vm_hwm() -> int | None:
    """Peak RSS since the last reset [bytes] (VmHWM of /proc/self/status)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def reset_peak() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def worker(n: int, mode: str, factor: float, steps: int) -> dict:
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    from sandflow.solver.step import particles_to_grid, step, time_step

    compile_s = C.compile_warmup(3)
    import gc
    gc.collect()
    baseline = C.rss_bytes()
    resettable = reset_peak()
    t0 = time.perf_counter()
    model, state = build(parse_scene(scene(n, mode, factor)))
    after_build = C.rss_bytes()
    t1 = time.perf_counter()
    if mode == "transfer":
        region = model.region(state)
        fields = particles_to_grid(model, state, region)
        iters = {}
        del fields
    else:
        for _ in range(steps):
            st = step(model, state, time_step(model, state, 1e9))
        iters = {"pressure_iterations": st.pressure_iterations,
                 "friction_iterations": st.friction_iterations,
                 "density_iterations": st.density_iterations, "region_cells": st.region_cells}
    t2 = time.perf_counter()
    peak = vm_hwm() if resettable else None
    if peak is None:
        peak = C.peak_rss_bytes()
    N = state.count
    return {"block_cells": n, "mode": mode, "particles": N, "grid": list(model.grid.shape),
            "cells": int(np.prod(model.grid.shape)), "compile_warmup_seconds": compile_s,
            "build_seconds": t1 - t0, "step_seconds": t2 - t1, **iters,
            "baseline_rss_bytes": baseline, "after_build_rss_bytes": after_build,
            "peak_rss_bytes": peak, "peak_is_since_reset": resettable,
            "process_peak_rss_bytes": C.peak_rss_bytes(),
            "added_bytes_per_particle": (peak - baseline) / N,
            "peak_bytes_per_particle": peak / N}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--blocks", type=int, nargs="+", default=[10, 20, 32, 40, 50],
                    help="block edges in cells (particles = 8 n^3)")
    ap.add_argument("--mode", choices=["capped", "full", "transfer"], default="capped")
    ap.add_argument("--full-max", type=int, default=8000,
                    help="with --mode full: counts above this run capped")
    ap.add_argument("--domain-factor", type=float, default=1.5,
                    help="domain edge / block edge (default 1.5)")
    ap.add_argument("--results")
    ap.add_argument("--no-save", action="store_true")
    ap.add_argument("--steps", type=int, default=2,
                    help="steps per count (default 2: the second one starts from warm starts)")
    ap.add_argument("--worker", nargs=4, metavar=("N", "MODE", "FACTOR", "STEPS"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print("RESULT " + json.dumps(worker(int(args.worker[0]), args.worker[1],
                                                    float(args.worker[2]), int(args.worker[3]))), flush=True)
        return 0
    m = C.machine()
    print(f"bench_memory, commit {C.git_commit()}, {C.machine_line(m)}, "
          f"{m['memory_gib']} GiB RAM", flush=True)
    print(f"{'particles':>10} {'mode':>8} {'grid':>10} {'base MiB':>9} {'built MiB':>9} "
          f"{'peak MiB':>9} {'added B/p':>10} {'peak B/p':>9} {'step s':>8}", flush=True)
    rows = []
    for n in args.blocks:
        mode = args.mode
        if mode == "full" and 8 * n**3 > args.full_max:
            mode = "capped"
        proc = subprocess.run([sys.executable, __file__, "--worker", str(n), mode,
                               str(args.domain_factor), str(args.steps)],
                              stdout=subprocess.PIPE, text=True)
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
        if proc.returncode != 0 or not lines:
            print(f"{8 * n**3:>10} {mode:>8}  FAILED (exit status {proc.returncode})", flush=True)
            continue
        r = json.loads(lines[-1][len("RESULT "):])
        rows.append(r)
        g = "x".join(str(k) for k in r["grid"])
        print(f"{r['particles']:>10} {mode:>8} {g:>10} {C.mib(r['baseline_rss_bytes']):>9.0f} "
              f"{C.mib(r['after_build_rss_bytes']):>9.0f} {C.mib(r['peak_rss_bytes']):>9.0f} "
              f"{r['added_bytes_per_particle']:>10.0f} {r['peak_bytes_per_particle']:>9.0f} "
              f"{r['step_seconds']:>8.1f}", flush=True)
    rec = {"rows": rows, "mode": args.mode, "domain_factor": args.domain_factor}
    if len(rows) >= 2:
        N = np.array([r["particles"] for r in rows], float)
        P = np.array([r["peak_rss_bytes"] for r in rows], float)
        slope, icpt = np.polyfit(N, P, 1)
        rec["marginal_bytes_per_particle"] = float(slope)
        rec["intercept_bytes"] = float(icpt)
        print(f"\nmarginal peak memory: {slope:.0f} bytes per particle (least squares over the "
              f"counts; intercept {C.mib(icpt):.0f} MiB)")
    big = max(rows, key=lambda r: r["particles"]) if rows else None
    if big:
        print(f"at {big['particles']} particles: {big['added_bytes_per_particle']:.0f} B per "
              f"particle added to the baseline, {big['peak_bytes_per_particle']:.0f} B per "
              f"particle for the whole process (target < 1024)")
    if not args.no_save and rows:
        C.append_result(C.stamp(rec, "memory"), args.results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
