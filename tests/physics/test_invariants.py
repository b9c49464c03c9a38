"""Short runs asserting physical invariants of the method."""
import numpy as np
import pytest

from sandflow.solver.step import particles_to_grid

from .helpers import make, run_to


@pytest.mark.parametrize("dim", [2, 3])
def test_free_fall_has_no_stress(dim):
    """A block in the air moves rigidly with v = v0 + g t; positions follow the scheme's
    discrete trajectory x_{n+1} = x_n + dt_n v_{n+1} exactly (symplectic Euler), which is
    x0 + v0 t + g t^2/2 up to the integrator's known first-order term g t dt/2."""
    size = [0.64, 0.64] if dim == 2 else [0.4, 0.4, 0.4]
    h = 0.02
    lo = [0.2] * dim if dim == 2 else [0.1, 0.1, 0.12]
    hi = [0.3] * dim if dim == 2 else [0.2, 0.2, 0.22]
    v0 = [0.3, 0.6] if dim == 2 else [0.3, -0.2, 0.6]
    model, state = make(size, h, [{"shape": "box", "min": lo, "max": hi, "velocity": v0}],
                        particles={"jitter": 0.0})
    x0, g = state.x.copy(), model.gravity
    rel0 = x0 - x0.mean(axis=0)
    dts = []
    run_to(model, state, 0.12, on_step=lambda st: dts.append(st.dt))
    t = state.t
    assert np.allclose(state.v, np.asarray(v0) + g * t, rtol=0, atol=1e-10)
    assert np.allclose(state.x - state.x.mean(axis=0), rel0, rtol=0, atol=1e-10)
    dts = np.array(dts)
    times = np.cumsum(dts)
    discrete = x0.mean(axis=0) + np.sum(dts[:, None] * (np.asarray(v0) + g * times[:, None]), axis=0)
    assert np.allclose(state.x.mean(axis=0), discrete, rtol=0, atol=1e-10)
    exact = x0.mean(axis=0) + np.asarray(v0) * t + 0.5 * g * t * t
    assert np.all(np.abs(state.x.mean(axis=0) - exact) <= 0.5 * np.abs(g) * t * dts.max() + 1e-12)


def test_mass_conserved_and_phi_bounded_in_collapse():
    model, state = make([0.48, 0.24], 0.015, [{"shape": "box", "min": [0, 0], "max": [0.12, 0.18]}])
    total = state.m.sum()
    unit = model.material.density * model.grid.cell_volume
    stats = []
    run_to(model, state, 0.3, on_step=stats.append)
    assert state.m.sum() == total and len(state.m) == len(state.x)
    phi = particles_to_grid(model, state).phi
    assert abs(phi.sum() * unit - total) < 1e-9 * total
    assert np.all((state.x >= 0) & (state.x <= model.grid.size))
    worst = max(st.max_phi_predicted for st in stats)
    assert worst <= 1.0 + 1e-4, worst
    assert all(st.pressure_residual <= model.settings.pressure_tol for st in stats)


def test_3d_collapse_conserves_mass_and_bounds_phi():
    model, state = make([0.2, 0.2, 0.16], 0.02, [{"shape": "box", "min": [0, 0, 0], "max": [0.08, 0.08, 0.12]}])
    total = state.m.sum()
    stats = []
    run_to(model, state, 0.15, on_step=stats.append)
    assert np.all((state.x >= 0) & (state.x <= model.grid.size))
    unit = model.material.density * model.grid.cell_volume
    assert abs(particles_to_grid(model, state).phi.sum() * unit - total) < 1e-9 * total
    assert max(st.max_phi_predicted for st in stats) <= 1.0 + 1e-4
    assert all(st.friction_residual <= model.settings.friction_tol for st in stats)
    # the column has slumped and spread along both horizontal axes
    assert state.x[:, 2].max() < 0.115
    assert np.quantile(state.x[:, 0], 0.99) > 0.09 and np.quantile(state.x[:, 1], 0.99) > 0.09


@pytest.mark.parametrize("pressure_solver", ["mprgp", "multigrid"])
def test_hydrostatic_pressure_in_column_at_rest(pressure_solver):
    """Frictionless column at rest (CB-Geo benchmark, within 3%): the pressure gradient is
    rho_max g, and the floor's normal stress carries the whole weight of the column; with
    either pressure solver."""
    model, state = make([0.1, 0.3], 0.01, [{"shape": "box", "min": [0, 0], "max": [0.1, 0.2]}],
                        alpha=0.0, solver={"pressure_solver": pressure_solver})
    run_to(model, state, 0.5)
    grid = model.grid
    rho_g = model.material.density * 9.81
    phi = particles_to_grid(model, state).phi
    surface = phi.sum(axis=1).mean() * grid.cell_size
    p_cell, p_wall = model.pressure.unpack(model.whole(state.pressure, "pressure"))
    z = (np.arange(grid.shape[1]) + 0.5) * grid.cell_size
    deep = z < surface - 3 * grid.cell_size
    slope = np.polyfit(z[deep], p_cell[:, deep].mean(axis=0), 1)[0]
    assert abs(-slope / rho_g - 1) < 0.03, slope / rho_g
    floor = p_wall[1][:, 0].mean()          # wall pressure on the floor faces [Pa]
    weight = state.m.sum() * 9.81 / grid.size[0]
    assert abs(floor / weight - 1) < 0.03, floor / weight


def test_static_collider_holds_sand():
    """Sand dropped on a box collider: no particle enters it and some sand rests on its top."""
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    data = {"domain": {"size": [0.4, 0.3], "cell_size": 0.02}, "time": {"end": 1.0},
            "material": {"alpha": 0.7},
            "sand": [{"shape": "box", "min": [0.14, 0.16], "max": [0.26, 0.26]}],
            "collider": [{"shape": "box", "min": [0.12, 0.0], "max": [0.28, 0.1]}]}
    model, state = build(parse_scene(data))
    assert model.mask.solid.sum() == 8 * 5
    run_to(model, state, 0.6)
    box = model.colliders[0].snapped(model.grid)
    inside = np.all((state.x > np.asarray(box.lo)) & (state.x < np.asarray(box.hi)), axis=1)
    assert not inside.any()
    on_top = (np.abs(state.x[:, 0] - 0.2) < 0.06) & (state.x[:, 1] > 0.1) & (state.x[:, 1] < 0.2)
    assert on_top.sum() > 0.3 * state.count
    assert np.abs(state.v[on_top]).max() < 0.2


@pytest.mark.parametrize("dim", [2, 3])
def test_active_region_gives_the_whole_domain_solution(dim):
    """Working on the box around the sand changes nothing but the cost.

    The QPs are solved to the full tolerances in every staggered pass here: with the default
    inexact passes (``staggered_inner_reduction``, ``friction_inner_tol``) the two runs take
    different solver paths, which agree only to the inner tolerance (measured: pressure 0.5%
    of its maximum apart)."""
    size = [0.6, 0.3] if dim == 2 else [0.5, 0.5, 0.2]
    hi = [0.3, 0.12] if dim == 2 else [0.16, 0.16, 0.1]
    lo = [0.2, 0.0] if dim == 2 else [0.08, 0.08, 0.0]
    states, cells, pressures = [], [], []
    for active in (False, True):
        model, state = make(size, 0.02, [{"shape": "box", "min": lo, "max": hi}],
                            solver={"active_region": active, "staggered_inner_reduction": 0.0,
                                    "friction_inner_tol": 0.0})
        stats = run_to(model, state, 0.08)
        states.append(state)
        cells.append(max(st.region_cells for st in stats))
        pressures.append(model.whole(state.pressure, "pressure"))
    assert cells[1] < 0.5 * cells[0]
    assert np.abs(states[0].x - states[1].x).max() < 1e-3 * 0.02
    assert np.abs(pressures[0] - pressures[1]).max() < 1e-3 * np.abs(pressures[0]).max()


def test_collapse_throws_no_grains_up_at_frame_boundaries():
    """scenes/collapse_2d.toml stepped to its 30 fps frames, as ``sandflow run`` does: the
    highest grain of the collapsing column never rises by more than one cell from a frame to
    the next. The QP tolerances are per step, so a sliver step before a frame boundary (0.15
    ms after 2.15 ms ones) turned the friction residual into a velocity error of ~0.2 m/s:
    grains were thrown 5 cm up at t = 0.2 s (0.296 -> 0.344 m) before ``time_step`` made the
    last two steps before a boundary equal. Measured now: it only falls (0.392 ... 0.251 m)."""
    from sandflow.scene import load_scene
    from sandflow.simulation import build
    from sandflow.solver.step import step, time_step
    model, state = build(load_scene("scenes/collapse_2d.toml"))
    h = model.grid.cell_size
    tops = []
    for k in range(1, 12):
        while state.t < k / 30 - 1e-9:
            step(model, state, time_step(model, state, k / 30 - state.t))
        tops.append(state.x[:, 1].max())
    assert np.max(np.diff(tops)) < h, np.round(tops, 3)


def test_time_step_leaves_no_sliver_before_a_frame():
    """Between 1.05 and 2 CFL steps before a boundary, the step is half of what remains; within
    5% of one step, the step reaches the boundary; otherwise the CFL step."""
    from sandflow.solver.step import time_step
    model, state = make((0.2, 0.2), 0.01, [{"shape": "box", "min": [0.0, 0.0], "max": [0.1, 0.1]}])
    state.v[:] = [1.0, 0.0]
    full = time_step(model, state, 1.0)
    assert time_step(model, state, 1.5 * full) == pytest.approx(0.75 * full)
    assert time_step(model, state, 1.04 * full) == pytest.approx(1.04 * full)
    assert time_step(model, state, 2.5 * full) == pytest.approx(full)
