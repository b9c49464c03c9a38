"""The Numba apply_A kernels reproduce the NumPy reference operators (2D and 3D, with solids)."""
import numpy as np
import pytest

from sandflow.solver.friction import FrictionProblem
from sandflow.solver.grid import Grid, SolidMask
from sandflow.solver.operator_kernels import CLOSED, INTERIOR, WALL_MINUS, WALL_PLUS, face_classes
from sandflow.solver.pressure import PressureProblem


def _masks():
    """(id, SolidMask) cases: random solids, thin solids, solids touching the walls, none, all."""
    rng = np.random.default_rng(7)
    cases = []
    for shape in [(7, 5), (1, 4), (4, 1), (16, 9), (3, 3), (5, 4, 6), (1, 3, 2), (6, 1, 5), (8, 7, 9)]:
        d = len(shape)
        for frac in (0.0, 0.15, 0.5):
            cases.append((f"{shape}-rand{frac}", shape, rng.random(shape) < frac))
        thin = np.zeros(shape, bool)          # 1-cell-thick slabs, one per axis, through the middle
        for a in range(d):
            idx = [slice(None)] * d
            idx[a] = shape[a] // 2
            if shape[a] > 2:
                thin[tuple(idx)] = True
        cases.append((f"{shape}-thin", shape, thin))
        touch = np.zeros(shape, bool)         # solids on the domain boundary (all low faces)
        for a in range(d):
            idx = [slice(None)] * d
            idx[a] = 0
            touch[tuple(idx)] = True
        touch[(-1,) * d] = True              # and the far corner
        cases.append((f"{shape}-touch", shape, touch))
        cases.append((f"{shape}-full", shape, np.ones(shape, bool)))
        checker = np.indices(shape).sum(axis=0) % 2 == 1   # isolated single solid cells
        cases.append((f"{shape}-checker", shape, checker))
    return [pytest.param(SolidMask(Grid(shape, 0.1), solid), id=name) for name, shape, solid in cases]


MASKS = _masks()


def _check(prob, size, seed):
    rng = np.random.default_rng(seed)
    vecs = [rng.standard_normal(size), rng.standard_normal(size) * 1e3 + 5.0, np.zeros(size),
            np.ones(size)]
    for v in vecs:
        ref = prob.apply_A_reference(v.copy())
        got = prob.apply_A(v.copy())
        assert got.shape == ref.shape and got.dtype == np.float64
        scale = max(np.max(np.abs(ref), initial=0.0), 1e-300)
        assert np.max(np.abs(got - ref), initial=0.0) <= 1e-12 * scale
        assert np.array_equal(np.isfinite(got), np.isfinite(ref))


@pytest.mark.parametrize("mask", MASKS)
@pytest.mark.parametrize("walls", [True, False], ids=["walls", "neumann"])
def test_pressure_kernel_matches_reference(mask, walls):
    prob = PressureProblem(mask, walls=walls)
    _check(prob, prob.packing.size, 1)


@pytest.mark.parametrize("mask", MASKS)
def test_friction_kernel_matches_reference(mask):
    prob = FrictionProblem(mask)
    _check(prob, prob.packing.size, 2)


def test_face_classes_match_mask():
    mask = MASKS[1].values[0]
    for a, c in enumerate(face_classes(mask)):
        assert c.dtype == np.int8
        assert np.array_equal(c == INTERIOR, mask.fluid_face[a])
        assert np.array_equal(c == WALL_PLUS, mask.wall_plus[a])
        assert np.array_equal(c == WALL_MINUS, mask.wall_minus[a])
        assert np.array_equal(c == CLOSED, ~mask.open_face[a])
    for c in face_classes(mask, walls=False):
        assert set(np.unique(c)) <= {CLOSED, INTERIOR}


def test_kernel_accepts_non_contiguous_input():
    mask = MASKS[1].values[0]
    for prob in (PressureProblem(mask), FrictionProblem(mask)):
        n = prob.packing.size
        big = np.random.default_rng(3).standard_normal(2 * n)
        v = big[::2]
        assert np.allclose(prob.apply_A(v), prob.apply_A_reference(v), rtol=0, atol=1e-12)
        with pytest.raises(ValueError):
            prob.apply_A(np.zeros(n + 1))


def test_kernel_cache_dir_follows_the_kernel_sources(tmp_path):
    """Numba's cache directory is named by the modules that define kernels: an edit to one of
    them (even one whose kernels only others call) moves it, an edit elsewhere does not, and the
    running package's own directory is where Numba writes (``sandflow.kernel_cache_dir``)."""
    import os
    import sandflow
    pkg = tmp_path / "pkg"
    (pkg / "solver").mkdir(parents=True)
    (pkg / "solver" / "kernels.py").write_text("import numba\n\n@numba.njit\ndef f(x):\n    return x\n")
    (pkg / "solver" / "callers.py").write_text("import numba\nfrom .kernels import f\n")
    (pkg / "scene.py").write_text("X = 1\n")
    first = sandflow.kernel_cache_dir(pkg)
    assert first.parent == pkg / "__pycache__" / "numba"
    (pkg / "scene.py").write_text("X = 2\n")
    assert sandflow.kernel_cache_dir(pkg) == first
    (pkg / "solver" / "kernels.py").write_text("import numba\n\n@numba.njit\ndef f(x):\n    return 2 * x\n")
    second = sandflow.kernel_cache_dir(pkg)
    assert second != first and second.parent == first.parent
    import numba
    assert os.environ["NUMBA_CACHE_DIR"] == numba.config.CACHE_DIR
    if sandflow.KERNEL_CACHE_DIR is not None:       # not a NUMBA_CACHE_DIR of the user's
        assert numba.config.CACHE_DIR == sandflow.KERNEL_CACHE_DIR == str(sandflow.kernel_cache_dir())
