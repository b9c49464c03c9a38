"""The cone yield set on physical cases: a layer under tilted gravity holds below atan(mu) and
flows above it (2D; 3D towards an axis and a diagonal), released piles steepen with alpha and
stand in the cone's band, and in 3D a pile is round (issue 13).

The layer is long (2 m, 200 cells, 12 cells deep in 2D) because its free ends slump whatever
the friction, and in a 1 m layer that disturbance reaches the middle within the 0.6 s
(mu = 0.3 at atan(mu) - 2.5 deg: rows 7-9 of the middle moved 0.7-1.8 cells in a 1 m layer,
at most 0.02 cell in a 2 m one). The floor is 4x rougher than the sand so that the layer's own
friction decides."""
import math

import numpy as np
import pytest

from sandflow.scene import build, parse_scene
from sandflow.simulation import advance

from .helpers import column_heights


def tilted_layer(mu, theta_deg, dim=2, azimuth_deg=0.0, yield_set="cone", end=0.6):
    """Displacement [cells] along the tilt of the middle fifth of a layer, per initial row."""
    g, th = 9.81, math.radians(theta_deg)
    if dim == 2:
        h, rows, length = 0.01, 12, 2.0
        size = [length + 0.6, (rows + 6) * h]
        gravity = [g * math.sin(th), -g * math.cos(th)]
        sand = {"shape": "box", "min": [0.3, 0.0], "max": [0.3 + length, rows * h]}
    else:
        h, rows, length = 0.025, 6, 1.5
        az = math.radians(azimuth_deg)
        size = [length + 0.6, length + 0.6, (rows + 6) * h]
        gravity = [g * math.sin(th) * math.cos(az), g * math.sin(th) * math.sin(az),
                   -g * math.cos(th)]
        sand = {"shape": "box", "min": [0.3, 0.3, 0.0], "max": [0.3 + length] * 2 + [rows * h]}
    alpha = mu / math.sqrt(1.5)
    data = {"domain": {"size": size, "cell_size": h, "gravity": gravity},
            "material": {"alpha": alpha, "yield": yield_set, "wall_friction": 4 * mu},
            "time": {"end": end}, "sand": [sand], "solver": {"flip_ratio": 0.0}}
    model, state = build(parse_scene(data))
    x0 = state.x.copy()
    advance(model, state, end)
    centre = 0.3 + length / 2
    middle = np.all(np.abs(x0[:, :dim - 1] - centre) < 0.1 * length, axis=1)
    direction = np.array(gravity[:dim - 1] + [0.0])
    direction /= np.linalg.norm(direction)
    moved = (state.x - x0) @ direction / h
    return np.array([moved[middle & (x0[:, -1] >= j * h) & (x0[:, -1] < (j + 1) * h)].mean()
                     for j in range(rows)])


@pytest.mark.parametrize("mu", [0.3, 0.5, 0.7, 1.0])
def test_2d_layer_holds_below_atan_mu_and_flows_above(mu):
    """Rows below the top two move < 0.5 cell at atan(mu) - 2.5 deg; their mean > 2 cells at
    atan(mu) + 2.5 deg. Measured: 0.02-0.03 cell held; 5.3 / 5.7 / 6.1 / 2.3 cells flowing.
    (The box at mu = 0.5, alpha = 0.41, flows at the lower angle: mean 8.3 cells.)"""
    base = math.degrees(math.atan(mu))
    held = tilted_layer(mu, base - 2.5)
    assert np.abs(held[:-2]).max() < 0.5, held
    flowing = tilted_layer(mu, base + 2.5)
    assert flowing[:-2].mean() > 2.0, flowing


def test_3d_layer_holds_below_atan_mu_and_flows_above_along_the_diagonal():
    """The same in 3D (mu = 0.5, 6 cells of 2.5 cm deep, 1.5 m square, 0.8 s), tilted towards
    the diagonal of x and y, where the box is weakest. Measured at 0.6 s (validation has the
    axis too): held 0.08 cell (axis) / 0.06 (diagonal); flowing rows 0-3 1.69 / 1.65 cells,
    the two directions alike (isotropic)."""
    base = math.degrees(math.atan(0.5))
    held = tilted_layer(0.5, base - 2.5, dim=3, azimuth_deg=45.0, end=0.8)
    assert np.abs(held[:-2]).max() < 0.5, held
    flowing = tilted_layer(0.5, base + 2.5, dim=3, azimuth_deg=45.0, end=0.8)
    assert flowing[:-2].mean() > 2.0, flowing


def round_pile_slopes(alpha, yield_set="cone", h=0.02, radius=0.16, height=0.16, floor=0.8,
                      end=3.0):
    """A round column (radius 8, height 8 cells, PIC) released on a 0.8 m floor; the flank slope
    [deg] along 8 azimuths (0, 22.5, ..., 157.5 deg: the grid axes, the diagonals and between),
    each the mean of the two flanks (``validation.repose.flank_fit`` on the column heights
    sampled along the line through the centre)."""
    from scipy.ndimage import map_coordinates

    from .test_validation_fast import _flank_angle_profile
    c = floor / 2
    data = {"domain": {"size": [floor, floor, height + 0.08], "cell_size": h},
            "material": {"alpha": alpha, "yield": yield_set}, "time": {"end": end},
            "sand": [{"shape": "box", "min": [c - radius, c - radius, 0.0],
                      "max": [c + radius, c + radius, height]}],
            "solver": {"flip_ratio": 0.0}}
    model, state = build(parse_scene(data))
    keep = np.hypot(state.x[:, 0] - c, state.x[:, 1] - c) <= radius
    state.x, state.v, state.m = (np.ascontiguousarray(a[keep]) for a in (state.x, state.v, state.m))
    advance(model, state, end)
    heights = column_heights(model, state)
    r = np.arange(-floor / 2 + h / 4, floor / 2, h / 2)
    slopes = {}
    for k in range(8):
        phi = math.pi * k / 8
        px = (c + r * math.cos(phi)) / h - 0.5
        py = (c + r * math.sin(phi)) / h - 0.5
        slopes[22.5 * k] = _flank_angle_profile(r, map_coordinates(heights, [px, py], order=1))
    return slopes


def test_3d_round_pile_is_round_and_stands_in_the_cone_band():
    """alpha = 0.5 (mu = 0.61): the slopes along the 8 azimuths agree within 2 deg and their
    mean lies between atan(mu) and asin(mu) (31.5-37.8 deg). Measured: 35.2-36.9 deg, mean
    36.4, axes 35.4 against diagonals 36.8 (the box: 29.0-30.1, mean 29.7, below the band)."""
    slopes = np.array(list(round_pile_slopes(0.5).values()))
    assert slopes.max() - slopes.min() <= 2.0, slopes
    mu = math.sqrt(1.5) * 0.5
    assert math.degrees(math.atan(mu)) <= slopes.mean() <= math.degrees(math.asin(mu)), slopes
