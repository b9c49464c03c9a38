"""The active region's warm starts (``region.Region``): the packed unknowns of the pressure and
friction QPs cropped to a region and pasted back keep every entry inside it, for both yield
sets, and each problem's ``layouts`` name one node alignment per packed part."""
from __future__ import annotations

import numpy as np
import pytest

from sandflow.solver.grid import Grid, SolidMask
from sandflow.solver.region import Region


@pytest.mark.parametrize("shape", [(12, 10), (8, 7, 6)])
@pytest.mark.parametrize("yield_set", ["cone", "box"])
def test_packed_warm_starts_survive_a_crop_and_a_paste(shape, yield_set):
    mask = SolidMask(Grid(shape, 0.1))
    whole = Region.build(mask, (0,) * len(shape), shape, yield_set=yield_set)
    lo, hi = (2,) * len(shape), tuple(n - 2 for n in shape)
    region = Region.build(mask, lo, hi, yield_set=yield_set)
    rng = np.random.default_rng(3)
    for kind in ("pressure", "friction"):
        big, small = getattr(whole, kind), getattr(region, kind)
        assert len(small.layouts) == len(small.packing.shapes)
        vec = rng.standard_normal(big.packing.size)
        cropped = region.crop_packed(vec, big, small)
        assert cropped.size == small.packing.size
        back = region.paste_packed(cropped, small, big)
        assert np.array_equal(region.crop_packed(back, big, small), cropped)
        # outside the region the paste is zero
        assert np.count_nonzero(back) <= cropped.size
    cells = rng.standard_normal(shape)
    inner = region.crop_cells(cells)
    assert np.array_equal(region.crop_cells(region.paste_cells(inner, shape)), inner)
