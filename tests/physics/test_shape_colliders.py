"""Polygon and mesh colliders (issue 17): over a pour onto them, static or moving, no grain ends
a step inside one (signed distance > -h/2), in 2D and 3D; and a static one holds sand."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from sandflow.scene import parse_scene
from sandflow.simulation import advance, build

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("make_meshes", ROOT / "scenes/meshes/make_meshes.py")
meshes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(meshes)


def _worst_depth(scene, t_end):
    """Run the scene to t_end; the deepest a grain is inside a collider at the end of any step
    (max of -sdf over grains and steps) [m], and the final state."""
    model, state = build(scene)
    worst = [-np.inf]

    def check(_stats):
        for body in model.kinematic_bodies(state.t, 0.0):
            worst[0] = max(worst[0], float(-body.signed_distance(state.x).min()))

    check(None)
    advance(model, state, t_end, on_step=check)
    return worst[0], model, state


def _gap(model, state):
    """The closest a grain is to the (first) collider at the end [m]."""
    return float(model.kinematic_bodies(state.t, 0.0)[0].signed_distance(state.x).min())


V_SHAPE = [[0.02, 0.16], [0.15, 0.04], [0.28, 0.16], [0.28, 0.20], [0.15, 0.08], [0.02, 0.20]]


@pytest.mark.parametrize("moving", [False, True], ids=["static", "moving"])
def test_2d_pour_onto_a_polygon_leaves_no_grain_inside(moving):
    col = {"shape": "polygon", "vertices": V_SHAPE}
    if moving:
        col["velocity"] = [0.0, 0.15]
    scene = parse_scene({"domain": {"size": [0.3, 0.3], "cell_size": 0.01},
                         "time": {"end": 0.1},
                         "sand": [{"shape": "box", "min": [0.1, 0.17], "max": [0.2, 0.23]}],
                         "collider": [col]})
    depth, model, state = _worst_depth(scene, 0.1)
    assert depth < 0.5 * 0.01
    assert _gap(model, state) < 0.01                   # the sand rests on it
    # the sand lies in the V: above its lower edge, none fell through to the floor
    assert state.x[:, 1].min() > 0.06
    if moving:                          # the V lifted it by about 0.15 m/s x 0.1 s
        assert np.median(state.x[:, 1]) > 0.14


@pytest.mark.parametrize("moving", [False, True], ids=["static", "moving"])
def test_3d_pour_onto_a_mesh_leaves_no_grain_inside(tmp_path, moving):
    V, F = meshes.sphere(0.05, 16)
    meshes.write_stl(tmp_path / "ball.stl", V, F)
    col = {"shape": "mesh", "file": "ball.stl", "translate": [0.1, 0.1, 0.06]}
    if moving:
        col["velocity"] = [0.2, 0.0, 0.0]
        col["translate"] = [0.07, 0.1, 0.06]
    scene = parse_scene({"domain": {"size": [0.2, 0.2, 0.2], "cell_size": 0.02},
                         "time": {"end": 0.08},
                         "sand": [{"shape": "box", "min": [0.06, 0.06, 0.12],
                                   "max": [0.14, 0.14, 0.18]}],
                         "collider": [col]}, base=tmp_path)
    depth, model, state = _worst_depth(scene, 0.08)
    assert depth < 0.5 * 0.02
    assert _gap(model, state) < 0.02                   # the sand reached it
    assert len(state.x) > 100


def _circle(c, r, n, start=0.0, stop=2 * np.pi, closed=True):
    a = np.linspace(start, stop, n, endpoint=not closed)
    return [[float(c[0] + r * np.cos(t)), float(c[1] + r * np.sin(t))] for t in a]


def test_a_turning_polygon_drum_carries_its_bed_round_and_keeps_every_grain():
    """A 2D drum (a polygon ring, 48 sides, inner radius 0.2 m, 3 cells thick) turning
    counter-clockwise at 3 rad/s about its centre, its lower half filled with sand (alpha 0.5):
    the drum's bottom moves towards +x, so the bed is carried up on the +x side and its free
    surface tilts up towards +x; no grain leaves the drum (every one stays inside the inner
    radius plus half a cell), and the drum is on its path at the end (turned by w t).
    Measured: surface slope 43.9 deg (-0.2 with the drum at rest), farthest grain 0.1999 m from
    the centre."""
    c, r_in, r_out, w, h, end = (0.25, 0.25), 0.2, 0.23, 3.0, 0.01, 0.8
    ring = {"shape": "polygon", "loops": [_circle(c, r_out, 48), _circle(c, r_in, 48)],
            "angular_velocity": w}
    bed = {"shape": "polygon",
           "vertices": _circle(c, r_in - 0.01, 25, np.pi, 2 * np.pi, closed=False)}
    scene = parse_scene({"domain": {"size": [0.5, 0.5], "cell_size": h},
                         "material": {"alpha": 0.5}, "time": {"end": end},
                         "sand": [bed], "collider": [ring]})
    model, state = build(scene)
    advance(model, state, end)
    rel = state.x - np.asarray(c)
    assert np.linalg.norm(rel, axis=1).max() < r_in + 0.5 * h
    # the free surface: the highest grain per column over the middle of the drum
    cols = np.floor(rel[:, 0] / h).astype(int)
    xs, tops = [], []
    for k in range(-10, 10):
        sel = cols == k
        if sel.sum() >= 4:
            xs.append((k + 0.5) * h)
            tops.append(rel[sel, 1].max())
    slope = np.degrees(np.arctan(np.polyfit(xs, tops, 1)[0]))
    assert slope > 8.0, slope
    assert np.isclose(scene.colliders[0].orientation(state.t), w * end)
