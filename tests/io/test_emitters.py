"""Issue 17 in runs: particle ids, emitters (rate, window, ids that continue, a resumed run
bitwise equal with an emitter running) and rotating colliders (grains stay out of the turned
shape and are carried round with it; frames record the orientation)."""
import numpy as np
import pytest

import sandflow.simulation as simulation
from sandflow.io.checkpoint import load_checkpoint
from sandflow.scene import load_scene
from sandflow.solver.bodies import Shape
from sandflow.solver.kinematics import slerp

POUR = """
[domain]
size = [0.4, 0.4]
cell_size = 0.02

[time]
end = 0.3
fps = 20

[[sand]]
shape = "box"
min = [0.0, 0.0]
max = [0.4, 0.06]

[[emitter]]
shape = "box"
min = [0.14, 0.26]
max = [0.26, 0.34]
velocity = [0.0, -0.5]
rate = 0.04
start = 0.05
stop = 0.2
"""

SITE = 0.01 ** 2          # a grain's packed area [m^2]: (h / per_cell)^2


def frames(out):
    paths = sorted((out / "frames").glob("*.npz"))
    return [dict(np.load(p)) for p in paths]


@pytest.fixture(scope="module")
def pour(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pour")
    (tmp / "pour.toml").write_text(POUR)
    scene = load_scene(tmp / "pour.toml")
    simulation.run(scene, tmp / "run", progress=False)
    return scene, tmp / "run"


def test_ids_are_stable_and_emitted_grains_number_on(pour):
    scene, out = pour
    fr = frames(out)
    n0 = len(fr[0]["x"])
    assert fr[0]["id"].dtype == np.int64 and np.array_equal(fr[0]["id"], np.arange(n0))
    counts = [len(f["x"]) for f in fr]
    assert counts == sorted(counts) and counts[-1] > n0
    for f in fr:
        assert len(f["id"]) == len(f["x"]) == len(f["v"])
        assert np.array_equal(f["id"], np.arange(len(f["x"])))    # rows keep their grain
    # a grain keeps its row and id: the resting bed's grains barely move between frames, and
    # the grains emitted by a frame are in the next at the same rows
    for a, b in zip(fr, fr[1:]):
        assert np.abs(b["x"][:n0] - a["x"][:n0]).max() < 0.01
        n = len(a["x"])
        assert np.abs(b["x"][n0:n] - a["x"][n0:n]).max(initial=0) < 0.1


def test_emitter_delivers_rate_times_duration(pour):
    scene, out = pour
    fr = frames(out)
    n0 = len(fr[0]["x"])
    t = np.array([float(f["t"]) for f in fr])
    emitted = np.array([len(f["x"]) for f in fr]) - n0
    assert emitted[t <= 0.05].max() == 0                      # nothing before start
    expect = 0.04 * (0.2 - 0.05) / SITE                       # 60 grains
    after = emitted[t >= 0.2]
    assert np.all(after == after[0])                           # nothing after stop
    assert abs(after[0] - expect) <= 0.03 * expect
    mid = emitted[np.argmin(np.abs(t - 0.15))]
    assert abs(mid - 0.04 * 0.1 / SITE) <= 0.03 * expect      # at the rate on the way
    # new grains start in the region with the emitter's velocity, and fall out of it
    first = fr[2]
    new = slice(n0, None)
    assert len(first["x"][new]) > 0
    assert np.all(first["x"][new][:, 1] > 0.2)
    assert len(fr[-1]["x"]) == n0 + after[0] and fr[-1]["x"][n0:, 1].max() < 0.26
    assert simulation.estimate_resources(scene).particles >= n0 + after[0]


class StopAfter:
    """A stop event set after ``n`` of its checks (one per step)."""

    def __init__(self, n):
        self.n = n

    def is_set(self):
        self.n -= 1
        return self.n < 0


def test_resume_with_an_emitter_running_is_bitwise(pour, tmp_path):
    scene, ref = pour
    out = tmp_path / "run"
    with pytest.raises(simulation.Interrupted):
        simulation.run(scene, out, progress=False, stop=StopAfter(14))
    ck = load_checkpoint(out)
    assert 0 < ck.state.emitted[0] < 60 and ck.state.t < 0.2     # stopped while emitting
    simulation.run(scene, out, progress=False, resume=True)
    fa, fb = frames(ref), frames(out)
    assert len(fa) == len(fb)
    for a, b in zip(fa, fb):
        assert sorted(a) == sorted(b)
        for key in a:
            assert np.array_equal(a[key], b[key]), key
    sa, sb = load_checkpoint(ref).state, load_checkpoint(out).state
    for key in ("x", "v", "m", "id", "emitted"):
        assert np.array_equal(getattr(sa, key), getattr(sb, key)), key


PADDLE = """
[domain]
size = [0.4, 0.4]
cell_size = 0.02

[time]
end = 0.3
fps = 10

[[sand]]
shape = "box"
min = [0.0, 0.0]
max = [0.4, 0.12]

[[collider]]
shape = "box"
center = [0.2, 0.18]
size = [0.28, 0.04]
angular_velocity = -4.0
"""


def test_a_turning_paddle_carries_the_sand_round_and_keeps_it_out(tmp_path):
    (tmp_path / "p.toml").write_text(PADDLE)
    scene = load_scene(tmp_path / "p.toml")
    col = scene.colliders[0]
    assert col.rotates
    simulation.run(scene, tmp_path / "run", progress=False)
    h = 0.02
    carried = []
    for f in frames(tmp_path / "run"):
        t = float(f["t"])
        assert f["collider_q"].shape == (1,) and f["collider_q"][0] == pytest.approx(-4.0 * t)
        body = col.body(t, 0.0)
        x = f["x"].astype(float)
        sd = body.signed_distance(x)
        assert sd.min() > -h / 2, t
        near = sd < h
        if near.sum() >= 5:
            r = x[near] - body.x
            rigid = -4.0 * np.stack([-r[:, 1], r[:, 0]], axis=1)
            carried.append(np.mean(np.sum(f["v"][near] * rigid, axis=1)))
    assert len(carried) >= 2 and min(carried) > 0     # the grains it touches move its way


def test_keyframed_turning_box_and_an_emitter_in_3d(tmp_path):
    text = """
[domain]
size = [0.24, 0.24, 0.24]
cell_size = 0.04
[time]
end = 0.1
fps = 20
[[sand]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.24, 0.24, 0.04]
[[collider]]
shape = "box"
size = [0.12, 0.04, 0.02]
keyframes = [[0.0, 0.12, 0.12, 0.1, 1.0, 0.0, 0.0, 0.0],
             [0.1, 0.12, 0.12, 0.1, 0.70710678, 0.0, 0.70710678, 0.0]]
[[emitter]]
shape = "sphere"
center = [0.12, 0.12, 0.18]
radius = 0.04
rate = 0.002
velocity = [0.0, 0.0, -0.3]
"""
    (tmp_path / "k.toml").write_text(text)
    scene = load_scene(tmp_path / "k.toml")
    simulation.run(scene, tmp_path / "run", progress=False)
    fr = frames(tmp_path / "run")
    col = scene.colliders[0]
    q1 = np.array([0.70710678, 0, 0.70710678, 0]) / np.linalg.norm([0.70710678, 0.70710678])
    for f in fr:
        t = float(f["t"])
        assert np.allclose(f["collider_q"][0], slerp([1, 0, 0, 0], q1, t / 0.1), atol=1e-12)
        assert col.body(t, 0.0).signed_distance(f["x"].astype(float)).min() > -0.02
    emitted = len(fr[-1]["x"]) - len(fr[0]["x"])
    assert emitted == int(0.002 * 0.1 / 0.02 ** 3 + 1e-9)          # 25 grains
    assert np.array_equal(fr[-1]["id"], np.arange(len(fr[-1]["x"])))


@pytest.mark.parametrize("dim", [2, 3])
def test_polygon_and_mesh_emitters_deliver_their_rate_from_inside_their_shape(dim):
    """[[emitter]] shape = "polygon" (2D) / "mesh" (3D): every site lies inside the shape (2D:
    the exact even-odd test; 3D: the mesh's signed-distance grid, accurate to 0.033 cells
    near the surface, below 0.1 cell), and the sand delivered over [start, stop] is rate x
    duration within 3%. Measured: 0.002 m^2 of 0.002 (2D), 1.0e-4 m^3 of 1.0e-4 (3D)."""
    from pathlib import Path
    from sandflow.scene import parse_scene
    from sandflow.simulation import advance, build
    if dim == 3:
        mesh = Path(__file__).resolve().parents[2] / "scenes/meshes/sand_block.stl"
        em = {"shape": "mesh", "file": str(mesh), "scale": 0.8, "translate": [0.15, 0.15, 0.2],
              "rate": 0.0005, "stop": 0.2, "velocity": [0.0, 0.0, -0.3]}
    else:
        em = {"shape": "polygon", "vertices": [[0.1, 0.2], [0.2, 0.2], [0.15, 0.26]],
              "rate": 0.01, "stop": 0.2}
    scene = parse_scene({"domain": {"size": [0.3] * dim, "cell_size": 0.02},
                         "time": {"end": 0.3}, "emitter": [em]})
    model, state = build(scene)
    emitter = model.emitters[0]
    geom = emitter.region.geometry
    sites = emitter.sites(model.seeding.spacing)
    assert len(sites) > 0
    if dim == 2:
        from sandflow.solver import polygon
        assert polygon.inside(geom.loops, sites - geom.centre).all()
    else:
        assert (geom.signed_distance(sites - geom.centre) < 0.1 * 0.02).all()
    advance(model, state, 0.3)
    delivered = state.count * model.seeding.spacing ** dim
    assert abs(delivered - em["rate"] * 0.2) <= 0.03 * em["rate"] * 0.2, delivered
