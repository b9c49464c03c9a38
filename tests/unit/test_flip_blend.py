"""The PIC/FLIP blend per step or per unit time (``SolverSettings.flip_blend``)."""
import copy
import dataclasses
import math
import tomllib

import numpy as np
import pytest

from sandflow.solver.config import SolverSettings
from sandflow.scene import parse_scene
from sandflow.simulation import build
from sandflow.solver.step import step

SCENE = """
[domain]
size = [0.2, 0.12]
cell_size = 0.02
[material]
alpha = 0.5
[time]
end = 0.1
[[sand]]
shape = "box"
min = [0.0, 0.0]
max = [0.08, 0.08]
velocity = [0.3, 0.0]
"""


@pytest.mark.parametrize("ratio", [0.5, 0.9, 0.95, 0.99])
@pytest.mark.parametrize("dt", [1e-3, 4e-3, 1 / 60])
def test_time_blend_two_half_steps_damp_as_one_step(ratio, dt):
    s = SolverSettings(flip_ratio=ratio, flip_blend="time", flip_time=0.01)
    half, full = s.flip_fraction(dt / 2), s.flip_fraction(dt)
    # the FLIP share of the velocity history left after two steps of dt/2 and one of dt
    assert half * half == pytest.approx(full, rel=1e-12)
    assert full == pytest.approx(ratio ** (dt / 0.01), rel=1e-12)
    # the damping rate (1 - r)/dt tends to -ln(ratio)/flip_time
    assert (1 - s.flip_fraction(1e-9)) / 1e-9 == pytest.approx(-math.log(ratio) / 0.01, rel=1e-6)


def test_step_blend_is_per_step_and_time_blend_meets_it_at_flip_time():
    step_mode = SolverSettings(flip_ratio=0.9, flip_blend="step")
    for dt in (1e-3, 1e-2):
        assert step_mode.flip_fraction(dt) == 0.9
    # two steps of dt/2 keep 0.81 in the per-step blend: less FLIP than one step of dt
    assert step_mode.flip_fraction(0.005) ** 2 < step_mode.flip_fraction(0.01)
    t = SolverSettings(flip_ratio=0.9, flip_blend="time", flip_time=0.004)
    assert t.flip_fraction(0.004) == pytest.approx(0.9, rel=1e-12)
    for ratio in (0.0, 1.0):        # pure PIC and pure FLIP are the same in both modes
        assert dataclasses.replace(t, flip_ratio=ratio).flip_fraction(0.001) == ratio


def test_step_applies_the_fraction_of_the_blend():
    """The step's particle velocity is r v_flip + (1 - r) v_pic with r = flip_fraction(dt):
    run one step from the same state with pure PIC, pure FLIP and the time blend."""
    model, state = build(parse_scene(tomllib.loads(SCENE)))
    rng = np.random.default_rng(0)
    state.v += 0.05 * rng.standard_normal(state.v.shape)   # a velocity the grid cannot hold
    dt = 0.004
    out = {}
    for name, settings in {
            "pic": SolverSettings(flip_ratio=0.0),
            "flip": SolverSettings(flip_ratio=1.0),
            "time": SolverSettings(flip_ratio=0.9, flip_blend="time", flip_time=0.01)}.items():
        m = dataclasses.replace(model, settings=settings)
        s = copy.deepcopy(state)
        step(m, s, dt)
        out[name] = s.v
    assert np.abs(out["flip"] - out["pic"]).max() > 1e-3    # the test can see the blend
    r = 0.9 ** (dt / 0.01)
    np.testing.assert_allclose(out["time"], r * out["flip"] + (1 - r) * out["pic"],
                               rtol=0, atol=1e-9)


def test_loose_sand_takes_pic():
    """flip_loose_phi: particles in loose sand (phi below flip_loose_phi - 0.2) take PIC."""
    model, state = build(parse_scene(tomllib.loads(SCENE)))
    rng = np.random.default_rng(1)
    state.v += 0.05 * rng.standard_normal(state.v.shape)
    x = state.x.copy()
    x[:4] = [[0.15, 0.1], [0.151, 0.1], [0.15, 0.101], [0.151, 0.101]]   # a loose clump
    state.x = x
    dt = 0.004
    out = {}
    for name, settings in {"pic": SolverSettings(flip_ratio=0.0),
                           "flip": SolverSettings(flip_ratio=0.95),
                           "loose": SolverSettings(flip_ratio=0.95, flip_loose_phi=0.9),
                           "loose_low": SolverSettings(flip_ratio=0.95, flip_loose_phi=0.5)}.items():
        m = dataclasses.replace(model, settings=settings)
        s = copy.deepcopy(state)
        step(m, s, dt)
        out[name] = s.v
    np.testing.assert_allclose(out["loose"][:4], out["pic"][:4], atol=1e-12)
    assert np.abs(out["flip"][:4] - out["pic"][:4]).max() > 1e-4
    # deep inside the block (phi near 1, above 0.5) that blend is unchanged, while the clump
    # (phi about 0.25-0.5 around it) is still PIC-ward of the plain blend
    inside = np.all((state.x > 0.03) & (state.x < 0.05), axis=1)
    assert inside.sum() >= 4
    np.testing.assert_allclose(out["loose_low"][inside], out["flip"][inside], atol=1e-12)
    assert (np.abs(out["loose_low"][:4] - out["pic"][:4]).max()
            < np.abs(out["flip"][:4] - out["pic"][:4]).max())


def test_scene_reads_the_blend_keys():
    sc = parse_scene(tomllib.loads(SCENE + '[solver]\nflip_blend = "time"\nflip_time = 0.005\n'
                                   'flip_loose_phi = 0.8\n'))
    assert sc.settings.flip_blend == "time"
    assert sc.settings.flip_time == 0.005
    assert sc.settings.flip_loose_phi == 0.8
