"""Fast versions of the validation cases (validation/repose.py, validation/lube2005_collapse.py;
report in docs/validation/README.md). The bands are the spread measured at this resolution over
jitter seeds plus a margin: they pin down the present behaviour so that a broken friction or
pressure solve fails, they are not agreement with experiments (the report has that).
"""
import math

import numpy as np
import pytest

from sandflow.solver.config import Material
from sandflow.scene import parse_scene
from sandflow.simulation import build

from .helpers import column_heights, make, run_to

H = 0.01


def _flank_angle(model, state, lo=0.2, hi=0.8):
    """Mean slope [deg] of the two flanks of a heap: line fit to the phi-weighted column heights
    between lo and hi of the crest height, contiguous from the crest (as validation.repose)."""
    heights = column_heights(model, state)
    x = (np.arange(len(heights)) + 0.5) * model.grid.cell_size
    return _flank_angle_profile(x, heights, lo, hi)


def _flank_angle_profile(x, heights, lo=0.2, hi=0.8):
    """``_flank_angle`` of a height profile ``heights`` [m] at positions ``x`` [m]."""
    smooth = np.convolve(heights, np.ones(3) / 3, mode="same")
    crest = int(np.argmax(smooth))
    top = smooth[crest]
    angles = []
    for step in (-1, 1):
        idx, i = [], crest
        while 0 <= i < len(heights) and heights[i] >= lo * top:
            if heights[i] <= hi * top:
                idx.append(i)
            i += step
        if len(idx) >= 3:
            angles.append(math.degrees(math.atan(abs(np.polyfit(x[idx], heights[idx], 1)[0]))))
    return float(np.mean(angles)) if angles else 0.0


def _release(alpha, end=1.5, yield_set=None, h=H):
    """validation/scenes/repose_2d.toml with PIC: a 0.4 m x 0.15 m block released mid-floor
    (15 cells tall at the default h = 1 cm)."""
    model, state = make((1.6, 0.3), h, [{"shape": "box", "min": [0.6, 0.0], "max": [1.0, 0.15]}],
                        alpha=alpha, solver={"flip_ratio": 0.0}, yield_set=yield_set)
    run_to(model, state, end)
    return model, state


@pytest.mark.parametrize("alpha, band", [(0.5, (23.0, 31.5)), (0.3, (14.0, 19.5))])
def test_box_pile_angle_of_released_block(alpha, band):
    """The box yield set. Measured (PIC, h = 0.01, seeds 0-3): alpha = 0.5 -> 30.3-30.6 deg,
    alpha = 0.3 -> 18.4-18.5 deg (29.3-29.9 and 17.0-17.3 with the single-pass density
    correction of before issue 13, whose left-over over-fill the pressure expanded every step).
    Theory for the implemented box would be 45 / 23.2 deg: see docs/validation/README.md."""
    angle = _flank_angle(*_release(alpha, yield_set="box"))
    assert band[0] <= angle <= band[1], angle


def test_cone_released_piles_steepen_with_alpha_and_stand_in_the_cone_band():
    """The cone (default): released piles steepen with alpha over 0.3-1.0, no saturation (the
    box levels off at 29-31 deg), and stand between atan(mu) - 1 deg and asin(mu), mu =
    sqrt(3/2) alpha, at alpha = 0.3 (h = 1 cm) and 0.5 (h = 1 and 0.5 cm).

    The rise is asserted at h = 0.5 cm (a 30-cell block), by more than 2 deg per step of alpha:
    at h = 1 cm the alpha = 0.7 block is under-resolved and stands within the scatter of alpha
    = 0.5 (33.4-34.7 against 33.8-34.0 deg over seeds and solver variants: a coin flip under
    rounding-level changes; docs/method.md, Known limitations). Measured at h = 0.5 cm (PIC,
    1.5 s; seeds 0-3, and seed 0 with max_dt 1 / 2 / 4 ms, 5 staggered passes or
    friction_step_start 0.5): alpha 0.3 19.2-19.9, 0.5 32.0-32.8, 0.7 35.8-37.1, 1.0 45.2-72.3
    deg (it only partly fails, the fit is noisy); alpha 0.7 above 0.5 by 3.6-4.5 deg in each
    run; at h = 1 cm alpha 0.3 21.4-21.5 (max_dt 4 ms 22.0; bands 20.2-21.6 / 31.5-37.8 /
    40.6-59.0 / 50.8-90). alpha = 0.7 stays below atan(mu) at both (36 deg at 0.5 cm; 42 at
    0.25 cm, validation repose_resolution), and alpha = 0.3 at 0.5 cm goes 1 deg below atan(mu)
    (the block collapses as a flow)."""
    alphas = (0.3, 0.5, 0.7, 1.0)
    fine = [_flank_angle(*_release(a, h=H / 2)) for a in alphas]
    assert all(b > a + 2.0 for a, b in zip(fine, fine[1:])), fine
    assert fine[-1] > fine[1] + 10.0, fine
    coarse = [_flank_angle(*_release(a)) for a in alphas[:2]]
    for a, angle in [(0.3, coarse[0]), (0.5, coarse[1]), (0.5, fine[1])]:
        mu = math.sqrt(1.5) * a
        assert math.degrees(math.atan(mu)) - 1.0 <= angle <= math.degrees(math.asin(mu)), \
            (a, angle, fine, coarse)


def test_friction_angle_pic_gives_the_requested_pile():
    """Material.alpha_for_pile_angle is a measured calibration (docs/validation/README.md,
    friction_angle calibration): 20 deg with PIC -> alpha 0.320 (table of c3944a8), measured
    20.4 deg for each of seeds 0-2 in the report (the mapping promises +-2.5 deg on the mean of
    three seeds)."""
    alpha = Material.alpha_for_pile_angle(20.0, flip_ratio=0.0)
    angle = _flank_angle(*_release(alpha, end=2.0, yield_set="box"))
    assert 17.5 <= angle <= 22.5, (alpha, angle)


@pytest.mark.parametrize("angle", [20.0, 30.0])
def test_friction_angle_scene_key_with_the_cone(angle):
    """What a user writes: [material] friction_angle = theta with the default solver (FLIP
    0.95, the cone): mu = tan(theta); the released pile 3 s later stands, on the mean of
    particle seeds 0-2 (as the friction_angle mapping is measured), between theta - 1 and
    asin(tan theta) (21.3 / 35.3 deg). Measured (56bc85c, seeds 0 / 1 / 2): 20.94 / 21.44 /
    20.86 (mean 21.08) and 31.18 / 31.59 / 31.30 deg; with the FISTA step started at half the
    2D bound (friction_step_share 0.5) 20.67 / 21.20 / 21.26 and 31.51 / 31.15 / 31.12. At 20
    deg the cone's band is 1.34 deg wide, narrower than one seed's spread over seeds and solver
    variants (20.3-21.5), so a single seed sits on or past its top edge (seed 1 here; seed 0
    alone was asserted before)."""
    got = []
    for seed in range(3):
        data = {"domain": {"size": [1.6, 0.3], "cell_size": H},
                "material": {"friction_angle": angle}, "time": {"end": 3.0},
                "particles": {"seed": seed},
                "sand": [{"shape": "box", "min": [0.6, 0.0], "max": [1.0, 0.15]}]}
        model, state = build(parse_scene(data))
        assert model.material.mu == pytest.approx(math.tan(math.radians(angle)))
        run_to(model, state, 3.0)
        got.append(_flank_angle(model, state))
    mean = float(np.mean(got))
    assert angle - 1.0 <= mean <= math.degrees(math.asin(math.tan(math.radians(angle)))), got


def test_friction_angle_scene_key_with_default_solver():
    """The box: [material] friction_angle = 10 with the default solver (FLIP 0.95),
    the pile measured 3 s after the release as in the calibration: 9.4-9.6 deg over seeds 0-2
    in the report (alpha 0.249, table of c3944a8)."""
    data = {"domain": {"size": [1.6, 0.3], "cell_size": H},
            "material": {"friction_angle": 10, "yield": "box"},
            "time": {"end": 3.0},
            "sand": [{"shape": "box", "min": [0.6, 0.0], "max": [1.0, 0.15]}]}
    model, state = build(parse_scene(data))
    assert model.material.alpha == Material.alpha_for_pile_angle(10.0)
    run_to(model, state, 3.0)
    angle = _flank_angle(model, state)
    assert 7.5 <= angle <= 12.5, angle


def test_frictionless_block_leaves_no_slope():
    """alpha = 0 must fail the pile-angle band: the block levels out (measured about 1 deg)."""
    angle = _flank_angle(*_release(0.0, end=1.0))
    assert angle < 8.0, angle


def test_collapse_runout_and_height_a2():
    """validation/scenes/lube2005_collapse_2d.toml, a = 2, L0 = 0.1 m, h = 0.01 m, PIC, the
    cone (default, alpha 0.5: mu = 0.61). Measured over jitter seeds 0-3: runout (L - L0)/L0
    1.24, H_inf/L0 = 1.43-1.47; the box at the same alpha: 1.54, 1.35-1.37 (Lube et al.
    2005: 2.4 and 1.3; at L0/h = 10 the runout is short of it for both yield sets, the known
    h-trend: docs/validation). The band [1.0, 3.3] catches a broken solve: frictionless sand
    runs to the far wall (runout 7) and a stuck column stays near 0. Runout is the front of the
    contiguous deposit (thinner than 0.1 cell beyond it)."""
    L0 = 0.1
    model, state = make((0.8, 0.24), H, [{"shape": "box", "min": [0.0, 0.0], "max": [L0, 2 * L0]}],
                        solver={"flip_ratio": 0.0})
    total = state.m.sum()
    run_to(model, state, 0.8)
    heights = column_heights(model, state)
    x = (np.arange(len(heights)) + 0.5) * H
    eps = 0.1 * H
    i = int(np.nonzero(heights < eps)[0][0])
    front = x[i - 1] + (heights[i - 1] - eps) / (heights[i - 1] - heights[i]) * H
    runout = (front - L0) / L0
    assert 1.0 <= runout <= 3.3, runout
    assert 0.85 <= heights.max() / L0 <= 1.6, heights.max() / L0
    assert state.m.sum() == total
    assert np.abs(state.v).max() < 0.5      # it has come (nearly) to rest


def _impact_depth_2d(ratio, speed, end=0.2):
    """validation/uehara2003_impact.py in 2D and small: a disc 6 cells across hits a bed
    24 x 12 cells at ``speed``; the depth [m] of its bottom below the initial surface at ``end``."""
    from sandflow.solver.bodies import RigidBody

    r, bed = 0.03, 0.12
    model, state = make((0.24, 0.2), H, [{"shape": "box", "min": [0, 0], "max": [0.24, bed]}],
                        alpha=Material.alpha_for_pile_angle(23.0))
    mass = model.material.density * ratio * np.pi * r * r
    state.bodies = [RigidBody("sphere", mass, np.array([0.12, bed + r + 0.002]),
                              np.array([0.0, -speed]), radius=r)]
    run_to(model, state, end)
    body = state.bodies[0]
    assert np.all(np.isfinite(body.x)) and body.x[1] - r > 0, body.x
    return bed - (body.x[1] - r)


def test_denser_sphere_dropped_from_the_same_height_goes_deeper():
    """Sphere impact (validation.uehara2003_impact), 2D: at the speed of a 0.1 m fall a disc 8
    times as dense as the sand stops deeper than one 2 times as dense, by more than a cell
    (Uehara et al.: d ~ rho_b^(1/2), i.e. twice as deep). Measured: 0.024 and 0.052 m (2.1 times);
    about 12 s of CPU."""
    light = _impact_depth_2d(2.0, 1.4)
    heavy = _impact_depth_2d(8.0, 1.4)
    assert light > 0 and heavy > light + H, (light, heavy)
