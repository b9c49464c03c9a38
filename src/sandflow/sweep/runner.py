"""Sweeps on Dask distributed: every case a complete run folder, run by a Dask worker.

``run_case`` is the task a worker runs: one ``simulation.run`` of a case into its own folder,
then the measures asked for; it never raises (a failing case is a row with its exit status and
one-line error, as ``sandflow run`` would print). A worker lost in the middle of a case (killed,
its machine gone) is seen by the Dask scheduler, which gives the task to another worker (or to
the restarted one): the task then finds its own sweep's name in SWEEP/.sweep/CASE and resumes
the case from its checkpoint, so the frames are bitwise those of an uninterrupted run.

``sweep`` is the driver: a ``LocalCluster`` (one single-threaded worker process per core,
``workers`` to choose) or a running scheduler's address; the dashboard address and a progress
bar counting cases; the table rewritten as cases finish. Dask is imported here only, when a
sweep starts (the ``sweep`` extra).
"""
from __future__ import annotations

import logging
import os
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from ..io.folder import SWEEP_STATE_DIR, checkpoint_path
from ..io.frames import RunError, atomic_write_bytes, read_summary
from ..measures import check_names, measure
from ..scene import load_scene
from ..simulation import exit_status, run, scene_record
from .cases import Case, expand, write_table

FAILED = "failed"
OK = "ok"
DONE = "done"
"""Statuses of a case's row: ok (run now), done (finished before; skipped by ``resume``),
failed (exit_code and error say why)."""


def _finished(case_dir: Path, scene) -> bool:
    """Whether ``case_dir`` holds a finished run of exactly ``scene``."""
    try:
        summary = read_summary(case_dir)
    except RunError:
        return False
    return (summary.get("status") == OK
            and summary.get("frames_written") == summary.get("frames_total")
            and summary.get("scene") == scene_record(scene)
            and summary.get("overrides") == list(scene.overrides))


def run_case(scene_file: str, overrides: list[str], case_dir: str, state_file: str,
             sweep_id: str, resume: bool, measures: list[str]) -> dict:
    """Run one case (the Dask task; see the module docstring). Returns its row: status,
    exit_code (0, or the exit status ``sandflow run`` gives: 2 a bad scene, 3 the simulation
    failed; 1 for anything else), error (one line), wall_time [s] (the run's stepping, over
    all its attempts), particles, resumed_at_frames, measures {NAME: value}, attempt (1, or 2
    and more after a lost worker) and the worker's host and process id."""
    t0 = time.perf_counter()
    out, state = Path(case_dir), Path(state_file)
    try:
        started, before = state.read_text().split("\n")[:2]
        retry, attempts = started == sweep_id, int(before) + 1
    except (OSError, ValueError):           # not started yet, or a file of another format
        retry = False
    if not retry:
        attempts = 1
    state.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(state, f"{sweep_id}\n{attempts}\n".encode())
    row = {"status": FAILED, "exit_code": 1, "error": "", "wall_time": None, "particles": None,
           "resumed_at_frames": [], "measures": {}, "attempt": attempts,
           "worker": f"{os.uname().nodename}:{os.getpid()}"}
    try:
        scene = load_scene(scene_file, list(overrides))
        if resume and _finished(out, scene):
            summary, row["status"] = read_summary(out), DONE
        else:
            again = (resume or retry) and checkpoint_path(out).exists()
            summary = run(scene, out, progress=False, resume=again, scene_file=scene_file)
            row["status"] = OK
        row.update(exit_code=0, wall_time=summary["wall_time"], particles=summary["particles"],
                   resumed_at_frames=summary.get("resumed_at_frames", []))
        row["measures"] = measure(out, measures)
    except Exception as exc:                    # the case fails, the sweep goes on
        known = exit_status(exc, out)
        if row["status"] != FAILED:             # the run went well, a measure did not
            known = (2, f"measure: {exc}") if isinstance(exc, RunError) else None
        code, message = known or (1, f"{type(exc).__name__}: {exc}")
        row.update(status=FAILED, exit_code=code, error=" ".join(message.split()))
    row["task_wall"] = time.perf_counter() - t0
    return row


@dataclass
class SweepResult:
    """The rows of a sweep in case order, the failed cases' names, and where the table is."""

    rows: list
    failed: list = field(default_factory=list)
    out: Path | None = None

    @property
    def ok(self) -> bool:
        return not self.failed


def open_client(workers: int | None = None, scheduler: str | None = None):
    """A Dask client and the LocalCluster it owns (None with ``scheduler``, a running
    cluster's address such as tcp://HOST:8786). The LocalCluster has ``workers`` (default: one
    per core) single-threaded worker processes, each started with NUMBA_NUM_THREADS=1, and its
    dashboard on a free port; Dask's log below errors is silenced."""
    from dask.distributed import Client, LocalCluster
    if scheduler:
        return Client(scheduler, timeout="30s"), None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR,
                           env={"NUMBA_NUM_THREADS": "1"})
    return Client(cluster), cluster


def dashboard_line(client) -> str:
    """Where the scheduler serves its dashboard (its plots need Bokeh), in words."""
    try:
        served = client.scheduler_info().get("services", {}).get("dashboard")
    except Exception:
        served = None
    link = getattr(client, "dashboard_link", None) if served else None
    return f"dashboard: {link}" if link else "dashboard: not served by this scheduler"


def sweep(scene_file, out, sets=(), measures=(), workers=None, scheduler=None, resume=False,
          progress=None, client=None, log=None, cases: list[Case] | None = None) -> SweepResult:
    """Run the cases of ``sets`` (``cases.expand``), or the given ``cases``, of ``scene_file``
    into ``out``/CASE on Dask, and write ``out``/sweep.csv and sweep.json. ``client``: a Dask
    client to use (else ``open_client(workers, scheduler)``, closed at the end). ``log``:
    where the lines go (default: print to stdout). Raises SceneError (the scene file itself
    is bad), SweepError (a bad ``--set``) and MeasureError (an unknown measure) before any
    case runs."""
    log = log or (lambda line: print(line, flush=True))
    scene_file = Path(scene_file).resolve()
    out = Path(out).resolve()
    measures = check_names(list(measures))
    varied = []
    if cases is None:
        cases, varied = expand(list(sets))
    else:
        varied = sorted({k for c in cases for k in c.values})
    load_scene(scene_file)                      # the scene file itself is sound
    out.mkdir(parents=True, exist_ok=True)
    sweep_id = uuid.uuid4().hex
    meta = {"scene_file": str(scene_file), "sets": list(sets), "measures": measures,
            "resume": resume, "sweep_id": sweep_id, "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
    rows = {c.name: {**c.record(), "status": "pending"} for c in cases}

    def table():
        write_table(out, [rows[c.name] for c in cases], varied, measures, meta)

    table()
    own = client is None
    cluster = None
    if own:
        client, cluster = open_client(workers, scheduler)
    from dask.distributed import as_completed
    from distributed import KilledWorker
    try:
        n = len(client.scheduler_info().get("workers", {}))
        where = scheduler or ("LocalCluster" if cluster is not None else "the given client")
        log(f"sandflow sweep: {len(cases)} cases on {where} ({n} workers); "
            f"{dashboard_line(client)}")
        futures = {}
        for c in cases:
            fut = client.submit(run_case, str(scene_file), list(c.overrides), str(out / c.name),
                                str(out / SWEEP_STATE_DIR / c.name), sweep_id, resume, measures,
                                key=f"sandflow-case-{c.name}-{sweep_id[:8]}", pure=False)
            futures[fut] = c
        bar = None
        if progress if progress is not None else sys.stderr.isatty():
            from tqdm import tqdm
            bar = tqdm(total=len(cases), desc="sweep", unit="case", file=sys.stderr)
        try:
            for fut in as_completed(list(futures)):
                c = futures[fut]
                try:
                    row = fut.result()
                except KilledWorker as exc:
                    row = {"status": FAILED, "exit_code": 1,
                           "error": f"the workers running it died ({exc})"}
                rows[c.name].update(row)
                table()
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix_str(f"{c.name}: {row['status']}", refresh=False)
        finally:
            if bar is not None:
                bar.close()
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
    failed = [c.name for c in cases if rows[c.name]["status"] == FAILED]
    for name in failed:
        log(f"sandflow sweep: case {name} failed (exit {rows[name]['exit_code']}): "
            f"{rows[name]['error']}")
    done = len(cases) - len(failed)
    log(f"sandflow sweep: {done} of {len(cases)} cases finished"
        + (f", {len(failed)} failed: {', '.join(failed)}" if failed else "") + f" -> {out}")
    return SweepResult(rows=[rows[c.name] for c in cases], failed=failed, out=out)
