"""Run the validation suite and write docs/validation/README.md (``make validate``).

    python -m validation.run_all                 # everything (about an hour on 2 cores)
    python -m validation.run_all --quick         # smallest version of every case (minutes)
    python -m validation.run_all --only repose --only hydrostatics
    python -m validation.run_all --reuse         # take measurements made before from runs/validation

Each case writes its rows, plots and report section into the context; the report is written at
the end from everything that ran; with --only, the other cases' rows, sections and summary lines
are carried over from the README being replaced (report._previous), so one case can be updated
alone.
"""
from __future__ import annotations

import argparse
import sys
import time
import traceback

from . import (archimedes, convergence, friction_angle, friction_angle_cone, friction_diagnosis,
               hydrostatics, inclined_layer, invariance, lube2005_collapse, repose,
               repose_resolution, report, uehara2003_impact)
from .framework import Context

CASES = {
    "inclined_layer": inclined_layer,
    "repose": repose,
    "repose_resolution": repose_resolution,
    "friction_angle_cone": friction_angle_cone,
    "friction_angle": friction_angle,
    "friction_diagnosis": friction_diagnosis,
    "lube2005_collapse": lube2005_collapse,
    "uehara2003_impact": uehara2003_impact,
    "hydrostatics": hydrostatics,
    "archimedes": archimedes,
    "invariance": invariance,
    "convergence": convergence,
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m validation.run_all", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smallest version of every case")
    ap.add_argument("--only", action="append", choices=sorted(CASES), help="run only this case")
    ap.add_argument("--reuse", action="store_true",
                    help="reuse measurements cached in runs/validation when nothing changed")
    args = ap.parse_args(argv)
    ctx = Context(quick=args.quick, reuse=args.reuse)
    names = args.only or list(CASES)
    t_all = time.perf_counter()
    failed = []
    for name in names:
        ctx.log(f"== {name}")
        t0 = time.perf_counter()
        n_summary = len(ctx.summary)
        ctx.case_now = name
        try:
            CASES[name].run(ctx)
        except Exception:          # a broken case is reported, the others still run
            failed.append(name)
            ctx.sections[name] = (f"## {name}\n\nThe case raised an exception:\n\n```\n"
                                  f"{traceback.format_exc()}```\n")
            traceback.print_exc()
        ctx.summary_owner += [name] * (len(ctx.summary) - n_summary)
        ctx.case_wall[name] = time.perf_counter() - t0
        ctx.log(f"== {name}: {ctx.case_wall[name]:.0f} s")
    path = report.write(ctx, names, time.perf_counter() - t_all, all_names=list(CASES))
    ctx.log(f"report: {path}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
