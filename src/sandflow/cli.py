"""Command line.

    sandflow run SCENE.toml --out DIR [--set KEY=VALUE ...] [--resume] [--quiet] [--force]
    sandflow render DIR [--color speed|height|vx|vy|vz|sand] [--size WxH] [--every N] [--no-movie]
                        [--set output.KEY=VALUE ...]
    sandflow export DIR --format ply --format vtk --format usd
    sandflow preview DIR
    sandflow measure DIR --measure NAME [--measure NAME ...]
    sandflow sweep SCENE.toml --out DIR --set KEY=A,B,C --set KEY=START:STOP [--measure NAME ...]
                   [--workers N | --scheduler tcp://HOST:PORT] [--resume] [--quiet]
    sandflow calibrate SCENE.toml --param KEY --range LO,HI --target MEASURE=VALUE [--tol T]
                       [--per-round N] [--rounds N] [--out DIR] [--set KEY=VALUE ...]
                       [--workers N | --scheduler tcp://HOST:PORT] [--quiet]

Exit status: 0 success, 2 bad scene, arguments or run folder (one line on stderr naming the
key, the value and what is allowed), 3 the simulation failed (e.g. NaN; frames so far are
kept; also a run-folder write that failed, e.g. a full disk), 130 interrupted (SIGINT or SIGTERM
stop the run at the end of its current step and write a checkpoint there; a second signal stops
at once; continue with --resume). A folder another run writes into is refused (exit 2).
sweep: 0 every case finished, 1 some failed (each named, with its exit status and error, on
stdout and in its row of the table), 2 a bad scene file, --set or --measure, 130 interrupted.
calibrate: 0 converged, 1 not converged or the target not bracketed (the closest run is
printed), 2 bad arguments or scene file, 130 interrupted.
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path

from .io.folder import (CALIBRATION_JSON_NAME, IMAGE_SUFFIX, MOVIE_NAME, PREVIEW_NAME,
                        RENDER_DIR, SWEEP_CSV_NAME, SWEEP_JSON_NAME)


class UsageError(Exception):
    """A bad command line (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):               # one line, no usage dump
        raise UsageError(f"error: {message} (see {self.prog} --help)")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="sandflow", description="Granular material simulator.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p_run = sub.add_parser("run", help="run a scene file")
    p_run.add_argument("scene", type=Path)
    p_run.add_argument("--out", type=Path, required=True, help="output folder")
    p_run.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="KEY=VALUE",
                       help="override a scene key, e.g. --set material.alpha=0.7 or "
                            "--set domain.size=[1,0.5] (TOML value; repeatable)")
    p_run.add_argument("--resume", action="store_true",
                       help="continue an interrupted run in --out from its last complete frame")
    p_run.add_argument("--quiet", action="store_true", help="no progress bar")
    p_run.add_argument("--force", action="store_true",
                       help="run even if the scene's estimated memory or disk exceeds what "
                            "this machine has")

    p_render = sub.add_parser("render", help=f"render a run's frames to DIR/{RENDER_DIR}/"
                                             f"*{IMAGE_SUFFIX} and DIR/{MOVIE_NAME}")
    p_render.add_argument("dir", type=Path)
    p_render.add_argument("--color", help="particle colouring: speed, height, vx, vy, vz, sand "
                                          "(default: [output] color, else speed)")
    p_render.add_argument("--size", help="image size WIDTHxHEIGHT in pixels (default: [output] "
                                         "resolution, else 1280x720 in 3D, 1280 wide in 2D)")
    p_render.add_argument("--every", type=int, default=1, metavar="N",
                          help="render every N-th frame (default 1)")
    p_render.add_argument("--set", dest="overrides", action="append", default=[],
                          metavar="output.KEY=VALUE",
                          help="change a recorded [output] option, e.g. --set "
                               "'output.camera={position=[1,-1,1], target=[0.2,0.2,0]}'")
    p_render.add_argument("--no-movie", action="store_true", help="PNG images only")
    p_render.add_argument("--quiet", action="store_true", help="no progress bar")

    p_export = sub.add_parser("export", help="write PLY / VTK files for an existing run's frames")
    p_export.add_argument("dir", type=Path)
    p_export.add_argument("--format", dest="formats", action="append", required=True,
                          choices=["ply", "vtk", "usd"],
                          help="ply, vtk or usd (repeatable; usd needs usd-core: "
                               "pip install sandflow[usd])")

    p_prev = sub.add_parser("preview", help=f"write DIR/{PREVIEW_NAME} from a run's frames")
    p_prev.add_argument("dir", type=Path)

    p_measure = sub.add_parser("measure", help="measures of a finished run (sandflow.measures)")
    p_measure.add_argument("dir", type=Path)
    p_measure.add_argument("--measure", dest="measures", action="append", required=True,
                           metavar="NAME", help="runout, pile_angle, final_height, settled, "
                                                "body_depth, mass_kept (repeatable)")

    p_sweep = sub.add_parser("sweep", help="run a scene for every combination of --set values "
                                           "on Dask (a LocalCluster or --scheduler)")
    p_sweep.add_argument("scene", type=Path)
    p_sweep.add_argument("--out", type=Path, required=True,
                         help=f"sweep folder: a run folder per case, {SWEEP_CSV_NAME} and "
                              f"{SWEEP_JSON_NAME}")
    _add_cases_arguments(p_sweep)
    p_sweep.add_argument("--set", dest="sets", action="append", default=[],
                         metavar="KEY=VALUES",
                         help="a scene key and its values: a list A,B,C, an integer range "
                              "START:STOP (STOP excluded) or one value as for run (repeatable; "
                              "the sweep runs the cartesian product)")
    p_sweep.add_argument("--resume", action="store_true",
                         help="skip the cases finished in --out, continue the stopped ones "
                              "from their checkpoints")

    p_cal = sub.add_parser("calibrate", help="find the value of a scene key whose run measures "
                                             "a target (parallel rounds on Dask)")
    p_cal.add_argument("scene", type=Path)
    p_cal.add_argument("--param", required=True, metavar="KEY",
                       help="the scene key to calibrate, e.g. material.alpha")
    p_cal.add_argument("--range", dest="range_", required=True, metavar="LO,HI",
                       help="where to look, e.g. 0.2,1.0")
    p_cal.add_argument("--target", required=True, metavar="NAME=VALUE",
                       help="a measure and the value it must reach, e.g. pile_angle=32")
    p_cal.add_argument("--tol", type=float,
                       help="how close the measure must come (default 1%% of the target)")
    p_cal.add_argument("--per-round", type=int, default=3, metavar="N",
                       help="runs per round, in parallel (default 3)")
    p_cal.add_argument("--rounds", type=int, default=6, metavar="N",
                       help="at most this many rounds (default 6)")
    p_cal.add_argument("--out", type=Path,
                       help=f"calibration folder: the rounds' sweeps and "
                            f"{CALIBRATION_JSON_NAME} (default runs/calibrate_SCENE)")
    p_cal.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                       help="a fixed override of every run, as for run (repeatable)")
    _add_cases_arguments(p_cal, measures=False)
    return parser


def _add_cases_arguments(p, measures: bool = True) -> None:
    """The options of the commands that run cases on Dask: --measure, --workers, --scheduler,
    --quiet."""
    if measures:
        p.add_argument("--measure", dest="measures", action="append", default=[],
                       metavar="NAME",
                       help="a measure of each case (sandflow measure's names; repeatable)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the LocalCluster (default: one per core)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this running Dask scheduler instead of a LocalCluster")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _size(text: str | None):
    if text is None:
        return None
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.isdigit() for p in parts) or \
            not all(16 <= int(p) <= 8192 for p in parts):
        raise UsageError(f"--size {text!r}: must be WIDTHxHEIGHT, integers from 16 to 8192, "
                         f"e.g. 1280x720")
    return int(parts[0]), int(parts[1])


def _stop_at_step_end(stop):
    """SIGINT and SIGTERM ask the run to stop at the end of its current step (it writes a
    checkpoint there); a second signal stops at once (the last frame's checkpoint stays)."""
    def handler(signum, frame):
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, handler)
        except ValueError:                  # not the main thread
            pass


def _err(message: str) -> None:
    print(f"sandflow: {' '.join(str(message).split())}", file=sys.stderr)


def main(argv=None) -> int:
    try:
        args = _parser().parse_args(argv)
        if args.command == "run":
            return _run(args)
        if args.command == "render":
            return _render(args)
        if args.command == "export":
            return _export(args)
        if args.command == "preview":
            return _preview(args)
        if args.command == "measure":
            return _measure(args)
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "calibrate":
            return _calibrate(args)
    except UsageError as exc:
        _err(exc)
        return 2
    return 2


def _run(args) -> int:
    import threading

    from .scene import SceneError, load_scene
    from .simulation import (Interrupted, ResourceError, ResumeError, RunFolderError,
                             SimulationError, WriteError, exit_status, run)
    stop = threading.Event()
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    _stop_at_step_end(stop)
    resume_hint = f"continue with: sandflow run {args.scene} --out {args.out} --resume"
    try:
        scene = load_scene(args.scene, args.overrides)
        summary = run(scene, args.out, progress=False if args.quiet else None,
                      resume=args.resume, scene_file=args.scene, stop=stop, force=args.force)
    except (SceneError, ResumeError, RunFolderError, ResourceError, SimulationError,
            WriteError) as exc:
        code, message = exit_status(exc, args.out)
        _err(message)
        return code
    except Interrupted as exc:
        _err(f"interrupted, {exc}: checkpoint written, frames so far kept in {args.out}; "
             + resume_hint)
        return 130
    except KeyboardInterrupt:
        _err(f"interrupted; frames so far kept in {args.out}; " + resume_hint)
        return 130
    finally:
        for sig, handler in previous.items():
            try:
                signal.signal(sig, handler)
            except (ValueError, TypeError):
                pass
    print(f"sandflow: {summary['frames_written']} frames, {summary['steps']} steps, "
          f"{summary['wall_time']:.1f} s wall -> {args.out}")
    return 0


def _render(args) -> int:
    from .io.frames import RunError
    from .view.render import render_run
    if args.every < 1:
        raise UsageError(f"--every {args.every}: must be >= 1")
    try:
        result = render_run(args.dir, color=args.color, size=_size(args.size), every=args.every,
                            movie=not args.no_movie, progress=False if args.quiet else None,
                            overrides=args.overrides)
    except RunError as exc:
        _err(exc)
        return 2
    except KeyboardInterrupt:
        _err("render interrupted")
        return 130
    print(f"sandflow: {len(result.images)} images in {result.image_dir}")
    if result.movie:
        print(f"sandflow: movie written to {result.movie}")
    return 0


def _export(args) -> int:
    from .io.export import export_run
    from .io.frames import RunError
    from .io.run_record import run_scene
    from .simulation import grain_sources
    try:
        try:
            sources = grain_sources(run_scene(args.dir)[0])
        except RunError:
            sources = None                  # no readable summary: the frames' own attributes
        paths = export_run(args.dir, args.formats, sources)
    except RunError as exc:
        _err(exc)
        return 2
    print(f"sandflow: {len(paths)} files written in {args.dir}")
    return 0


def _preview(args) -> int:
    from .view.preview import preview
    try:
        path = preview(args.dir)
    except FileNotFoundError as exc:
        _err(exc)
        return 2
    print(f"sandflow: preview written to {path}")
    return 0


def _measure(args) -> int:
    from .io.frames import RunError
    from .measures import MEASURES, measure
    try:
        values = measure(args.dir, args.measures)
    except RunError as exc:
        _err(exc)
        return 2
    for name, value in values.items():
        print(f"{name} = {value:.6g} {MEASURES[name].unit}".rstrip())
    return 0


def _dask_options(args) -> None:
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be >= 1")
    if args.workers is not None and args.scheduler:
        raise UsageError("--workers and --scheduler: give one (a running cluster has its own "
                         "workers)")
    try:
        import dask  # noqa: F401
        import distributed  # noqa: F401
    except ImportError:
        raise UsageError("sweeps need Dask: pip install 'sandflow[sweep]'") from None


class _Failed(Exception):
    """A Dask command that could not start or was interrupted: its exit status."""

    def __init__(self, code: int):
        super().__init__(code)
        self.code = code


def _on_dask(out, stopped: str, call):
    """``call()``, with the errors of a sweep or calibration before its cases run (a bad
    scene file, --set or --measure; an unreachable cluster) and an interrupt turned into one
    line on stderr and _Failed with the exit status (2, 130). ``stopped``: the line for an
    interrupt, with ``{out}``."""
    from .io.frames import RunError
    from .scene import SceneError
    from .sweep.cases import SweepError
    try:
        return call()
    except SceneError as exc:
        _err(f"scene error: {exc}")
        raise _Failed(2) from None
    except (SweepError, RunError) as exc:
        _err(exc)
        raise _Failed(2) from None
    except OSError as exc:
        _err(f"cannot reach the cluster or write {out}: {exc}")
        raise _Failed(2) from None
    except KeyboardInterrupt:
        _err(stopped.format(out=out))
        raise _Failed(130) from None


def _sweep(args) -> int:
    from .sweep.runner import sweep
    _dask_options(args)
    try:
        result = _on_dask(args.out, "sweep interrupted: finished cases and checkpoints kept in "
                                    "{out}; continue with --resume",
                          lambda: sweep(args.scene, args.out, sets=args.sets,
                                        measures=args.measures, workers=args.workers,
                                        scheduler=args.scheduler, resume=args.resume,
                                        progress=False if args.quiet else None))
    except _Failed as exc:
        return exc.code
    return 0 if result.ok else 1


def _numbers(option: str, text: str, n: int) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise UsageError(f"{option} {text!r}: must be {n} number{'s' if n > 1 else ''}"
                         + (" separated by a comma, e.g. 0.2,1.0" if n > 1 else ""))
    return values


def _calibrate(args) -> int:
    from .sweep.calibrate import calibrate
    lo, hi = _numbers("--range", args.range_, 2)
    name, sep, value = args.target.partition("=")
    if not sep:
        raise UsageError(f"--target {args.target!r}: must be NAME=VALUE, e.g. pile_angle=32")
    (target,) = _numbers("--target", value, 1)
    _dask_options(args)
    out = args.out or Path("runs") / f"calibrate_{args.scene.stem}"
    try:
        cal = _on_dask(out, "calibration interrupted: the rounds' cases kept in {out}",
                       lambda: calibrate(args.scene, out, args.param, lo, hi, name.strip(),
                                         target, tol=args.tol, per_round=args.per_round,
                                         rounds=args.rounds, sets=args.sets,
                                         workers=args.workers, scheduler=args.scheduler,
                                         progress=False if args.quiet else None))
    except _Failed as exc:
        return exc.code
    cases = ", ".join(f"{e.case} ({'%.5g' % e.measured if e.measured is not None else e.status})"
                      for e in cal.evaluations)
    print(f"sandflow calibrate: ran {len(cal.evaluations)} cases: {cases}")
    if cal.value is None:
        _err(f"calibration failed: {cal.reason}")
        return 1
    verdict = "converged" if cal.converged else f"not converged ({cal.reason})"
    print(f"sandflow calibrate: {cal.param} = {cal.value:.6g} gives {cal.measure} = "
          f"{cal.measured:.6g} (target {cal.target:g} +- {cal.tol:g}): {verdict} -> "
          f"{out / CALIBRATION_JSON_NAME}")
    return 0 if cal.converged else 1


if __name__ == "__main__":
    sys.exit(main())
