"""Hostile scenes (issue 16): scene files mutated at random (wrong types, NaN and inf, huge and
tiny numbers, missing, unknown and duplicated keys, unicode, deep nesting, long arrays, shapes
outside the domain) are either run or refused with a ``SceneError`` (exit 2, one line); never
another exception, never a hang.

Property-based (hypothesis): each example mutates a valid scene, parses it, estimates its
resources, builds it and takes one step when it is small. A second property feeds arbitrary
bytes to the command line. Examples are derandomised, so a failure is reproducible."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sandflow.cli import main
from sandflow.scene import SceneError, load_scene, parse_scene
from sandflow.simulation import SimulationError, advance, build, estimate_resources

BASE_2D = {
    "domain": {"size": [0.4, 0.2], "cell_size": 0.02, "gravity": [0.0, -9.81]},
    "material": {"density": 1600.0, "alpha": 0.5},
    "time": {"end": 0.05, "fps": 40},
    "particles": {"per_cell": 2, "jitter": 0.25, "seed": 0},
    "solver": {"flip_ratio": 0.95},
    "sand": [{"shape": "box", "min": [0.0, 0.0], "max": [0.1, 0.1]},
             {"shape": "sphere", "center": [0.2, 0.1], "radius": 0.03}],
    "collider": [{"shape": "box", "min": [0.28, 0.0], "max": [0.32, 0.06]}],
    "body": [{"shape": "sphere", "center": [0.3, 0.15], "radius": 0.02, "density": 2000.0}],
    "output": {"formats": ["npz"]},
}
BASE_3D = {
    "domain": {"size": [0.2, 0.2, 0.2], "cell_size": 0.04},
    "time": {"end": 0.05},
    "sand": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.08, 0.08, 0.08]}],
    "body": [{"shape": "box", "center": [0.14, 0.14, 0.14], "size": [0.04, 0.04, 0.04],
              "density": 1000.0}],
}

SMALL = 4000
"""Cells and particles up to which an example is also built and stepped (a few ms)."""

WEIRD_NUMBERS = st.sampled_from([0, -1, 1, 2**63, -(2**63), 10**400, 0.0, -0.0, 1e-320, 1e308,
                                 -1e308, math.inf, -math.inf, math.nan, 1e-9, 1e9, 0.5, 3])
LEAVES = st.one_of(st.none(), st.booleans(), WEIRD_NUMBERS, st.integers(),
                   st.floats(allow_nan=True, allow_infinity=True),
                   st.text(max_size=20), st.sampled_from(["box", "sphere", "cone", "mesh", "",
                                                          "npz", "ply", "\u00e9\u6c99\U0001F3D6"]))
VALUES = st.recursive(LEAVES, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=12)


def _paths(node, prefix=()):
    """Every (path, container) below ``node``: dict keys and list indices."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node[:8]):        # a long list's head stands for it
            out.append(prefix + (i,))
            out += _paths(v, prefix + (i,))
    return out


def _get(node, path):
    for p in path:
        node = node[p]
    return node


@st.composite
def mutated_scenes(draw):
    data = copy.deepcopy(draw(st.sampled_from([BASE_2D, BASE_3D])))
    n = draw(st.integers(1, 4))
    for i in range(n):
        paths = _paths(data)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = _get(data, path[:-1]), path[-1]
        # a long array only as the last mutation (lists of lists of 10^4 would fill memory)
        ops = ["replace", "delete", "add", "scale", "nest"] + (["long"] if i == n - 1 else [])
        op = draw(st.sampled_from(ops))
        if op == "replace":
            parent[key] = draw(VALUES)
        elif op == "delete":
            del parent[key]
        elif op == "add" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=10))] = draw(VALUES)
        elif op == "scale" and isinstance(parent[key], (int, float)) and not isinstance(
                parent[key], bool):
            parent[key] = parent[key] * draw(st.sampled_from([-1, 0, 1e-12, 1e-3, 10, 1e6, 1e300]))
        elif op == "nest":
            value = parent[key]
            for _ in range(draw(st.integers(1, 60))):
                value = [value]
            parent[key] = value
        elif op == "long":
            parent[key] = [parent[key]] * draw(st.sampled_from([3, 100, 10_000]))
    return data


def _run_if_small(scene):
    need = estimate_resources(scene)
    assert need.cells >= 1 and need.particles >= 0 and need.memory > 0 and need.disk >= 0
    if need.cells > SMALL or need.particles > SMALL:
        return
    model, state = build(scene)
    advance(model, state, min(scene.end, 0.005))


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(mutated_scenes())
def test_a_mutated_scene_is_run_or_refused_with_a_scene_error(data):
    _run_or_refuse(data)


def _run_or_refuse(data):
    """Parse and (when small) step a scene; a SceneError or SimulationError is a refusal."""
    try:
        scene = parse_scene(data)
        _run_if_small(scene)
    except (SceneError, SimulationError):
        pass


def test_the_base_scenes_are_valid_and_run():
    for base in (BASE_2D, BASE_3D, BASE_MOTION, BASE_MOTION_3D):
        _run_if_small(parse_scene(copy.deepcopy(base)))


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.one_of(st.binary(max_size=300),
                 st.text(max_size=300).map(lambda s: s.encode("utf-8", "surrogatepass")),
                 st.sampled_from([b"[domain]\nsize = [1, 1]\nsize = [2, 2]\n",     # duplicate key
                                  b"[domain]\n[domain]\n", b"\xff\xfe[domain]", b"a" * 10_000,
                                  b"x = " + b"[" * 5000 + b"]" * 5000,
                                  b"[[sand]]\n" * 500])))
def test_arbitrary_bytes_exit_2_with_one_line(tmp_path_factory, capsys, raw):
    path = tmp_path_factory.mktemp("raw") / "scene.toml"
    path.write_bytes(raw)
    code = main(["run", str(path), "--out", str(path.parent / "run"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("sandflow: ") and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("text", ["\xe9\u6c99 = 1\n", "[domain]\nsize = [nan, 1.0]\ncell_size = 0.1\n"])
def test_unicode_and_nan_in_a_file_are_scene_errors(tmp_path, text):
    path = tmp_path / "scene.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SceneError):
        load_scene(path)


def test_a_nan_scene_never_reaches_the_solver():
    data = copy.deepcopy(BASE_2D)
    data["sand"][0]["max"] = [np.nan, 0.1]
    with pytest.raises(SceneError, match="sand"):
        parse_scene(data)


def test_a_deeply_nested_override_is_a_scene_error(tmp_path, capsys):
    from tinyrun import tiny_scene
    scene = tiny_scene(tmp_path / "tiny.toml")
    deep = "[" * 5000 + "]" * 5000
    assert main(["run", str(scene), "--out", str(tmp_path / "run"), "--quiet",
                 "--set", f"material.alpha={deep}"]) == 2
    err = capsys.readouterr().err
    assert "nested too deeply" in err and len(err.strip().splitlines()) == 1


# issue 17: turning colliders and emitters
BASE_MOTION = {
    "domain": {"size": [0.4, 0.2], "cell_size": 0.02},
    "time": {"end": 0.05},
    "sand": [{"shape": "box", "min": [0.0, 0.0], "max": [0.1, 0.06]}],
    "collider": [{"shape": "box", "center": [0.2, 0.1], "size": [0.1, 0.02],
                  "angular_velocity": 2.0, "pivot": [0.18, 0.1], "velocity": [0.1, 0.0]},
                 {"shape": "sphere", "radius": 0.02,
                  "keyframes": [[0.0, 0.32, 0.1, 0.0], [0.05, 0.33, 0.1, 30.0]]}],
    "emitter": [{"shape": "box", "min": [0.02, 0.14], "max": [0.08, 0.18], "rate": 0.01,
                 "velocity": [0.0, -0.5], "start": 0.0, "stop": 0.04}],
}
BASE_MOTION_3D = {
    "domain": {"size": [0.2, 0.2, 0.2], "cell_size": 0.04},
    "time": {"end": 0.05},
    "collider": [{"shape": "box", "size": [0.08, 0.04, 0.04],
                  "keyframes": [[0.0, 0.1, 0.1, 0.1, 1.0, 0.0, 0.0, 0.0],
                                [0.05, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0, 1.0]]}],
    "emitter": [{"shape": "sphere", "center": [0.1, 0.1, 0.14], "radius": 0.04, "rate": 0.01}],
}


@pytest.mark.parametrize("where, value, key", [
    (("collider", 0, "spin"), 1.0, "spin"),                              # unknown key
    (("collider", 0, "angular_velocity"), [1.0, 2.0], "angular_velocity"),  # 2D: a number
    (("collider", 0, "pivot"), [0.1], "pivot"),                          # wrong length
    (("collider", 1, "keyframes"), [[0.0, 0.3, 0.1, 0.0], [0.0, 0.3, 0.1, 5.0]], "keyframes"),
    (("collider", 1, "keyframes"), [[0.0, 0.3, 0.1], [0.1, 0.3, 0.1, 5.0]], "keyframes"),
    (("collider", 1, "angular_velocity"), 1.0, "angular_velocity"),      # with keyframes
    (("collider", 1, "velocity"), [1.0, 0.0], "velocity"),               # with keyframes
    (("collider", 0, "angular_velocity"), math.inf, "angular_velocity"),
    (("emitter", 0, "rate"), -1.0, "rate"),
    (("emitter", 0, "stop"), -0.01, "stop"),
    (("emitter", 0, "max"), [0.08, 0.25], "max"),                        # outside the domain
    (("emitter", 0, "min"), [0.02, 0.14, 0.0], "min"),
    (("emitter", 0, "rte"), 0.01, "rte"),
    (("emitter", 0, "shape"), "cone", "shape"),
])
def test_bad_motion_and_emitter_keys_are_one_line_scene_errors(where, value, key):
    data = copy.deepcopy(BASE_MOTION)
    _get(data, where[:-1])[where[-1]] = value
    with pytest.raises(SceneError) as err:
        parse_scene(data)
    msg = str(err.value)
    assert key in msg and "\n" not in msg, msg


def test_a_pivot_needs_angular_velocity_and_rates_and_window_are_checked():
    data = copy.deepcopy(BASE_MOTION)
    del data["collider"][0]["angular_velocity"]
    with pytest.raises(SceneError, match="pivot"):
        parse_scene(data)
    data = copy.deepcopy(BASE_MOTION)         # swept out of the domain about a low pivot
    data["collider"][0].update(angular_velocity=40.0, pivot=[0.2, 0.04])
    with pytest.raises(SceneError, match="angular_velocity: at t = .* leaves the domain"):
        parse_scene(data)
    data["collider"][0].update(angular_velocity=40.0, pivot=[0.2, 0.1])
    parse_scene(data)
    data = copy.deepcopy(BASE_MOTION)
    del data["emitter"][0]["rate"]
    with pytest.raises(SceneError, match="rate"):
        parse_scene(data)


@pytest.mark.parametrize("q, why", [([0.0, 0.0, 0.0, 0.0], "norm 0"), ([1.0, 0.0, 0.1, 0.0], "norm"),
                                    ([1.0, 0.0, 0.0], "row")])
def test_bad_keyframe_quaternions_are_scene_errors(q, why):
    data = copy.deepcopy(BASE_MOTION_3D)
    data["collider"][0]["keyframes"][1] = [0.05, 0.1, 0.1, 0.1] + q
    with pytest.raises(SceneError, match="keyframes") as err:
        parse_scene(data)
    assert why in str(err.value)


def test_a_bad_emitter_exits_2_with_one_line(tmp_path, capsys):
    path = tmp_path / "scene.toml"
    path.write_text('[domain]\nsize = [0.4, 0.2]\ncell_size = 0.02\n[time]\nend = 0.1\n'
                    '[[emitter]]\nshape = "box"\nmin = [0.1, 0.1]\nmax = [0.2, 0.3]\nrate = 0.1\n')
    assert main(["run", str(path), "--out", str(tmp_path / "run"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "[[emitter]] #1" in err and "domain" in err and len(err.strip().splitlines()) == 1


@st.composite
def mutated_motion_scenes(draw):
    data = copy.deepcopy(draw(st.sampled_from([BASE_MOTION, BASE_MOTION_3D])))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(data) if p[0] in ("collider", "emitter")]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = _get(data, path[:-1]), path[-1]
        op = draw(st.sampled_from(["replace", "delete", "scale"]))
        if op == "replace":
            parent[key] = draw(VALUES)
        elif op == "delete":
            del parent[key]
        elif isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            parent[key] = parent[key] * draw(st.sampled_from([-1, 0, 1e-12, 10, 1e6, 1e300]))
    return data


@settings(max_examples=20, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(mutated_motion_scenes())
def test_a_mutated_motion_or_emitter_scene_is_run_or_refused(data):
    _run_or_refuse(data)
