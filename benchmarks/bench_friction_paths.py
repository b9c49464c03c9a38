"""Which product the friction QP should run on (issue 14): the three paths of
``FrictionProblem.solve`` on the same captured QPs, at several loaded fractions.

    python benchmarks/bench_friction_paths.py [--repeats 5] [--yield cone box] [--quick]

A QP's unknowns of bound 0 are 0 at every feasible point, so the QP can run
- "all": on every unknown of the region, the stencil product (today above the support
  threshold);
- "csr": on the loaded unknowns only, with the CSR normal product of their columns
  (``SupportOperator``, rebuilt per solve);
- "stencil": on the loaded unknowns only, its vectors (gradient step, projection, momentum,
  residual) on the support, the product the region's stencil on a vector 0 off it.
Each scene is stepped to a few times (the sand spreads, so the loaded fraction of the region's
box falls); at each, the step's last friction QP (the final staggered pass) is captured and
solved by each path, alternating, ``--repeats`` times; the fastest repetition of each is kept
(ms per iteration; the iteration counts must agree). Scenes: the suite's 3D column collapses
(``collapse_3d_64``, and issue 14's ``collapse_3d_64x32``), a 3D bed (sand 0.12 m deep filling a
0.4 x 0.4 m floor: nearly all loaded), the suite's 2D collapse (256 x 128), a 2D bed, and two 2D
columns at the ends of a 2 m floor (one region box over both: few unknowns loaded). The
figures behind ``friction.CSR_SUPPORT_MAX`` come from this script.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import _common as C
from suite import CASES, _collapse


def _scene(case: dict, yield_set: str) -> dict:
    """A suite-style scene (``suite._collapse``, 2 particles per cell per axis, alpha 0.5) with
    the yield set and an end time (the capture times decide how far it runs)."""
    return {**case, "material": {**case["material"], "yield": yield_set}, "time": {"end": 2.0}}


SCENES = {
    "collapse_3d_64": (CASES["collapse_3d_64"], (0.03, 0.15, 0.3, 0.6)),
    "collapse_3d_64x32": (CASES["collapse_3d_64x32"], (0.05, 0.2, 0.5)),
    "bed_3d": (_collapse([0.4, 0.4, 0.2], 0.01, [0.4, 0.4, 0.12]), (0.03,)),
    "collapse_2d_256x128": (CASES["collapse_2d_256x128"], (0.03, 0.3, 0.8, 1.5)),
    "bed_2d": (_collapse([1.0, 0.4], 0.005, [1.0, 0.2]), (0.03,)),
    # two columns at the ends of a 2 m floor: one region box over both, mostly air
    "two_piles_2d": ({**_collapse([2.0, 0.6], 0.005, [0.2, 0.4]),
                      "sand": [{"shape": "box", "min": [0.0, 0.0], "max": [0.2, 0.4]},
                               {"shape": "box", "min": [1.8, 0.0], "max": [2.0, 0.4]}]},
                     (0.03, 0.3)),
}
QUICK = {"collapse_3d_64": (0.03,), "bed_3d": (0.03,), "collapse_2d_256x128": (0.03, 0.3),
         "bed_2d": (0.03,)}


def capture(scene: dict, times) -> list:
    """Step the scene; at each time in ``times`` keep the step's last friction solve's
    (problem, args, kwargs)."""
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    from sandflow.solver import friction
    from sandflow.solver.step import step, time_step

    model, state = build(parse_scene(scene))
    calls = []
    orig = friction.FrictionProblem.solve

    def record(self, *args, **kw):
        calls.append((self, args, dict(kw)))
        return orig(self, *args, **kw)

    out = []
    for t_end in times:
        while state.t < t_end - 1e-12:
            step(model, state, time_step(model, state, t_end - state.t))
        friction.FrictionProblem.solve = record
        try:
            calls.clear()
            step(model, state, time_step(model, state, 1e9))
        finally:
            friction.FrictionProblem.solve = orig
        out.append((state.t, calls[-1]))
    return out


def time_paths(call, repeats: int) -> dict:
    problem, args, kw = call
    kw = {k: v for k, v in kw.items() if k != "support"}
    best, its = {}, {}
    for _ in range(repeats):
        for path in ("all", "csr", "stencil"):
            t0 = time.perf_counter()
            res, _ = problem.solve(*args, **kw, support=False if path == "all" else path)
            wall = time.perf_counter() - t0
            best[path] = min(best.get(path, np.inf), wall)
            its[path] = res.iterations
    m = problem.bounds(args[1], args[2], args[3], phi=kw.get("phi"), wall_mu=kw.get("wall_mu"))
    return {"unknowns": int(m.size), "loaded": float(np.count_nonzero(m) / m.size),
            "iterations": its, "ms_per_iteration": {p: 1e3 * best[p] / max(its[p], 1)
                                                    for p in best},
            "chosen": problem.support_path(np.count_nonzero(m) / m.size, False)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--yield", dest="yields", nargs="+", default=["cone", "box"])
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--quick", action="store_true", help="fewer capture times")
    ap.add_argument("--results", help="JSON-lines file (default benchmarks/results.jsonl)")
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args(argv)
    C.compile_warmup(2)
    C.compile_warmup(3)
    rows = []
    print(C.machine_line(C.machine()))
    for yield_set in args.yields:
        for name in args.scenes:
            case, times = SCENES[name]
            times = QUICK.get(name, times) if args.quick else times
            for t, call in capture(_scene(case, yield_set), times):
                r = time_paths(call, args.repeats)
                r.update(scene=name, yield_set=yield_set, t=round(t, 4))
                rows.append(r)
                ms = r["ms_per_iteration"]
                print(f"{yield_set:4s} {name:20s} t = {t:.3f} s: {r['unknowns']:7d} unknowns, "
                      f"{r['loaded']:4.0%} loaded, {r['iterations']['all']:4d} its; ms/it "
                      f"all {ms['all']:.3f}  csr {ms['csr']:.3f}  stencil {ms['stencil']:.3f}"
                      f"  (chosen: {r['chosen']})", flush=True)
    rec = C.stamp({"rows": rows, "repeats": args.repeats}, "friction_paths")
    if not args.no_save:
        C.append_result(rec, args.results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
