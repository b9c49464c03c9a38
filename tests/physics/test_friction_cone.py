"""The cone yield set on physical cases: a layer under tilted gravity holds below atan(mu) and
flows above it (2D; 3D towards an axis and a diagonal), released piles steepen with alpha and
stand in the cone's band, and in 3D a pile is round (issue 13).

The layer is long (2 m, 200 cells, 12 cells deep in 2D) because its free ends slump whatever
the friction, and in a 1 m layer that disturbance reaches the middle within the 0.6 s
(mu = 0.3 at atan(mu) - 2.5 deg: rows 7-9 of the middle moved 0.7-1.8 cells in a 1 m layer,
at most 0.02 cell in a 2 m one). The floor is 4x rougher than the sand so that the layer's own
friction decides. The set-up is ``validation.inclined_layer.tilted_layer`` (make validate runs
the same layers for both yield sets and in 3D towards the axis too)."""
import math

import numpy as np
import pytest

from validation.inclined_layer import tilted_layer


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
    """The same in 3D, tilted towards the diagonal of x and y, where the box is weakest: mu =
    0.5, a coarse layer for the fast tier (5 cells of 3 cm deep, 1.2 m square, 1.0 s; the
    validation case inclined_layer runs 6 cells of 2.5 cm, 1.5 m, 0.8 s, along the axis and
    the diagonal: held 0.024 / 0.019 cell, flowing 2.60 / 2.52 cells). Measured here: held
    0.044 cell, flowing rows 0-2 2.39 cells (1.74 at 0.8 s)."""
    base = math.degrees(math.atan(0.5))
    coarse = (0.03, 5, 1.2)
    held = tilted_layer(0.5, base - 2.5, dim=3, azimuth_deg=45.0, end=1.0, geometry=coarse)
    assert np.abs(held[:-2]).max() < 0.5, held
    flowing = tilted_layer(0.5, base + 2.5, dim=3, azimuth_deg=45.0, end=1.0, geometry=coarse)
    assert flowing[:-2].mean() > 2.0, flowing


def round_pile_slopes(alpha, yield_set="cone", h=0.02, radius=0.16, height=0.16, floor=0.8,
                      end=3.0):
    """A round column (radius 8, height 8 cells, PIC) released on a 0.8 m floor; the flank slope
    [deg] along 8 azimuths (0, 22.5, ..., 157.5 deg: the grid axes, the diagonals and between),
    each the mean of the two flanks of the column heights sampled along the line through the
    centre. The set-up is ``validation.repose.round_pile`` (make validate runs it for both
    yield sets); the slope of a profile is this suite's ``_flank_angle_profile``."""
    from validation.repose import round_pile

    from .test_validation_fast import _flank_angle_profile
    return round_pile(alpha, yield_set=yield_set, h=h, radius=radius, height=height,
                      floor=floor, end=end, angle_of=_flank_angle_profile)[0]


def test_3d_round_pile_is_round_and_stands_in_the_cone_band():
    """alpha = 0.5 (mu = 0.61): the slopes along the 8 azimuths agree within 2 deg and their
    mean lies between atan(mu) and asin(mu) (31.5-37.8 deg). Measured: 35.2-36.9 deg, mean
    36.4, axes 35.4 against diagonals 36.8 (the box: 29.0-30.1, mean 29.7, below the band)."""
    slopes = np.array(list(round_pile_slopes(0.5).values()))
    assert slopes.max() - slopes.min() <= 2.0, slopes
    mu = math.sqrt(1.5) * 0.5
    assert math.degrees(math.atan(mu)) <= slopes.mean() <= math.degrees(math.asin(mu)), slopes
