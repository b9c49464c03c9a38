import numpy as np
import pytest

from sandflow.solver.grid import Grid, SolidMask


def random_mask(shape, seed=0, solid_fraction=0.15):
    rng = np.random.default_rng(seed)
    return SolidMask(Grid(tuple(shape), 0.1), rng.random(shape) < solid_fraction)


@pytest.fixture(params=[(7, 5), (5, 4, 6)], ids=["2d", "3d"])
def mask(request):
    return random_mask(request.param)
