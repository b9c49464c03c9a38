"""The benchmark suite of issue 6 (``make bench``): wall time per step and per simulated second,
by phase, with QP iterations, particles, active cells and peak memory, for five scenes.

    python benchmarks/suite.py [--cases NAME ...] [--steps N] [--warmup W] [--quick]
                               [--budget SECONDS] [--results FILE] [--list]
                               [--yield cone box]

Cases (2 particles per cell per axis: 4 per cell in 2D, 8 in 3D; alpha = 0.5):
  collapse_2d_256x128  2D column 0.5 x 1.0 m in a 2.56 x 1.28 m box, h = 10 mm (20k particles)
  collapse_2d_512x256  the same scene at h = 5 mm (80k particles)
  collapse_3d_64       3D column 0.2 x 0.2 x 0.4 m in a corner of a 0.64 m cube, h = 10 mm,
                       64^3 cells (128k particles)
  collapse_3d_128      the same sand volume at h = 5 mm, 128^3 cells (1.02M particles)
  collapse_3d_64x32    issue 14's case: a 0.4 m column in a corner of 1.28 x 1.28 x 0.64 m,
                       h = 20 mm, 64 x 64 x 32 cells (64k particles)
  bodies_3d            two spheres (r = 40 mm, 500 and 3000 kg/m^3) dropped at 1 m/s onto a
                       75 mm sand bed, 0.4 x 0.2 x 0.25 m box, h = 12.5 mm (25k particles)

Each case runs in its own process (so that its peak RSS is its own). Warm-up, timed apart and
reported, not counted: a tiny scene of the same dimension is stepped first (it compiles every
Numba kernel a step may use, or loads them from the cache), the scene is built, and W warm-up
steps are taken (the first region's operators, the start-up transient). Then N steps are timed (fewer when
--budget seconds are spent, at least one). Each case prints its figures and appends one JSON
line to the results file (default benchmarks/results.jsonl) with the commit, date and machine.
--quick: 2 steps after 1 warm-up step, and only the cases marked quick (all but
collapse_3d_128) unless --cases is given.

The machine may be shared: compare alternatives within one run, and read `loadavg_1min` in
the record. --yield cone box runs every case with both friction yield sets, one after the
other (issue 13: the cone against the box in the same run); --pressure-solver mprgp multigrid
likewise with both pressure solvers (issue 14); --friction-step-start 2 1 with the friction
FISTA's fixed step and the backtracking one started at the operator's interior eigenvalue.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import _common as C

QUICK_SKIP = {"collapse_3d_128"}


def _collapse(size, h, sand_max, per_cell=2):
    return {"domain": {"size": size, "cell_size": h},
            "material": {"alpha": 0.5},
            "particles": {"per_cell": per_cell},
            "sand": [{"shape": "box", "min": [0.0] * len(size), "max": sand_max}]}


CASES = {
    "collapse_2d_256x128": _collapse([2.56, 1.28], 0.01, [0.5, 1.0]),
    "collapse_2d_512x256": _collapse([2.56, 1.28], 0.005, [0.5, 1.0]),
    "collapse_3d_64": _collapse([0.64, 0.64, 0.64], 0.01, [0.2, 0.2, 0.4]),
    "collapse_3d_128": _collapse([0.64, 0.64, 0.64], 0.005, [0.2, 0.2, 0.4]),
    "collapse_3d_64x32": _collapse([1.28, 1.28, 0.64], 0.02, [0.4, 0.4, 0.4]),
    "bodies_3d": {
        "domain": {"size": [0.4, 0.2, 0.25], "cell_size": 0.0125},
        "material": {"alpha": 0.5},
        "sand": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.4, 0.2, 0.075]}],
        "body": [
            {"shape": "sphere", "center": [0.12, 0.1, 0.13], "radius": 0.04, "density": 500.0,
             "velocity": [0.0, 0.0, -1.0]},
            {"shape": "sphere", "center": [0.28, 0.1, 0.13], "radius": 0.04, "density": 3000.0,
             "velocity": [0.0, 0.0, -1.0]},
        ],
    },
}


def scene_data(name: str, yield_set: str | None = None,
               pressure_solver: str | None = None,
               friction_step_start: float | None = None, solver: dict | None = None) -> dict:
    data = {"time": {"end": 100.0}, **json.loads(json.dumps(CASES[name]))}
    if yield_set is not None:
        data["material"]["yield"] = yield_set
    if pressure_solver is not None:
        data.setdefault("solver", {})["pressure_solver"] = pressure_solver
    if friction_step_start is not None:
        data.setdefault("solver", {})["friction_step_start"] = friction_step_start
    if solver:
        data.setdefault("solver", {}).update(solver)
    return data


def solver_variant(text: str) -> dict:
    """``--solver``'s KEY=VALUE[,KEY=VALUE...] as a [solver] table (values as in TOML: numbers,
    true / false, quoted strings)."""
    import tomllib
    out = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(f"{item!r}: expected KEY=VALUE")
        out[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
    return out


def run_case(name: str, steps: int, warmup: int, budget: float | None,
             yield_set: str | None = None, pressure_solver: str | None = None,
             friction_step_start: float | None = None, solver: dict | None = None) -> dict:
    """Build and time one case in this process (``yield_set``: the scenes' [material] yield,
    ``pressure_solver`` and ``friction_step_start`` their [solver] settings, ``solver`` more
    [solver] keys; default the simulator's)."""
    import numpy as np

    from sandflow.scene import parse_scene

    from sandflow.simulation import build

    data = scene_data(name, yield_set, pressure_solver, friction_step_start, solver)
    compile_s = C.compile_warmup(len(data["domain"]["size"]), bool(data.get("body")))
    rss0 = C.rss_bytes()
    t0 = time.perf_counter()
    model, state = build(parse_scene(data))
    setup = time.perf_counter() - t0
    h = model.grid.cell_size
    rec = {"case": name, "yield": model.material.yield_set,
           "pressure_solver": str(model.settings.pressure_solver),
           "friction_step_start": model.settings.friction_step_start,
           "solver_set": solver or {},
           "dim": model.grid.dim, "grid": list(model.grid.shape),
           "cells": int(np.prod(model.grid.shape)), "cell_size": h,
           "particles": state.count, "bodies": len(state.bodies),
           "sand_cells_start": C.occupied_cells(state.x, h), "setup_seconds": setup,
           "compile_warmup_seconds": compile_s,
           "rss_before_setup_bytes": rss0}
    log = lambda s: print(s, file=sys.stderr, flush=True)     # noqa: E731
    rec.update(C.run_steps(model, state, steps, warmup, budget, log=log))
    rec["sand_cells_end"] = C.occupied_cells(state.x, h)
    rec["peak_rss_bytes"] = C.peak_rss_bytes()
    rec["peak_rss_bytes_per_particle"] = rec["peak_rss_bytes"] / max(state.count, 1)
    return rec


def report(rec: dict) -> str:
    if "error" in rec:
        return f"{rec['case']}: FAILED: {rec['error']}"
    g = "x".join(str(n) for n in rec["grid"])
    warm = ", ".join(f"{w:.2f}" for w in rec["warmup_step_seconds"])
    lines = [f"{rec['case']} (yield {rec.get('yield', 'box')}, pressure "
             f"{rec.get('pressure_solver', 'mprgp')}, friction step start "
             f"{rec.get('friction_step_start', 2.0):g}"
             + "".join(f", {k} {v}" for k, v in rec.get("solver_set", {}).items())
             + f"): grid {g} "
             f"(h = {rec['cell_size'] * 1000:g} mm), "
             f"{rec['particles']} particles, {rec['bodies']} bodies",
             f"  warm-up (not timed): compile/cache load on a tiny scene "
             f"{rec['compile_warmup_seconds']:.2f} s, setup {rec['setup_seconds']:.2f} s, "
             f"warm-up steps {warm} s"]
    if not rec.get("steps"):
        lines.append("  no timed steps")
    else:
        ph = rec["phase_seconds_per_step"]
        lines += [
            f"  timed {rec['steps']} steps: {rec['seconds_per_step']:.3f} s/step "
            f"(median {rec['seconds_per_step_median']:.3f}), dt {rec['dt_mean']:.4g} s, "
            f"{rec['seconds_per_simulated_second']:.4g} s per simulated second",
            "  phases [s/step]: " + "  ".join(f"{k} {v:.3f}" for k, v in ph.items()),
            f"  QP iterations/step: pressure {rec['pressure_iterations_per_step']:.0f}, "
            f"friction {rec['friction_iterations_per_step']:.0f}, "
            f"density {rec['density_iterations_per_step']:.0f}; staggered "
            f"{rec['staggered_iterations']:.1f}",
            f"  active region cells {rec['region_cells_mean']:.0f} (max "
            f"{rec['region_cells_max']}), sand cells {rec['sand_cells_start']} -> "
            f"{rec['sand_cells_end']}"]
    lines.append(f"  peak RSS {C.mib(rec['peak_rss_bytes']):.0f} MiB "
                 f"({rec['peak_rss_bytes_per_particle']:.0f} B per particle, whole process)")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", metavar="NAME", choices=sorted(CASES))
    ap.add_argument("--steps", type=int, help="timed steps per case (default 5, --quick 2)")
    ap.add_argument("--warmup", type=int, help="untimed warm-up steps (default 1, >= 1)")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--budget", type=float, default=900.0,
                    help="seconds of timed stepping per case before stopping early (default 900)")
    ap.add_argument("--results", help="JSON-lines file to append to (default "
                    "benchmarks/results.jsonl)")
    ap.add_argument("--no-save", action="store_true", help="do not append to the results file")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    ap.add_argument("--yield", dest="yield_sets", nargs="+", choices=("cone", "box"),
                    help="run each case with these [material] yield sets, one after the other "
                    "(default: the simulator's default)")
    ap.add_argument("--pressure-solver", dest="pressure_solvers", nargs="+",
                    choices=("mprgp", "multigrid"),
                    help="run each case with these [solver] pressure_solver values, one after "
                    "the other (default: the simulator's default)")
    ap.add_argument("--friction-step-start", dest="friction_step_starts", nargs="+", type=float,
                    help="run each case with these [solver] friction_step_start values, one "
                    "after the other (default: the simulator's default)")
    ap.add_argument("--solver", dest="solver_variants", nargs="+", type=solver_variant,
                    metavar="KEY=VALUE[,KEY=VALUE]",
                    help="run each case once per variant, each variant [solver] keys set "
                    "(e.g. --solver pressure_mg_sweeps=1 pressure_mg_sweeps=2), one after the "
                    "other")
    ap.add_argument("--worker", metavar="NAME", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    steps = args.steps if args.steps is not None else (2 if args.quick else 5)
    warmup = max(1, args.warmup if args.warmup is not None else 1)

    if args.worker:
        rec = run_case(args.worker, steps, warmup, args.budget,
                       args.yield_sets[0] if args.yield_sets else None,
                       args.pressure_solvers[0] if args.pressure_solvers else None,
                       args.friction_step_starts[0] if args.friction_step_starts else None,
                       args.solver_variants[0] if args.solver_variants else None)
        print("RESULT " + json.dumps(rec), flush=True)
        return 0
    if args.list:
        for name in CASES:
            print(name + ("" if name not in QUICK_SKIP else "  (not in --quick)"))
        return 0

    cases = args.cases or [c for c in CASES if not (args.quick and c in QUICK_SKIP)]
    m = C.machine()
    print(f"sandflow benchmark suite, commit {C.git_commit()}, {C.machine_line(m)}")
    print(f"{steps} timed steps after {warmup} warm-up step(s) per case; budget "
          f"{args.budget:g} s per case\n", flush=True)
    failed = 0
    runs = [(name, y, ps, fs, sv) for name in cases for y in (args.yield_sets or [None])
            for ps in (args.pressure_solvers or [None])
            for fs in (args.friction_step_starts or [None])
            for sv in (args.solver_variants or [None])]
    for name, yield_set, pressure_solver, step_start, variant in runs:
        cmd = [sys.executable, __file__, "--worker", name, "--steps", str(steps),
               "--warmup", str(warmup), "--budget", str(args.budget)]
        if yield_set is not None:
            cmd += ["--yield", yield_set]
        if pressure_solver is not None:
            cmd += ["--pressure-solver", pressure_solver]
        if step_start is not None:
            cmd += ["--friction-step-start", repr(step_start)]
        if variant:
            cmd += ["--solver", ",".join(f"{k}={json.dumps(v)}" for k, v in variant.items())]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
        if proc.returncode != 0 or not lines:
            rec = {"case": name, "error": f"worker exit status {proc.returncode}"}
            failed += 1
        else:
            rec = json.loads(lines[-1][len("RESULT "):])
        rec["process_seconds"] = time.perf_counter() - t0
        rec = C.stamp(rec, "suite")
        print(report(rec), flush=True)
        if not args.no_save and "error" not in rec:
            path = C.append_result(rec, args.results)
            print(f"  -> {path.relative_to(C.ROOT) if path.is_relative_to(C.ROOT) else path}")
        print(flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
