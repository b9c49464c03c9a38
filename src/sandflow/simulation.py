"""The run loop: steps the model to each output frame and writes the run folder.

Per frame, in this order (each file written to a temporary name and renamed): the npz frame
(the contract), the ply/vtk exports the scene asks for, the .pvd series, the line of
log.jsonl, the checkpoint, the summary. The checkpoint is written after the frame's other
files, so it always names a complete frame; ``run(..., resume=True)`` continues from it.
A stop asked for through ``run(..., stop=event)`` (the command line's SIGINT and SIGTERM) takes
effect at the end of the current step: the checkpoint then holds that step's state (and the
part of the frame stepped so far), and a resumed run writes the same frames, bit for bit.
Formats: docs/output-format.md.
"""
from __future__ import annotations

import dataclasses
import json
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .io.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from .solver.bodies import Shape
from .solver.colliders import BoxCollider, MovingCollider
from .io.export import write_exports, write_grid, write_pvd
from .solver.emitters import Seeding
from .solver.grid import Grid
from .io.frames import atomic_write_bytes, write_frame, write_json
from .solver.particles import particle_mass, seed_box, seed_inside, seed_sphere
# the names live in run_folder; LOG_NAME and SUMMARY_NAME stay importable from here
from .io.folder import (CHECKPOINT_NAME, FRAME_SUFFIX, FRAMES_DIR, IMAGE_SUFFIX, LOG_NAME,
                         MOVIE_NAME, PLY_DIR, PLY_SUFFIX, PREVIEW_NAME, PVD_NAME, RENDER_DIR,
                         RUN_MARKERS, SUMMARY_NAME, TMP_PATTERN, USD_NAME, USD_TMP_NAME, VTK_DIR,
                         VTP_SUFFIX, GRID_DIR, GRID_PVD_NAME, VTI_SUFFIX, FORCES_NAME)
from .io.lock import FolderInUse, RunFolderLock
from .io.usd import load_pxr, write_usd_run
from .io.forces import csv_rows, read_rows as read_force_rows, write_csv as write_forces_csv
from .scene import Scene, SceneError
from .solver.step import Model, State, StepStats, step, time_step
from .solver.fields import cell_fields, grain_fields
from .io.grains import FIELDS as GRID_FIELDS, grain_attributes, grain_radius


def model_of(scene: Scene) -> Model:
    """The static part of a scene: grid, material, solver settings, gravity, colliders,
    emitters (with the seeding rule their grains follow) and the force recording."""
    h = scene.cell_size
    grid = Grid(tuple(round(c / h) for c in scene.size), h)
    static = tuple(c for c in scene.colliders if isinstance(c, BoxCollider))
    movers = tuple(c for c in scene.colliders if isinstance(c, MovingCollider))
    emitters = tuple(scene.emitters)
    seeding = Seeding(h, scene.material.density, scene.per_cell, scene.jitter, scene.seed,
                      first_source=len(scene.sand))
    return Model(grid=grid, material=scene.material, settings=scene.settings,
                 gravity=scene.gravity, colliders=static, movers=movers, emitters=emitters,
                 seeding=seeding if emitters else None, record_forces=scene.output.forces)


def build(scene: Scene) -> tuple[Model, State]:
    """The model and the initial state of a scene (deterministic for a given seed)."""
    h = scene.cell_size
    model = model_of(scene)
    grid = model.grid
    seeding = model.seeding
    for k, emitter in enumerate(model.emitters):
        if emitter.rate > 0 and len(emitter.sites(seeding.spacing)) == 0:
            raise SceneError(f"[[emitter]] #{k + 1}: its region holds no seeding site at this "
                             f"cell_size (sites every {seeding.spacing:g} m); make it larger")
    x, v, source = seed_grains(scene, grid, model.colliders, model.kinematic_bodies(0.0, 0.0))
    bodies = [b.copy() for b in scene.bodies]
    m = np.full(len(x), particle_mass(scene.material.density, h, grid.dim, scene.per_cell))
    emitted = np.zeros(len(model.emitters), np.int64) if model.emitters else None
    return model, State(x=np.ascontiguousarray(x), v=np.ascontiguousarray(v), m=m, bodies=bodies,
                        emitted=emitted, source=source)


def grain_sources(scene: Scene) -> np.ndarray:
    """(N,) the index of the [[sand]] entry (scene order, from 0) that made each particle of
    ``build(scene)``'s state, in its particle order (which every frame keeps); for a run folder
    whose frames lack ``source`` (emitted grains, which come later, carry theirs in the
    frames)."""
    h = scene.cell_size
    grid = Grid(tuple(round(c / h) for c in scene.size), h)
    static = tuple(c for c in scene.colliders if isinstance(c, BoxCollider))
    movers = [c.body(0.0, 0.0) for c in scene.colliders if isinstance(c, MovingCollider)]
    return seed_grains(scene, grid, static, movers)[2]


def seed_grains(scene: Scene, grid: Grid, colliders, kinematic) -> tuple:
    """The seeded particles of the scene's [[sand]] blocks, less those inside the static
    ``colliders``, the bodies and the ``kinematic`` bodies (moving colliders at t = 0):
    positions, velocities and the index of the block each came from (int32). A scene with
    emitters may have no [[sand]]."""
    h = scene.cell_size
    rng = np.random.default_rng(scene.seed)
    xs, vs, src = [], [], []
    for i, block in enumerate(scene.sand):
        if block["shape"] == Shape.BOX:
            pts = seed_box(block["min"], block["max"], h, scene.per_cell, scene.jitter, rng)
        elif block["shape"] in (Shape.POLYGON, Shape.MESH):
            geom = block["geometry"]
            pts = seed_inside(geom.centre + geom.lo, geom.centre + geom.hi, geom.inside_lattice,
                              h, scene.per_cell, scene.jitter, rng)
        else:
            pts = seed_sphere(block["center"], block["radius"], h, scene.per_cell, scene.jitter, rng)
        xs.append(pts)
        vs.append(np.broadcast_to(np.asarray(block["velocity"]), pts.shape))
        src.append(np.full(len(pts), i, np.int32))
    x = np.concatenate(xs) if xs else np.zeros((0, grid.dim))
    v = np.concatenate(vs).astype(float) if vs else np.zeros((0, grid.dim))
    source = np.concatenate(src) if src else np.zeros(0, np.int32)
    # drop particles seeded inside colliders
    keep = np.ones(len(x), bool)
    for col in colliders:
        keep &= col.snapped(grid).signed_distance(x) >= 0
    x, v, source = x[keep], v[keep], source[keep]
    if len(x) == 0 and scene.sand:
        raise SceneError("[[sand]]: the sand blocks contain no particles at this cell_size")
    for body in list(scene.bodies) + list(kinematic):   # nor inside a body
        keep = body.signed_distance(x) >= 0
        x, v, source = x[keep], v[keep], source[keep]
    if len(x) == 0 and scene.sand:
        raise SceneError("[[sand]]: the sand blocks contain no particles outside the bodies")
    return x, v, source


class SimulationError(RuntimeError):
    """The simulation became invalid (e.g. a NaN); frames written so far are kept."""


class ResumeError(ValueError):
    """``--resume`` cannot continue this run folder (no checkpoint, or another scene)."""


class RunFolderError(ValueError):
    """``--out`` names a folder the run must not write into: in use by another run, or a
    non-empty folder that is not a sandflow run folder."""


class ResourceError(ValueError):
    """The scene would not fit in this machine's memory or disk (``check_resources``)."""


class WriteError(RuntimeError):
    """A file of the run folder could not be written (disk full, permission); the frames
    written before are intact and the run is resumable from its checkpoint."""


class Interrupted(KeyboardInterrupt):
    """The run stopped at the end of a step, as asked (``run(..., stop=...)``); the checkpoint
    holds that step. ``t`` [s] and ``steps``: where it stopped."""

    def __init__(self, t: float, steps: int):
        super().__init__(f"stopped at t = {t:.6g} s (step {steps})")
        self.t, self.steps = t, steps


def exit_status(exc: BaseException, out_dir) -> tuple[int, str] | None:
    """The command line's exit status and one-line message (without the program's name) for
    an exception that loading a scene or ``run`` raised into ``out_dir``: 2 a bad scene, a run
    folder refused or in use, a resume impossible, a scene too large; 3 the simulation failed
    or a write failed. None for any other exception (interrupts included)."""
    if isinstance(exc, SceneError):
        return 2, f"scene error: {exc}"
    if isinstance(exc, (ResumeError, RunFolderError, ResourceError)):
        return 2, str(exc)
    if isinstance(exc, SimulationError):
        return 3, f"simulation failed: {exc}; frames so far kept in {out_dir}"
    if isinstance(exc, WriteError):
        return 3, str(exc)
    return None


def _frame_arrays(state: State, scene: Scene | None = None, model: Model | None = None,
                  sources: np.ndarray | None = None, cells: dict | None = None) -> dict:
    out = {"t": np.float64(state.t), "x": state.x.astype(np.float32),
           "v": state.v.astype(np.float32), "id": np.asarray(state.id, np.int64)}
    fields = scene.output.fields if scene is not None else ()
    if "radius" in fields:
        out["radius"] = np.full(state.count, grain_radius(scene.cell_size, scene.per_cell),
                                np.float32)
    sources = state.source if state.source is not None else sources
    emitted = scene is not None and bool(scene.emitters)    # the count varies: keep them
    if ("source" in fields or emitted) and sources is not None:
        out["source"] = np.asarray(sources, np.int32)
    grid_names = [f for f in fields if f in GRID_FIELDS]
    if grid_names and model is not None:
        for name, arr in grain_fields(model, state, grid_names, cells).items():
            out[name] = arr.astype(np.float32)
    if scene is not None and any(c.moves for c in scene.colliders):
        # centres of all [[collider]] entries, in scene order (static ones as written)
        out["collider_x"] = np.array([c.centre(state.t) for c in scene.colliders])
    if scene is not None and any(getattr(c, "rotates", False) for c in scene.colliders):
        # orientations of all [[collider]] entries (2D: angle [rad]; 3D: quaternion w, x, y, z)
        out["collider_q"] = collider_orientations(scene, state.t)
    if state.bodies:
        out["body_x"] = np.array([b.x for b in state.bodies])
        out["body_v"] = np.array([b.v for b in state.bodies])
        out["body_q"] = np.array([b.orientation for b in state.bodies])
        out["body_w"] = np.array([b.omega for b in state.bodies])
    return out


def collider_orientations(scene: Scene, t: float) -> np.ndarray:
    """(C,) angles [rad] in 2D or (C, 4) unit quaternions in 3D of the [[collider]] entries at
    t, in scene order (those that do not turn: 0 or (1, 0, 0, 0))."""
    rest = 0.0 if scene.dim == 2 else (1.0, 0.0, 0.0, 0.0)
    return np.array([c.orientation(t) if getattr(c, "rotates", False) else rest
                     for c in scene.colliders], float)


def advance(model: Model, state: State, t_end: float, on_step=None) -> list[StepStats]:
    """Step until state.t == t_end; raise SimulationError on non-finite particles."""
    all_stats = []
    while t_end - state.t > 1e-12 * max(1.0, t_end):
        dt = time_step(model, state, t_end - state.t)
        stats = step(model, state, dt)
        if abs(t_end - state.t) < 1e-12 * max(1.0, t_end):
            state.t = t_end
        problem = state_problem(model, state)
        if problem:
            raise SimulationError(f"{problem} at t = {state.t:.6g} s (step {state.steps})")
        all_stats.append(stats)
        if on_step:
            on_step(stats)
    return all_stats


def state_problem(model: Model, state: State) -> str | None:
    """What makes a state invalid, in words, or None: non-finite particle positions or
    velocities, a particle outside the domain by more than a cell (the advection keeps them
    inside; one outside is a failed step), a rigid body with a non-finite pose or velocity."""
    for name, arr in (("position", state.x), ("velocity", state.v)):
        bad = ~np.isfinite(arr).all(axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            return (f"non-finite particle {name} ({int(bad.sum())} particles, particle {i}: "
                    f"{arr[i].tolist()})")
    h, size = model.grid.cell_size, np.asarray(model.grid.size)
    out = ((state.x < -h) | (state.x > size + h)).any(axis=1)
    if out.any():
        i = int(np.argmax(out))
        return (f"{int(out.sum())} particles left the domain (particle {i} at "
                f"{np.round(state.x[i], 6).tolist()} m)")
    for k, body in enumerate(state.bodies):
        pose = np.concatenate([np.ravel(body.x), np.ravel(body.v), np.atleast_1d(body.omega),
                               np.ravel(body.orientation)])
        if not np.isfinite(pose).all():
            return f"non-finite state of body {k + 1} (x {np.ravel(body.x).tolist()})"
    return None


def frame_times(scene: Scene) -> list[float]:
    """Times of frames 1, 2, ... [s]: k / fps, the last one at [time] end."""
    n_frames = int(math.floor(scene.end * scene.fps + 1e-9))
    times = [min(k / scene.fps, scene.end) for k in range(1, n_frames + 1)]
    if not times or times[-1] < scene.end - 1e-12:
        times.append(scene.end)
    return times


def scene_record(scene: Scene) -> dict:
    """The resolved scene (file data with the --set overrides applied) as plain JSON data."""
    return json.loads(json.dumps(scene.source, default=str))


def effective_record(scene: Scene) -> dict:
    """What a run depends on, defaults applied, keyed like the scene file: two scenes with the
    same record give the same frames (``[output]`` color, resolution and camera are left out:
    only ``sandflow render`` reads them). Top-level tables not listed here are taken as
    written in the file."""
    rec = {
        "domain": {"size": scene.size, "cell_size": scene.cell_size, "gravity": scene.gravity},
        "material": dataclasses.asdict(scene.material),
        "time": {"end": scene.end, "fps": scene.fps},
        "particles": {"per_cell": scene.per_cell, "jitter": scene.jitter, "seed": scene.seed},
        "solver": dataclasses.asdict(scene.settings),
        "sand": [{k: v for k, v in b.items() if k != "geometry"} for b in scene.sand],
        "collider": [c.record() for c in scene.colliders],
        **({"emitter": [e.record() for e in scene.emitters]} if scene.emitters else {}),
        "output": {"formats": scene.output.formats},
    }
    if scene.output.fields:             # only when asked: older checkpoints resume as they were
        rec["output"]["fields"] = scene.output.fields
    for key in ("grid", "forces"):
        if getattr(scene.output, key):
            rec["output"][key] = True
    # tables this function does not know (added to the scene format later) count as written
    for key, value in scene.source.items():
        if key not in rec and key != "version":
            rec[key] = value
    return json.loads(json.dumps(rec, default=str))


_MISSING = object()

ADDED_LATER = {("solver", "friction_flux_stop"): 0.0, ("solver", "pressure_solver"): "mprgp",
               ("solver", "friction_step_start"): 2.0, ("solver", "friction_inner_tol"): 0.0,
               ("solver", "pressure_mg_sweeps"): 1, ("solver", "friction_step_share"): 1.0}
"""Keys of the effective record added after run folders were written, with the value that does
what those runs did: a run recorded without one resumes with that value (``as_it_ran``) unless
the scene sets the key itself, and then only if it sets that value."""


def as_it_ran(scene: Scene, record) -> Scene:
    """The scene with each ``ADDED_LATER`` [solver] setting that a run's record (its
    checkpoint's effective record) lacks, and the scene (file and --set) does not set, at the
    value that does what the run did: a run started before a default changed resumes as it
    ran (pressure_solver: "mprgp" before the multigrid became the default)."""
    if not isinstance(record, dict):
        return scene
    written = scene.source.get("solver") or {}
    recorded = record.get("solver") or {}
    old = {key: value for (table, key), value in ADDED_LATER.items()
           if table == "solver" and key not in recorded and key not in written}
    if not old:
        return scene
    return dataclasses.replace(scene, settings=dataclasses.replace(scene.settings, **old))


def with_added_keys(record):
    """The effective record of a run (a checkpoint's) with the ``ADDED_LATER`` keys it lacks
    set to their old behaviour's values (a copy; None stays None)."""
    if not isinstance(record, dict):
        return record
    out = json.loads(json.dumps(record))
    for (table, key), value in ADDED_LATER.items():
        if isinstance(out.get(table), dict):
            out[table].setdefault(key, value)
    return out


def scene_difference(a, b, path: str = "") -> str | None:
    """The first key where two scene records differ, as 'key: A in the run, B now', or None."""
    def show(v):
        return "not set" if v is _MISSING else json.dumps(v)
    if isinstance(a, dict) or isinstance(b, dict):
        da = a if isinstance(a, dict) else ({} if a is _MISSING else None)
        db = b if isinstance(b, dict) else ({} if b is _MISSING else None)
        if da is not None and db is not None:
            for key in sorted(set(da) | set(db), key=str):
                sub = f"{path}.{key}" if path else str(key)
                diff = scene_difference(da.get(key, _MISSING), db.get(key, _MISSING), sub)
                if diff:
                    return diff
            return None
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            diff = scene_difference(x, y, f"{path}.{i + 1}")
            if diff:
                return diff
        return None
    if a is _MISSING or b is _MISSING or a != b or type(a) is not type(b):
        return f"{path}: {show(a)} in the run, {show(b)} now"
    return None


class FrameStats:
    """StepStats of one frame's steps, reduced to one log.jsonl record."""

    def __init__(self):
        self.steps = 0
        self.dt = []
        self.sums = {"pressure_iterations": 0, "friction_iterations": 0, "density_iterations": 0,
                     "density_passes": 0}
        self.maxes = {"staggered_iterations": 0, "pressure_residual": 0.0,
                      "friction_residual": 0.0, "density_residual": 0.0, "max_phi": 0.0,
                      "max_phi_predicted": 0.0, "max_overfill": 0.0, "density_passes": 0,
                      "yield_ratio": 0.0}
        self.phase = {"transfer": 0.0, "density": 0.0, "friction": 0.0, "pressure": 0.0}
        self.impulse = {}           # the forces' time integrals over the frame's steps

    def add(self, st: StepStats) -> None:
        self.steps += 1
        self.dt.append(st.dt)
        if st.forces is not None:
            for k, val in st.forces.items():
                self.impulse[k] = self.impulse.get(k, 0.0) + st.dt * np.asarray(val, float)
        for k in self.sums:
            self.sums[k] += getattr(st, k, 0)
        for k in self.maxes:
            self.maxes[k] = max(self.maxes[k], getattr(st, k, 0.0))
        for k, v in st.times.items():
            self.phase[k] = self.phase.get(k, 0.0) + v

    def snapshot(self) -> dict:
        """The stats so far as JSON data (a checkpoint taken within a frame keeps them)."""
        return {"steps": self.steps, "dt": list(self.dt), "sums": dict(self.sums),
                "maxes": dict(self.maxes), "phase": dict(self.phase),
                "impulse": {k: {"shape": list(np.shape(v)), "values": np.ravel(v).tolist()}
                            for k, v in self.impulse.items()}}

    @classmethod
    def restored(cls, snap: dict | None) -> "FrameStats":
        out = cls()
        if snap:
            out.steps, out.dt = int(snap["steps"]), list(snap["dt"])
            out.sums.update(snap["sums"])
            out.maxes.update(snap["maxes"])
            out.phase.update(snap["phase"])
            out.impulse = {k: np.asarray(v["values"], float).reshape(v["shape"])
                           for k, v in snap.get("impulse", {}).items()}
        return out

    def mean_forces(self, scene: Scene, model: Model) -> dict:
        """The frame keys of the forces (io.forces.FORCE_KEYS): the sand's force and torque on
        the walls, the colliders (scene order) and the bodies, averaged over the frame's
        steps by their dt (zero without steps: frame 0)."""
        d = scene.dim
        na = 1 if d == 2 else 3
        span = sum(self.dt)

        def mean(key, n):
            shape = (n, d) if not key.endswith("torque") else ((n,) if d == 2 else (n, 3))
            if key not in self.impulse or span <= 0:
                return np.zeros(shape)
            return (self.impulse[key] / span).reshape(shape)
        static = iter(zip(mean("static", len(model.colliders)),
                          mean("static_torque", len(model.colliders))))
        movers = iter(zip(mean("movers", len(model.movers)),
                          mean("mover_torque", len(model.movers))))
        cols = [next(movers) if isinstance(c, MovingCollider) else next(static)
                for c in scene.colliders]
        out = {"wall_force": mean("walls", 2 * d), "wall_torque": mean("wall_torque", 2 * d),
               "collider_force": np.array([c[0] for c in cols]).reshape(len(cols), d),
               "collider_torque": np.array([c[1] for c in cols]).reshape(
                   (len(cols),) if d == 2 else (len(cols), na)),
               "body_force": mean("bodies", len(scene.bodies)),
               "body_torque": mean("body_torque", len(scene.bodies))}
        return out

    def record(self, frame: int, state: State, wall: float, wall_total: float) -> dict:
        return {
            "frame": frame, "t": state.t, "steps": state.steps, "frame_steps": self.steps,
            "dt_min": min(self.dt) if self.dt else None,
            "dt_max": max(self.dt) if self.dt else None,
            **self.sums,
            "staggered_iterations_max": self.maxes["staggered_iterations"],
            "pressure_residual_max": self.maxes["pressure_residual"],
            "friction_residual_max": self.maxes["friction_residual"],
            "density_residual_max": self.maxes["density_residual"],
            "max_phi": self.maxes["max_phi"],
            "max_phi_predicted": self.maxes["max_phi_predicted"],
            "yield_ratio_max": self.maxes["yield_ratio"],
            "max_overfill": self.maxes["max_overfill"],
            "density_passes_max": self.maxes["density_passes"],
            "phase_times": self.phase,
            "wall_time": wall,
            "wall_total": wall_total,
        }


class Progress:
    """tqdm bar on stderr over simulated time: frame, t, steps per second, time left."""

    def __init__(self, enabled: bool, n_frames: int, end: float, frame: int, t: float):
        self.bar = None
        self.n_frames, self.end, self.frame = n_frames, end, frame
        self.steps, self.t0, self.last = 0, time.perf_counter(), 0.0
        if enabled:
            from tqdm import tqdm
            self.bar = tqdm(total=end, initial=t, file=sys.stderr, desc="sandflow",
                            bar_format="{desc} {percentage:3.0f}%|{bar}| "
                                       "[{elapsed}<{remaining}{postfix}]",
                            dynamic_ncols=True, mininterval=0.2, smoothing=0.05)
            self._postfix(t)

    def _postfix(self, t: float) -> None:
        wall = time.perf_counter() - self.t0
        rate = self.steps / wall if wall > 0 else 0.0
        self.bar.set_postfix_str(f"frame {self.frame}/{self.n_frames}, t {t:.3f}/{self.end:g} s, "
                                 f"{rate:.1f} steps/s", refresh=False)

    def on_step(self, st: StepStats, t: float) -> None:
        if self.bar is None:
            return
        self.steps += 1
        self.bar.update(min(st.dt, self.end - self.bar.n))
        now = time.perf_counter()
        if now - self.last > 0.2:
            self.last = now
            self._postfix(t)

    def on_frame(self, frame: int, t: float) -> None:
        if self.bar is None:
            return
        self.frame = frame
        self._postfix(t)
        self.bar.update(max(0.0, t - self.bar.n))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _clear_outputs(out: Path) -> None:
    """Remove what an earlier run left in ``out`` (only files sandflow writes)."""
    for sub, pattern in ((FRAMES_DIR, f"*{FRAME_SUFFIX}"), (PLY_DIR, f"*{PLY_SUFFIX}"),
                         (VTK_DIR, f"*{VTP_SUFFIX}"), (RENDER_DIR, f"*{IMAGE_SUFFIX}"),
                         (FRAMES_DIR, TMP_PATTERN), (PLY_DIR, TMP_PATTERN),
                         (VTK_DIR, TMP_PATTERN), (GRID_DIR, f"*{VTI_SUFFIX}"),
                         (GRID_DIR, TMP_PATTERN)):
        for p in (out / sub).glob(pattern):
            p.unlink()
    for name in (PVD_NAME, LOG_NAME, CHECKPOINT_NAME, SUMMARY_NAME, MOVIE_NAME, PREVIEW_NAME,
                 USD_NAME, USD_TMP_NAME, GRID_PVD_NAME, FORCES_NAME):
        (out / name).unlink(missing_ok=True)


def _drop_frames_after(out: Path, frame: int) -> None:
    for sub, ext in ((FRAMES_DIR, FRAME_SUFFIX), (PLY_DIR, PLY_SUFFIX), (VTK_DIR, VTP_SUFFIX),
                     (GRID_DIR, VTI_SUFFIX)):
        for p in (out / sub).glob(f"*{ext}"):
            if p.stem.isdigit() and int(p.stem) > frame:
                p.unlink()


def _read_log(out: Path, upto: int) -> list[str]:
    """Lines of log.jsonl for frames 0..upto (an incomplete or later line is dropped)."""
    path = out / LOG_NAME
    lines = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            if isinstance(rec, dict) and isinstance(rec.get("frame"), int) and rec["frame"] <= upto:
                lines.append(line)
    return lines


BYTES_PER_PARTICLE = 600
"""Memory a particle costs while stepping [bytes]: its float64 arrays and its share of the
transfers' and solvers' work (benchmarks/bench_memory.py: about 350 added per particle at 1M
particles in 3D), with a margin."""
BYTES_PER_CELL = 300
"""Memory a grid cell of the domain costs [bytes] (bench_memory: about 180 per cell from
75^3 to 128^3 cells at 1M particles), with a margin."""
BASE_BYTES = 250_000_000
"""The process before the first step: the interpreter, NumPy, SciPy and Numba's compiled code."""


@dataclasses.dataclass(frozen=True)
class Resources:
    """What a run of a scene needs, estimated before the first step: grid cells, particles
    (from the sand's volume and what the emitters deliver before [time] end, at the seeding
    density; every frame counted with the run's last, largest, count), memory [bytes], and disk
    [bytes] for its frames, exports and checkpoint."""

    cells: int
    particles: int
    frames: int
    memory: int
    disk: int


def _sand_volume(block: dict, size) -> float:
    """Volume [m^3] (area in 2D) of one [[sand]] block inside the domain (a sphere's whole
    volume: an overestimate where it is cut by the walls)."""
    d = len(size)
    if block["shape"] == Shape.BOX:
        lo = [max(0.0, min(float(v), s)) for v, s in zip(block["min"], size)]
        hi = [max(0.0, min(float(v), s)) for v, s in zip(block["max"], size)]
        return math.prod(max(0.0, b - a) for a, b in zip(lo, hi))
    if "volume" in block:                       # a polygon or a mesh (inside the domain)
        return float(block["volume"])
    r = float(block["radius"])
    return math.pi * r * r if d == 2 else 4.0 / 3.0 * math.pi * r ** 3


def estimate_resources(scene: Scene) -> Resources:
    """The ``Resources`` of a scene, without building it (cheap for any scene)."""
    d, h = scene.dim, scene.cell_size
    cells = math.prod(max(1, round(s / h)) for s in scene.size)
    per_volume = scene.per_cell ** d / h ** d
    emitted = sum(e.volume_due(scene.end) for e in scene.emitters)   # packed volume emitted
    particles = int((sum(_sand_volume(b, scene.size) for b in scene.sand) + emitted) * per_volume)
    frames = len(frame_times(scene)) + 1
    memory = BASE_BYTES + BYTES_PER_PARTICLE * particles + BYTES_PER_CELL * cells
    per_frame = 2 * d * 4 + 8 + 8                 # npz: float32 x and v, int64 id, zip overhead
    formats = set(scene.output.formats)
    per_frame += (2 * d * 4 + 4) * ("ply" in formats) + (2 * d * 4 + 12) * ("vtk" in formats)
    per_frame += (2 * 3 * 4 + 4 + 8) * ("usd" in formats)
    disk = frames * particles * per_frame + (2 * d + 1) * 8 * particles + 8 * 10 * cells
    return Resources(cells=int(cells), particles=particles, frames=frames, memory=int(memory),
                     disk=int(disk))


def _available_memory() -> int | None:
    """MemAvailable of /proc/meminfo [bytes] (Linux); None where it cannot be read."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _gb(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.0f} MB"


def check_resources(scene: Scene, out_dir: str | Path) -> Resources:
    """Refuse (ResourceError) a scene whose estimated memory exceeds the memory available or
    whose frames would not fit on the disk of ``out_dir``. Returns the estimate."""
    need = estimate_resources(scene)
    what = f"{need.particles:,} particles, {need.cells:,} cells, {need.frames} frames"
    have = _available_memory()
    if have is not None and need.memory > have:
        raise ResourceError(f"the scene needs about {_gb(need.memory)} of memory ({what}); "
                            f"{_gb(have)} is available; coarsen [domain] cell_size or lower "
                            "[particles] per_cell, or use --force to run anyway")
    probe = Path(out_dir)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    try:
        free = shutil.disk_usage(probe).free
    except OSError:
        return need
    if need.disk > free:
        raise ResourceError(f"the run needs about {_gb(need.disk)} of disk ({what}); "
                            f"{_gb(free)} is free at {probe}; lower [time] fps or end, or use "
                            "--force to run anyway")
    return need


def _check_out_folder(out: Path) -> None:
    """Refuse a non-empty ``out`` that is not a sandflow run folder (it is not ours to clear)."""
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"--out {out} is a file, not a folder")
    if out.is_dir() and any(out.iterdir()) and not any((out / m).exists() for m in RUN_MARKERS):
        raise RunFolderError(f"--out {out} is not empty and is not a sandflow run folder "
                             f"(no {RUN_MARKERS[0]}, {RUN_MARKERS[1]} or {RUN_MARKERS[2]}/); "
                             "name a new or empty folder")


def run(scene: Scene, out_dir: str | Path, progress: bool | None = None, resume: bool = False,
        scene_file: str | Path | None = None, stop=None, force: bool = False) -> dict:
    """Run a scene into ``out_dir`` (frames, exports, log, checkpoint, summary); with
    ``resume`` continue from ``out_dir``'s checkpoint. Returns the summary. ``stop``: an object
    with ``is_set()`` (a ``threading.Event``); once set, the run stops at the end of the
    current step, writes a checkpoint of it and raises Interrupted. Unless ``force``, a scene
    that would not fit the machine (``check_resources``) raises ResourceError before anything
    is written.

    The folder is locked for the run (``io.lock``). Raises RunFolderError (the folder is in use
    or not a run folder), ResumeError (resume impossible), SimulationError (non-finite state;
    the frames so far are kept), WriteError (a file could not be written; likewise, and
    resumable) and KeyboardInterrupt (Interrupted at a step's end, or a hard interrupt)."""
    out = Path(out_dir)
    if "usd" in scene.output.formats:
        load_pxr()                  # usd-core missing: UsdUnavailable (a SceneError) up front
    if not force:
        check_resources(scene, out)
    if not resume:
        _check_out_folder(out)
    elif not out.is_dir():
        raise ResumeError(f"{out / CHECKPOINT_NAME} does not exist: nothing to resume (run "
                          "without --resume to start the run)")
    lock = RunFolderLock(out)
    try:
        lock.acquire()
    except FolderInUse as exc:
        raise RunFolderError(str(exc)) from None
    try:
        return _run_locked(scene, out, progress, resume, scene_file, stop)
    finally:
        lock.release()


def _run_locked(scene, out, progress, resume, scene_file, stop) -> dict:
    times = [0.0] + frame_times(scene)
    n_frames = len(times) - 1
    record = scene_record(scene)
    effective = effective_record(scene)
    formats = scene.output.formats
    # the grains' [[sand]] indices, for the exports and [output] fields (a second seeding)
    wants_sources = set(formats) & {"ply", "vtk", "usd"} or "source" in scene.output.fields
    sources = grain_sources(scene) if wants_sources else None
    radius = grain_radius(scene.cell_size, scene.per_cell)
    if progress is None:
        progress = sys.stderr.isatty()

    if resume:
        try:
            ck = load_checkpoint(out)
        except CheckpointError as exc:
            raise ResumeError(str(exc)) from None
        scene = as_it_ran(scene, ck.meta.get("effective"))
        effective = effective_record(scene)
        diff = scene_difference(with_added_keys(ck.meta.get("effective")), effective)
        if diff:
            started = ck.meta.get("overrides") or []
            how = (" (it was started with " + " ".join(f"--set {o}" for o in started) + ")"
                   if started else "")
            raise ResumeError(f"--resume: the scene differs from the one {out} was started with: "
                              f"{diff}{how}")
        model, _ = build(scene)
        state, frame0 = ck.state, ck.frame
        if frame0 > n_frames:
            raise ResumeError(f"--resume: checkpoint frame {frame0} is past the last frame "
                              f"{n_frames}")
        totals = ck.meta["totals"]
        totals.setdefault("density_passes", 0)        # checkpoints written before they were kept
        totals.setdefault("max_overfill", 0.0)
        totals["resumed_at_frames"] = totals.get("resumed_at_frames", []) + [frame0]
        partial = ck.meta.get("partial_frame")      # stopped within frame frame0 + 1
        log_lines = _read_log(out, frame0)
        force_rows = read_force_rows(out, frame0)
        _drop_frames_after(out, frame0)
    else:
        out.mkdir(parents=True, exist_ok=True)
        _clear_outputs(out)
        model, state = build(scene)
        frame0 = 0
        totals = {"steps": 0, "pressure_iterations": 0, "friction_iterations": 0,
                  "density_iterations": 0, "density_passes": 0, "max_overfill": 0.0,
                  "wall_time": 0.0,
                  "phase_times": {"transfer": 0.0, "density": 0.0, "friction": 0.0,
                                  "pressure": 0.0},
                  "resumed_at_frames": []}
        log_lines = []
        force_rows = []
        partial = None
    (out / FRAMES_DIR).mkdir(parents=True, exist_ok=True)

    wall_start = time.perf_counter()
    wall_before = totals["wall_time"]
    status = "running"
    error = None
    last_frame = frame0

    def wall_total() -> float:
        return wall_before + time.perf_counter() - wall_start

    def summary() -> dict:
        frames = sorted((out / FRAMES_DIR).glob(f"*{FRAME_SUFFIX}"))
        return {
            "version": __version__,
            "status": status,
            **({"error": error} if error else {}),
            "scene_file": str(scene_file) if scene_file is not None else None,
            "overrides": list(scene.overrides),
            "scene": record,
            "dim": scene.dim,
            "grid": list(model.grid.shape),
            "cell_size": model.grid.cell_size,
            "particles": state.count,
            "material": dataclasses.asdict(model.material),
            "settings": dataclasses.asdict(model.settings),
            "output": dataclasses.asdict(scene.output),
            "frames_total": n_frames + 1,
            "frames_written": len(frames),
            "last_frame": last_frame,
            "simulated_time": state.t,
            **totals,
            "wall_time": wall_total(),
        }

    def checkpoint_meta(**extra) -> dict:
        return {"version": __version__, "scene": record, "effective": effective,
                "overrides": list(scene.overrides), "totals": totals, **extra}

    def write_frame_files(k: int, fstats: FrameStats | None, frame_wall: float) -> None:
        need_cells = scene.output.grid or any(f in GRID_FIELDS for f in scene.output.fields)
        cells = cell_fields(model, state) if need_cells else None
        arrays = _frame_arrays(state, scene, model, sources, cells)
        if scene.output.forces:
            arrays.update((fstats or FrameStats()).mean_forces(scene, model))
        write_frame(out, k, **arrays)
        if scene.output.forces:
            force_rows.extend(csv_rows(k, arrays, scene.dim))
            write_forces_csv(out, scene.dim, force_rows)
        if scene.output.grid:
            write_grid(out, k, cells, model.grid.cell_size, state.t,
                       [(i, times[i]) for i in range(k + 1)])
        if set(formats) & {"ply", "vtk"}:
            attributes = grain_attributes(arrays, radius,
                                          state.source if state.source is not None else sources)
            write_exports(out, k, formats, state.t, arrays["x"], arrays["v"], attributes)
        if "vtk" in formats:
            write_pvd(out, [(i, times[i]) for i in range(k + 1)])
        rec = (fstats or FrameStats()).record(k, state, frame_wall, wall_total())
        log_lines.append(json.dumps(rec))
        atomic_write_bytes(out / LOG_NAME, ("\n".join(log_lines) + "\n").encode())
        totals["wall_time"] = wall_total()
        save_checkpoint(out, k, state, checkpoint_meta())
        totals["wall_time"] = wall_before
        write_json(out / SUMMARY_NAME, summary())

    def checkpoint_within_frame(fstats: FrameStats) -> None:
        """The state at the end of a step inside frame last_frame + 1: the totals without
        this frame's part, which the checkpoint keeps apart (the resumed frame goes on
        counting from it)."""
        snap = fstats.snapshot()
        saved = json.loads(json.dumps(totals))
        for key, val in snap["sums"].items():
            saved[key] -= val
        for key, val in snap["phase"].items():
            saved["phase_times"][key] = saved["phase_times"].get(key, 0.0) - val
        saved["wall_time"] = wall_total()
        save_checkpoint(out, last_frame, state, {**checkpoint_meta(), "totals": saved,
                                                 "partial_frame": snap})

    try:
        if not resume:
            write_frame_files(0, None, 0.0)
        else:
            write_json(out / SUMMARY_NAME, summary())
    except OSError as exc:
        raise WriteError(_write_failure(exc, out, frame0)) from None

    bar = Progress(progress, n_frames, scene.end, frame0, state.t)
    fstats = FrameStats()
    try:
        for k in range(frame0 + 1, n_frames + 1):
            t_frame0 = time.perf_counter()
            fstats = FrameStats.restored(partial if k == frame0 + 1 else None)

            def on_step(st, fstats=fstats):
                fstats.add(st)
                bar.on_step(st, state.t)
                if stop is not None and stop.is_set():
                    raise Interrupted(state.t, state.steps)

            try:
                advance(model, state, times[k], on_step)
            finally:
                totals["steps"] = state.steps
                for key in ("pressure_iterations", "friction_iterations", "density_iterations",
                            "density_passes"):
                    totals[key] += fstats.sums[key]
                totals["max_overfill"] = max(totals["max_overfill"], fstats.maxes["max_overfill"])
                for key, val in fstats.phase.items():
                    totals["phase_times"][key] = totals["phase_times"].get(key, 0.0) + val
            last_frame = k
            try:
                write_frame_files(k, fstats, time.perf_counter() - t_frame0)
            except OSError as exc:
                last_frame = k - 1
                raise WriteError(_write_failure(exc, out, k - 1)) from None
            bar.on_frame(k, state.t)
        if "usd" in formats:        # one stage for the run: written once, from the frames
            try:
                write_usd_run(out, scene, sources)
            except OSError as exc:
                raise WriteError(_write_failure(exc, out, last_frame)) from None
        status = "ok"
    except SimulationError as exc:
        status, error = "failed", str(exc)
        raise
    except WriteError as exc:
        status, error = "failed", str(exc)
        raise
    except Interrupted:
        status = "interrupted"
        try:
            checkpoint_within_frame(fstats)
        except OSError as exc:
            status = "failed"
            raise WriteError(_write_failure(exc, out, last_frame)) from None
        raise
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        bar.close()
        if status == "running":
            status = "failed"
        try:
            write_json(out / SUMMARY_NAME, summary())
        except OSError:
            if status != "failed":
                raise
    return summary()


def _write_failure(exc: OSError, out: Path, last_good: int) -> str:
    where = f"{exc.filename}: " if exc.filename else ""
    return (f"cannot write the run folder ({where}{exc.strerror or exc}); frames 0-{last_good} "
            f"in {out} are intact; free the space or fix the permission and continue with "
            "--resume")
