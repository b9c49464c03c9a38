"""The sand's force on the floor, the walls, a collider and a body ([output] forces): a layer at
rest pushes the floor with its weight and the side walls outward with a lateral earth pressure
between the active one and the hydrostatic; a body resting on sand feels its weight; the forces
are diagnostics (the frames are the same, bit for bit, with or without them)."""
import csv

import numpy as np
import pytest

from sandflow.io.frames import read_frame
from sandflow.scene import parse_scene
from sandflow.simulation import run

H = 0.02
PARTICLE = 1600 * H**2 / 4          # kg per unit depth (per_cell 2)
G = 9.81


def scene(forces=True, end=0.2, **extra):
    data = {"domain": {"size": [0.4, 0.16], "cell_size": H},
            "time": {"end": end, "fps": 10}, "material": {"alpha": 0.6},
            "output": {"forces": forces}}
    data.update(extra)
    return parse_scene(data)


def frames(out):
    return [read_frame(p) for p in sorted((out / "frames").glob("*.npz"))]


@pytest.fixture(scope="module")
def layer(tmp_path_factory):
    """A layer 6 cm deep across the whole floor."""
    out = tmp_path_factory.mktemp("forces") / "layer"
    run(layer_scene(), out, progress=False)
    return out


def layer_scene():
    return scene(sand=[{"shape": "box", "min": [0.0, 0.0], "max": [0.4, 0.06]}])


@pytest.fixture(scope="module")
def body_runs(tmp_path_factory):
    """A disc resting on a layer of sand, and a box collider buried in a second layer, with
    and without [output] forces."""
    tmp = tmp_path_factory.mktemp("forces_body")
    kw = dict(end=0.1, sand=[{"shape": "box", "min": [0.06, 0.0], "max": [0.26, 0.06]},
                             {"shape": "box", "min": [0.28, 0.0], "max": [0.4, 0.06]}],
              body=[{"shape": "sphere", "center": [0.16, 0.07], "radius": 0.03,
                     "density": 1000.0}],
              collider=[{"shape": "box", "min": [0.32, 0.0], "max": [0.36, 0.04]}])
    run(scene(True, **kw), tmp / "on", progress=False)
    run(scene(False, **kw), tmp / "off", progress=False)
    return tmp / "on", tmp / "off", scene(True, **kw).bodies[0].mass


def test_layer_at_rest_pushes_the_floor_with_its_weight(layer):
    fr = frames(layer)
    assert not fr[0]["wall_force"].any()                    # frame 0: no step yet
    for d in fr[1:]:
        weight = len(d["x"]) * PARTICLE * G
        # the floor: wall 2, the low side of y
        assert abs(-d["wall_force"][2, 1] / weight - 1) < 0.01, -d["wall_force"][2, 1] / weight
        assert abs(d["wall_force"][2, 0]) < 0.01 * weight
    d = fr[-1]
    # the side walls are pushed outward by K rho g H^2 / 2 with Ka < K < 1 (mu = tan 36 deg)
    phi = np.arctan(np.sqrt(1.5) * 0.6)
    ka = (1 - np.sin(phi)) / (1 + np.sin(phi))
    ref = 1600 * G * 0.06**2 / 2
    k_left, k_right = -d["wall_force"][0, 0] / ref, d["wall_force"][1, 0] / ref
    assert ka < k_left < 1 and ka < k_right < 1, (k_left, k_right)
    assert not d["wall_force"][3].any()                     # nothing reaches the top wall


def test_forces_csv_holds_the_frames_forces(layer):
    rows = list(csv.DictReader(open(layer / "forces.csv")))
    fr = frames(layer)
    assert [r["object"] for r in rows[:4]] == ["wall_x-", "wall_x+", "floor", "wall_y+"]
    assert len(rows) == 4 * len(fr)
    last = {r["object"]: r for r in rows if int(r["frame"]) == len(fr) - 1}
    assert float(last["floor"]["fy"]) == fr[-1]["wall_force"][2, 1]
    assert float(last["wall_x+"]["tz"]) == fr[-1]["wall_torque"][1]


def test_a_resumed_run_writes_the_same_forces(layer, tmp_path):
    # stopped within frame 2, resumed: the same forces.csv, the frame's partial sums kept
    from sandflow.simulation import Interrupted

    class StopAfter:
        def __init__(self, n):
            self.n = n

        def is_set(self):
            self.n -= 1
            return self.n < 0

    out = tmp_path / "run"
    with pytest.raises(Interrupted):
        run(layer_scene(), out, progress=False, stop=StopAfter(8))
    run(layer_scene(), out, progress=False, resume=True)
    assert (out / "forces.csv").read_text() == (layer / "forces.csv").read_text()
    assert np.array_equal(frames(out)[-1]["wall_force"], frames(layer)[-1]["wall_force"])


def test_body_resting_on_sand_feels_its_weight(body_runs):
    on, _, mass = body_runs
    d = frames(on)[-1]
    f = d["body_force"][0]
    assert abs(f[1] / (mass * G) - 1) < 0.02, f[1] / (mass * G)
    assert abs(f[0]) < 0.02 * mass * G
    assert abs(d["body_torque"][0]) < 0.02 * mass * G * 0.03
    # the buried collider holds at least half the sand above it (4 x 2 cm), less than the
    # whole column over it
    above = 0.04 * 0.02 * 1600 * G
    assert 0.5 * above < -d["collider_force"][0, 1] < 0.04 * 0.06 * 1600 * G
    rows = list(csv.DictReader(open(on / "forces.csv")))
    assert {r["object"] for r in rows} >= {"collider_1", "body_1", "floor"}


def test_forces_leave_the_frames_unchanged(body_runs):
    on, off, _ = body_runs
    for a, b in zip(frames(on), frames(off)):
        assert "body_force" not in b
        for key in b:
            assert np.array_equal(a[key], b[key]), key


def test_3d_layer_rests_on_the_floor_and_the_walls(tmp_path):
    # a 3 cell deep layer in a 8 x 8 cell box: the floor and the four side walls' friction
    # together carry its weight; the side walls are pushed outward
    sc = parse_scene({"domain": {"size": [0.16, 0.16, 0.12], "cell_size": H},
                      "time": {"end": 0.1, "fps": 10}, "material": {"alpha": 0.6},
                      "sand": [{"shape": "box", "min": [0, 0, 0], "max": [0.16, 0.16, 0.06]}],
                      "output": {"forces": True}})
    run(sc, tmp_path / "run", progress=False)
    d = frames(tmp_path / "run")[-1]
    weight = len(d["x"]) * 1600 * H**3 / 8 * G
    f = d["wall_force"]                         # x-, x+, y-, y+, floor, z+
    assert abs(-f[:, 2].sum() / weight - 1) < 0.01, -f[:, 2].sum() / weight
    assert -f[4, 2] > 0.8 * weight and np.all(f[:4, 2] < 0)
    assert f[0, 0] < 0 < f[1, 0] and f[2, 1] < 0 < f[3, 1]
    assert d["wall_torque"].shape == (6, 3)
