"""Scene files (TOML): validation into a ``Scene`` (the model and initial state are built from it
by ``simulation.build``; parsing imports no solver module and not Numba).

The format is documented key by key in docs/scene-format.md (schema version 1). Every error is a
``SceneError`` with a one-line message naming the key, the value and what is allowed.
"""
from __future__ import annotations

import copy
import difflib
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .solver.bodies import RigidBody, Shape
from .solver.colliders import BoxCollider, MovingCollider
from .solver.emitters import BoxRegion, Emitter, ShapeRegion, SphereRegion
from .solver.kinematics import orientation_columns
from .solver.calibration import CalibrationRangeError
from .solver.config import (FLIP_BLENDS, PRESSURE_SOLVERS, FlipBlend, Material, PressureSolver,
                            SolverSettings, YieldSet)

SCHEMA_VERSION = 1
MAX_CELLS = 50_000_000


class SceneError(ValueError):
    """A scene that cannot be run; the message is one line naming the key."""


@dataclass
class Scene:
    """A validated scene (plain data; ``build`` turns it into a model and a state)."""

    size: tuple[float, ...]
    cell_size: float
    gravity: tuple[float, ...]
    material: Material
    settings: SolverSettings
    end: float
    fps: float
    per_cell: int = 2
    jitter: float = 0.25
    seed: int = 0
    sand: list[dict] = field(default_factory=list)
    colliders: list = field(default_factory=list)    # BoxCollider | MovingCollider, in scene order
    bodies: list[RigidBody] = field(default_factory=list)
    emitters: list = field(default_factory=list)     # emitters.Emitter, in scene order
    source: dict = field(default_factory=dict)
    output: "OutputOptions" = field(default_factory=lambda: OutputOptions())
    overrides: tuple[str, ...] = ()

    @property
    def dim(self) -> int:
        return len(self.size)


# ---------------------------------------------------------------------------- helpers

def _where(table: str, key: str) -> str:
    if not table:
        return key
    return f"{table} {key}" if table.startswith("[") else f"[{table}] {key}"


def _check_keys(table: str, data: dict, allowed) -> None:
    for key in data:
        if key not in allowed:
            near = difflib.get_close_matches(key, list(allowed), n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else f"; allowed: {', '.join(sorted(allowed))}"
            raise SceneError(f"unknown key {_where(table, key)}{hint}")


def _number(table, key, value, *, low=None, high=None, low_open=False, integer=False):
    ok_type = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok_type:
        kind = "an integer" if integer else "a number"
        raise SceneError(f"{_where(table, key)} = {value!r}: must be {kind}")
    if not math.isfinite(value):
        raise SceneError(f"{_where(table, key)} = {value!r}: must be finite")
    if low is not None and (value <= low if low_open else value < low):
        raise SceneError(f"{_where(table, key)} = {value!r}: must be {'>' if low_open else '>='} {low}")
    if high is not None and value > high:
        raise SceneError(f"{_where(table, key)} = {value!r}: must be <= {high}")
    return value


def _vector(table, key, value, dim=None):
    if not isinstance(value, list) or not value or not all(
            isinstance(c, (int, float)) and not isinstance(c, bool) for c in value):
        raise SceneError(f"{_where(table, key)} = {value!r}: must be a list of numbers")
    if any(not math.isfinite(c) for c in value):
        raise SceneError(f"{_where(table, key)} = {value!r}: must be finite")
    if dim is not None and len(value) != dim:
        raise SceneError(f"{_where(table, key)} = {value!r}: must have {dim} components "
                         f"(the domain is {dim}D)")
    return tuple(float(c) for c in value)


def _table(data, name, required=False):
    value = data.get(name, {})
    if name not in data and required:
        raise SceneError(f"missing table [{name}]")
    if not isinstance(value, dict):
        raise SceneError(f"{name} must be a table ([{name}])")
    return value


# ---------------------------------------------------------------------------- parsing

def load_scene(path: str | Path, overrides=None) -> Scene:
    """Read and validate a scene file; ``overrides`` are ``KEY=VALUE`` strings (``--set``)
    applied to the file's data before validation (see ``apply_overrides``)."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise SceneError(f"cannot read scene file {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise SceneError(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise SceneError(f"{path}: nested too deeply to be a scene") from None
    overrides = tuple(overrides or ())
    scene = parse_scene(apply_overrides(data, overrides), base=path.parent)
    scene.overrides = overrides
    return scene


def parse_scene(data: dict, base: str | Path | None = None) -> Scene:
    """Validate scene data (a parsed TOML file) into a ``Scene``; ``base``: the folder that
    relative mesh ``file`` paths start from (the scene file's; default the working folder)."""
    _check_keys("", data, {"version", "domain", "material", "time", "particles", "solver",
                           "sand", "collider", "body", "emitter", "output"})
    version = data.get("version", SCHEMA_VERSION)
    if version != SCHEMA_VERSION:
        raise SceneError(f"version = {version!r}: this sandflow reads scene version {SCHEMA_VERSION}")

    dom = _table(data, "domain", required=True)
    _check_keys("domain", dom, {"size", "cell_size", "gravity"})
    if "size" not in dom:
        raise SceneError("missing key [domain] size")
    size = _vector("domain", "size", dom["size"])
    if len(size) not in (2, 3):
        raise SceneError(f"[domain] size = {dom['size']!r}: must have 2 (2D) or 3 (3D) components")
    if any(c <= 0 for c in size):
        raise SceneError(f"[domain] size = {dom['size']!r}: every component must be > 0")
    dim = len(size)
    if "cell_size" not in dom:
        raise SceneError("missing key [domain] cell_size")
    h = float(_number("domain", "cell_size", dom["cell_size"], low=0, low_open=True))
    shape = [round(c / h) for c in size]
    if any(abs(n * h - c) > 1e-6 * c for n, c in zip(shape, size)):
        raise SceneError(f"[domain] cell_size = {h}: must divide every component of size {list(size)}")
    if min(shape) < 4 or math.prod(shape) > MAX_CELLS:
        raise SceneError(f"[domain] cell_size = {h}: gives a grid of {shape} cells; need at least 4 "
                         f"per axis and at most {MAX_CELLS:,} in all")
    gravity = _vector("domain", "gravity", dom.get("gravity", [0.0] * (dim - 1) + [-9.81]), dim)

    # the solver first: the friction_angle calibration depends on its flip_ratio
    settings = _parse_solver(_table(data, "solver"))

    mat = _table(data, "material")
    _check_keys("material", mat, {"density", "alpha", "friction_angle", "yield",
                                  "wall_friction"})
    density = float(_number("material", "density", mat.get("density", 1600.0), low=0, low_open=True))
    yield_set = mat.get("yield", Material.yield_set)
    if yield_set not in Material.YIELD_SETS:
        raise SceneError(f"[material] yield = {yield_set!r}: must be one of "
                         + ", ".join(f'"{y}"' for y in Material.YIELD_SETS))
    yield_set = YieldSet(yield_set)
    if "alpha" in mat and "friction_angle" in mat:
        raise SceneError("[material] alpha and friction_angle: give one of them, not both")
    if "friction_angle" in mat:
        if yield_set == YieldSet.CONE:
            angle = _number("material", "friction_angle", mat["friction_angle"], low=0,
                            high=80)
            alpha = Material.alpha_for_friction_angle(angle)
        else:
            angle = _number("material", "friction_angle", mat["friction_angle"], low=0, high=80)
            try:
                alpha = Material.alpha_for_pile_angle(angle, settings.flip_ratio, dim=dim)
            except CalibrationRangeError as exc:
                raise SceneError(str(exc)) from None
    else:
        alpha = float(_number("material", "alpha", mat.get("alpha", 0.5), low=0, high=5))
    wall = mat.get("wall_friction")
    if wall is not None:
        wall = float(_number("material", "wall_friction", wall, low=0, high=10))
    material = Material(density=density, alpha=alpha, yield_set=yield_set, wall_friction=wall)

    tim = _table(data, "time", required=True)
    _check_keys("time", tim, {"end", "fps"})
    if "end" not in tim:
        raise SceneError("missing key [time] end")
    end = float(_number("time", "end", tim["end"], low=0, low_open=True))
    fps = float(_number("time", "fps", tim.get("fps", 30), low=0, low_open=True, high=10000))

    par = _table(data, "particles")
    _check_keys("particles", par, {"per_cell", "jitter", "seed"})
    per_cell = int(_number("particles", "per_cell", par.get("per_cell", 2), low=1, high=6, integer=True))
    jitter = float(_number("particles", "jitter", par.get("jitter", 0.25), low=0, high=1))
    seed = int(_number("particles", "seed", par.get("seed", 0), low=0, integer=True))

    sand = [_parse_shape_sand(i, item, size, h, base) if item.get("shape") in SHAPE_NAMES
            else _parse_sand(i, item, size) for i, item in enumerate(_array(data, "sand"))]
    emitters = [_parse_emitter(i, item, size, end, h, base)
                for i, item in enumerate(_array(data, "emitter"))]
    if not sand and not emitters:
        raise SceneError("no [[sand]] block: a scene needs at least one (or an [[emitter]])")
    colliders = [_parse_shape_collider(i, item, size, end, h, base)
                 if item.get("shape") in SHAPE_NAMES else _parse_collider(i, item, size, end)
                 for i, item in enumerate(_array(data, "collider"))]
    bodies = [_parse_body(i, item, size, density) for i, item in enumerate(_array(data, "body"))]
    output = parse_output(_table(data, "output"), dim)
    return Scene(size=size, cell_size=h, gravity=gravity, material=material, settings=settings,
                 end=end, fps=fps, per_cell=per_cell, jitter=jitter, seed=seed, sand=sand,
                 colliders=colliders, bodies=bodies, emitters=emitters, source=data,
                 output=output)


def _array(data, name):
    items = data.get(name, [])
    if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
        raise SceneError(f"{name} must be an array of tables ([[{name}]])")
    return items


CHOICES = {"flip_blend": FLIP_BLENDS, "pressure_solver": PRESSURE_SOLVERS}
"""The allowed values of the string-valued [solver] keys."""

ENUMS = {"flip_blend": FlipBlend, "pressure_solver": PressureSolver}
"""The closed set (``enum.StrEnum``) each string-valued [solver] key is parsed into."""


def _parse_solver(sol: dict) -> SolverSettings:
    allowed = {f.name: f for f in fields(SolverSettings)}
    _check_keys("solver", sol, allowed)
    limits = {"flip_ratio": (0, 1), "cfl": (0, 2), "max_dt": (0, 1), "max_correction": (0, 1),
              "density_relaxation": (0, 2),
              "flip_time": (0, 10), "flip_loose_phi": (0, 1.2), "friction_flux_stop": (0, 1),
              "friction_step_start": (0, 100), "friction_step_share": (0, 1)}
    kwargs = {}
    for key, value in sol.items():
        default = allowed[key].default
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise SceneError(f"[solver] {key} = {value!r}: must be true or false")
            kwargs[key] = value
        elif isinstance(default, str):
            choices = CHOICES[key]
            if value not in choices:
                raise SceneError(f"[solver] {key} = {value!r}: must be one of "
                                 + ", ".join(f'"{c}"' for c in choices))
            kwargs[key] = ENUMS[key](value)
        elif isinstance(default, int):
            kwargs[key] = int(_number("solver", key, value, low=1, integer=True))
        else:
            lo, hi = limits.get(key, (0, None))
            kwargs[key] = float(_number("solver", key, value, low=lo, high=hi,
                                        low_open=key not in ("flip_ratio", "staggered_inner_reduction",
                                                               "pressure_overfill",
                                                               "flip_loose_phi",
                                                               "friction_flux_stop",
                                                               "friction_inner_tol")))
    return SolverSettings(**kwargs)


def _inside(table, key, point, size):
    if any(c < 0 or c > s for c, s in zip(point, size)):
        raise SceneError(f"{table} {key} = {list(point)}: outside the domain [0, {list(size)}]")


def _parse_sand(i, item, size, table=None):
    """[[sand]] (or, with ``table``, another entry with a sand block's shape keys)."""
    table = table or f"[[sand]] #{i + 1}"
    dim = len(size)
    shape = item.get("shape")
    common = {"shape", "velocity"}
    if shape == "box":
        _check_keys(table, item, common | {"min", "max"})
        for k in ("min", "max"):
            if k not in item:
                raise SceneError(f"missing key {table} {k}")
        lo, hi = _vector(table, "min", item["min"], dim), _vector(table, "max", item["max"], dim)
        if any(a >= b for a, b in zip(lo, hi)):
            raise SceneError(f"{table} min = {list(lo)}, max = {list(hi)}: need min < max on every axis")
        _inside(table, "min", lo, size)
        _inside(table, "max", hi, size)
        out = {"shape": Shape.BOX, "min": lo, "max": hi}
    elif shape == "sphere":
        _check_keys(table, item, common | {"center", "radius"})
        for k in ("center", "radius"):
            if k not in item:
                raise SceneError(f"missing key {table} {k}")
        c = _vector(table, "center", item["center"], dim)
        r = float(_number(table, "radius", item["radius"], low=0, low_open=True))
        _inside(table, "center", tuple(np.subtract(c, r)), size)
        _inside(table, "center", tuple(np.add(c, r)), size)
        out = {"shape": Shape.SPHERE, "center": c, "radius": r}
    else:
        raise SceneError(f"{table} shape = {shape!r}: must be \"box\", \"sphere\", "
                         f"\"polygon\" (2D) or \"mesh\" (3D)")
    out["velocity"] = _vector(table, "velocity", item.get("velocity", [0.0] * dim), dim)
    return out


def _parse_body(i, item, size, sand_density):
    """[[body]]: a dynamic rigid body (sphere / disc, or box)."""
    table = f"[[body]] #{i + 1}"
    dim = len(size)
    shape = item.get("shape")
    common = {"shape", "center", "density", "mass", "velocity", "angular_velocity"}
    if shape == "sphere":
        _check_keys(table, item, common | {"radius"})
    elif shape == "box":
        _check_keys(table, item, common | {"size", "rotation"})
    else:
        raise SceneError(f"{table} shape = {shape!r}: must be \"sphere\" or \"box\"")
    if "center" not in item:
        raise SceneError(f"missing key {table} center")
    c = np.asarray(_vector(table, "center", item["center"], dim))
    if shape == "sphere":
        if "radius" not in item:
            raise SceneError(f"missing key {table} radius")
        radius = float(_number(table, "radius", item["radius"], low=0, low_open=True))
        volume = np.pi * radius**2 if dim == 2 else 4.0 / 3.0 * np.pi * radius**3
        half = None
    else:
        if "size" not in item:
            raise SceneError(f"missing key {table} size")
        full = np.asarray(_vector(table, "size", item["size"], dim))
        if np.any(full <= 0):
            raise SceneError(f"{table} size = {list(full)}: every component must be > 0")
        half, radius = full / 2, 0.0
        volume = float(np.prod(full))
    if ("density" in item) == ("mass" in item):
        raise SceneError(f"{table}: give exactly one of density [kg/m^3] or mass [kg]")
    if "density" in item:
        mass = float(_number(table, "density", item["density"], low=0, low_open=True)) * volume
    else:
        mass = float(_number(table, "mass", item["mass"], low=0, low_open=True))
    v = _vector(table, "velocity", item.get("velocity", [0.0] * dim), dim)
    n_ang = 1 if dim == 2 else 3
    default_w = 0.0 if dim == 2 else [0.0, 0.0, 0.0]
    w = item.get("angular_velocity", default_w)
    if dim == 2:
        w = float(_number(table, "angular_velocity", w))
    else:
        w = np.asarray(_vector(table, "angular_velocity", w, n_ang))
    if dim == 2:
        rot = np.radians(float(_number(table, "rotation", item.get("rotation", 0.0)))) if shape == "box" else 0.0
    else:
        q = item.get("rotation", [1.0, 0.0, 0.0, 0.0])
        if not (isinstance(q, list) and len(q) == 4):
            raise SceneError(f"{table} rotation = {q!r}: in 3D a quaternion [w, x, y, z]")
        rot = np.asarray(_vector(table, "rotation", q))
        if np.linalg.norm(rot) == 0:
            raise SceneError(f"{table} rotation = {q!r}: the quaternion must not be zero")
    body = RigidBody(shape, mass, c, np.asarray(v), radius=radius, half=half,
                     orientation=rot, omega=w)
    # the body's axis-aligned half-extent: the radius, or for a (rotated) box sum_b |R_ab| half_b
    reach = (np.full(dim, radius) if shape == "sphere"
             else np.abs(body.rotation()) @ np.asarray(half))
    if np.any(c - reach < 0) or np.any(c + reach > np.asarray(size)):
        lo, hi = [round(float(x), 6) for x in c - reach], [round(float(x), 6) for x in c + reach]
        raise SceneError(f"{table} center = {[float(x) for x in c]}: the body (from {lo} to {hi}) "
                         f"must lie inside the domain [0, {[float(x) for x in size]}]")
    return body


def _keyframes(table, value, dim):
    """[[t, x, y(, z)], ...], or with the orientation in every row [[t, x, y, angle_deg], ...]
    (2D) / [[t, x, y, z, qw, qx, qy, qz], ...] (3D, unit quaternions): times >= 0, strictly
    increasing."""
    axes = ", ".join("xyz"[:dim])
    turned = f"[t, {axes}, angle_deg]" if dim == 2 else f"[t, {axes}, qw, qx, qy, qz]"
    what = f"[[t, {axes}], ...] or [{turned}, ...]"
    if not isinstance(value, list) or not value:
        raise SceneError(f"{table} keyframes = {value!r}: must be a list of rows {what}")
    lengths = (dim + 1, dim + 1 + orientation_columns(dim))
    rows = []
    for row in value:
        if not isinstance(row, list) or len(row) not in lengths:
            raise SceneError(f"{table} keyframes: row {row!r} must be [t, {axes}] or {turned}"
                             f" (time [s], the centre [m] and optionally the orientation; the "
                             f"domain is {dim}D)")
        rows.append(_vector(table, "keyframes", row))
    if len({len(r) for r in rows}) > 1:
        raise SceneError(f"{table} keyframes: rows of {sorted({len(r) for r in rows})} numbers;"
                         f" give the orientation in every row or in none")
    if dim == 3 and len(rows[0]) == lengths[1]:
        for row in rows:
            _unit_quaternion(table, "keyframes", row[4:])
    times = [r[0] for r in rows]
    if times[0] < 0 or any(b <= a for a, b in zip(times, times[1:])):
        raise SceneError(f"{table} keyframes: times {times} must be >= 0 and strictly increasing")
    return tuple(rows)


def _unit_quaternion(table, key, q):
    """A quaternion [w, x, y, z] of norm 1 (within 1e-3: it is not renormalised silently)."""
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > 1e-3:
        raise SceneError(f"{_where(table, key)}: quaternion {list(q)} has norm {norm:.6g}; an "
                         f"orientation must be a unit quaternion [w, x, y, z]")


def _spin(table, item, dim):
    """(angular_velocity, pivot) of a [[collider]]: [rad/s] a number in 2D, [wx, wy, wz] in 3D;
    the pivot [m] it turns about (default: its centre). (None, None) when not given."""
    if "angular_velocity" not in item:
        if "pivot" in item:
            raise SceneError(f"{table} pivot: a pivot needs angular_velocity (the collider turns "
                             f"about it)")
        return None, None
    if "keyframes" in item:
        raise SceneError(f"{table} angular_velocity: give angular_velocity (and velocity) or "
                         f"keyframes, not both; keyframe rows carry the orientation")
    value = item["angular_velocity"]
    if dim == 2:
        w = float(_number(table, "angular_velocity", value))
    else:
        w = _vector(table, "angular_velocity", value, 3)
    pivot = _vector(table, "pivot", item["pivot"], dim) if "pivot" in item else None
    return w, pivot


def _path(table, item, dim):
    """A [[collider]]'s path keys: (keyframes, velocity, angular_velocity, pivot, whether it
    turns at a constant rate); velocity and keyframes exclude each other."""
    if "velocity" in item and "keyframes" in item:
        raise SceneError(f"{table}: give velocity or keyframes, not both")
    keyframes = _keyframes(table, item["keyframes"], dim) if "keyframes" in item else None
    velocity = _vector(table, "velocity", item["velocity"], dim) if "velocity" in item else None
    spin, pivot = _spin(table, item, dim)
    turns = spin is not None and bool(np.any(np.asarray(spin) != 0))
    return keyframes, velocity, spin, pivot, turns


def _check_path_inside(table, key, col, size, end, turns):
    """A collider that cannot be stopped must not be driven into the domain's walls. Its
    bounding box is checked where a translating path turns (piecewise linear: the extremes are
    at these times), and for a turning one also at 1000 even times over [0, end]."""
    times = list(turns)
    if col.rotates:
        times += list(np.linspace(0.0, end, 1001))
    slack = 1e-6 * max(size)        # rounding (a mesh's float32 vertices, a turned hull)
    for t in sorted(times):
        c, ext = col.centre(t), col.reach(t)
        if np.any(c - ext < -slack) or np.any(c + ext > np.asarray(size) + slack):
            raise SceneError(f"{table} {key}: at t = {t:g} s the collider (centre {c.round(6).tolist()})"
                             f" leaves the domain [0, {list(size)}]; a moving collider must stay "
                             f"inside it until [time] end = {end:g} s")


def _parse_collider(i, item, size, end):
    """[[collider]]: a static box (voxelised), or a kinematic box / sphere (moving on a
    prescribed path, or any sphere)."""
    table = f"[[collider]] #{i + 1}"
    dim = len(size)
    shape = item.get("shape")
    path_keys = {"velocity", "keyframes", "angular_velocity", "pivot"}
    if shape == "box":
        _check_keys(table, item, {"shape", "min", "max", "center", "size"} | path_keys)
    elif shape == "sphere":
        _check_keys(table, item, {"shape", "center", "radius"} | path_keys)
    else:
        raise SceneError(f"{table} shape = {shape!r}: must be \"box\", \"sphere\", "
                         f"\"polygon\" (2D) or \"mesh\" (3D)")
    keyframes, velocity, spin, pivot, turns = _path(table, item, dim)
    placed = [k for k in ("min", "max", "center") if k in item]
    if keyframes is not None and placed:
        raise SceneError(f"{table} {placed[0]}: with keyframes the keyframes place the collider; "
                         f"give only its {'size' if shape == 'box' else 'radius'}")
    half, radius = None, 0.0
    if shape == "box":
        if keyframes is None and ("min" in item or "max" in item):
            if "size" in item or "center" in item:
                raise SceneError(f"{table}: give min and max, or center and size, not both")
            for k in ("min", "max"):
                if k not in item:
                    raise SceneError(f"missing key {table} {k}")
            lo, hi = _vector(table, "min", item["min"], dim), _vector(table, "max", item["max"], dim)
            if any(a >= b for a, b in zip(lo, hi)):
                raise SceneError(f"{table} min = {list(lo)}, max = {list(hi)}: need min < max on "
                                 f"every axis")
            if (velocity is None or not any(velocity)) and not turns:
                return BoxCollider(lo, hi)             # static: voxelised
            start = tuple((a + b) / 2 for a, b in zip(lo, hi))
            half = tuple((b - a) / 2 for a, b in zip(lo, hi))
        else:
            for k in (("size",) if keyframes is not None else ("center", "size")):
                if k not in item:
                    raise SceneError(f"missing key {table} {k}")
            full = _vector(table, "size", item["size"], dim)
            if any(c <= 0 for c in full):
                raise SceneError(f"{table} size = {list(full)}: every component must be > 0")
            half = tuple(c / 2 for c in full)
            start = (keyframes[0][1:1 + dim] if keyframes is not None
                     else _vector(table, "center", item["center"], dim))
            if keyframes is None and (velocity is None or not any(velocity)) and not turns:
                return BoxCollider(tuple(c - h for c, h in zip(start, half)),
                                   tuple(c + h for c, h in zip(start, half)))
    else:
        need = ("radius",) if keyframes is not None else ("center", "radius")
        for k in need:
            if k not in item:
                raise SceneError(f"missing key {table} {k}")
        radius = float(_number(table, "radius", item["radius"], low=0, low_open=True))
        start = (keyframes[0][1:1 + dim] if keyframes is not None
                 else _vector(table, "center", item["center"], dim))
    col = MovingCollider(shape, tuple(start), half=half, radius=radius, velocity=velocity,
                         keyframes=keyframes, angular_velocity=spin, pivot=pivot)
    key = ("keyframes" if keyframes is not None else "angular_velocity" if turns
           else "velocity" if velocity else "center")
    times = [0.0, end] + ([k[0] for k in keyframes if k[0] < end] if keyframes else [])
    _check_path_inside(table, key, col, size, end, times)
    return col


# ---------------------------------------------------------------------------- [[emitter]]

def _parse_emitter(i, item, size, end, h=None, base=None):
    """[[emitter]]: a region where packed sand appears at ``rate`` between ``start`` and
    ``stop`` (``emitters``); its shape keys (and velocity) are a [[sand]] block's (box, sphere,
    polygon in 2D, mesh in 3D)."""
    table = f"[[emitter]] #{i + 1}"
    timing = {"rate", "start", "stop"}
    if item.get("shape") in SHAPE_NAMES:
        geom, record = _shape_geometry(table, item, size, h, base, extra={"velocity"} | timing)
        dim = len(size)
        velocity = _vector(table, "velocity", item.get("velocity", [0.0] * dim), dim)
        return _emitter_timing(table, item, end, ShapeRegion(geom, record), velocity)
    try:
        block = _parse_sand(i, {k: v for k, v in item.items() if k not in timing}, size, table)
    except SceneError as exc:       # a key the shape does not know may be a near miss of ours
        for key in item:
            near = difflib.get_close_matches(key, sorted(timing), n=1)
            if near and str(exc).startswith(f"unknown key {table} {key}"):
                raise SceneError(f"unknown key {table} {key} (did you mean '{near[0]}'?)") from None
        raise
    if block["shape"] == Shape.BOX:
        region = BoxRegion(block["min"], block["max"])
    else:
        region = SphereRegion(block["center"], block["radius"])
    return _emitter_timing(table, item, end, region, block["velocity"])


def _emitter_timing(table, item, end, region, velocity):
    """The [[emitter]] of ``region``: its rate, start and stop keys checked."""
    if "rate" not in item:
        raise SceneError(f"missing key {table} rate (packed sand [m^3/s; m^2/s in 2D])")
    rate = float(_number(table, "rate", item["rate"], low=0))
    start = float(_number(table, "start", item.get("start", 0.0), low=0))
    stop = float(_number(table, "stop", item.get("stop", max(end, start))))
    if stop < start:
        raise SceneError(f"{table} stop = {stop:g}: must be >= start = {start:g} [s]")
    return Emitter(region, velocity, rate, start, stop)


# ---------------------------------------------------------------------------- polygon and mesh shapes

SHAPE_NAMES = ("polygon", "mesh")
"""The ``shape`` values of [[sand]] and [[collider]] entries with a geometry of their own."""

MAX_POLYGON_VERTICES = 20_000
"""Most vertices of a polygon (all its loops)."""

PLACEMENT_KEYS = {"file", "scale", "translate", "rotation"}


def _polygon_loops(table, item):
    """The loops of ``vertices = [[x, y], ...]`` or ``loops = [[[x, y], ...], ...]``, checked
    (``polygon.check_loops``: >= 3 vertices, no crossing, area > 0)."""
    from .solver import polygon
    if ("vertices" in item) == ("loops" in item):
        raise SceneError(f"{table}: give vertices = [[x, y], ...] (one loop) or "
                         f"loops = [[[x, y], ...], ...] (several, even-odd fill), not both")
    key = "vertices" if "vertices" in item else "loops"
    raw = [item[key]] if key == "vertices" else item[key]
    if not isinstance(raw, list) or not raw:
        raise SceneError(f"{table} {key}: must be a non-empty list of loops of [x, y] points")
    if len(raw) > MAX_POLYGON_VERTICES or sum(
            len(lp) if isinstance(lp, list) else 1 for lp in raw) > MAX_POLYGON_VERTICES:
        raise SceneError(f"{table} {key}: more than {MAX_POLYGON_VERTICES} vertices")
    loops = []
    for k, lp in enumerate(raw):
        if not isinstance(lp, list) or not all(
                isinstance(p, list) and len(p) == 2 and all(
                    isinstance(c, (int, float)) and not isinstance(c, bool) for c in p)
                for p in lp):
            where = "" if key == "vertices" else f" (loop {k + 1})"
            raise SceneError(f"{table} {key}{where}: must be a list of [x, y] points [m] "
                             f"(the polygon shapes are 2D)")
        loops.append(lp)
    loops = polygon.as_loops(loops)
    problem = polygon.check_loops(loops)
    if problem:
        raise SceneError(f"{table} {key}: {problem}")
    return key, loops


def _placement(table, item):
    """scale (a number or [sx, sy, sz] > 0), rotation [w, x, y, z] (non-zero), translate [m]."""
    s = item.get("scale", 1.0)
    if isinstance(s, list):
        scale = _vector(table, "scale", s, 3)
        if any(c <= 0 for c in scale):
            raise SceneError(f"{table} scale = {s!r}: every component must be > 0")
    else:
        scale = float(_number(table, "scale", s, low=0, low_open=True))
    q = item.get("rotation", [1.0, 0.0, 0.0, 0.0])
    if not (isinstance(q, list) and len(q) == 4):
        raise SceneError(f"{table} rotation = {q!r}: a quaternion [w, x, y, z]")
    rotation = _vector(table, "rotation", q)
    if not math.hypot(*rotation) > 1e-12:
        raise SceneError(f"{table} rotation = {q!r}: the quaternion must not be zero")
    translate = _vector(table, "translate", item.get("translate", [0.0, 0.0, 0.0]), 3)
    return scale, rotation, translate


def _mesh(table, item, base):
    """Read, place and check the mesh of a ``shape = "mesh"`` entry: (vertices, triangles,
    the entry's record). The file path, relative to ``base``, is made absolute in ``item``."""
    from .meshfile import MeshFileError, read_mesh
    from .solver.mesh_geometry import closed_mesh, place
    if "file" not in item:
        raise SceneError(f"missing key {table} file")
    name = item["file"]
    if not isinstance(name, str) or not name.strip() or "\0" in name:
        raise SceneError(f"{table} file = {name!r}: must be the path of an OBJ, STL or PLY file")
    path = Path(name).expanduser()
    if not path.is_absolute():
        path = Path(base if base is not None else ".") / path
    path = path.resolve()
    scale, rotation, translate = _placement(table, item)
    try:
        V, F, digest = read_mesh(path)
    except MeshFileError as exc:
        raise SceneError(f"{table} file = {name!r}: {exc}") from None
    V, F, problem = closed_mesh(place(V, scale, rotation, translate) if np.isfinite(V).all()
                                else V, F)
    if problem:
        raise SceneError(f"{table} file = {name!r}: the mesh cannot be used: {problem}")
    item["file"] = str(path)
    record = {"file": str(path), "sha256": digest, "scale": scale, "rotation": rotation,
              "translate": translate}
    return V, F, record


def _shape_geometry(table, item, size, h, base, extra=frozenset()):
    """The ``ShapeGeometry`` of a polygon (2D) or mesh (3D) entry and its record, checked to
    lie inside the domain."""
    from .solver.shaped import ShapeGeometry
    dim = len(size)
    shape = item["shape"]
    if shape == "polygon":
        if dim != 2:
            raise SceneError(f"{table} shape = \"polygon\": polygons are 2D; in 3D use "
                             f"shape = \"mesh\"")
        _check_keys(table, item, {"shape", "vertices", "loops"} | extra)
        key, loops = _polygon_loops(table, item)
        geom = ShapeGeometry(h, loops=loops)
        record = {key: [lp.tolist() for lp in loops]}
    else:
        if dim != 3:
            raise SceneError(f"{table} shape = \"mesh\": meshes are 3D; in 2D use "
                             f"shape = \"polygon\"")
        _check_keys(table, item, {"shape"} | PLACEMENT_KEYS | extra)
        key, name = "translate", item.get("file")
        V, F, record = _mesh(table, item, base)
        geom = ShapeGeometry(h, vertices=V, triangles=F)
    lo, hi = geom.centre + geom.lo, geom.centre + geom.hi
    slack = 1e-6 * max(size)            # float32 files: 0.6 is stored as 0.60000002
    if np.any(lo < -slack) or np.any(hi > np.asarray(size) + slack):
        where = f" (file {name!r})" if shape == "mesh" else ""
        raise SceneError(f"{table} {key}: the {shape}{where} spans {lo.round(6).tolist()} to "
                         f"{hi.round(6).tolist()} m; it must lie inside the domain "
                         f"[0, {list(size)}]")
    return geom, record


def _parse_shape_sand(i, item, size, h, base):
    """[[sand]] shape = "polygon" (2D) or "mesh" (3D): the shape filled with packed sand."""
    table = f"[[sand]] #{i + 1}"
    dim = len(size)
    geom, record = _shape_geometry(table, item, size, h, base, extra={"velocity"})
    velocity = _vector(table, "velocity", item.get("velocity", [0.0] * dim), dim)
    return {"shape": Shape(item["shape"]), **record, "volume": geom.volume, "velocity": velocity,
            "geometry": geom}


def _parse_shape_collider(i, item, size, end, h, base):
    """[[collider]] shape = "polygon" (2D) or "mesh" (3D): kinematic (``ShapeCollider``), at
    rest or on a path like a box collider's: velocity and / or angular_velocity about pivot, or
    keyframes (with an orientation per row, or none), moving its centre (the centre of its
    bounding box as placed) and turning it about that centre."""
    from .solver.shaped import ShapeCollider
    table = f"[[collider]] #{i + 1}"
    dim = len(size)
    geom, record = _shape_geometry(table, item, size, h, base,
                                   extra={"velocity", "keyframes", "angular_velocity", "pivot"})
    keyframes, velocity, spin, pivot, turns = _path(table, item, dim)
    start = tuple(keyframes[0][1:1 + dim]) if keyframes is not None else tuple(geom.centre)
    col = ShapeCollider(item["shape"], start, velocity=velocity, keyframes=keyframes,
                        angular_velocity=spin, pivot=pivot, geometry=geom, description=record)
    key = ("keyframes" if keyframes is not None else "angular_velocity" if turns
           else "velocity" if velocity else "vertices")
    times = [0.0, end] + ([k[0] for k in keyframes if k[0] < end] if keyframes else [])
    if keyframes is not None or col.moves:      # a static one was checked with its geometry
        _check_path_inside(table, key, col, size, end, times)
    return col


# ---------------------------------------------------------------------------- [output]

FORMATS = ("npz", "ply", "vtk", "usd")
"""Frame formats of ``[output] formats``: npz (always written: the contract), ply, vtk (.vtp),
usd (one stage for the run, sand.usdc; needs usd-core)."""
GRAIN_FIELDS = ("radius", "source", "pressure", "phi", "stress", "yield_ratio")
"""Per-grain arrays of ``[output] fields``, added to the npz frames (and to every export):
radius [m], source ([[sand]] index), and the grid's pressure [Pa], phi [-], deviatoric stress
(N, d, d) [Pa] and yield ratio |s| / (mu p) [-] at the grains (``solver.fields``)."""
COLORS = ("speed", "height", "vx", "vy", "vz", "sand")
"""Particle colourings of ``[output] color`` and ``sandflow render --color``."""


@dataclass
class OutputOptions:
    """The ``[output]`` table: what a run writes besides its npz frames, and how it is rendered.

    formats: frame formats written at every frame ("npz" always included).
    color: default particle colouring of ``sandflow render``.
    resolution: (width, height) of rendered images [pixels], or None for the default.
    camera: 3D only: {"position": (x, y, z), "target": (x, y, z), "fov": degrees} or None for
        the default view.
    fields: per-grain arrays (GRAIN_FIELDS) added to the frames, in GRAIN_FIELDS order.
    grid: write the grid's cell fields (pressure, phi, velocity, stress) as VTK ImageData.
    forces: write the sand's force and torque on the walls, colliders and bodies per frame.
    """

    formats: tuple[str, ...] = ("npz",)
    color: str = "speed"
    resolution: tuple[int, int] | None = None
    camera: dict | None = None
    fields: tuple[str, ...] = ()
    grid: bool = False
    forces: bool = False


def _choices(key: str, value, allowed, what: str) -> list:
    """[output] ``key``: a list of strings from ``allowed`` (``what``: "format", "field")."""
    if not isinstance(value, list) or not all(isinstance(f, str) for f in value):
        raise SceneError(f"[output] {key} = {value!r}: must be a list of strings from "
                         f"{list(allowed)}")
    for f in value:
        if f not in allowed:
            raise SceneError(f"[output] {key} = {value!r}: unknown {what} {f!r}; allowed: "
                             f"{', '.join(allowed)}")
    return value


def parse_output(out: dict, dim: int) -> OutputOptions:
    _check_keys("output", out, {"formats", "color", "resolution", "camera", "fields", "grid",
                                "forces"})
    opts = OutputOptions()
    for key in ("grid", "forces"):
        if key in out:
            if not isinstance(out[key], bool):
                raise SceneError(f"[output] {key} = {out[key]!r}: must be true or false")
            setattr(opts, key, out[key])
    if "fields" in out:
        value = _choices("fields", out["fields"], GRAIN_FIELDS, "field")
        opts.fields = tuple(f for f in GRAIN_FIELDS if f in value)
    if "formats" in out:
        value = _choices("formats", out["formats"], FORMATS, "format")
        opts.formats = tuple(f for f in FORMATS if f == "npz" or f in value)
    if "color" in out:
        value = out["color"]
        allowed = [c for c in COLORS if c != "vz" or dim == 3]
        if value not in allowed:
            raise SceneError(f"[output] color = {value!r}: must be one of {', '.join(allowed)}")
        opts.color = value
    if "resolution" in out:
        value = out["resolution"]
        if (not isinstance(value, list) or len(value) != 2
                or not all(isinstance(c, int) and not isinstance(c, bool) for c in value)
                or not all(16 <= c <= 8192 for c in value)):
            raise SceneError(f"[output] resolution = {value!r}: must be [width, height], integers "
                             f"from 16 to 8192 [pixels]")
        opts.resolution = (value[0], value[1])
    if "camera" in out:
        cam = out["camera"]
        if dim != 3:
            raise SceneError("[output] camera: only 3D scenes have a camera (2D renders show the "
                             "whole domain)")
        if not isinstance(cam, dict):
            raise SceneError(f"[output] camera = {cam!r}: must be a table "
                             f"{{position = [x, y, z], target = [x, y, z], fov = degrees}}")
        _check_keys("[output] camera", cam, {"position", "target", "fov"})
        for k in ("position", "target"):
            if k not in cam:
                raise SceneError(f"missing key [output] camera {k}")
        pos = _vector("[output] camera", "position", cam["position"], 3)
        tgt = _vector("[output] camera", "target", cam["target"], 3)
        if pos == tgt:
            raise SceneError(f"[output] camera position = {list(pos)}: must differ from target")
        fov = float(_number("[output] camera", "fov", cam.get("fov", 40.0), low=0, low_open=True,
                            high=170))
        opts.camera = {"position": pos, "target": tgt, "fov": fov}
    return opts


# ---------------------------------------------------------------------------- --set overrides

def _toml_value(key: str, text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    except RecursionError:
        raise SceneError(f"--set {key}=...: nested too deeply") from None
    if text and all(c.isalnum() or c in "_-" for c in text) and not text[0].isdigit() \
            and text[0] not in "-+":
        return text                     # a bare word: a string, e.g. --set output.color=height
    raise SceneError(f"--set {key}={text}: not a TOML value (allowed: a number, true/false, "
                     f"\"text\", [a, list] or {{an = inline table}})")


def apply_overrides(data: dict, overrides) -> dict:
    """A copy of the scene data with ``KEY=VALUE`` overrides applied (``--set``).

    KEY is a dotted path: ``material.alpha``, ``domain.size``, ``sand.1.velocity`` (blocks of an
    array of tables are numbered from 1, as in error messages), ``domain.size.2`` (one component).
    VALUE is a TOML value (``0.7``, ``[1, 0.5]``, ``"box"``, ``true``, ``{fov = 30, ...}``); a
    bare word is taken as a string. Missing tables are created; validation happens afterwards,
    exactly as for the file."""
    data = copy.deepcopy(data)
    for item in overrides:
        key, sep, text = str(item).partition("=")
        key, text = key.strip(), text.strip()
        parts = key.split(".")
        if not sep or not key or not all(parts):
            raise SceneError(f"--set {item!r}: must be KEY=VALUE with a dotted KEY, "
                             f"e.g. --set material.alpha=0.7")
        value = _toml_value(key, text)
        node = data
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(parts[:depth]) or "the scene"
            if isinstance(node, list):
                n = len(node)
                if not part.isdigit() or not 1 <= int(part) <= n:
                    raise SceneError(f"--set {key}: {where} has {n} entries, numbered 1 to {n}; "
                                     f"got {part!r}")
                if last:
                    node[int(part) - 1] = value
                else:
                    node = node[int(part) - 1]
            elif isinstance(node, dict):
                if last:
                    node[part] = value
                else:
                    node = node.setdefault(part, {})
            else:
                raise SceneError(f"--set {key}: {where} = {node!r} is a value, not a table")
    return data
