"""Over-fill the density correction leaves, and what the pressure makes of it (issue 13, D1 of
the friction review).

Run from the repository root, e.g.
    PYTHONPATH=src:. .venv/bin/python dev/probes/density_overfill.py pile
    SET="solver.density_passes=1 solver.pressure_overfill=100" PYTHONPATH=src:. \
        .venv/bin/python dev/probes/density_overfill.py collapse 2 10 0.0

Commands:
  pile [T0 T1]          validation/scenes/repose_2d.toml, alpha 0.5, PIC, seed 0: run to T0
                        (default 2.0 s), then record every step up to T1 (default 2.5 s)
  collapse A N [FLIP]   validation lube2005 collapse, L0 = 0.2 m, L0/h = N, to rest: runout
                        (L - L0)/L0, and the over-fill statistics over the first 3 tau
  hydro                 validation/hydrostatics.py's columns and layer: pressure gradient and
                        floor load / weight (at 0.5 s, and per step over 0.3-0.5 s)
Environment: SET (space-separated --set overrides, e.g. solver.density_passes=4).

Per step it records the largest phi before the correction, the over-fill left after it
(StepStats.max_overfill), the passes, the density phase's wall time, and the expansion speed
the stress QPs impose on the cells still over 1 + 1e-3: max over them of -div(q) h / dt (q the
final face flux, in cells per step), as the review measured it. At the end: grain speeds
(median, 99th percentile) and the fastest upward grain speed over the window.
"""
import math
import os
import sys
import time

import numpy as np

import sandflow.solver.step as st
from sandflow.solver.operators import divergence

SET = tuple(os.environ.get("SET", "").split())


def instrument(rec):
    """Wrap step.correct_density / step.solve_stresses to append one record per step."""
    cd0, ss0 = st.correct_density, st.solve_stresses
    cur = {"dx": 0.0}
    import sandflow.solver.density_correction as dens
    pd0 = dens.DensityCorrection.particle_displacement

    def pd(self, pos, face_disp, max_cells):
        out = pd0(self, pos, face_disp, 1e300)      # unclamped, to record its length
        length = np.linalg.norm(out, axis=1) / self.mask.grid.cell_size
        cur["dx"] = max(cur["dx"], float(length.max()))
        scale = np.minimum(1.0, max_cells / np.maximum(length, 1e-300))
        return out * scale[:, None]
    dens.DensityCorrection.particle_displacement = pd

    def cd(m, region, s, fields, stats, coupling=None):
        cur["dx"] = 0.0
        t0 = time.perf_counter()
        out = cd0(m, region, s, fields, stats, coupling)
        cur["t"] = time.perf_counter() - t0
        # holes the correction opened: bulk cells (themselves and their 2d neighbours > 0.95
        # before) that it left below 0.9
        bulk = fields.phi > 0.95
        for a in range(fields.phi.ndim):
            for sh in (1, -1):
                bulk &= np.roll(fields.phi, sh, a) > 0.95
        cur["holes"] = int((bulk & (out.phi < 0.9)).sum())
        return out

    def ss(m, region, s, fields, vstar, dt, stats, coupling=None):
        res = ss0(m, region, s, fields, vstar, dt, stats, coupling)
        impulse, donor, _ = res
        h = region.grid.cell_size
        q0 = [d * v * (dt / h) for d, v in zip(donor, vstar)]
        grow = -divergence(region.mask, [a + b for a, b in zip(q0, impulse)])
        over = (fields.phi > 1.001) & region.mask.fluid_cell
        expand = float(np.maximum(-grow[over], 0).max()) * h / dt if over.any() else 0.0
        v = np.linalg.norm(s.v, axis=1)
        rec.append(dict(holes=cur["holes"], stats=stats, v99=float(np.quantile(v, 0.99)), vup=float(s.v[:, -1].max()),
                        dx=cur["dx"], before=stats.max_phi - 1, left=stats.max_overfill,
                        passes=stats.density_passes, t=cur["t"], expand=expand, dt=dt,
                        iters=stats.density_iterations,
                        frac=float(over.sum() / max((fields.phi > 0.5).sum(), 1))))
        return res
    st.correct_density, st.solve_stresses = cd, ss


def summary(rec, h):
    left = np.array([r["left"] for r in rec])
    dt = np.array([r["dt"] for r in rec])
    exp = np.array([r["expand"] for r in rec])
    tt = np.array([r["t"] for r in rec])
    return (f"{len(rec)} steps (dt {1e3 * dt.mean():.2f} ms); over-fill before "
            f"{np.mean([r['before'] for r in rec]):.4f} mean of step max; left after: mean "
            f"{left.mean():.4f} max {left.max():.4f}; cells > 1.001 after {np.mean([r['frac'] for r in rec]):.3f} "
            f"of sand; (phi-1)h/dt mean {(left * h / dt).mean():.4f} m/s max {(left * h / dt).max():.4f}; "
            f"QP expansion of cells > 1.001: mean {1e3 * exp.mean():.2f} mm/s max {1e3 * exp.max():.2f} mm/s; "
            f"passes mean {np.mean([r['passes'] for r in rec]):.2f} max {max(r['passes'] for r in rec)}; "
            f"density iters/step {np.mean([r['iters'] for r in rec]):.1f}; density time/step "
            f"{1e3 * tt.mean():.2f} ms of {1e3 * np.mean([sum(r['stats'].times.values()) for r in rec]):.1f} ms; largest correction asked {max(r['dx'] for r in rec):.3f} cell; "
            f"grain v99 (at the steps' start) mean {1e3 * np.mean([r['v99'] for r in rec]):.2f} mm/s; "
            f"fastest upward grain {1e3 * max(r['vup'] for r in rec):.1f} mm/s; holes opened "
            f"{sum(r['holes'] for r in rec)}")


def pile(t0=2.0, t1=2.5):
    from validation.common import scene
    from sandflow.simulation import advance, build
    model, state = build(scene("repose_2d", ["material.alpha=0.5", "solver.flip_ratio=0.0",
                                             "particles.seed=0", *SET]))
    c0 = time.process_time()
    advance(model, state, t0)
    rec = []
    instrument(rec)
    vup = 0.0
    while state.t < t1 - 1e-12:
        st.step(model, state, st.time_step(model, state, t1 - state.t))
        vup = max(vup, float(state.v[:, 1].max()))
    v = np.linalg.norm(state.v, axis=1)
    top = float(state.x[:, 1].max())
    print(f"pile {' '.join(SET)} [{t0}-{t1} s]: " + summary(rec, model.grid.cell_size)
          + f"; grain speed median {1e3 * np.median(v):.2f} mm/s, 99% "
          f"{1e3 * np.quantile(v, 0.99):.2f} mm/s, fastest upward {1e3 * vup:.2f} mm/s; "
          f"top grain {top:.4f} m; cpu {time.process_time() - c0:.0f} s")


def collapse(a, n, flip=0.0):
    import validation.lube2005_collapse as lube
    from validation.common import simulate
    L0 = 0.2
    sc, tau = lube.collapse_scene(a, L0, L0 / n, flip, None, 9.81, SET)
    rec = []
    instrument(rec)
    c0 = time.process_time()
    r = simulate(sc, sample_dt=tau / 20, settle_speed=0.005 * math.sqrt(9.81 * a * L0),
                 settle_time=tau, min_time=4 * tau)
    d = lube.deposit(r.model, r.state)
    dts = np.cumsum([x["dt"] for x in rec])
    early = [x for x, t in zip(rec, dts) if t <= 3 * tau]
    print(f"collapse a={a} L0/h={n} flip={flip} {' '.join(SET)}: runout "
          f"{(d['front'] - L0) / L0:.2f} q999 {(d['q999'] - L0) / L0:.2f} H_inf/L0 "
          f"{d['H_inf'] / L0:.2f} (t_end {r.state.t / tau:.1f} tau); first 3 tau: "
          + summary(early, r.model.grid.cell_size)
          + f"; whole run density time/step {1e3 * np.mean([x['t'] for x in rec]):.2f} ms "
          f"over {len(rec)} steps; cpu {time.process_time() - c0:.0f} s")


def hydro():
    """validation/hydrostatics.py's measures at 0.5 s, and the floor load / weight over every
    step of 0.3-0.5 s (mean, min, max): 2D and 3D columns alpha = 0, 2D wide layer alpha = 0.5."""
    from sandflow.measures import column_heights
    from validation.common import scene
    from sandflow.simulation import advance, build
    cases = [("hydrostatic_column_2d", [], "2D column alpha=0"),
             ("hydrostatic_column_3d", [], "3D column alpha=0"),
             ("hydrostatic_column_2d", ["material.alpha=0.5", "domain.size=[0.6, 0.2]",
                                        "sand.1.max=[0.6, 0.1]"], "2D wide layer alpha=0.5")]
    for name, over, label in cases:
        model, state = build(scene(name, over + list(SET)))
        grid, d, h = model.grid, model.grid.dim, model.grid.cell_size
        rho, g = model.material.density, abs(model.gravity[-1])
        weight = float(state.m.sum() * g)
        advance(model, state, 0.3)
        rec = []
        instrument(rec)
        ratios = []
        while state.t < 0.5 - 1e-12:
            st.step(model, state, st.time_step(model, state, 0.5 - state.t))
            _, p_wall = model.pressure.unpack(model.whole(state.pressure, "pressure"))
            floor = p_wall[d - 1][(slice(None),) * (d - 1) + (0,)].sum() * h ** (d - 1)
            ratios.append(float(floor) / weight)
        st.correct_density, st.solve_stresses = _ORIG
        p_cell, _ = model.pressure.unpack(model.whole(state.pressure, "pressure"))
        surface = float(column_heights(model, state).mean())
        z = (np.arange(grid.shape[-1]) + 0.5) * h
        prof = p_cell.mean(axis=tuple(range(d - 1)))
        deep = z < surface - 3 * h
        slope = float(np.polyfit(z[deep], prof[deep], 1)[0])
        r = np.array(ratios)
        syy = ""
        if d == 2 and model.material.alpha > 0:      # validation's sigma_yy = p - s_yy at mid-width
            s_diag, _ = model.friction.stresses(model.whole(state.stress, model.friction_kind))
            mid = grid.shape[0] // 2
            col = p_cell[mid] - s_diag[1][mid]
            syy = f"; d(sigma_yy)/dz / (rho g) at mid-width {-np.polyfit(z[deep], col[deep], 1)[0] / (rho * g):.4f}"
        print(f"hydro {label} {' '.join(SET)}: grad ratio {-slope / (rho * g):.4f}{syy}; floor/weight at "
              f"0.5 s {r[-1]:.4f}, over 0.3-0.5 s mean {r.mean():.4f} min {r.min():.4f} max "
              f"{r.max():.4f}; v max {np.abs(state.v).max() * 1e3:.2f} mm/s; "
              + summary(rec, h))


_ORIG = (st.correct_density, st.solve_stresses)


if __name__ == "__main__":
    cmd, args = sys.argv[1], sys.argv[2:]
    if cmd == "pile":
        pile(*map(float, args))
    elif cmd == "collapse":
        collapse(float(args[0]), int(args[1]), *(float(x) for x in args[2:]))
    elif cmd == "hydro":
        hydro()
    else:
        raise SystemExit(__doc__)
