"""Density correction (method text eq. 5.14) next to rigid bodies."""
import numpy as np

from sandflow.solver.bodies import RigidBody
from sandflow.solver.coupling import Coupling
from sandflow.solver.density_correction import DensityCorrection, occupied
from sandflow.solver.grid import Grid, SolidMask


def test_occupied_counts_the_body_and_tolerates_smeared_overlap():
    phi = np.array([0.2, 0.7, 1.2])
    assert np.allclose(occupied(phi, np.array([0.5, 0.5, 0.5])), [0.7, 1.0, 1.2])


def _overfull_row_against_a_disc():
    """2D, 12 x 10 cells of 0.1 m: a disc of radius 0.25 m at rest at (0.35, 0.5), sand smeared
    half a cell into it (0.3 in the cells it covers in part), and a column of over-full cells
    (phi = 1.3) against its right side, with air beyond them."""
    grid = Grid((12, 10), 0.1)
    disc = RigidBody("sphere", 1.0, np.array([0.35, 0.5]), np.zeros(2), radius=0.25)
    coupling = Coupling(grid, SolidMask(grid), np.zeros(2), [disc], 0.01, 1600.0, np.zeros(2))
    phi = np.where((coupling.phi_solid > 0) & (coupling.phi_solid < 1), 0.3, 0.0)
    phi[6, 3:7] = 1.3
    return DensityCorrection(SolidMask(grid)), phi, coupling


def test_density_correction_counts_the_body_volume():
    """Blind to the disc, the correction sees room in the cells it covers (0.3 of sand) and
    fills them past full with sand and disc together (measured 1.136); counting the disc's
    volume, the QP's constraint holds there, and only the flux that passes through the disc's
    empty cells (where the particles cannot follow it) overfills them (measured 1.034). The
    over-fill is removed in both."""
    corr, phi, coupling = _overfull_row_against_a_disc()
    y0 = np.zeros(corr.problem.packing.size)
    _, blind = corr.face_displacement(phi, y0, tol=1e-10, max_iter=5000)
    res, seen = corr.face_displacement(phi, y0, tol=1e-10, max_iter=5000,
                                       phi_solid=coupling.phi_solid)
    assert res.converged

    def inflow(disp):
        """Net sand flux into each cell (cells): face displacements times donor phi."""
        net = np.zeros(phi.shape)
        for a, d in enumerate(disp):
            pad = np.pad(phi, [(1, 1) if k == a else (0, 0) for k in range(2)])
            lo = pad[tuple(slice(0, -1) if k == a else slice(None) for k in range(2))]
            hi = pad[tuple(slice(1, None) if k == a else slice(None) for k in range(2))]
            q = d * np.where(d > 0, lo, hi)
            n = phi.shape[a]
            net += np.take(q, range(n), axis=a) - np.take(q, range(1, n + 1), axis=a)
        return net
    covered = coupling.phi_solid > 0
    after_blind = occupied(phi, coupling.phi_solid) + inflow(blind)
    after_seen = occupied(phi, coupling.phi_solid) + inflow(seen)
    assert after_blind[covered].max() > 1.1
    assert after_seen[covered].max() < 1.05
    assert after_seen.max() < 1.05 and phi.max() > 1.25      # the over-fill is removed


def _packed_blob(solver=None, gravity=(0.0, -9.81), factor=1.15, jitter=0.25):
    """2D, 24 x 16 cells of 2 cm: a block of sand 12 x 6 cells on the floor, its 4 x 4 cells in
    the middle of the bottom packed 15% over (particle masses x 1.15: phi up to 1.21 with the
    seeding's jitter), as advection leaves a column's impact zone; the rest of the block at
    phi about 1 (up to 1.05 from the jitter) with room only at its edges."""
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    data = {"domain": {"size": [0.48, 0.32], "cell_size": 0.02, "gravity": list(gravity)},
            "material": {"alpha": 0.5}, "time": {"end": 1.0}, "particles": {"jitter": jitter},
            "sand": [{"shape": "box", "min": [0.12, 0.0], "max": [0.36, 0.12]}],
            "solver": solver or {}}
    model, state = build(parse_scene(data))
    blob = (np.abs(state.x[:, 0] - 0.24) < 0.04) & (state.x[:, 1] < 0.08)
    state.m[blob] *= factor
    return model, state


def _correct(model, state):
    from sandflow.solver.coupling import NeutralCoupling
    from sandflow.solver.step import StepStats, correct_density, particles_to_grid
    region = model.region(state)
    fields = particles_to_grid(model, state, region)
    stats = StepStats()
    out = correct_density(model, region, state, fields, stats, NeutralCoupling(region.grid))
    return stats, out, region


def test_passes_converge_to_density_tol_where_one_pass_does_not():
    """The single pass of before (density_passes = 1) leaves a quarter of the over-fill (the
    particle transfer smears its displacement: measured 0.053 of 0.21); the passes, relaxed
    after the first, end at phi <= 1 + density_tol before their cap (measured: 6 passes), and
    StepStats reports the over-fill left and the passes taken. 4 passes (the default) get within
    a few times the tolerance (measured 0.0029)."""
    from sandflow.solver.step import particles_to_grid
    model, state = _packed_blob({"density_passes": 1})
    stats1, _, _ = _correct(model, state)
    assert stats1.max_phi > 1.2 and stats1.density_passes == 1
    assert stats1.max_overfill > 0.04

    model, state = _packed_blob({"density_passes": 10})
    tol = model.settings.density_tol
    stats, fields, region = _correct(model, state)
    assert stats.max_phi > 1.2
    assert 2 <= stats.density_passes < 10
    assert stats.max_overfill <= tol
    # the stat is the over-fill of the particles' splat after the last pass
    phi = particles_to_grid(model, state, region).phi[region.mask.fluid_cell]
    assert np.isclose(stats.max_overfill, max(phi.max() - 1.0, 0.0))
    assert np.allclose(fields.phi[region.mask.fluid_cell], phi)
    # ... and nothing was torn open: the bulk of the block stays packed (0.979; relaxing the
    # first pass too tore it to 0.87)
    assert fields.phi[7:17, 1:4].min() > 0.95

    model, state = _packed_blob({"density_passes": 4})
    stats4, _, _ = _correct(model, state)
    assert stats4.density_passes == 4
    assert stats4.max_overfill < 0.1 * stats1.max_overfill


def test_relaxed_passes_converge_faster_than_plain_ones():
    """Relaxation 2 after the first pass: 0.0029 left after 4 passes; 1: 0.0145."""
    left = {}
    for w in (1.0, 2.0):
        model, state = _packed_blob({"density_passes": 4, "density_relaxation": w})
        left[w] = _correct(model, state)[0].max_overfill
    assert left[2.0] < 0.5 * left[1.0], left


def test_correction_passes_stop_at_the_tolerance_and_at_the_cap():
    model, state = _packed_blob({"density_passes": 2})
    stats, _, _ = _correct(model, state)
    assert stats.density_passes == 2 and stats.max_overfill > model.settings.density_tol
    model, state = _packed_blob({"density_passes": 4}, factor=1.0, jitter=0.0)   # phi <= 1
    stats, _, _ = _correct(model, state)
    assert stats.max_phi <= 1.0 + 1e-12
    assert stats.density_passes == 0 and stats.density_iterations == 0
    assert stats.max_overfill < 1e-12


def test_pressure_does_not_turn_leftover_overfill_into_a_rebound():
    """Without gravity, at rest, and with the correction off, the pressure QP expanded the
    over-full blob within one step (b1 = 1 - phi as before, pressure_overfill large); capped at
    1 + pressure_overfill it leaves the sand at rest but for that much over-fill (h/dt each)."""
    from sandflow.solver.step import step
    speeds = {}
    for cap in (100.0, 1e-3):
        model, state = _packed_blob({"density_correction": False, "pressure_overfill": cap,
                                     "density_passes": 4},
                                    gravity=(0.0, 0.0))
        stats = step(model, state, 0.01)
        speeds[cap] = float(np.abs(state.v).max())
        assert stats.density_passes == 0 and stats.max_overfill > 0.2
        assert stats.max_phi_predicted <= 1.0 + min(cap, 1.0) + 1e-4
    h_dt = 0.02 / 0.01
    assert speeds[100.0] > 10 * 1e-3 * h_dt, speeds           # measured 0.08 m/s
    assert speeds[1e-3] <= 4 * 1e-3 * h_dt, speeds


def test_compiled_particle_kernels_give_the_numpy_formulas_bit_for_bit():
    """The density pass's particle work in compiled loops (selection of the particles in flagged
    cells, the clamp of their displacement, the push back into the domain) gives exactly the
    NumPy formulas it replaced, in 2D and 3D, with particles on and past the domain's faces."""
    from sandflow.solver.colliders import push_out
    from sandflow.solver.density_correction import clamp_to_metres, particles_in
    rng = np.random.default_rng(1)
    for shape in ((10, 8), (10, 8, 6)):
        dim = len(shape)
        grid = Grid(shape, 0.1)
        pos = rng.uniform(-0.3, 1.3, (4000, dim)) * grid.size
        pos[:10] = 0.0
        pos[10:20] = grid.size
        near = rng.random(shape) < 0.3
        cell = np.clip((pos / 0.1).astype(np.int64), 0, np.array(shape) - 1)
        got = particles_in(near.reshape(shape + (1,) * (3 - dim)), pos, 0.1)
        assert np.array_equal(got, np.flatnonzero(near[tuple(cell.T)]))

        dx = rng.standard_normal((4000, dim)) * 0.3
        dx[:5] = 0.0
        want = dx * np.minimum(1.0, 0.25 / np.maximum(np.linalg.norm(dx, axis=1, keepdims=True),
                                                      1e-300)) * 0.02
        clamp_to_metres(dx, 0.25, 0.02)
        assert np.array_equal(dx, want)

        v = rng.standard_normal(pos.shape)
        eps = 1e-6 * grid.cell_size
        low, high = pos < eps, pos > grid.size - eps
        want_x = np.clip(pos, eps, grid.size - eps)
        want_v = v.copy()
        want_v[low & (v < 0)] = 0.0
        want_v[high & (v > 0)] = 0.0
        push_out(grid, [], pos, v)
        assert np.array_equal(pos, want_x) and np.array_equal(v, want_v)
        assert (low.any() and high.any())


def test_compiled_face_displacement_gives_the_numpy_formula_bit_for_bit():
    """The face displacement q / phi_donor of ``face_displacement``, compiled per axis, equals
    the NumPy formula exactly (2D and 3D, flux of both signs, empty donors)."""
    from sandflow.solver.density_correction import donor_displacement
    from sandflow.solver.grid import axis_first, pad_axis, take
    rng = np.random.default_rng(4)
    for shape in ((9, 7), (7, 6, 5), (1, 5), (4, 1, 3)):
        grid = Grid(shape, 0.1)
        phi = rng.random(shape) * (rng.random(shape) < 0.8)
        for a in range(grid.dim):
            q = rng.standard_normal(grid.face_shape(a))
            padded = pad_axis(phi, a)
            left, right = take(padded, a, None, -1), take(padded, a, 1, None)
            donor = np.where(q > 0, left, right)
            want = np.where(donor > 1e-6, q / np.maximum(donor, 1e-6), 0.0)
            got = np.empty(grid.face_shape(a))
            donor_displacement(axis_first(phi, a), axis_first(q, a), axis_first(got, a))
            assert np.array_equal(want, got)
            assert (want == 0).any() and (want != 0).any()
