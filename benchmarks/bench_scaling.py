"""Cost follows the sand (issue 6): seconds per step against the empty domain, and against the
number of active cells.

    python benchmarks/bench_scaling.py [--part domain|slope|all] [--dim 2|3] [--steps N]
                                       [--repeats R] [--no-save]

domain: the same small pile (a block in the corner of the domain, alpha 0.5: 2D 0.4 m at
    h = 10 mm, 40 x 40 cells; 3D 0.2 m at h = 25 mm, 8^3 cells) in a tight domain (2 block
    widths wide, 1.5 tall) and in domains 2x and 4x larger along every axis (4x and 16x the cells
    in 2D, 8x and 64x in 3D), all empty space; one more row (2D only) runs the largest domain with
    the active region turned off, to show what the region saves. Seconds per step should be about
    equal in the three active-region rows.
slope: columns w x 2w cells (2D) for w = 16 ... 64 (16x range of sand cells), in one 3 x 1.5 m
    domain; fits the log-log slope of seconds per step against the active (region) cells, and
    also of QP iterations per step and of seconds per QP iteration (the per-iteration cost
    should be linear, slope ~1; the iteration count is what the solver's convergence adds).

Every configuration gets 1 untimed warm-up step, then N timed steps (default 10), from the same
start; the configurations are run round-robin R times (default 3, the order rotated each time)
and the fastest repetition
of each is kept, which damps the noise of a shared machine (all in one process, one run).
Appends one JSON line per part to benchmarks/results.jsonl.
"""
from __future__ import annotations

import argparse
import sys
import time

import sandflow  # noqa: F401  (first: it asks for single-threaded BLAS before NumPy loads)
import numpy as np

import _common as C


def pile(dim, domain, block=0.2, h=0.01, active=True, height=None, pressure_solver=None):
    height = block if height is None else height
    solver = {"active_region": active}
    if pressure_solver is not None:
        solver["pressure_solver"] = pressure_solver
    return {"domain": {"size": list(domain), "cell_size": h},
            "material": {"alpha": 0.5}, "time": {"end": 100.0},
            "solver": solver,
            "sand": [{"shape": "box", "min": [0.0] * dim,
                      "max": [block] * (dim - 1) + [height]}]}


def measure(data, steps):
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    model, state = build(parse_scene(data))
    r = C.run_steps(model, state, steps, warmup=1)
    r.update(particles=state.count, cells=int(np.prod(model.grid.shape)),
             grid=list(model.grid.shape), sand_cells=C.occupied_cells(state.x, model.grid.cell_size))
    return r


def round_robin(configs, steps, repeats):
    best = {}
    for rep in range(repeats):
        k = rep % len(configs)          # rotate the order: no configuration always goes first
        for name, data in configs[k:] + configs[:k]:
            t0 = time.perf_counter()
            r = measure(data, steps)
            print(f"  [{rep + 1}/{repeats}] {name}: {r['seconds_per_step']:.4f} s/step "
                  f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr, flush=True)
            if name not in best or r["seconds_per_step"] < best[name]["seconds_per_step"]:
                best[name] = r
    return best


def part_domain(dim, steps, repeats, h, block):
    tight = [2 * block] * (dim - 1) + [1.5 * block]
    configs = []
    for f in (1, 2, 4):
        configs.append((f"x{f}", pile(dim, [f * s for s in tight], block=block, h=h)))
    if dim == 2:    # in 3D the whole 64x domain would take far too long today
        configs.append(("x4_no_region", pile(dim, [4 * s for s in tight], block=block, h=h,
                                             active=False)))
    best = round_robin(configs, steps, repeats)
    base = best["x1"]["seconds_per_step"]
    print(f"\nsame pile ({best['x1']['particles']} particles, {block} m, h = {h * 1000:g} mm), "
          f"domain grown along every axis:")
    print(f"{'domain':>14} {'cells':>9} {'region cells':>13} {'s/step':>9} {'vs tight':>9}"
          f" {'p it':>6} {'f it':>6}")
    rows = []
    for name, _ in configs:
        r = best[name]
        g = "x".join(str(n) for n in r["grid"])
        ratio = r["seconds_per_step"] / base
        print(f"{g:>14} {r['cells']:>9} {r['region_cells_mean']:>13.0f} "
              f"{r['seconds_per_step']:>9.4f} {ratio:>9.2f} "
              f"{r['pressure_iterations_per_step']:>6.0f} {r['friction_iterations_per_step']:>6.0f}"
              + ("   (active region off)" if "no_region" in name else ""))
        rows.append({"config": name, "grid": r["grid"], "cells": r["cells"],
                     "region_cells": r["region_cells_mean"], "particles": r["particles"],
                     "seconds_per_step": r["seconds_per_step"], "ratio_to_tight": ratio,
                     "phase_seconds_per_step": r["phase_seconds_per_step"],
                     "pressure_iterations_per_step": r["pressure_iterations_per_step"],
                     "friction_iterations_per_step": r["friction_iterations_per_step"]})
    return {"part": "domain", "dim": dim, "cell_size": h, "steps": steps, "repeats": repeats,
            "rows": rows,
            "max_ratio_active": max(r["ratio_to_tight"] for r in rows if "no_region" not in r["config"])}


def part_slope(steps, repeats, h, pressure_solver=None):
    widths = [16, 23, 32, 45, 64]
    configs = [(f"w{w}", pile(2, [3.0, 1.5], block=w * h, height=2 * w * h, h=h,
                              pressure_solver=pressure_solver))
               for w in widths]
    best = round_robin(configs, steps, repeats)
    rows = []
    print(f"\n2D columns w x 2w cells, h = {h * 1000:g} mm, in a 3 x 1.5 m domain"
          + (f", pressure solver {pressure_solver}:" if pressure_solver else ":"))
    print(f"{'w':>4} {'particles':>9} {'sand cells':>10} {'region cells':>12} {'s/step':>9} "
          f"{'QP it/step':>10} {'s per QP it':>11}")
    for (name, _), w in zip(configs, widths):
        r = best[name]
        it = r["pressure_iterations_per_step"] + r["friction_iterations_per_step"]
        print(f"{w:>4} {r['particles']:>9} {r['sand_cells']:>10} {r['region_cells_mean']:>12.0f} "
              f"{r['seconds_per_step']:>9.4f} {it:>10.0f} {r['qp_seconds_per_iteration']:>11.2e}")
        rows.append({"w": w, "particles": r["particles"], "sand_cells": r["sand_cells"],
                     "region_cells": r["region_cells_mean"],
                     "seconds_per_step": r["seconds_per_step"], "qp_iterations_per_step": it,
                     "pressure_iterations_per_step": r["pressure_iterations_per_step"],
                     "friction_iterations_per_step": r["friction_iterations_per_step"],
                     "qp_seconds_per_iteration": r["qp_seconds_per_iteration"],
                     "phase_seconds_per_step": r["phase_seconds_per_step"]})
    cells = [r["region_cells"] for r in rows]
    fits = {
        "seconds_per_step_vs_region_cells": C.loglog_slope(cells, [r["seconds_per_step"] for r in rows])[0],
        "seconds_per_step_vs_sand_cells": C.loglog_slope([r["sand_cells"] for r in rows],
                                                         [r["seconds_per_step"] for r in rows])[0],
        "qp_iterations_vs_region_cells": C.loglog_slope(cells, [r["qp_iterations_per_step"] for r in rows])[0],
        "seconds_per_qp_iteration_vs_region_cells": C.loglog_slope(
            cells, [r["qp_seconds_per_iteration"] for r in rows])[0],
    }
    span = max(cells) / min(cells)
    print(f"\nlog-log slopes over a {span:.1f}x range of region cells "
          f"({max(r['sand_cells'] for r in rows) / min(r['sand_cells'] for r in rows):.1f}x of sand cells):")
    for k, v in fits.items():
        print(f"  {k}: {v:.2f}")
    print("  (target: seconds per step vs active cells <= 1.1)")
    return {"part": "slope", "dim": 2, "cell_size": h, "steps": steps, "repeats": repeats,
            "pressure_solver": pressure_solver or "default",
            "region_cell_range": span, "rows": rows, "slopes": fits}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", choices=["domain", "slope", "all"], default="all")
    ap.add_argument("--dim", type=int, choices=[2, 3], default=2, help="for --part domain")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--pressure-solver", dest="pressure_solvers", nargs="+",
                    choices=("mprgp", "multigrid"),
                    help="--part slope with each of these [solver] pressure_solver values, one "
                    "after the other (default: the simulator's default)")
    ap.add_argument("--results")
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args(argv)
    m = C.machine()
    print(f"bench_scaling, commit {C.git_commit()}, {C.machine_line(m)}", flush=True)
    out = []
    if args.part in ("domain", "all"):
        print(f"compile warm-up: {C.compile_warmup(args.dim):.1f} s", file=sys.stderr)
        if args.dim == 2:
            out.append(part_domain(2, args.steps, args.repeats, h=0.01, block=0.4))
        else:
            out.append(part_domain(3, args.steps, args.repeats, h=0.025, block=0.2))
    if args.part in ("slope", "all"):
        print(f"compile warm-up: {C.compile_warmup(2):.1f} s", file=sys.stderr)
        for solver in args.pressure_solvers or [None]:
            out.append(part_slope(args.steps, args.repeats, 0.01, solver))
    for rec in out:
        rec = C.stamp(rec, "scaling")
        if not args.no_save:
            C.append_result(rec, args.results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
