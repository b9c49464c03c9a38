"""What a sweep on Dask costs against running its cases one by one (issue 19: with N workers on
N cores a sweep of identical cases should take at most 1.2x one case per N cases, and the
scheduler's overhead per case stay under 1 s).

    python benchmarks/bench_sweep.py [--scene scenes/collapse_2d.toml] [--end 0.4]
                                     [--workers 2] [--no-save]

Runs, each from a fresh process and in this order: N cases alone with `sandflow run` (particle
seeds 0 .. N-1, the same scene otherwise, so the cases cost the same up to the jitter), then
`sandflow sweep --workers N` on a LocalCluster over N cases and over 2N cases (seeds 0 .. 2N-1).
Printed: the lone cases' wall times; each sweep's wall time (cluster start and shutdown
included) and its ratio to one lone case per N cases; the steady-state ratio (the 2N-case
sweep less the N-case one, i.e. N more cases on warm workers, over one lone case: 1.0 is
perfect use of the N cores); and the fixed cost (the N-case sweep less that steady-state share:
starting the cluster and its workers, which load sandflow and the Numba cache, and stopping
it). Appends one JSON line to benchmarks/results.jsonl. Needs an otherwise idle machine: a
process beside it takes a core from the workers.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common as C


def sandflow(*args) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "sandflow.cli", *map(str, args)], check=True,
                   capture_output=True, text=True)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(C.ROOT / "scenes" / "collapse_2d.toml"))
    ap.add_argument("--end", type=float, default=0.4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args(argv)
    m = C.machine()
    print(f"bench_sweep, commit {C.git_commit()}, {C.machine_line(m)}", flush=True)
    n = args.workers
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # a first run loads (or compiles) the Numba cache, outside every timing
        sandflow("run", args.scene, "--out", tmp / "warm", "--quiet", "--set", "time.end=0.02")
        lone = []
        for seed in range(n):
            lone.append(sandflow("run", args.scene, "--out", tmp / f"lone{seed}", "--quiet",
                                 "--set", f"time.end={args.end}", "--set", f"particles.seed={seed}"))
            print(f"  lone case seed {seed}: {lone[-1]:.2f} s", file=sys.stderr, flush=True)
        walls = {}
        for count in (n, 2 * n):
            seeds = ",".join(str(s) for s in range(count))
            walls[count] = sandflow("sweep", args.scene, "--out", tmp / f"sweep{count}",
                                    "--workers", n, "--quiet", "--set", f"time.end={args.end}",
                                    "--set", f"particles.seed={seeds}")
            print(f"  sweep of {count} cases: {walls[count]:.2f} s", file=sys.stderr, flush=True)
    mean_lone = sum(lone) / n
    steady = (walls[2 * n] - walls[n]) / mean_lone
    fixed = walls[n] - (walls[2 * n] - walls[n])
    print(f"\n{Path(args.scene).name} to {args.end} s, {n} workers:")
    print("  lone cases (sandflow run, process start included): "
          + ", ".join(f"{t:.2f}" for t in lone) + " s")
    for count, wall in walls.items():
        print(f"  sweep of {count} cases: {wall:.2f} s wall (cluster start and stop included), "
              f"{wall / (mean_lone * count / n):.2f} x one lone case per {n} cases")
    print(f"  steady state ({n} more cases on warm workers): {steady:.2f} x one lone case "
          f"(target <= 1.2); fixed cost of the cluster: {fixed:.2f} s")
    rec = C.stamp({"scene": Path(args.scene).name, "end": args.end, "workers": n,
                   "lone_seconds": lone, "sweep_seconds": {str(k): v for k, v in walls.items()},
                   "steady_ratio": steady, "fixed_seconds": fixed}, "sweep")
    if not args.no_save:
        C.append_result(rec, None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
