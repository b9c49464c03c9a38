"""What empty space costs (issue 14): the same 3D block of sand in a tight domain and in a large
one, simulated for the same time, each in its own process for a clean peak RSS.

    python benchmarks/bench_empty_domain.py [--end 1.2] [--h 0.02] [--no-save]

The scene of issue 14: a 0.2 m cube of packed sand (alpha 0.5) in the corner of a
0.6 x 0.6 x 0.4 m domain ("tight") and of a 2.4 x 2.4 x 0.8 m one ("large", 21x the cells), run
to --end seconds (default 1.2). Printed per domain: cells, steps, wall seconds of stepping (the
build and a compile warm-up excluded), peak RSS, and for the large domain the extra
milliseconds per step and bytes per extra (empty) cell against the tight one. The two run
alternately twice, the faster repetition kept. Appends one JSON line to
benchmarks/results.jsonl.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import _common as C

DOMAINS = {"tight": [0.6, 0.6, 0.4], "large": [2.4, 2.4, 0.8]}


def scene(domain, h, end):
    return {"domain": {"size": domain, "cell_size": h}, "material": {"alpha": 0.5},
            "time": {"end": end},
            "sand": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.2, 0.2, 0.2]}]}


def child(domain, h, end):
    """Runs in the child process: warm up, build, step to ``end``; prints one JSON line."""
    import numpy as np
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    from sandflow.solver.step import step, time_step
    C.compile_warmup(3)
    model, state = build(parse_scene(scene(domain, h, end)))
    steps, t0 = 0, time.perf_counter()
    while state.t < end - 1e-12:
        step(model, state, time_step(model, state, end - state.t))
        steps += 1
    wall = time.perf_counter() - t0
    print(json.dumps({"cells": int(np.prod(model.grid.shape)), "grid": list(model.grid.shape),
                      "particles": state.count, "steps": steps, "wall_seconds": wall,
                      "peak_rss_bytes": C.peak_rss_bytes()}))


def run_child(name, h, end):
    out = subprocess.run([sys.executable, __file__, "--child", name, "--h", str(h),
                          "--end", str(end)], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--end", type=float, default=1.2)
    ap.add_argument("--h", type=float, default=0.02)
    ap.add_argument("--child", choices=sorted(DOMAINS))
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args(argv)
    if args.child:
        child(DOMAINS[args.child], args.h, args.end)
        return 0
    m = C.machine()
    print(f"bench_empty_domain, commit {C.git_commit()}, {C.machine_line(m)}", flush=True)
    best = {}
    for rep in range(args.repeats):
        for name in (("tight", "large") if rep % 2 == 0 else ("large", "tight")):
            r = run_child(name, args.h, args.end)
            print(f"  [{rep + 1}/{args.repeats}] {name}: {r['wall_seconds']:.1f} s, "
                  f"{r['steps']} steps, peak {C.mib(r['peak_rss_bytes']):.0f} MiB",
                  file=sys.stderr, flush=True)
            if name not in best or r["wall_seconds"] < best[name]["wall_seconds"]:
                best[name] = r
    t, g = best["tight"], best["large"]
    extra_cells = g["cells"] - t["cells"]
    ms_per_step = 1e3 * (g["wall_seconds"] / g["steps"] - t["wall_seconds"] / t["steps"])
    bytes_per_cell = (g["peak_rss_bytes"] - t["peak_rss_bytes"]) / extra_cells
    print(f"\n0.2 m block, h = {args.h} m, {args.end} s simulated ({t['particles']} particles):")
    for name in ("tight", "large"):
        r = best[name]
        print(f"  {name:>6} {'x'.join(map(str, r['grid'])):>12} {r['cells']:>8} cells: "
              f"{r['wall_seconds']:6.1f} s, {r['steps']} steps, peak RSS "
              f"{C.mib(r['peak_rss_bytes']):.0f} MiB")
    print(f"  empty space: {ms_per_step:+.1f} ms per step, {bytes_per_cell:+.0f} B per extra cell")
    rec = C.stamp({"end": args.end, "cell_size": args.h, "tight": t, "large": g,
                   "extra_ms_per_step": ms_per_step, "bytes_per_extra_cell": bytes_per_cell},
                  "empty_domain")
    if not args.no_save:
        C.append_result(rec, None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
