"""Soak: a long run of a small 2D scene with bodies (issue 16, "long runs").

    python benchmarks/bench_soak.py [--steps 10000] [--every 50] [--no-save]

The scene: a 0.6 m x 0.3 m box at h = 2 cm, a 0.2 m x 0.12 m block of sand, a dense disc dropped
onto it and a light box body resting beside it (about 1,000 particles). It is stepped
``--steps`` times in one process with the run's own writers: every ``--every`` steps a frame
(``io.frames.write_frame``), the log line and a checkpoint (``io.checkpoint.save_checkpoint``)
into a scratch run folder, as ``sandflow run`` writes them. Measured:

- resident memory (/proc/self/statm) after 100 steps and at the end: growth must stay under 5%;
- open file descriptors (/proc/self/fd) after 100 steps and at the end: no growth;
- the sand's mass and particle count: exactly those of the start (no grain lost or made);
- the bodies stay finite and inside the domain.

Printed and appended to benchmarks/results.jsonl (benchmark "soak").
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import _common as C
import numpy as np

from sandflow.io.checkpoint import save_checkpoint
from sandflow.io.frames import write_frame
from sandflow.scene import parse_scene
from sandflow.simulation import advance, build, state_problem
from sandflow.solver.step import time_step

SCENE = {
    "domain": {"size": [0.6, 0.3], "cell_size": 0.02},
    "time": {"end": 1000.0},
    "sand": [{"shape": "box", "min": [0.2, 0.0], "max": [0.4, 0.12]}],
    "body": [{"shape": "sphere", "center": [0.3, 0.22], "radius": 0.03, "density": 3000.0},
             {"shape": "box", "center": [0.1, 0.04], "size": [0.06, 0.04], "density": 800.0}],
}
GROWTH_LIMIT = 0.05


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--every", type=int, default=50)
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args(argv)
    m = C.machine()
    print(f"bench_soak, commit {C.git_commit()}, {C.machine_line(m)}", flush=True)
    model, state = build(parse_scene(SCENE))
    mass0, count0 = float(state.m.sum()), state.count
    rec = {"steps": args.steps, "every": args.every, "particles": count0,
           "grid": list(model.grid.shape), "bodies": len(state.bodies)}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        frame = 0
        for k in range(1, args.steps + 1):
            dt = time_step(model, state, 1.0)
            advance(model, state, state.t + dt)
            if k % args.every == 0:
                frame += 1
                write_frame(out, frame, t=np.float64(state.t), x=state.x.astype(np.float32),
                            v=state.v.astype(np.float32))
                save_checkpoint(out, frame, state, {"totals": {"steps": state.steps}})
            if k == 100:
                rss100, fds100, t100 = C.rss_bytes(), open_fds(), time.perf_counter()
            if k % 1000 == 0:
                print(f"  step {k}: t = {state.t:.2f} s, RSS {C.mib(C.rss_bytes()):.1f} MiB, "
                      f"fds {open_fds()}", flush=True)
        frames_on_disk = len(list((out / "frames").glob("*.npz")))
    wall = time.perf_counter() - t0
    rss_end, fds_end = C.rss_bytes(), open_fds()
    growth = rss_end / rss100 - 1.0
    problem = state_problem(model, state)
    rec.update({
        "simulated_time": state.t, "wall_seconds": wall,
        "ms_per_step_after_100": 1e3 * (time.perf_counter() - t100) / max(1, args.steps - 100),
        "rss_after_100_bytes": rss100, "rss_end_bytes": rss_end, "rss_growth": growth,
        "fds_after_100": fds100, "fds_end": fds_end, "frames_written": frames_on_disk,
        "mass_change": float(state.m.sum()) - mass0, "count_change": state.count - count0,
        "state_problem": problem, "peak_rss_bytes": C.peak_rss_bytes(),
    })
    ok = (growth < GROWTH_LIMIT and fds_end <= fds100 and rec["mass_change"] == 0.0
          and rec["count_change"] == 0 and problem is None)
    rec["pass"] = bool(ok)
    print(f"{args.steps} steps ({state.t:.1f} s simulated) in {wall:.0f} s; RSS {C.mib(rss100):.1f} "
          f"-> {C.mib(rss_end):.1f} MiB ({100 * growth:+.2f}%, limit {100 * GROWTH_LIMIT:.0f}%); "
          f"fds {fds100} -> {fds_end}; mass change {rec['mass_change']:.3g} kg, count change "
          f"{rec['count_change']}; state {'valid' if problem is None else problem}: "
          f"{'pass' if ok else 'FAIL'}", flush=True)
    if not args.no_save:
        C.append_result(C.stamp(rec, "soak"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
