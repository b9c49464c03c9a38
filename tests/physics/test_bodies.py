"""Rigid bodies in sand: Archimedes with alpha = 0, friction holding dense discs."""
import numpy as np
import pytest

from sandflow.solver.bodies import RigidBody

from .helpers import column_heights, make, run_to

H = 0.01
R = 0.04
BED = 0.15


def _disc_on_bed(ratio, alpha, drop=0.005):
    model, state = make((0.3, 0.3), H, [{"shape": "box", "min": [0, 0], "max": [0.3, BED]}],
                        alpha=alpha)
    mass = model.material.density * ratio * np.pi * R * R
    state.bodies = [RigidBody("sphere", mass, np.array([0.15, BED + R + drop]), np.zeros(2), radius=R)]
    return model, state


def _surface_away_from(model, state, body):
    heights = column_heights(model, state)
    x = (np.arange(len(heights)) + 0.5) * H
    far = np.abs(x - body.x[0]) > body.radius + 3 * H
    return heights[far].mean()


@pytest.mark.parametrize("ratio", [0.25, 0.5, 0.75])
def test_frictionless_disc_floats_at_archimedes_depth(ratio):
    """2D disc of density ratio r floats with submerged depth/diameter 0.298 / 0.5 / 0.702
    (REFERENCES.md), within a cell, averaged over the last half second (it bobs)."""
    expected = {0.25: 0.298, 0.5: 0.5, 0.75: 0.702}[ratio]
    model, state = _disc_on_bed(ratio, alpha=0.0)
    run_to(model, state, 1.0)
    depths = []
    for t in np.arange(1.1, 1.55, 0.1):
        run_to(model, state, t)
        body = state.bodies[0]
        surface = _surface_away_from(model, state, body)
        depths.append((surface - (body.x[1] - R)) / (2 * R))
    assert abs(np.mean(depths) - expected) < H / (2 * R), (np.mean(depths), expected)


def test_3d_sphere_floats_at_archimedes_depth():
    """3D, alpha = 0, 12 x 12 x 16 cells: a sphere (radius 2.5 cells) half as dense as the sand
    floats half submerged, within a cell, averaged over 0.4-0.8 s (measured: 0.43 of its
    diameter, i.e. 0.35 cell shallow, with the surface taken away from the sphere)."""
    L, r, bed = 0.12, 0.025, 0.08
    model, state = make((L, L, 0.16), H, [{"shape": "box", "min": [0, 0, 0], "max": [L, L, bed]}],
                        alpha=0.0)
    mass = model.material.density * 0.5 * 4.0 / 3.0 * np.pi * r**3
    state.bodies = [RigidBody("sphere", mass, np.array([L / 2, L / 2, bed + r + 0.003]),
                              np.zeros(3), radius=r)]
    depths = []
    for t in np.arange(0.4, 0.81, 0.1):
        run_to(model, state, t)
        body = state.bodies[0]
        heights = column_heights(model, state)
        c = (np.arange(heights.shape[0]) + 0.5) * H
        X, Y = np.meshgrid(c, c, indexing="ij")
        far = np.hypot(X - body.x[0], Y - body.x[1]) > r + 2 * H
        depths.append((heights[far].mean() - (body.x[2] - r)) / (2 * r))
    assert abs(np.mean(depths) - 0.5) < H / (2 * r), depths


def _resting_sphere_3d(t_end, solver=None):
    """3D, alpha = 0.5, h = 2.5 cm, a bed 14 x 14 x 8 cells: a sphere 6 cells across and 4x as
    dense as the sand let go at rest 2 mm above the surface, run to t_end. Returns (the body,
    its largest excursion per axis [cells] from its place at t = 0.3 s, the bed height, r)."""
    h, D, ratio = 0.025, 6, 4.0
    r, L, bed = D * h / 2, 14 * h, 8 * h
    model, state = make((L, L, bed + 2 * r + 2 * h), h,
                        [{"shape": "box", "min": [0, 0, 0], "max": [L, L, bed]}], alpha=0.5,
                        solver=solver)
    mass = model.material.density * ratio * 4.0 / 3.0 * np.pi * r**3
    state.bodies = [RigidBody("sphere", mass, np.array([L / 2, L / 2, bed + r + 0.002]),
                              np.zeros(3), radius=r)]
    body = state.bodies[0]
    run_to(model, state, 0.3)
    x0 = body.x.copy()
    path = []
    run_to(model, state, t_end, on_step=lambda *a: path.append(body.x.copy()))
    return body, np.abs(np.array(path) - x0).max(axis=0) / h, bed, r


def test_3d_dense_sphere_resting_in_a_bed_does_not_creep():
    """3D, alpha = 0.5, h = 2.5 cm, a bed 14 x 14 x 8 cells: a sphere 6 cells across and 4x as
    dense as the sand, let go at rest 2 mm above the surface, has settled by t = 0.3 s; over
    the next 0.3 s its centre moves by less than 0.1 cell and never strays further than that.

    Measured: it rests with its bottom 1.9-2.0 cells below the surface and moves by at most
    0.079 / 0.024 / 0.008 / 0.073 / 0.012 / 0.063 / 0.089 cell (jitter seeds 0-6, at 5492250;
    before ``coupling.GRAVITY_KICK_SHARE`` 0.021 / 0.019 / 0.016 / 0.070 / 0.033 / 0.058 /
    0.085: the same spread, the motion is chaotic and one seed's figure moves with
    rounding-level changes). The sand far from it creeps at 0.003 cell/s.
    Before ``Coupling.gather`` it kept sinking at 0.75-0.94 cell/s (0.33-0.36 cell over the
    window, its bottom 3 cells deep at 0.3 s): the grains next to it were carried away from
    under it along its surface by the velocities of faces it covers, which the QPs leave
    undetermined."""
    body, excursion, bed, r = _resting_sphere_3d(0.6)
    assert body.x[2] - r > bed - 2 * r, body.x          # held up by the sand, not on the floor
    assert excursion.max() < 0.1, excursion


def test_3d_friction_holds_dense_spheres_near_the_surface_a_heavier_one_deeper():
    """3D, alpha = 0.5, h = 2.5 cm: spheres 6 cells across, 2x and 8x as dense as the sand, let
    go at rest on the bed, are held up by friction with their centres above the surface minus
    one diameter (their bottoms far above the floor), and the 8x one rests deeper.

    Measured at t = 0.6 s (jitter seeds 0 / 1 / 2): bottoms 1.61 / 1.61 / 1.60 and 2.60 / 2.63 /
    2.68 cells below the surface (the floor is 8 cells down). Both still sink slowly then (2x:
    0.03-0.08 cell/s over 0.6-1.2 s; 8x: 0.05-0.09; docs/method.md, Known limitations)."""
    h, D = 0.025, 6
    r, L, bed = D * h / 2, 14 * h, 8 * h
    depth = {}
    for ratio in (2.0, 8.0):
        model, state = make((L, L, bed + 2 * r + 2 * h), h,
                            [{"shape": "box", "min": [0, 0, 0], "max": [L, L, bed]}], alpha=0.5)
        mass = model.material.density * ratio * 4.0 / 3.0 * np.pi * r**3
        state.bodies = [RigidBody("sphere", mass, np.array([L / 2, L / 2, bed + r + 0.002]),
                                  np.zeros(3), radius=r)]
        run_to(model, state, 0.6)
        body = state.bodies[0]
        assert body.x[2] > bed - 2 * r, (ratio, body.x)
        depth[ratio] = (bed - (body.x[2] - r)) / h
    assert depth[8.0] > depth[2.0] + 0.5, depth


def test_3d_dense_sphere_resting_in_a_bed_with_short_steps_does_not_creep():
    """The sphere of the test above with steps of at most 5 ms (max_dt; frame boundaries cut
    steps the same way) instead of its 13 ms: over 0.3-0.8 s its centre strays by less than 0.1
    cell. Measured (seeds 0 / 1 / 2): 0.014 / 0.017 / 0.030 cell; before the faces normal to
    gravity went fully upwind at a share of the step's gravity kick (``GRAVITY_KICK_SHARE``),
    0.167 / 0.202 / 0.199 (sinking at 0.33-0.41 cell/s)."""
    _, excursion, _, _ = _resting_sphere_3d(0.8, {"max_dt": 0.005})
    assert excursion.max() < 0.1, excursion


def test_frictionless_heavy_disc_sinks():
    model, state = _disc_on_bed(2.0, alpha=0.0)
    run_to(model, state, 1.5)
    assert state.bodies[0].x[1] < R + 2 * H


def test_friction_holds_a_dense_disc_at_rest_and_a_heavier_one_deeper():
    """alpha = 0.6: discs 2x and 4x as dense as the sand are held up by friction near the
    surface (centre above the surface minus one diameter), where without friction a 2x one
    sinks to the floor (test above), and the 4x one rests deeper. Once settled (t = 0.6 s) the
    2x disc stays at rest: over the next 0.4 s its centre moves less than 0.1 cell (no creep),
    never strays further than that (no jitter) and turns by less than 0.01 rad.

    Measured (h = 1 cm, t = 0.6 s, jitter seeds 0 / 1 / 2, at f41e046): the 2x disc rests at
    0.180 m, the 4x one 3.8 / 6.2 / 7.8 mm deeper (an 8x one another 7.5-8.5 mm deeper); the 2x
    disc's largest excursion over the 0.4 s is 0.025 cell, its rotation 0.005 rad."""
    model, state = _disc_on_bed(2.0, alpha=0.6)
    run_to(model, state, 0.6)
    body = state.bodies[0]
    x0, q0 = body.x.copy(), body.orientation
    path = []
    for t in np.arange(0.65, 1.001, 0.05):
        run_to(model, state, t)
        path.append(body.x.copy())
    path = np.array(path)
    assert body.x[1] > BED - 2 * R, body.x
    assert np.abs(path - x0).max() < 0.1 * H, np.abs(path - x0).max(axis=0) / H
    assert abs(body.orientation - q0) < 0.01
    heavy_model, heavy = _disc_on_bed(4.0, alpha=0.6)
    run_to(heavy_model, heavy, 0.6)
    assert BED - 2 * R < heavy.bodies[0].x[1] < x0[1] - 0.2 * H, (heavy.bodies[0].x, x0)


def test_moving_blade_pushes_sand_ahead_and_none_passes_through():
    """A kinematic blade (a box collider moving at a constant 0.4 m/s along the floor) ploughs
    into a sand bed: the sand ahead of it piles up well above the bed and is pushed forward,
    no faster than 2.5 times the blade (measured: at most 1.9 times), no particle is ever
    inside the blade or behind it, and the blade keeps exactly to its path (the sand cannot
    push it back)."""
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    bed, v = 0.06, 0.4
    data = {"domain": {"size": [0.4, 0.2], "cell_size": H}, "time": {"end": 0.5},
            "material": {"alpha": 0.5},
            "sand": [{"shape": "box", "min": [0.1, 0.0], "max": [0.4, bed]}],
            "collider": [{"shape": "box", "min": [0.05, 0.0], "max": [0.08, 0.12],
                          "velocity": [v, 0.0]}]}
    model, state = build(parse_scene(data))
    blade = model.movers[0]
    x0 = state.x.copy()
    for t in (0.05, 0.1, 0.15, 0.2):
        run_to(model, state, t)
        c = blade.centre(state.t)
        assert np.array_equal(c, np.array([0.065, 0.06]) + np.array([v, 0.0]) * state.t)
        assert blade.body(state.t, 0.0).signed_distance(state.x).min() > 0      # none inside
        assert not np.any(state.x[:, 0] < c[0] - 0.015)                         # none behind
        # no grain squirted along the blade (without ``Coupling.sand_share``: 1.1-1.3 m/s)
        assert np.linalg.norm(state.v, axis=1).max() < 2.5 * v
    front = c[0] + 0.015
    ahead = (state.x[:, 0] > front) & (state.x[:, 0] < front + 0.05)
    # a heap in front of the blade: its top grain 2.46 cells above the bed with the cone (the
    # default), 2.7 with the box (3.4 with the single-pass density correction of before issue
    # 13, whose left-over over-fill the pressure expanded every step: that heap was looser,
    # bulk phi 0.984 against 0.988, and shorter); a flat bed would give under 1
    assert state.x[ahead, 1].max() > bed + 2.0 * H
    swept = x0[:, 0] < front                               # sand that was where the blade is
    assert swept.sum() > 100 and np.all(state.x[swept, 0] > front - 1e-3 * H)
    assert state.v[ahead, 0].mean() > 0.5 * v              # and it is being pushed


def _impact():
    """No gravity, far from the walls: a disc as dense as the sand at 1 m/s, aimed at a sand
    blob of 4 times its mass."""
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    data = {"domain": {"size": [0.8, 0.5], "cell_size": H, "gravity": [0.0, 0.0]},
            "time": {"end": 1.0}, "material": {"alpha": 0.5},
            "sand": [{"shape": "sphere", "center": [0.4, 0.25], "radius": 0.06}]}
    model, state = build(parse_scene(data))
    r = 0.03
    body = RigidBody("sphere", model.material.density * np.pi * r * r, np.array([0.22, 0.25]),
                     np.array([1.0, 0.0]), radius=r)
    state.bodies = [body]
    return model, state, body


def test_momentum_of_sand_and_body_through_an_impact():
    """The disc of ``_impact`` strikes the blob and gives it over a third of its momentum.
    Total momentum (sand plus body) stays within 15% of the initial one through the impact.

    Why 15%: the coupling itself exchanges equal and opposite impulses (the QPs give the sand
    W f of each face and the body the rest, phi_s f: the next test, to rounding; the push-out's
    impulse on the grains is taken from the body: ``test_push_out_conserves_momentum``), and
    neither the walls (none touched) nor the QPs' inexactness (body and sand get the same f)
    lose any. The sand's own velocity update is not momentum-conserving: it divides the face
    impulse by the donor-cell volume fraction (what the QPs assumed, which keeps statics exact)
    rather than by the face's splatted mass, and surface faces take their neighbour's change.
    Budget at a8676e3 (x momentum, fractions of the initial): at the impact (t = 0.10 s) +7.5%,
    of which +4.4% on the faces the disc covers in part (sand smeared into it, face mass above
    W phi_donor), +2.0% surface extrapolation, +1.1% donor denominators elsewhere; by t = 0.3 s
    the covered faces' +4.4% is offset by -3.3% surface and -2.3% bulk (total -1.2%). Giving the
    sand exactly W f on the covered faces (denominator face mass / W) removes their share, but
    the bulk and surface terms then reach -4.9% by 0.3 s, and a disc resting on sand sinks
    0.8 cm deeper and moves by 0.3-0.4 cell (test_friction_holds_...: < 0.1 cell). The figure
    is sensitive to rounding-level changes of the solver (the test samples t = 0.10 s, near the
    impact's peak): 6.9% at 04b1bd2, 12.9% with b9c43f2's fused kernels but the former
    power-iteration pressure step, 6.9% at a8676e3; so 15% is not tightened. In the same
    impact with a sand disc instead of the body the sand's update alone moved the total by up
    to 13% (solver of 10e9aa5) and 7% (b720472). (With the velocity update divided by the face
    mass and no surface extrapolation the sand-sand impact conserves momentum to 1e-15 and this
    one to 1.3%, but then a resting pile or body is no longer static.)"""
    model, state, body = _impact()

    def momentum():
        return (state.m[:, None] * state.v).sum(axis=0) + body.mass * body.v

    p0 = momentum()
    errors = []
    for t in np.arange(0.05, 0.301, 0.05):
        run_to(model, state, t)
        errors.append(np.abs(momentum() - p0) / p0[0])
    assert body.mass * body.v[0] < 0.6 * p0[0]                    # it did hit the blob
    assert state.x.min() > 0.1 and state.x.max() < 0.7             # nothing near the walls
    assert np.max(errors) < 0.15, np.max(errors, axis=0)


def test_coupling_exchanges_equal_and_opposite_impulses(monkeypatch):
    """In every step of the impact of ``_impact`` the QPs' impulse field f acts on sand and
    body in proportion to their shares of each face: the sand's W f (in momentum units
    rho h^(d+1) / dt) and the body's momentum change m dV (from phi_s f) sum to that of
    sum_f f, which vanishes (internal stresses, no wall touched): the exchange itself conserves
    linear momentum to rounding, whatever the QPs' residuals."""
    import sandflow.solver.step as S
    model, state, body = _impact()
    seen = []
    solve = S.solve_stresses

    def record(model, region, state, fields, vstar, dt, stats, coupling=None):
        out = solve(model, region, state, fields, vstar, dt, stats, coupling)
        seen.append((region.grid.cell_size, dt, coupling, out))
        return out

    monkeypatch.setattr(S, "solve_stresses", record)
    run_to(model, state, 0.15)
    rho, d = model.material.density, 2
    checked = 0
    for h, dt, coupling, (impulse, _, body_dv) in seen:
        scale = rho * h ** (d + 1) / dt
        sand = scale * np.array([(coupling.W[a] * impulse[a]).sum() for a in range(d)])
        solid = body.mass * body_dv[0][:d]
        if np.abs(solid).max() < 1e-4 * body.mass:       # not in contact
            continue
        checked += 1
        assert np.abs(sand + solid).max() <= 1e-9 * np.abs(solid).max(), (sand, solid)
    assert checked > 10


@pytest.mark.parametrize("d", [2, 3])
def test_push_out_conserves_momentum(d):
    """Grains found inside a moving, spinning body are put on its surface with their inward
    relative velocity removed; the body takes the opposite impulse, so linear and angular
    momentum (about the origin) of grains plus body are unchanged (to rounding)."""
    from sandflow.solver.bodies import push_particles_out
    rng = np.random.default_rng(0)
    omega = 3.0 if d == 2 else np.array([1.0, -2.0, 0.5])
    body = RigidBody("box", 2.0, np.full(d, 0.5), np.r_[1.0, -0.5, 0.3][:d],
                     half=np.r_[0.2, 0.1, 0.15][:d], omega=omega,
                     orientation=0.3 if d == 2 else np.array([0.9, 0.1, 0.3, 0.2]))
    x = 0.5 + 0.25 * rng.uniform(-1, 1, (400, d))
    v = rng.standard_normal((400, d))
    m = rng.uniform(0.5, 1.5, 400)

    def moment(r, p):
        return r[:, 0] * p[:, 1] - r[:, 1] * p[:, 0] if d == 2 else np.cross(r, p)

    def totals(x, v, body):
        lin = (m[:, None] * v).sum(0) + body.mass * body.v
        spin = (body.inertia_body * body.omega if d == 2 else
                body.rotation() @ (body.inertia_body * (body.rotation().T @ body.omega)))
        ang = (moment(x, m[:, None] * v).sum(0)
               + moment(body.x[None], body.mass * body.v[None])[0] + spin)
        return lin, ang

    assert (body.signed_distance(x) < 0).sum() > 50
    before, v0 = body.copy(), v.copy()
    push_particles_out([body], x, v, 1e-3, m=m)
    assert body.signed_distance(x).min() > 0
    # the grains' impulses act at their new positions (on the surface): compare there
    lin0, ang0 = totals(x, v0, before)
    lin1, ang1 = totals(x, v, body)
    assert np.abs(body.v - before.v).max() > 0.01                  # the body felt it
    assert np.allclose(lin1, lin0, rtol=0, atol=1e-12 * np.abs(lin0).max())
    assert np.allclose(ang1, ang0, rtol=0, atol=1e-12 * np.abs(ang0).max())


def test_a_disc_dropped_on_a_disc_stays_on_it():
    """Bodies meet each other through the pressure constraint (phi + sum of phi_s <= 1, also with
    no sand between them): a disc dropped at 1 m/s onto a resting one, slightly off-centre,
    neither passes into it by more than half a cell nor through it, and ends resting on the
    floor or on the other disc (measured at f71cb26: deepest overlap 0.23 cell)."""
    model, state = make((0.4, 0.4), H, [{"shape": "box", "min": [0.0, 0.0], "max": [0.02, 0.01]}],
                        alpha=0.5)
    mass = 2000.0 * np.pi * R * R
    state.bodies = [RigidBody("sphere", mass, np.array([0.2, 0.05]), np.zeros(2), radius=R),
                    RigidBody("sphere", mass, np.array([0.205, 0.25]), np.array([0.0, -1.0]),
                              radius=R)]
    gaps = []
    run_to(model, state, 0.5, on_step=lambda *a: gaps.append(
        np.linalg.norm(state.bodies[0].x - state.bodies[1].x) - 2 * R))
    low, high = sorted(state.bodies, key=lambda b: b.x[1])
    assert min(gaps) > -0.5 * H, min(gaps)
    assert low.x[1] > R - 0.5 * H                    # the lower disc is not pushed into the floor
    assert high.x[1] > low.x[1] + R                  # the upper one did not pass the lower one
    assert np.all(np.abs(np.array([b.v for b in state.bodies])) < 0.5)    # no explosion


def _drop_on_floor(dim, bed, yield_set=None, seed=0):
    """A disc (2D, 8 cells across, h = 1 cm) or sphere (3D, 3 cells across, h = 2 cm) 8x as
    dense as the sand, dropped at 1 m/s on the bare floor (bed = 0; a little sand rests in a
    corner, away from it) or into a bed-cell layer of sand; run to 0.4 s (bare floor) or 0.9 s
    (layer), then 0.1 s more. Returns (model, the body, its centre at the window's start, per
    step of the window: (bottom above the floor [cells], speed, vertical velocity))."""
    h, D = (0.01, 8) if dim == 2 else (0.02, 3)
    L = 0.3 if dim == 2 else 0.24
    r = D * h / 2
    top = bed * h if bed else 2 * h
    sand = [{"shape": "box", "min": [0.0] * dim,
             "max": ([L] * (dim - 1) if bed else [2 * h] * (dim - 1)) + [top]}]
    model, state = make((L,) * dim, h, sand, alpha=0.5, yield_set=yield_set,
                        particles={"seed": seed} if seed else None)
    volume = np.pi * r * r if dim == 2 else 4 / 3 * np.pi * r**3
    centre = np.full(dim, L / 2)
    centre[-1] = r + (bed * h + 0.01 if bed else 0.02)
    v = np.zeros(dim)
    v[-1] = -1.0
    state.bodies = [RigidBody("sphere", 8 * model.material.density * volume, centre, v, radius=r)]
    start = 0.9 if bed else 0.4
    run_to(model, state, start)
    body = state.bodies[0]
    x0 = body.x.copy()
    record = []
    run_to(model, state, start + 0.1, on_step=lambda *a: record.append(
        ((body.x[-1] - r) / h, np.linalg.norm(body.v), body.v[-1])))
    return model, body, x0, np.array(record)


@pytest.mark.parametrize("dim, bed, yield_set", [(2, 0, None), (3, 0, None), (3, 2, "box"),
                                                 (3, 2, "cone")])
def test_a_dense_body_dropped_on_the_floor_stays_on_it(dim, bed, yield_set):
    """``_drop_on_floor``: over the window (0.4-0.5 s on the bare floor, 0.9-1.0 s in the
    2-cell layer) the body's bottom is never more than 0.1 cell below the floor; on the bare
    floor its speed stays below 1 mm/s and its centre moves by less than 0.1 mm. Before the
    wall contact (9108726) the disc ended 0.37 cell and the sphere 0.42 cell below the floor on
    the bare floor, where the wall pressures do not stop them (docs/method.md, Rigid bodies).

    The 3D sphere in the layer with the cone (the default): the cone holds the film under it
    better than the box (it is strong in extension), so at 0.9 s the sphere still rests on 0.15
    cell of sand it is squeezing out, sinking by 0.006-0.009 cell per 0.1 s (to 0.11 cell at
    1.5 s); asserted: above the floor, and sinking by under 0.05 cell in the 0.1 s. With the
    box it is on the floor by 0.75 s. The 2D disc in the layer: below."""
    model, body, x0, record = _drop_on_floor(dim, bed, yield_set)
    h = model.grid.cell_size
    assert record[:, 0].min() > -0.1, record[:, 0].min()
    if bed and model.material.yield_set == "cone":     # still on a thin film
        assert record[:, 0].min() > 0.0, record[:, 0].min()
        assert x0[-1] - body.x[-1] < 0.05 * h, body.x - x0
    elif not bed:
        assert record[:, 1].max() < 1e-3, record[:, 1].max()
        assert np.linalg.norm(body.x - x0) < 1e-4, body.x - x0


def test_a_dense_disc_dropped_into_a_thin_layer_stays_on_a_film_of_it():
    """The 2D disc of ``_drop_on_floor`` in the 2-cell layer, over particle seeds 0-4, in the
    0.9-1.0 s window: it still sits on a film of the sand it is squeezing out (its bottom 0.26-
    0.63 cell above the floor, measured), in most runs at rest (the median over the seeds sinks
    by under 0.02 cell: measured 0.0006), and none sinks through the film (each by under 0.5
    cell). Its motion there is chaotic: it sank by 0.0006 / -0.0009 / 0.0094 / 0.185 / 0.0003
    cell over seeds 0-4 (seed 3 in an episode of squeezing out, its lowest vertical speed -37
    mm/s), and the same run with the disc's start 1 ulp higher ended the window 0.013 cell
    higher instead of 0.0006 lower; so the single trajectory's speed and displacement at the
    0.1 mm level that were asserted before (seed 0 alone: seeds 2 and 3 failed them) are not a
    property of the scheme. It also rolls to and fro on the film (not asserted)."""
    sinks = []
    for seed in range(5):
        model, body, x0, record = _drop_on_floor(2, 2, seed=seed)
        h = model.grid.cell_size
        assert record[:, 0].min() > 0.0, (seed, record[:, 0].min())
        sinks.append((x0[-1] - body.x[-1]) / h)
    assert max(sinks) < 0.5, sinks
    assert np.median(sinks) < 0.02, sinks


def test_a_tilted_box_dropped_on_a_static_collider_lands_flat_on_it():
    """A box body (6 x 3 cells, 32x as dense as the sand, tilted by 0.3 rad) dropped at 1 m/s
    on a static collider: over 0.35-0.45 s none of its corners is inside the collider by more
    than 0.1 cell, it lies flat on it, its vertical speed stays below 1 mm/s and its speed
    below 2 mm/s (it moves at up to 1.1 mm/s after the step that ends a run, decaying
    within 0.1 s; 1.3-1.8 mm/s on the frictionless contact). Before the wall
    contact (9108726) it was 0.16 cell inside it at 0.4 s, tilted by 0.034 rad (0.54 cell at
    the impact; an 8x dense one 0.30 cell at the impact, 0.004 cell at 0.4 s)."""
    from sandflow.solver.bodies import wall_contacts
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    data = {"domain": {"size": [0.3, 0.3], "cell_size": H},
            "material": {"alpha": 0.5, "wall_friction": 0.5},
            "time": {"end": 1.0}, "sand": [{"shape": "box", "min": [0, 0], "max": [0.02, 0.02]}],
            "collider": [{"shape": "box", "min": [0.1, 0.0], "max": [0.3, 0.05]}]}
    model, state = build(parse_scene(data))
    half = np.array([0.03, 0.015])
    state.bodies = [RigidBody("box", 32 * 2000.0 * 4 * half.prod(), np.array([0.2, 0.1]),
                              np.array([0.0, -1.0]), half=half, orientation=0.3)]
    boxes = [c.snapped(model.grid) for c in model.colliders]
    body = state.bodies[0]
    run_to(model, state, 0.35)
    record = []
    run_to(model, state, 0.45, on_step=lambda *a: record.append(
        (max([c[2] for c in wall_contacts(body, model.grid.size, boxes)] + [0.0]) / H,
         np.linalg.norm(body.v), body.v[1])))
    record = np.array(record)
    assert record[:, 0].max() < 0.1, record[:, 0].max()
    assert record[:, 1].max() < 2e-3, record[:, 1].max()
    assert np.abs(record[:, 2]).max() < 1e-3, record[:, 2]
    assert abs(body.orientation) < 0.01 and abs(body.x[1] - 0.05 - half[1]) < 0.1 * H, body.x


def _slide(dim, layer, ratio, t_settle, t_end, v0=0.5, wait=0.05, seed=None):
    """A box body (6 x 4 cells, 6 x 6 x 4 in 3D, h = 1 cm / 2 cm) resting on the floor
    (wall_friction 0.5), bare
    (a little sand in a corner) or in a layer of sand ``layer`` [m] deep, given the horizontal
    speed v0 at t_settle: the distance it slides by t_end [m], and its final speed (``seed``:
    the particles' jitter seed, default the scene's)."""
    h = 0.01 if dim == 2 else 0.02
    L = 0.3 if dim == 2 else 0.36
    half = np.array([3 * h] * (dim - 1) + [2 * h])
    sand = [{"shape": "box", "min": [0.0] * dim,
             "max": ([L] * (dim - 1) + [layer]) if layer else [2 * h] * dim}]
    model, state = make((L,) * dim, h, sand, alpha=0.5, wall_friction=0.5,
                        particles=None if seed is None else {"seed": seed})
    centre = np.full(dim, 0.1 if dim == 2 else 0.12)
    centre[-1] = layer + half[-1] + (0.002 if layer else 0.0)
    state.bodies = [RigidBody("box", ratio * model.material.density * np.prod(2 * half), centre,
                              np.zeros(dim), half=half)]
    body = state.bodies[0]
    run_to(model, state, t_settle)
    body.v = body.v + np.eye(dim)[0] * v0
    x0 = body.x.copy()
    run_to(model, state, t_end - wait)
    before = body.x[0] - x0[0]
    run_to(model, state, t_end)
    return body.x[0] - x0[0], before


@pytest.mark.parametrize("dim", [2, 3])
def test_a_box_sliding_on_the_bare_floor_stops_after_the_coulomb_distance(dim):
    """A box body 4x as dense as the sand, sliding at 0.5 m/s on the bare floor, stops within
    10% of v^2 / (2 mu g) = 25.5 mm with mu = wall_friction = 0.5 and stays (the last 0.05 s: under
    0.1 mm): measured 24.2 mm in 2D, 23.3 mm in 3D, the same before the contact's friction
    (the wall pressure under the box holds it, and the QP's wall friction, alpha times that
    pressure, stops it)."""
    distance, before = _slide(dim, 0.0, 4.0, 0.0, 0.2)
    expected = 0.5**2 / (2 * 0.5 * 9.81)
    assert abs(distance / expected - 1) < 0.1, (distance, expected)
    assert abs(distance - before) < 1e-4, (distance, before)


def test_a_dense_box_sliding_on_the_floor_in_a_thin_layer_stops_after_the_coulomb_distance():
    """2D: a box body 32x as dense as the sand, resting in a 1-cell layer of sand (on 1.4 mm of
    it), given 0.5 m/s along the floor: pressed onto the floor, it stops, on the mean of three
    jitter seeds, within 10% of v^2 / (2 mu g) = 25.5 mm (mu = wall_friction = 0.5). Here the wall
    contact carries the box's load (the QP's wall pressures do not: docs/method.md, Rigid
    bodies), so its Coulomb friction stops it by t = 0.5 s. Over the next 0.1 s it moves by
    less than 0.05 cell (the sand it ploughed up may push it back a little).

    Why three seeds: one run's distance depends on the jitter of the sand under the box and
    moves by several percent with rounding-level changes. Eight seeds gave 0.94-1.27x (mean
    1.02) at a99cc6e and 0.95-1.13x (mean 1.00) with ``coupling.GRAVITY_KICK_SHARE``; the
    default seed alone read 1.07x then 1.13x. Measured here (seeds default / 1 / 2): 1.126 /
    0.960 / 0.979, mean 1.02. With the frictionless contact it slid 51.3 mm (2.0x, at
    c7eef67)."""
    expected = 0.5**2 / (2 * 0.5 * 9.81)
    ratios = []
    for seed in (None, 1, 2):
        distance, before = _slide(2, 0.01, 32.0, 0.3, 0.6, wait=0.1, seed=seed)
        ratios.append(before / expected)
        assert abs(distance - before) < 0.05 * 0.01, (seed, distance, before)
    assert abs(np.mean(ratios) - 1) < 0.1, ratios


def test_a_dense_box_sliding_on_a_static_collider_stops_after_the_coulomb_distance():
    """2D: a box body (6 x 3 cells) 32x as dense as the sand, lying on a static collider, given
    0.3 m/s: it stops within 10% of v^2 / (2 mu g) = 9.2 mm (mu = wall_friction = 0.5) (measured 8.8 mm). The wall
    pressure carries its load, and the QP's wall friction stops it, once the friction unknowns
    on the wall edges under it are not fixed as inert (``CoupledTerm._inert``): their curvature
    is the heavy body's alone (the sand's share W^2 ~ 0), and fixed to 0 they let it slide
    44 mm in 0.2 s, still at 0.17 m/s (a 4x dense one stopped in 8.3 mm)."""
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    data = {"domain": {"size": [0.3, 0.3], "cell_size": H},
            "material": {"alpha": 0.5, "wall_friction": 0.5},
            "time": {"end": 1.0}, "sand": [{"shape": "box", "min": [0, 0], "max": [0.02, 0.02]}],
            "collider": [{"shape": "box", "min": [0.1, 0.0], "max": [0.3, 0.05]}]}
    model, state = build(parse_scene(data))
    half = np.array([0.03, 0.015])
    state.bodies = [RigidBody("box", 32 * 2000.0 * 4 * half.prod(), np.array([0.16, 0.05 + half[1]]),
                              np.array([0.3, 0.0]), half=half)]
    body = state.bodies[0]
    run_to(model, state, 0.15)
    before = body.x[0] - 0.16
    run_to(model, state, 0.2)
    expected = 0.3**2 / (2 * 0.5 * 9.81)
    assert abs(before / expected - 1) < 0.1, (before, expected)
    assert abs(body.x[0] - 0.16 - before) < 1e-4, (body.x[0] - 0.16, before)


@pytest.mark.parametrize("mu, slips", [(0.1, True), (1.0, False)])
def test_wall_contact_friction_cone(mu, slips):
    """``resolve_wall_contact`` with friction, 3D: a sphere pressed into the floor at 1 m/s
    while sliding diagonally at 0.3 m/s per axis, not spinning. The normal impulse is m x 1 m/s.
    mu = 0.1: it slides on, the friction impulse at its bound mu m x 1 m/s and opposite to the
    slip (the centre loses 0.1 m/s, its direction kept: a round cone, not a box); mu = 1: the
    contact point sticks, and the sphere rolls at 5/7 of the speed (I = 2/5 m r^2)."""
    from sandflow.solver.bodies import resolve_wall_contact
    r = 0.05
    body = RigidBody("sphere", 3.0, np.array([0.5, 0.5, r]), np.array([0.3, 0.3, -1.0]),
                     radius=r)
    resolve_wall_contact(body, np.ones(3), slop=1e-3, sweeps=10, friction=mu)
    speed = np.hypot(0.3, 0.3)
    assert abs(body.v[2]) < 1e-12
    assert abs(body.v[0] - body.v[1]) < 1e-12                  # along the slip
    contact = body.v + np.cross(body.omega, np.array([0.0, 0.0, -r]))
    if slips:
        assert abs(np.hypot(*body.v[:2]) - (speed - mu)) < 1e-9, body.v
        # the contact point's slip drops by mu (1/m + r^2/I) m = 3.5 mu: still slipping
        assert abs(np.hypot(*contact[:2]) - (speed - 3.5 * mu)) < 1e-9, contact
    else:
        assert abs(np.hypot(*body.v[:2]) - 5 / 7 * speed) < 1e-9, body.v
        assert np.abs(contact).max() < 1e-9, contact


def test_wall_contact_solver_gives_symmetric_contacts_equal_impulses():
    """``bodies._contact_impulses`` on a hand-built symmetric case, 3D: a body (m = 2 kg,
    inertia diag(0.01, 0.01, 0.02) kg m^2) touches the floor at 4 points (+-a, +-a) in the
    horizontal plane of its centre (no moment arm for the friction about a horizontal axis, so
    no load shifts to the front), pressed in at 0.1 m/s while sliding obliquely at
    (0.3, 0.2) m/s, mu = 0.5. The 4 points are alike: their normal impulses are equal to 1e-8
    (relative), they sum to m x 0.1 m/s, and each point's friction impulse is at its bound
    mu lam_i, opposite to the sliding (to 1e-9 rad): the body keeps its heading and does not
    spin. With the sequential Gauss-Seidel it replaced the normal impulses were equal here too,
    but each point's friction was its stopping impulse -K^-1 u_t (K = T_i M^-1 T_i^T, not
    isotropic off the centre) projected radially onto the disc: 3.8 and 5.2 deg to either side
    of opposite the slip, the body's heading turned by 0.1 deg."""
    from sandflow.solver.bodies import _contact_impulses, _point_row, _tangents
    centre = RigidBody("sphere", 2.0, np.zeros(3), np.zeros(3), radius=0.1)   # rows about 0
    minv = np.diag(1 / np.array([2.0, 2.0, 2.0, 0.01, 0.01, 0.02]))
    a, n = 0.05, np.array([0.0, 0.0, 1.0])
    points = [np.array([sx * a, sy * a, 0.0]) for sx in (-1, 1) for sy in (-1, 1)]
    J = np.array([_point_row(centre, p, n) for p in points])
    T = np.array([[_point_row(centre, p, t) for t in _tangents(n)] for p in points])
    V, lam, tau = _contact_impulses(J, T, minv, np.array([0.3, 0.2, -0.1, 0, 0, 0]), 0.5)
    assert np.ptp(lam) <= 1e-8 * lam.max(), lam
    assert abs(lam.sum() - 2.0 * 0.1) < 1e-12, lam
    force = np.einsum("ikj,ik->ij", T, tau)[:, :2]           # each point's friction, world x, y
    slip = np.array([0.3, 0.2]) / np.hypot(0.3, 0.2)
    assert np.allclose(np.linalg.norm(force, axis=1), 0.5 * lam, rtol=1e-9, atol=0), (force, lam)
    across = force[:, 0] * slip[1] - force[:, 1] * slip[0]
    assert np.all(np.abs(across) <= 1e-9 * np.linalg.norm(force, axis=1)), force
    assert np.all(force @ slip < 0), force
    assert abs(V[2]) < 1e-12 and np.abs(V[3:]).max() < 1e-12, V


def test_a_box_sliding_on_its_corners_keeps_its_heading_and_does_not_spin():
    """The wall contact alone (no sand, no QP), 3D: a box (half extents 3 x 3 x 1.5 cm, 4x
    the sand's 1600 kg/m^3) lying on the floor, set sliding at 0.5 m/s, each step (1 ms) as in
    ``step.step``: gravity, the move, ``resolve_wall_contact`` (slop 0.5 mm, mu = 0.5). Along
    the diagonal (1, 1) / sqrt(2), obliquely along (3, 2) and, turned by 0.4 rad about the
    vertical, along x: its horizontal displacement keeps the initial heading within 0.01 deg,
    it spins at under 1e-3 rad/s and it stops within 10% of v^2 / (2 mu g) = 25.5 mm.
    Measured: 0.000 deg, 0 rad/s (to rounding), 25.73 mm (1.010x) in all three. With the
    sequential Gauss-Seidel (10 sweeps; converged: the same with 1000) it was 0.000 deg / 0 /
    1.010x on the diagonal, but +2.3 deg / 0.41 rad/s / 1.029x along (3, 2) and -3.6 deg /
    0.47 rad/s / 1.069x turned (each corner's friction was projected radially in the metric of
    its own, anisotropic, inverse mass matrix, not opposite to its slip)."""
    from sandflow.solver.bodies import resolve_wall_contact
    half, mu, v0, dt = np.array([0.03, 0.03, 0.015]), 0.5, 0.5, 1e-3
    expected = v0**2 / (2 * mu * 9.81)
    for heading, turn in [(np.pi / 4, 0.0), (np.arctan2(2, 3), 0.0), (0.0, 0.4)]:
        direction = np.array([np.cos(heading), np.sin(heading), 0.0])
        start = np.array([0.5, 0.5, half[2]])
        body = RigidBody("box", 4 * 1600 * np.prod(2 * half), start, v0 * direction, half=half,
                         orientation=np.array([np.cos(turn / 2), 0, 0, np.sin(turn / 2)]))
        spin = 0.0
        for _ in range(200):
            body.v = body.v + dt * np.array([0.0, 0.0, -9.81])
            body.integrate(dt)
            resolve_wall_contact(body, np.ones(3), (), 5e-4, friction=mu)
            spin = max(spin, abs(body.omega[2]))
        moved = body.x - start
        veer = np.degrees(np.arctan2(moved[1], moved[0]) - heading)
        assert abs(veer) < 0.01, (heading, turn, veer)
        assert spin < 1e-3, (heading, turn, spin)
        assert abs(np.hypot(*moved[:2]) / expected - 1) < 0.1, (heading, turn, moved)
        assert np.linalg.norm(body.v) < 1e-6, body.v
