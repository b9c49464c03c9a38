"""The cone against the box friction yield set (issue 13): CPU seconds per simulated second of a
whole collapse, friction iterations per step and the friction phase, both yield sets in one run.

    python benchmarks/bench_yield.py [--scenes scenes/collapse_3d.toml ...] [--sim-time 0.4]
                                     [--rounds 2]

Each (scene, yield set) is stepped from the start to --sim-time in this process, the two yield
sets alternating, --rounds times; the fastest round of each is reported (the machine may be
shared: the records carry the load). CPU time (process_time) rather than wall time, since the
compiled kernels run on one thread. The cost per simulated second includes the time steps the
flow takes (both yield sets use the same CFL rule, but a stiffer sand moves differently).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import _common as C

ROOT = Path(__file__).resolve().parent.parent


def run(scene: Path, yield_set: str, sim_time: float) -> dict:
    from sandflow.scene import load_scene
    from sandflow.simulation import build
    from sandflow.solver.step import step, time_step

    sc = load_scene(scene, overrides=[f"material.yield={yield_set}"])
    model, state = build(sc)
    steps = 0
    sums = {"friction_iterations": 0, "pressure_iterations": 0}
    phases = {}
    t0 = time.process_time()
    while state.t < sim_time - 1e-12:
        st = step(model, state, time_step(model, state, sim_time - state.t))
        steps += 1
        for k in sums:
            sums[k] += getattr(st, k)
        for k, v in st.times.items():
            phases[k] = phases.get(k, 0.0) + v
    cpu = time.process_time() - t0
    return {"scene": scene.name, "yield": yield_set, "sim_time": sim_time, "steps": steps,
            "cpu_seconds": cpu, "cpu_per_sim_second": cpu / sim_time,
            "friction_iterations_per_step": sums["friction_iterations"] / steps,
            "pressure_iterations_per_step": sums["pressure_iterations"] / steps,
            "phase_seconds_per_step": {k: v / steps for k, v in phases.items()},
            "particles": state.count}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=["scenes/collapse_2d.toml",
                                                    "scenes/collapse_3d.toml"])
    ap.add_argument("--sim-time", type=float, default=0.4)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--results", help="JSON-lines file (default benchmarks/results.jsonl)")
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args(argv)
    C.compile_warmup(2, False)
    C.compile_warmup(3, False)
    m = C.machine()
    print(f"bench_yield, commit {C.git_commit()}, {C.machine_line(m)}", flush=True)
    for name in args.scenes:
        scene = (ROOT / name) if not Path(name).is_absolute() else Path(name)
        best = {}
        for _ in range(args.rounds):
            for ys in ("box", "cone"):
                rec = run(scene, ys, args.sim_time)
                if ys not in best or rec["cpu_seconds"] < best[ys]["cpu_seconds"]:
                    best[ys] = rec
        for ys in ("box", "cone"):
            rec = C.stamp(best[ys], "bench_yield")
            ph = "  ".join(f"{k} {v:.4f}" for k, v in rec["phase_seconds_per_step"].items())
            print(f"{rec['scene']} {ys}: {rec['cpu_per_sim_second']:.2f} CPU s per simulated s "
                  f"({rec['steps']} steps to {args.sim_time} s), friction iterations "
                  f"{rec['friction_iterations_per_step']:.0f}/step, pressure "
                  f"{rec['pressure_iterations_per_step']:.0f}/step; phases [s/step]: {ph}",
                  flush=True)
            if not args.no_save:
                C.append_result(rec, args.results)
        ratio = best["cone"]["cpu_per_sim_second"] / best["box"]["cpu_per_sim_second"]
        print(f"{scene.name}: cone / box = {ratio:.2f}\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
