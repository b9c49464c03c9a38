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
