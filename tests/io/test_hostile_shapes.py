"""Bad polygons and mesh files (issue 17): a missing or unreadable file, an unsupported type, a
mesh that is not closed, degenerate or has NaN vertices, a polygon that crosses itself or has
fewer than 3 vertices, a shape outside the domain: a one-line SceneError naming the key (and the
file), exit status 2, before any step. A hypothesis corpus of malformed polygons and meshes
(bounded sizes) is either refused so or built and stepped; never another exception."""
from __future__ import annotations

import copy
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sandflow.cli import main
from sandflow.scene import SceneError, parse_scene
from sandflow.simulation import SimulationError, advance, build

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("make_meshes", ROOT / "scenes/meshes/make_meshes.py")
meshes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(meshes)

SCENE_2D = {"domain": {"size": [0.2, 0.2], "cell_size": 0.02}, "time": {"end": 0.01}}
SCENE_3D = {"domain": {"size": [0.2, 0.2, 0.2], "cell_size": 0.04}, "time": {"end": 0.01}}
SQUARE = [[0.05, 0.05], [0.15, 0.05], [0.15, 0.15], [0.05, 0.15]]
CUBE_V, CUBE_F = meshes.revolve([(0.0, 0.0), (0.05, 0.0), (0.05, 0.06), (0.0, 0.06)], 4)


def _scene_2d(sand=None, collider=None):
    data = copy.deepcopy(SCENE_2D)
    data["sand"] = [sand or {"shape": "box", "min": [0.0, 0.0], "max": [0.04, 0.04]}]
    if collider:
        data["collider"] = [collider]
    return data


def _scene_3d(entry, as_collider=False):
    data = copy.deepcopy(SCENE_3D)
    box = {"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.08, 0.08, 0.08]}
    data["sand"] = [box] if as_collider else [entry]
    if as_collider:
        data["collider"] = [entry]
    return data


def _refused(data, base, *words):
    with pytest.raises(SceneError) as err:
        parse_scene(data, base=base)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg
    return msg


@pytest.mark.parametrize("vertices, words", [
    ([[0.05, 0.05], [0.15, 0.15], [0.15, 0.05], [0.05, 0.15]], ["[[sand]] #1 vertices", "cross"]),
    ([[0.05, 0.05], [0.15, 0.05]], ["at least 3"]),
    ([[0.05, 0.05], [0.15, 0.05], [0.1, math.nan]], ["vertices"]),
    ([[0.05, 0.05], [0.25, 0.05], [0.1, 0.1]], ["inside the domain", "[[sand]] #1 vertices"]),
    ([[0.05, 0.05, 0.0], [0.15, 0.05, 0.0], [0.1, 0.1, 0.0]], ["[x, y]"]),
    ("square", ["must be a list of [x, y] points"]),
])
def test_bad_polygons_are_one_line_errors(vertices, words):
    _refused(_scene_2d(sand={"shape": "polygon", "vertices": vertices}), None, *words)


def test_polygon_key_errors():
    _refused(_scene_2d(collider={"shape": "polygon", "vertices": SQUARE, "loops": [SQUARE]}),
             None, "[[collider]] #1", "not both")
    _refused(_scene_2d(collider={"shape": "polygon", "vertices": SQUARE, "radius": 1}),
             None, "unknown key [[collider]] #1 radius")
    _refused(_scene_2d(collider={"shape": "polygon", "vertices": SQUARE,
                                 "velocity": [10.0, 0.0]}), None, "leaves the domain")
    _refused(_scene_3d({"shape": "polygon", "vertices": SQUARE}), None, "polygons are 2D")
    _refused(_scene_2d(sand={"shape": "mesh", "file": "x.obj"}), None, "meshes are 3D")


def _write(path: Path, V, F):
    {".obj": meshes.write_obj, ".stl": meshes.write_stl, ".ply": meshes.write_ply}[path.suffix](
        path, V, F)
    return path.name


def test_bad_mesh_files_are_one_line_errors(tmp_path):
    _bad_mesh_files(tmp_path)


def _bad_mesh_files(tmp_path):
    """Checks each bad file; returns a scene file whose collider names the one with a hole."""
    V, F = CUBE_V + 0.1, CUBE_F
    entry = {"shape": "mesh"}
    cases = []
    cases.append(({"file": "missing.obj"}, ["[[sand]] #1 file = 'missing.obj'", "cannot read"]))
    (tmp_path / "dir.obj").mkdir()
    cases.append(({"file": "dir.obj"}, ["file = 'dir.obj'"]))
    (tmp_path / "part.3ds").write_bytes(b"x")
    cases.append(({"file": "part.3ds"}, ["unsupported file type", "'part.3ds'"]))
    cases.append(({"file": _write(tmp_path / "hole.stl", V, F[1:])}, ["'hole.stl'", "not closed"]))
    flipped = F.copy()
    flipped[0] = flipped[0, ::-1]
    cases.append(({"file": _write(tmp_path / "flip.ply", V, flipped)}, ["'flip.ply'", "same way"]))
    flat = V * [1, 1, 0] + [0, 0, 0.1]
    cases.append(({"file": _write(tmp_path / "flat.obj", flat, F)}, ["'flat.obj'"]))
    (tmp_path / "nan.obj").write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                                      "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n")
    cases.append(({"file": "nan.obj"}, ["'nan.obj'", "not finite"]))
    (tmp_path / "junk.stl").write_bytes(b"\x00\x01garbage" * 7)
    cases.append(({"file": "junk.stl"}, ["'junk.stl'"]))
    cases.append(({"file": _write(tmp_path / "ok.obj", V, F), "translate": [0.2, 0, 0]},
                  ["[[sand]] #1 translate", "'ok.obj'", "inside the domain"]))
    cases.append(({"file": "ok.obj", "scale": 0}, ["[[sand]] #1 scale"]))
    cases.append(({"file": "ok.obj", "rotation": [0, 0, 0, 0]}, ["[[sand]] #1 rotation"]))
    cases.append(({"file": 3}, ["[[sand]] #1 file = 3"]))
    cases.append(({}, ["missing key [[sand]] #1 file"]))
    for extra, words in cases:
        _refused(_scene_3d({**entry, **extra}), tmp_path, *words)
    # the same through the command line: exit status 2, one line naming key and file
    scene = tmp_path / "scene.toml"
    scene.write_text('[domain]\nsize = [0.2, 0.2, 0.2]\ncell_size = 0.04\n[time]\nend = 0.01\n'
                     '[[sand]]\nshape = "box"\nmin = [0, 0, 0]\nmax = [0.08, 0.08, 0.08]\n'
                     '[[collider]]\nshape = "mesh"\nfile = "hole.stl"\n')
    return scene


def test_a_bad_mesh_exits_2_with_one_line(tmp_path, capsys):
    scene = _bad_mesh_files(tmp_path)
    assert main(["run", str(scene), "--out", str(tmp_path / "run"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "[[collider]] #1 file = 'hole.stl'" in err and "not closed" in err
    assert not (tmp_path / "run" / "frames").exists()


# ------------------------------------------------------------------------------ the corpus

def _step_if_valid(data, base):
    try:
        scene = parse_scene(data, base=base)
        model, state = build(scene)
        advance(model, state, 0.004)
    except (SceneError, SimulationError) as exc:
        assert "\n" not in str(exc)


COORD = st.one_of(st.floats(-0.05, 0.25, allow_nan=False),
                  st.sampled_from([0.0, 0.1, 0.2, math.nan, math.inf, -1e300, 1e-300]))
POINT = st.lists(COORD, min_size=2, max_size=2)
POLY_MUTATIONS = ["none", "hole", "swap", "repeat", "nan", "far", "two", "collinear",
                  "crossing loop", "random"]


@st.composite
def polygons(draw):
    """Loops: a star-shaped polygon of 3 to 9 vertices inside the domain, mutated."""
    n = draw(st.integers(3, 9))
    c = draw(st.lists(st.floats(0.06, 0.14), min_size=2, max_size=2))
    radii = draw(st.lists(st.floats(0.01, 0.05), min_size=n, max_size=n))
    t = 2 * np.pi * np.arange(n) / n
    loop = [[c[0] + r * np.cos(a), c[1] + r * np.sin(a)] for r, a in zip(radii, t)]
    loops = [loop]
    op = draw(st.sampled_from(POLY_MUTATIONS))
    k = draw(st.integers(0, n - 1))
    if op == "hole":
        loops.append([[c[0] + 0.004 * np.cos(a), c[1] + 0.004 * np.sin(a)] for a in t])
    elif op == "swap":
        loop[k], loop[(k + 2) % n] = loop[(k + 2) % n], loop[k]
    elif op == "repeat":
        loop.insert(k, list(loop[k]))
    elif op == "nan":
        loop[k][draw(st.integers(0, 1))] = draw(st.sampled_from([math.nan, math.inf]))
    elif op == "far":
        loop[k] = [draw(COORD), draw(COORD)]
    elif op == "two":
        loops[0] = loop[:2]
    elif op == "collinear":
        loops[0] = [[0.05, 0.05], [0.1, 0.1], [0.15, 0.15]]
    elif op == "crossing loop":
        loops.append([[c[0], c[1]], [c[0] + 0.06, c[1]], [c[0], c[1] + 0.06]])
    elif op == "random":
        loops = draw(st.lists(st.lists(POINT, min_size=0, max_size=8), min_size=1, max_size=3))
    return loops


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(polygons(), st.booleans())
def test_malformed_polygons_are_refused_or_run(loops, as_collider):
    entry = {"shape": "polygon", "loops": loops}
    _step_if_valid(_scene_2d(collider=entry) if as_collider else _scene_2d(sand=entry), None)


MUTATIONS = ["none", "drop", "flip", "nan", "collapse", "duplicate", "shuffle", "far",
             "truncate", "random"]


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.sampled_from(MUTATIONS), st.sampled_from([".obj", ".stl", ".ply"]),
       st.integers(0, 10_000), st.booleans())
def test_malformed_meshes_are_refused_or_run(tmp_path_factory, mutation, ext, seed, as_collider):
    rng = np.random.default_rng(seed)
    V, F = CUBE_V.copy() + 0.1, CUBE_F.copy()
    k = int(rng.integers(len(F)))
    if mutation == "drop":
        F = np.delete(F, k, axis=0)
    elif mutation == "flip":
        F[k] = F[k, ::-1]
    elif mutation == "nan":
        V[int(rng.integers(len(V))), int(rng.integers(3))] = np.nan
    elif mutation == "collapse":
        V[F[k, 0]] = V[F[k, 1]]
    elif mutation == "duplicate":
        F = np.concatenate([F, F[k:k + 1]])
    elif mutation == "shuffle":
        F = rng.permuted(F, axis=1)
    elif mutation == "far":
        V = V * float(rng.choice([1e-9, 1e3]))
    elif mutation == "random":
        V = rng.uniform(0.02, 0.18, (int(rng.integers(1, 10)), 3))
        F = rng.integers(0, len(V), (int(rng.integers(1, 14)), 3))
    path = tmp_path_factory.mktemp("m") / f"mesh{ext}"
    _write(path, V, F)
    if mutation == "truncate":
        raw = path.read_bytes()
        path.write_bytes(raw[:int(rng.integers(len(raw)))])
    entry = {"shape": "mesh", "file": path.name}
    _step_if_valid(_scene_3d(entry, as_collider), path.parent)
