"""The active region's warm starts (``region.Region``): the packed unknowns of the pressure and
friction QPs cropped to a region and pasted back keep every entry inside it, for both yield
sets, each problem's ``layouts`` name one node alignment per packed part, and the arrays kept
between steps (``keep`` / ``take``) start the next region as a whole-domain paste and crop
would."""
from __future__ import annotations

import numpy as np
import pytest

from sandflow.solver.grid import Grid, SolidMask
from sandflow.solver.region import Region


def crop_packed(region, vec, whole, local):
    """Whole-domain packed unknowns of ``whole`` cut down to the region's problem ``local``."""
    return local.packing.pack(region.crop(whole.packing.unpack(vec), local.layouts))


def paste_packed(region, vec, local, whole):
    """The region's packed unknowns as the whole domain's, zero outside the region."""
    return whole.packing.pack(region.paste(local.packing.unpack(vec), local.layouts,
                                           whole.packing.shapes))


def crop_cells(region, full):
    return region.crop([full], [()])[0]


def paste_cells(region, arr, shape):
    return region.paste([arr], [()], [shape])[0]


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
        cropped = crop_packed(region, vec, big, small)
        assert cropped.size == small.packing.size
        back = paste_packed(region, cropped, small, big)
        assert np.array_equal(crop_packed(region, back, big, small), cropped)
        # outside the region the paste is zero
        assert np.count_nonzero(back) <= cropped.size
    cells = rng.standard_normal(shape)
    inner = crop_cells(region, cells)
    assert np.array_equal(crop_cells(region, paste_cells(region, inner, shape)), inner)


@pytest.mark.parametrize("shape", [(12, 10), (8, 7, 6)])
@pytest.mark.parametrize("yield_set", ["cone", "box"])
def test_kept_arrays_start_the_next_region_as_a_whole_domain_paste_and_crop_would(shape, yield_set):
    """``Region.keep`` / ``Region.take`` between two overlapping boxes (one sticking out of the
    other on every side) give bitwise the start that pasting into a whole-domain array of zeros
    and cropping gave; boxes that only touch share their common faces; ``whole`` is that paste."""
    dim = len(shape)
    mask = SolidMask(Grid(shape, 0.1))
    whole = Region.build(mask, (0,) * dim, shape, yield_set=yield_set)
    first = Region.build(mask, (1,) * dim, tuple(n - 3 for n in shape), yield_set=yield_set)
    boxes = [((3,) * dim, tuple(n - 1 for n in shape)),      # overlaps, sticks out
             ((0,) * dim, (1,) * dim),                       # touches the low corner only
             ((0,) * dim, shape)]                            # the whole domain
    rng = np.random.default_rng(5)
    for kind in ("pressure", "friction", "cells"):
        local = None if kind == "cells" else getattr(first, kind)
        big = None if kind == "cells" else getattr(whole, kind)
        vec = rng.standard_normal(first.grid.shape if kind == "cells" else local.packing.size)
        kept = first.keep(vec, local, kind)
        pasted = (paste_cells(first, vec, shape) if kind == "cells"
                  else paste_packed(first, vec, local, big))
        flat = np.concatenate([a.ravel() for a in kept.whole(shape)])
        assert np.array_equal(flat, pasted.ravel())
        for lo, hi in boxes:
            nxt = Region.build(mask, lo, hi, yield_set=yield_set)
            target = None if kind == "cells" else getattr(nxt, kind)
            expect = (crop_cells(nxt, pasted) if kind == "cells"
                      else crop_packed(nxt, pasted, big, target))
            got = nxt.take(kept, target)
            assert got.shape == expect.shape and np.array_equal(got, expect), (kind, lo, hi)
