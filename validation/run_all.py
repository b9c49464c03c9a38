"""Run the validation suite and write docs/validation/README.md (``make validate``).

    python -m validation.run_all                 # everything (about an hour on 2 cores)
    python -m validation.run_all --quick         # smallest version of every case (minutes)
    python -m validation.run_all --only repose --only hydrostatics
    python -m validation.run_all --reuse         # take measurements made before from runs/validation
    python -m validation.run_all --workers 2     # the cases in parallel on a Dask LocalCluster
    python -m validation.run_all --scheduler tcp://HOST:8786   # ... on a running Dask cluster

Each case writes its rows, plots and report section into the context; the report is written at
the end from everything that ran; with --only, the other cases' rows, sections and summary lines
are carried over from the README being replaced (report._previous), so one case can be updated
alone. With --workers or --scheduler each case is a task on Dask distributed, through
sandflow.sweep's cluster (``sandflow sweep``'s machinery): the cases run in parallel, each in a
context of its own, and their results are merged in the suite's order, so the report is the
one a run in this process writes.
"""
from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path

from . import (archimedes, convergence, friction_angle, friction_angle_cone, friction_diagnosis,
               hydrostatics, inclined_layer, invariance, lube2005_collapse, repose,
               repose_resolution, report, uehara2003_impact)
from .framework import CACHE, DOCS, Context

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


def run_case(name: str, quick: bool = False, reuse: bool = False, out=DOCS, cache=CACHE) -> dict:
    """Run one case in a Context of its own (in this process or as a task on a Dask worker)
    and return what the report takes from it: rows, runs, sections, summary lines, commits,
    log lines, its wall time [s] and whether it raised (its section then holds the
    traceback; the other cases still run)."""
    ctx = Context(quick=quick, reuse=reuse, out=Path(out), cache=Path(cache))
    ctx.case_now = name
    ctx.log(f"== {name}")
    t0 = time.perf_counter()
    failed = False
    try:
        CASES[name].run(ctx)
    except Exception:          # a broken case is reported, the others still run
        failed = True
        ctx.sections[name] = (f"## {name}\n\nThe case raised an exception:\n\n```\n"
                              f"{traceback.format_exc()}```\n")
        traceback.print_exc()
    wall = time.perf_counter() - t0
    ctx.log(f"== {name}: {wall:.0f} s")
    return {"rows": ctx.rows, "runs": ctx.runs, "sections": ctx.sections, "summary": ctx.summary,
            "commits": ctx.commits, "log_lines": ctx.log_lines, "wall": wall, "failed": failed}


def merge(ctx: Context, name: str, part: dict) -> None:
    """Add one case's ``run_case`` result to the suite's context (in the suite's case order,
    whatever order the cases finished in, so the report is the one a serial run writes)."""
    ctx.rows += part["rows"]
    ctx.runs += part["runs"]
    ctx.sections.update(part["sections"])
    ctx.summary += part["summary"]
    ctx.summary_owner += [name] * len(part["summary"])
    for case, made in part["commits"].items():
        into = ctx.commits.setdefault(case, {})
        for commit, n in made.items():
            into[commit] = into.get(commit, 0) + n
    ctx.case_wall[name] = part["wall"]
    ctx.log_lines += part["log_lines"]


def _on_dask(names, args) -> dict:
    """The cases as tasks on Dask (sandflow.sweep's cluster: a LocalCluster of
    ``--workers`` single-threaded processes, or ``--scheduler``); their results by name."""
    from dask.distributed import as_completed

    from sandflow.sweep.runner import dashboard_line, open_client
    client, cluster = open_client(args.workers, args.scheduler)
    try:
        n = len(client.scheduler_info().get("workers", {}))
        print(f"validation: {len(names)} cases on {args.scheduler or 'a LocalCluster'} "
              f"({n} workers); {dashboard_line(client)}", flush=True)
        futures = {client.submit(run_case, name, args.quick, args.reuse, DOCS, CACHE,
                                 key=f"validation-{name}-{time.time_ns()}", pure=False): name
                   for name in names}
        parts = {}
        for fut in as_completed(list(futures)):
            name = futures[fut]
            parts[name] = fut.result()
            print(f"[{time.strftime('%H:%M:%S')}] == {name}: back from its worker "
                  f"({parts[name]['wall']:.0f} s" + (", raised" if parts[name]["failed"] else "")
                  + ")", flush=True)
        return parts
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m validation.run_all", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smallest version of every case")
    ap.add_argument("--only", action="append", choices=sorted(CASES), help="run only this case")
    ap.add_argument("--reuse", action="store_true",
                    help="reuse measurements cached in runs/validation when nothing changed")
    ap.add_argument("--workers", type=int, metavar="N",
                    help="run the cases on a Dask LocalCluster of N worker processes")
    ap.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                    help="run the cases on this running Dask scheduler's workers")
    args = ap.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        ap.error(f"--workers {args.workers}: must be >= 1")
    ctx = Context(quick=args.quick, reuse=args.reuse)
    names = args.only or list(CASES)
    t_all = time.perf_counter()
    if args.workers or args.scheduler:
        parts = _on_dask(names, args)
    else:
        parts = {name: run_case(name, args.quick, args.reuse) for name in names}
    for name in names:
        merge(ctx, name, parts[name])
    failed = [name for name in names if parts[name]["failed"]]
    path = report.write(ctx, names, time.perf_counter() - t_all, all_names=list(CASES))
    ctx.log(f"report: {path}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
