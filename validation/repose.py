"""Angle of repose in 2D: the slope a pile settles at, against alpha, compared with the slope
the model's yield set predicts (``theory``) and with the mapping of the scene key
``friction_angle``.

Three measurements, each a scene under validation/scenes/:
- ``repose_2d`` (release): a low wide block collapses at both sides; the flanks of the deposit.
  This is the measurement the brief asks for; done for every alpha with PIC and with the
  default PIC/FLIP ratio, at three cell sizes for alpha = 0.5.
- ``repose_pour_2d`` (pour): sand added slowly from a spout above the apex of a growing heap
  (the laboratory "poured angle of repose"; least inertia).
- ``repose_wedge_2d`` (static): a wedge cut at angle beta, left alone for 1 s; bisection on beta
  gives the steepest slope that stands (the static bound of the model, no flow history).

The slope of a heap is fitted to the phi-weighted column heights H(x) on each flank, over the
columns with 0.2 H_top <= H <= 0.8 H_top (this leaves out the flat top or rounded crest and the
thin toe), contiguous from the crest outwards.
"""
from __future__ import annotations

import math

import numpy as np

from sandflow.simulation import advance, build
from sandflow.solver.state import State

from . import theory
from sandflow.measures import (axis_and_diagonal_angles, axis_and_diagonal_fits, cell_centres,
                               column_heights, flank_fit)

from .common import scene, simulate
from .framework import fmt, run_record

CASE = "repose"
ALPHAS = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.85, 1.0)
MAIN_ALPHAS = (0.3, 0.5, 0.7)
CONE_ALPHAS = (0.3, 0.5, 0.7, 1.0)   # box and cone side by side (issue 13)
ROUND_ALPHA = 0.5
ROUND_SPREAD_DEG = 2.0     # the 8 azimuths' slopes of a round 3D pile agree within this
DEFAULT_FLIP = 0.95
SETTLE_SPEED = 0.005       # [m/s] 99% of the grains slower than this for 0.3 s = settled
POUR = {"rate": 0.01, "width": 0.02, "duration": 3.0, "every": 0.02, "speed": 0.3}
"""Pour: rate [m^2/s of packed sand per unit depth], spout width [m], pouring time [s],
injection interval [s], downward speed of the new sand [m/s]; it enters 2 cells above the
highest column under the spout."""
WEDGE_CREST = 0.2          # [m]
WEDGE_MOVE = 1.0           # [cells] largest change of a column height that still counts as standing
TOLERANCE_DEG = 2.0
SEEDS = (0, 1, 2)          # jitter seeds of the PIC release runs (the angle varies by ~1 deg)


# ---------------------------------------------------------------------------- release

def release(ctx, alpha, flip, h=0.01, end=3.0, seed=0, yield_set="box"):
    """``yield_set``: "box" (thesis eq. 5.15; what this case measured before the cone became
    the default, and what PILE_ANGLE_TABLE calibrates) or "cone"."""
    label = f"release {yield_set} alpha={alpha} flip={flip} h={h}" + (f" seed={seed}" if seed else "")
    params = {"alpha": alpha, "flip": flip, "h": h, "end": end, "v": 4, "yield": yield_set}
    if seed:
        params["seed"] = seed

    def fn():
        sc = scene("repose_2d", [f"material.alpha={alpha}", f"solver.flip_ratio={flip}",
                                 f"domain.cell_size={h}", f"time.end={end}",
                                 f"particles.seed={seed}", f"material.yield={yield_set}"])
        hist = {"t": [], "angle": []}

        def sample(model, state):
            k = round(state.t / 0.05)
            if k % 5 == 0:
                f = flank_fit(cell_centres(model), column_heights(model, state))
                hist["t"].append(state.t)
                hist["angle"].append(f["mean"])

        r = simulate(sc, sample_dt=0.05, settle_speed=SETTLE_SPEED, settle_time=0.3,
                     min_time=0.5, on_sample=sample)
        x, H = cell_centres(r.model), column_heights(r.model, r.state)
        f = flank_fit(x, H)
        return {"angle": f["mean"], "left": f["left"], "right": f["right"], "lines": f["lines"],
                "n": [f["n_left"], f["n_right"]], "t_end": float(r.state.t),
                "settled": bool(r.state.t < end - 1e-9), "v99": float(r.v99[-1]),
                "x": x, "H": H, "hist": hist,
                "_runs": [run_record(CASE, label, r)]}

    return ctx.measure(CASE, label, params, fn)


# ---------------------------------------------------------------------------- pour

def pour(ctx, alpha, flip, h=0.01, yield_set="box"):
    label = f"pour {yield_set} alpha={alpha} flip={flip} h={h}"
    params = {"alpha": alpha, "flip": flip, "h": h, "pour": POUR, "v": 2, "yield": yield_set}

    def fn():
        import time
        sc = scene("repose_pour_2d", [f"material.alpha={alpha}", f"solver.flip_ratio={flip}",
                                      f"domain.cell_size={h}", f"material.yield={yield_set}"])
        model, state = build(sc)
        xc = sc.size[0] / 2
        rng = np.random.default_rng(1)
        spacing = h / sc.per_cell
        mp = float(state.m[0])
        width, every = POUR["width"], POUR["every"]
        nx = int(round(width / spacing))
        owed = 0.0
        t0 = time.perf_counter()
        while state.t < sc.end - 1e-9:
            if state.t < POUR["duration"] - 1e-9:
                owed += POUR["rate"] * every
                layers = int(owed / (width * spacing))
                if layers:
                    owed -= layers * width * spacing
                    xs = cell_centres(model)
                    under = np.abs(xs - xc) < width
                    top = float(column_heights(model, state)[under].max())
                    gx, gy = np.meshgrid(xc - width / 2 + (np.arange(nx) + 0.5) * spacing,
                                         top + 2 * h + (np.arange(layers) + 0.5) * spacing,
                                         indexing="ij")
                    new = np.stack([gx.ravel(), gy.ravel()], 1)
                    new += rng.uniform(-0.125, 0.125, new.shape) * spacing
                    vnew = np.zeros_like(new)
                    vnew[:, 1] = -POUR["speed"]
                    state.x = np.ascontiguousarray(np.concatenate([state.x, new]))
                    state.v = np.ascontiguousarray(np.concatenate([state.v, vnew]))
                    state.m = np.concatenate([state.m, np.full(len(new), mp)])
            advance(model, state, min(state.t + every, sc.end))
        wall = time.perf_counter() - t0
        x, H = cell_centres(model), column_heights(model, state)
        f = flank_fit(x, H)
        speed = np.linalg.norm(state.v, axis=1)

        class _R:
            pass
        r = _R()
        r.model, r.state, r.steps, r.wall = model, state, state.steps, wall
        return {"angle": f["mean"], "left": f["left"], "right": f["right"], "lines": f["lines"],
                "n": [f["n_left"], f["n_right"]], "v99": float(np.quantile(speed, 0.99)),
                "x": x, "H": H, "_runs": [run_record(CASE, label, r)]}

    return ctx.measure(CASE, label, params, fn)


# ---------------------------------------------------------------------------- wedge

def wedge(ctx, alpha, beta, flip=0.0, h=0.01, extra=()):
    """Cut a symmetric wedge of flank angle beta; after 1 s, does it still stand? It stands if
    no column height changed by more than one cell (the cut leaves part-filled surface cells
    that settle by about half a cell even on gentle slopes)."""
    label = f"wedge alpha={alpha} beta={beta:.2f} flip={flip} h={h}" + "".join(f" {e}" for e in extra)
    params = {"alpha": alpha, "beta": round(beta, 4), "flip": flip, "h": h, "v": 3}
    if extra:
        params["extra"] = list(extra)

    def fn():
        sc = scene("repose_wedge_2d", [f"material.alpha={alpha}", f"solver.flip_ratio={flip}",
                                       f"domain.cell_size={h}", "material.yield=box", *extra])
        model, state = build(sc)
        xc = sc.size[0] / 2
        keep = state.x[:, 1] <= WEDGE_CREST - np.abs(state.x[:, 0] - xc) * math.tan(math.radians(beta))
        state = State(x=np.ascontiguousarray(state.x[keep]), v=np.ascontiguousarray(state.v[keep]),
                      m=state.m[keep].copy())
        H0 = column_heights(model, state)
        r = simulate(sc, sample_dt=0.05, model_state=(model, state))
        H1 = column_heights(model, state)
        dH = float(np.abs(H1 - H0).max())
        crest_drop = float(H0.max() - H1.max())
        holds = dH <= WEDGE_MOVE * h and crest_drop <= WEDGE_MOVE * h
        return {"holds": bool(holds), "max_dH": dH, "crest_drop": crest_drop,
                "_runs": [run_record(CASE, label, r)]}

    return ctx.measure(CASE, label, params, fn)


def wedge_angle(ctx, alpha, flip=0.0, lo=10.0, hi=70.0, iterations=5, extra=()):
    """Bisection: (steepest beta that stood, shallowest that failed) [deg]."""
    if not wedge(ctx, alpha, lo, flip, extra=extra)["holds"]:
        return (float("nan"), lo)
    if wedge(ctx, alpha, hi, flip, extra=extra)["holds"]:
        return (hi, float("nan"))
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if wedge(ctx, alpha, mid, flip, extra=extra)["holds"] else (lo, mid)
    return (lo, hi)


# ---------------------------------------------------------------------------- stress use

def stress_use(ctx, alpha=0.5, t_flow=0.25):
    """How close the friction stress is to its bound in the flowing surface layer (release, PIC):
    |s_xx| / (alpha p) on cells and |s_xy| / (alpha p_edge) on nodes, at t_flow and at rest."""
    label = f"stress use alpha={alpha} PIC"
    params = {"alpha": alpha, "t": t_flow, "v": 2}

    def fn():
        from sandflow.solver.friction import edge_pressure
        from sandflow.solver.step import particles_to_grid
        sc = scene("repose_2d", [f"material.alpha={alpha}", "solver.flip_ratio=0",
                                 "material.yield=box"])      # the box's stresses (u, w)
        snaps = {}

        def sample(model, state):
            if abs(state.t - t_flow) < 1e-6:
                snaps["flow"] = (model.whole(state.pressure, "pressure"),
                                 model.whole(state.stress, model.friction_kind), state.x.copy())

        r = simulate(sc, sample_dt=0.05, settle_speed=SETTLE_SPEED, settle_time=0.3,
                     min_time=0.5, on_sample=sample)
        model, state = r.model, r.state
        snaps["rest"] = (model.whole(state.pressure, "pressure"),
                         model.whole(state.stress, model.friction_kind), state.x.copy())
        out = {"_runs": [run_record(CASE, label, r)]}
        for key, (P, S, X) in snaps.items():
            p_cell, p_wall = model.pressure.unpack(P)
            s_diag, s_off = model.friction.stresses(S)
            u, w = s_diag[0], s_off[0]
            pe = edge_pressure(model.mask, p_cell, p_wall)[0]
            state.x = X
            phi = particles_to_grid(model, state).phi
            heights = phi.sum(axis=1)            # in cells
            j = np.arange(phi.shape[1])[None, :] + 0.5
            depth = heights[:, None] - j
            xc = (np.arange(phi.shape[0]) + 0.5) * model.grid.cell_size - sc.size[0] / 2
            flank = (np.abs(xc) > 0.1)[:, None] & (heights[:, None] > 2)
            layer = flank & (depth > 0.5) & (depth < 3.0) & (phi > 0.5) & (p_cell > 0)
            ru = np.abs(u[layer]) / (alpha * p_cell[layer])
            # s_xy and its bound on the 4 nodes of each cell, averaged to the cell
            w_c = 0.25 * (w[:-1, :-1] + w[1:, :-1] + w[:-1, 1:] + w[1:, 1:])
            rn = np.where(pe > 0, np.abs(w) / (alpha * np.where(pe > 0, pe, 1.0)), 0.0)
            rw_c = 0.25 * (rn[:-1, :-1] + rn[1:, :-1] + rn[:-1, 1:] + rn[1:, 1:])
            rw = rw_c[layer]
            # the corner of the square that maximum dissipation picks on a flank descending
            # away from the centre: u > 0 and w of the sign of x - x_centre
            side = np.sign(xc)[:, None] * np.ones_like(u)
            same = float(np.mean((u[layer] > 0) & (w_c[layer] * side[layer] > 0))) if layer.any() else float("nan")
            out[key] = {"u_median": float(np.median(ru)) if ru.size else float("nan"),
                        "u_sat": float(np.mean(ru > 0.95)) if ru.size else float("nan"),
                        "w_median": float(np.median(rw)) if rw.size else float("nan"),
                        "w_sat": float(np.mean(rw > 0.95)) if rw.size else float("nan"),
                        "corner_sign": same, "cells": int(layer.sum()),
                        "p_ratio_median": float(np.median(p_cell[layer] / (model.material.density * 9.81 * depth[layer] * model.grid.cell_size))) if layer.any() else float("nan")}
        return out

    return ctx.measure(CASE, label, params, fn)


# ---------------------------------------------------------------------------- 3D

def release_3d(ctx, alpha, flip=0.0, seed=0, floor=0.8, yield_set="box"):
    """Coarse 3D release; flank slopes along the x and y mid-lines and the two diagonals.
    ``floor``: side of the square domain [m] (the scene's 0.8; the block stays in the middle)."""
    label = f"3D release {yield_set} alpha={alpha} flip={flip} h=0.02" \
        + (f" seed={seed}" if seed else "") + (f" floor={floor}" if floor != 0.8 else "")
    params = {"alpha": alpha, "flip": flip, "v": 1, "yield": yield_set}
    if seed:
        params["seed"] = seed
    if floor != 0.8:
        params["floor"] = floor

    def fn():
        lo, hi = (floor - 0.32) / 2, (floor + 0.32) / 2
        sc = scene("repose_3d", [f"material.alpha={alpha}", f"solver.flip_ratio={flip}",
                                 f"particles.seed={seed}", f"domain.size=[{floor}, {floor}, 0.24]",
                                 f"sand.1.min=[{lo:.4f}, {lo:.4f}, 0.0]",
                                 f"sand.1.max=[{hi:.4f}, {hi:.4f}, 0.16]",
                                 f"material.yield={yield_set}"])
        r = simulate(sc, sample_dt=0.05, settle_speed=SETTLE_SPEED, settle_time=0.3, min_time=0.5)
        Hxy = column_heights(r.model, r.state)
        fits = axis_and_diagonal_fits(Hxy, r.model.grid.cell_size)
        axis_angle, diag_angle = axis_and_diagonal_angles(fits)
        return {"fits": {k: {"left": f["left"], "right": f["right"], "mean": f["mean"]}
                         for k, f in fits.items()},
                "axis_angle": axis_angle, "diag_angle": diag_angle,
                "H": Hxy, "t_end": float(r.state.t), "_runs": [run_record(CASE, label, r)]}

    return ctx.measure(CASE, label, params, fn)


# ---------------------------------------------------------------------------- round 3D pile

def round_pile(alpha, yield_set="cone", h=0.02, radius=0.16, height=0.16, floor=0.8, end=3.0,
               angle_of=None):
    """A round column (radius 8, height 8 cells at h = 0.02, PIC) released in the middle of a
    square floor; the flank slope [deg] along 8 azimuths (0, 22.5, ..., 157.5 deg: the grid
    axes, the diagonals and between), each the mean of the two flanks of the column heights
    sampled (bilinearly) along the line through the centre. ``angle_of(r, H)``: the slope of a
    profile (default: ``flank_fit``'s mean). Returns (slopes by azimuth, column heights, run)
    (tests/physics/test_friction_cone.py uses the same set-up)."""
    import time as _time

    from scipy.ndimage import map_coordinates

    from sandflow.scene import parse_scene

    if angle_of is None:
        def angle_of(x, H):
            return flank_fit(x, H)["mean"]
    c = floor / 2
    data = {"domain": {"size": [floor, floor, height + 0.08], "cell_size": h},
            "material": {"alpha": alpha, "yield": yield_set}, "time": {"end": end},
            "sand": [{"shape": "box", "min": [c - radius, c - radius, 0.0],
                      "max": [c + radius, c + radius, height]}],
            "solver": {"flip_ratio": 0.0}}
    model, state = build(parse_scene(data))
    keep = np.hypot(state.x[:, 0] - c, state.x[:, 1] - c) <= radius
    state.x, state.v, state.m = (np.ascontiguousarray(a[keep]) for a in (state.x, state.v, state.m))
    t0 = _time.perf_counter()
    advance(model, state, end)
    wall = _time.perf_counter() - t0
    heights = column_heights(model, state)
    r = np.arange(-floor / 2 + h / 4, floor / 2, h / 2)
    slopes = {}
    for k in range(8):
        phi = math.pi * k / 8
        px = (c + r * math.cos(phi)) / h - 0.5
        py = (c + r * math.sin(phi)) / h - 0.5
        slopes[22.5 * k] = float(angle_of(r, map_coordinates(heights, [px, py], order=1)))

    class _R:
        pass
    run = _R()
    run.model, run.state, run.steps, run.wall = model, state, state.steps, wall
    return slopes, heights, run


def round_pile_measure(ctx, alpha, yield_set):
    label = f"3D round pile {yield_set} alpha={alpha} PIC h=0.02"
    params = {"alpha": alpha, "yield": yield_set, "v": 1}

    def fn():
        slopes, heights, r = round_pile(alpha, yield_set=yield_set)
        return {"slopes": {str(k): v for k, v in slopes.items()}, "H": heights,
                "_runs": [run_record(CASE, label, r)]}

    return ctx.measure(CASE, label, params, fn)


# ---------------------------------------------------------------------------- box and cone

def band(alpha):
    """The cone's band for a pile's slope [deg]: (atan(mu), asin(mu)), mu = sqrt(3/2) alpha:
    a flowing layer arrests at atan(mu), no slope steeper than asin(mu) can stand (``theory``)."""
    return theory.cone_flowing(alpha), theory.cone_static(alpha)


def side_by_side(ctx):
    """Release (PIC, seeds SEEDS; default FLIP, seeds SEEDS) and pour (PIC and default FLIP)
    at CONE_ALPHAS, the 3D block release and the 3D round pile at alpha = 0.5, for both yield
    sets."""
    alphas = (0.3, 0.5) if ctx.quick else CONE_ALPHAS
    seeds = (0,) if ctx.quick else SEEDS
    out = {"alphas": alphas, "seeds": seeds, "rel": {}, "pour": {}, "r3": {}, "round": {}}
    for ys in ("cone", "box"):
        for a in alphas:
            for flip in (0.0, DEFAULT_FLIP):
                runs = [release(ctx, a, flip, seed=s, yield_set=ys) for s in seeds]
                out["rel"][(ys, a, flip)] = dict(
                    runs[0], angle=float(np.mean([r["angle"] for r in runs])),
                    seeds=[r["angle"] for r in runs], t_ends=[r["t_end"] for r in runs])
                out["pour"][(ys, a, flip)] = pour(ctx, a, flip, yield_set=ys)
        if not ctx.quick:
            out["r3"][ys] = release_3d(ctx, ROUND_ALPHA, yield_set=ys)
            out["round"][ys] = round_pile_measure(ctx, ROUND_ALPHA, ys)
    _rows_both(ctx, out)
    _plot_both(ctx, out)
    return out


def _in_band(v, a):
    lo, hi = band(a)
    return lo <= v <= hi


def _band_error(v, a):
    lo, hi = band(a)
    return "in the band" if lo <= v <= hi else (f"{v - lo:+.1f} deg below atan(mu)" if v < lo
                                                 else f"{v - hi:+.1f} deg above asin(mu)")


def _rows_both(ctx, out):
    sec = "angle-of-repose-2d"
    for a in out["alphas"]:
        lo, hi = band(a)
        for ys in ("cone", "box"):
            for kind, flip, d in (("release", 0.0, out["rel"][(ys, a, 0.0)]),
                                  ("release", DEFAULT_FLIP, out["rel"][(ys, a, DEFAULT_FLIP)]),
                                  ("pour", 0.0, out["pour"][(ys, a, 0.0)]),
                                  ("pour", DEFAULT_FLIP, out["pour"][(ys, a, DEFAULT_FLIP)])):
                what = "PIC" if flip == 0 else f"default FLIP {flip}"
                v = d["angle"]
                sd = d.get("seeds", [])
                spread = (f" [seeds {min(sd):.1f} - {max(sd):.1f}]" if len(sd) > 1 else "")
                if ys == "cone":
                    status = "pass" if _in_band(v, a) else "fail"
                    err = _band_error(v, a) + spread
                else:
                    status = "info"
                    ref_box = theory.box_flowing(a)
                    err = (f"{v - ref_box:+.1f} deg from the box's arrest "
                           f"{ref_box:.1f}; cone band: {_band_error(v, a)}" + spread)
                ctx.row(case=CASE, quantity=f"{ys}: pile angle, {kind}, alpha = {a} "
                                            f"(mu = {theory.eta(a):.2f}), {what}",
                        reference=f"cone yield set, atan(mu) (band up to asin(mu) = {hi:.1f} deg)",
                        ref_value=lo, value=v, unit="deg", tolerance="inside the band"
                        + ("" if ys == "cone" else " (box: for information)"),
                        status=status, error=err, section=sec)
    for ys, d in out["round"].items():
        sl = np.array(list(d["slopes"].values()))
        spread = float(sl.max() - sl.min())
        ok = spread <= ROUND_SPREAD_DEG
        ctx.row(case=CASE, quantity=f"{ys}: 3D round pile, alpha = {ROUND_ALPHA} (PIC, h = 0.02): "
                                    "spread of the slopes along 8 azimuths",
                reference="isotropy: 0", ref_value=0.0, value=spread, unit="deg",
                tolerance=f"<= {ROUND_SPREAD_DEG} deg" + ("" if ys == "cone" else
                                                            " (box: for information)"),
                status=("pass" if ok else "fail") if ys == "cone" else "info",
                error=f"slopes {sl.min():.1f} - {sl.max():.1f} deg, mean {sl.mean():.1f}; cone "
                      f"band: {_band_error(float(sl.mean()), ROUND_ALPHA)}", section=sec)
    for ys, d in out["r3"].items():
        ctx.row(case=CASE, quantity=f"{ys}: 3D square block released, alpha = {ROUND_ALPHA} "
                                    "(PIC, h = 0.02): slope along the axes minus along the diagonals",
                reference="isotropy: 0", ref_value=0.0,
                value=d["axis_angle"] - d["diag_angle"], unit="deg",
                tolerance="info (the diagonals start at the block's corners)", status="info",
                error=f"axes {d['axis_angle']:.1f}, diagonals {d['diag_angle']:.1f} deg",
                section=sec)


def _plot_both(ctx, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 3, figsize=(15, 4.6))
    ax = axs[0]
    ag = np.linspace(0.05, 1.05, 200)
    ax.fill_between(ag, [band(a)[0] for a in ag], [band(a)[1] for a in ag], color="tab:blue",
                    alpha=0.15, label="cone band [atan(mu), asin(mu)]")
    ax.plot(ag, [theory.box_flowing(a) for a in ag], "k-", lw=0.8, label="box arrest (theory)")
    alphas = out["alphas"]
    colors = {"cone": "tab:blue", "box": "tab:red"}
    for ys in ("cone", "box"):
        c = colors[ys]
        ax.plot(alphas, [out["rel"][(ys, a, 0.0)]["angle"] for a in alphas], "o-", color=c,
                label=f"{ys}: release PIC")
        ax.plot(alphas, [out["rel"][(ys, a, DEFAULT_FLIP)]["angle"] for a in alphas], "s--",
                mfc="none", color=c, label=f"{ys}: release FLIP {DEFAULT_FLIP}")
        ax.plot(alphas, [out["pour"][(ys, a, 0.0)]["angle"] for a in alphas], "^:", color=c,
                label=f"{ys}: pour PIC")
        ax.plot(alphas, [out["pour"][(ys, a, DEFAULT_FLIP)]["angle"] for a in alphas], "v:",
                mfc="none", color=c, label=f"{ys}: pour FLIP {DEFAULT_FLIP}")
    ax.set_xlabel("alpha (mu = sqrt(3/2) alpha)")
    ax.set_ylabel("pile angle [deg]")
    ax.set_ylim(0, 70)
    ax.set_title("2D piles, h = 0.01 m: box and cone", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, loc="upper left")
    ax = axs[1]
    for ys in ("cone", "box"):
        for a, ls in zip(alphas, ("-", "--", "-.", ":")):
            d = out["rel"][(ys, a, 0.0)]
            ax.plot(d["x"], d["H"], ls, color=colors[ys], lw=1,
                    label=f"{ys}, alpha = {a}: {d['angle']:.1f} deg")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("H(x) [m]")
    ax.set_title("release deposits, PIC, seed 0 (heights exaggerated)", fontsize=9)
    ax.legend(fontsize=6, ncol=2)
    ax = axs[2]
    lo, hi = band(ROUND_ALPHA)
    ax.axhspan(lo, hi, color="tab:blue", alpha=0.15, label="cone band")
    for ys, d in out["round"].items():
        az = [float(k) for k in d["slopes"]]
        ax.plot(az, list(d["slopes"].values()), "o-", color=colors[ys], label=f"{ys}: round pile")
    for ys, d in out["r3"].items():
        ax.plot([0, 90], [d["fits"]["x"]["mean"], d["fits"]["y"]["mean"]], "s", mfc="none",
                color=colors[ys], label=f"{ys}: square block, axes")
        ax.plot([45, 135], [d["fits"]["diagonal"]["mean"], d["fits"]["anti-diagonal"]["mean"]],
                "D", mfc="none", color=colors[ys], label=f"{ys}: square block, diagonals")
    ax.set_xlabel("azimuth [deg] (0, 90: grid axes; 45, 135: diagonals)")
    ax.set_ylabel("flank slope [deg]")
    ax.set_title(f"3D, alpha = {ROUND_ALPHA}, PIC, h = 0.02 m", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    ctx.save_figure(fig, "repose_box_vs_cone.png")


def _section_both(out, ctx):
    alphas, seeds = out["alphas"], out["seeds"]
    L = ["## Angle of repose (2D)\n",
         "### Box and cone side by side\n",
         "Since commit 5c155e4 the default yield set is the cone (`[material] yield = \"cone\"`, "
         "eq. 5.4 itself: sqrt(J2) <= mu p, mu = sqrt(3/2) alpha, `src/sandflow/solver/friction_cone.py`); "
         "the box (`yield = \"box\"`, thesis eq. 5.15, |s_ij| <= alpha p) is kept for comparison. "
         "For the cone a pile's slope should lie in the band [atan(mu), asin(mu)]: a flowing "
         "layer arrests at atan(mu), no slope steeper than asin(mu) can stand (derivation below). "
         "Same scenes and measures as the box subsection below (release of the 0.4 m x 0.15 m "
         "block, h = 0.01 m, mean of the two flanks; pour from the 2 cm spout), same alpha for "
         f"both sets. Release: mean of the jitter seeds {list(seeds)}; PIC runs end when settled, "
         "default-FLIP runs when settled or at 3 s. Pour: one run. 3D (alpha = 0.5, PIC, "
         "h = 0.02 m): the square block of `repose_3d.toml` (slopes along the axes and the "
         "diagonals, which start at its corners), and a round column of radius 0.16 m and "
         "height 0.16 m released on a 0.8 m floor for 3 s (`round_pile`: slopes along 8 "
         "azimuths, 22.5 deg apart; tests/physics/test_friction_cone.py uses the same set-up).\n",
         "![box and cone](repose_box_vs_cone.png)\n",
         "| alpha | mu | cone band [deg] | release PIC: cone / box (seeds) | release FLIP "
         f"{DEFAULT_FLIP}: cone / box | pour PIC: cone / box | pour FLIP {DEFAULT_FLIP}: "
         "cone / box | box arrest (theory) |",
         "|---|---|---|---|---|---|---|---|"]
    for a in alphas:
        lo, hi = band(a)

        def pair(key, table):
            c, b = table[("cone",) + key], table[("box",) + key]
            mark = "" if _in_band(c["angle"], a) else " (out)"
            return f"{c['angle']:.1f}{mark} / {b['angle']:.1f}"
        rc, rb = out["rel"][("cone", a, 0.0)], out["rel"][("box", a, 0.0)]
        seeds_txt = (f" (cone {', '.join(f'{v:.1f}' for v in rc['seeds'])}; box "
                     f"{', '.join(f'{v:.1f}' for v in rb['seeds'])})" if len(seeds) > 1 else "")
        L.append(f"| {a} | {theory.eta(a):.2f} | {lo:.1f} - {hi:.1f} | "
                 f"{pair((a, 0.0), out['rel'])}{seeds_txt} | {pair((a, DEFAULT_FLIP), out['rel'])} | "
                 f"{pair((a, 0.0), out['pour'])} | {pair((a, DEFAULT_FLIP), out['pour'])} | "
                 f"{theory.box_flowing(a):.1f} |")
    L.append("\n(out): the cone's value lies outside its band. Default-FLIP release runs: "
             + "; ".join(f"{ys} alpha = {a}: ended at " + ", ".join(
                 f"{t:.2f}" for t in out["rel"][(ys, a, DEFAULT_FLIP)]["t_ends"]) + " s"
                 for ys in ("cone", "box") for a in alphas) + " (3.00 s: still moving).\n")
    if out["round"]:
        L.append("3D, alpha = 0.5 (mu = 0.61, band "
                 f"{band(ROUND_ALPHA)[0]:.1f} - {band(ROUND_ALPHA)[1]:.1f} deg):\n")
        L.append("| yield set | round pile: slopes at azimuth 0 / 22.5 / ... / 157.5 deg | "
                 "spread | mean | square block: x / y / diagonal / anti-diagonal | axes - "
                 "diagonals |")
        L.append("|---|---|---|---|---|---|")
        for ys in ("cone", "box"):
            d, q = out["round"][ys], out["r3"][ys]
            sl = np.array(list(d["slopes"].values()))
            f = q["fits"]
            L.append(f"| {ys} | " + " / ".join(f"{v:.1f}" for v in sl)
                     + f" | {sl.max() - sl.min():.1f} | {sl.mean():.1f} | "
                     f"{f['x']['mean']:.1f} / {f['y']['mean']:.1f} / {f['diagonal']['mean']:.1f}"
                     f" / {f['anti-diagonal']['mean']:.1f} | "
                     f"{q['axis_angle'] - q['diag_angle']:+.1f} |")
        L.append("")
    L.append("Not re-measured for the cone: the cut wedges, the FLIP-ratio sweep, the 6 s creep "
             "run, the grid refinement and the stress use, which follow for the box only.\n")
    return "\n".join(L)


def _summary_both(out):
    alphas = out["alphas"]
    c = [out["rel"][("cone", a, 0.0)]["angle"] for a in alphas]
    b = [out["rel"][("box", a, 0.0)]["angle"] for a in alphas]
    inside = sum(_in_band(out[k][("cone", a, f)]["angle"], a) for k in ("rel", "pour")
                 for a in alphas for f in (0.0, DEFAULT_FLIP))
    t = ("**Pile angle, cone (the default) against box (2D, h = 0.01 m):** released PIC piles at "
         "alpha = " + " / ".join(f"{a:g}" for a in alphas) + ": cone "
         + " / ".join(f"{v:.1f}" for v in c) + " deg, box " + " / ".join(f"{v:.1f}" for v in b)
         + " deg; the cone's band [atan(mu), asin(mu)] is "
         + " / ".join(f"{band(a)[0]:.1f}-{band(a)[1]:.1f}" for a in alphas) + " deg. "
         f"{inside} of {4 * len(alphas)} cone piles (release and pour, PIC and FLIP "
         f"{DEFAULT_FLIP}) lie in the band.")
    if out["round"]:
        parts = []
        for ys in ("cone", "box"):
            sl = np.array(list(out["round"][ys]["slopes"].values()))
            q = out["r3"][ys]
            parts.append(f"{ys}: round pile {sl.min():.1f}-{sl.max():.1f} deg (spread "
                         f"{sl.max() - sl.min():.1f}), square block axes {q['axis_angle']:.1f} / "
                         f"diagonals {q['diag_angle']:.1f} deg")
        t += " 3D (alpha = 0.5, PIC, h = 0.02): " + "; ".join(parts) + "."
    return t


# ---------------------------------------------------------------------------- the case

def run(ctx):
    alphas = MAIN_ALPHAS if ctx.quick else ALPHAS
    seeds = (0,) if ctx.quick else SEEDS
    rel = {}
    for a in alphas:
        runs = [release(ctx, a, 0.0, seed=s) for s in seeds]
        rel[(a, 0.0)] = dict(runs[0], angle=float(np.mean([r["angle"] for r in runs])),
                             seeds=[r["angle"] for r in runs])
        runs = [release(ctx, a, DEFAULT_FLIP, seed=s) for s in seeds]
        rel[(a, DEFAULT_FLIP)] = dict(runs[0], angle=float(np.mean([r["angle"] for r in runs])),
                                      seeds=[r["angle"] for r in runs])
    flips = (0.0, 0.5, 0.8, DEFAULT_FLIP) if not ctx.quick else (0.0, DEFAULT_FLIP)
    for flip in flips:
        if (0.5, flip) not in rel:
            rel[(0.5, flip)] = release(ctx, 0.5, flip)
    creep = release(ctx, 0.5, DEFAULT_FLIP, end=6.0) if not ctx.quick else None
    res_h = (0.02, 0.01) if ctx.quick else (0.02, 0.01, 0.005)
    conv = {h: release(ctx, 0.5, 0.0, h=h) for h in res_h}     # seed 0 at every h
    pours = {}
    for a in MAIN_ALPHAS:
        for flip in (0.0, DEFAULT_FLIP):
            pours[(a, flip)] = pour(ctx, a, flip)
    wedges = {}
    wedge_alphas = (0.5,) if ctx.quick else (0.3, 0.5, 0.7, 1.0)
    for a in wedge_alphas:
        wedges[(a, 0.0)] = wedge_angle(ctx, a, 0.0, iterations=3 if ctx.quick else 5)
    if not ctx.quick:
        wedges[(0.5, DEFAULT_FLIP)] = wedge_angle(ctx, 0.5, DEFAULT_FLIP)

    use = stress_use(ctx)
    r3 = {} if ctx.quick else {a: release_3d(ctx, a) for a in (0.5,)}
    both = side_by_side(ctx)

    mapping = _mapping(rel, alphas)
    _rows(ctx, rel, pours, wedges, mapping)
    for a, d in r3.items():
        ctx.row(case=CASE, quantity=f"3D pile angle, alpha = {a} (PIC, h = 0.02): along the axes / diagonals",
                reference="box arrest (slope along an axis)", ref_value=theory.box_flowing(a),
                value=d["axis_angle"], unit="deg", tolerance="info (coarse)", status="info",
                error=f"axes {d['axis_angle']:.1f}, diagonals {d['diag_angle']:.1f} deg",
                section="angle-of-repose-2d")
    _plots(ctx, rel, pours, wedges, conv, creep, alphas, flips)
    ctx.sections[CASE] = _section(rel, pours, wedges, conv, creep, mapping, alphas, flips, use, r3)
    ctx.sections[CASE] = _section_both(both, ctx) + "\n" + ctx.sections[CASE]
    ctx.summary.append(_summary_both(both))
    main = [a for a in MAIN_ALPHAS if (a, 0.0) in rel]
    ctx.summary.append(
        "**The box yield set (`yield = \"box\"`, kept for comparison): pile angle (2D) far below "
        "its own prediction.** Settled PIC piles at alpha = "
        + " / ".join(f"{a}" for a in main) + ": " + " / ".join(f"{rel[(a, 0.0)]['angle']:.1f}" for a in main)
        + " deg; the implemented box yield set predicts " + " / ".join(f"{theory.box_flowing(a):.1f}" for a in main)
        + " deg, the method text's cone (and the old `friction_angle` mapping) "
        + " / ".join(f"{theory.cone_flowing(a):.1f}" for a in main) + f" deg. The angle saturates at about "
        f"{mapping['saturation']:.0f} deg for alpha >= 0.6."
        + (f" With the default FLIP ratio 0.95 piles never come to rest and keep flattening (alpha = 0.5: "
           f"{creep['angle']:.1f} deg after {creep['t_end']:.0f} s)." if creep else ""))


def _mapping(rel, alphas):
    """The measured alpha -> angle relation (PIC and default), its inverse where it is monotone,
    the saturation angle, and what friction_angle = 30 deg gives."""
    a = np.array(alphas, float)
    b = np.array([rel[(x, 0.0)]["angle"] for x in alphas])
    bd = np.array([rel[(x, DEFAULT_FLIP)]["angle"] for x in alphas])
    sat = float(b[a >= 0.6].mean()) if np.any(a >= 0.6) else float(b.max())
    sat_d = float(bd[a >= 0.6].mean()) if np.any(a >= 0.6) else float(bd.max())
    alpha30 = math.sqrt(2 / 3) * math.tan(math.radians(30))
    # inverse on the rising part (up to the first alpha whose angle is within 1 deg of saturation)
    rising = [i for i in range(len(a)) if b[i] < sat - 1.0 or i == 0]
    upto = max(rising) + 2 if rising else len(a)
    inv_a, inv_b = a[:upto], np.maximum.accumulate(b[:upto])
    targets = [t for t in (10, 15, 20, 25) if inv_b[0] <= t <= inv_b[-1]]
    inverse = {t: float(np.interp(t, inv_b, inv_a)) for t in targets}
    near = np.abs(np.tan(np.radians(b)) - a)
    lin = (a >= 0.3) & (a <= 0.5)
    return {"saturation": sat, "saturation_default": sat_d, "alpha30": alpha30,
            "got30": float(np.interp(alpha30, a, b)), "got30_default": float(np.interp(alpha30, a, bd)),
            "inverse": inverse, "tan_dev": float(np.degrees(np.arctan(a[lin])).__sub__(b[lin]).__abs__().max()),
            "low": (float(a[0]), float(b[0]), float(math.degrees(math.atan(a[0])))),
            "max_alpha_rising": float(inv_a[-1])}


def _rows(ctx, rel, pours, wedges, mapping):
    sec = "angle-of-repose-2d"
    for a in MAIN_ALPHAS:
        ref = theory.box_flowing(a)
        for flip, what in ((DEFAULT_FLIP, "default FLIP 0.95, t = 3 s"), (0.0, "PIC, settled")):
            v = rel[(a, flip)]["angle"]
            ctx.row(case=CASE, quantity=f"pile angle, release, alpha = {a} ({what})",
                    reference="box yield set, arrest of a flowing layer (derived below)",
                    ref_value=ref, value=v, unit="deg", tolerance=f"+-{TOLERANCE_DEG} deg",
                    status="pass" if abs(v - ref) <= TOLERANCE_DEG else "fail",
                    error=f"{v - ref:+.1f} deg", section=sec)
        v = pours[(a, 0.0)]["angle"]
        ctx.row(case=CASE, quantity=f"pile angle, pour, alpha = {a} (PIC)",
                reference="box yield set, arrest of a flowing layer", ref_value=ref, value=v,
                unit="deg", tolerance=f"+-{TOLERANCE_DEG} deg",
                status="pass" if abs(v - ref) <= TOLERANCE_DEG else "fail",
                error=f"{v - ref:+.1f} deg", section=sec)
    for (a, flip), (lo, hi) in sorted(wedges.items()):
        ref = theory.box_static(a)
        v = 0.5 * (lo + hi) if np.isfinite(lo) and np.isfinite(hi) else (lo if np.isfinite(lo) else hi)
        what = "PIC" if flip == 0 else "default FLIP 0.95"
        ctx.row(case=CASE, quantity=f"steepest standing wedge, alpha = {a} ({what})",
                reference="box yield set, static bound (derived below)", ref_value=ref, value=v,
                unit="deg", tolerance=f"+-{TOLERANCE_DEG} deg + bracket",
                status="pass" if (lo - TOLERANCE_DEG <= ref <= hi + TOLERANCE_DEG) else "fail",
                error=f"{v - ref:+.1f} deg (stood {fmt(lo)}, failed {fmt(hi)})", section=sec)


def _plots(ctx, rel, pours, wedges, conv, creep, alphas, flips):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ag = np.linspace(0.05, 1.05, 200)
    fig, ax = plt.subplots(figsize=(7.5, 5))
    styles = {"box, flowing layer (arrest)": ("k", "-"), "box, static bound": ("k", ":"),
              "cone, flowing layer = old friction_angle mapping": ("tab:blue", "-"),
              "cone, static bound": ("tab:blue", ":"),
              "tan(beta) = alpha (grid-aligned Coulomb)": ("tab:green", "--")}
    for name, f in theory.PREDICTIONS.items():
        c, ls = styles[name]
        ax.plot(ag, [f(a) for a in ag], color=c, ls=ls, lw=1.2, label=f"theory: {name}")
    ax.plot(alphas, [rel[(a, 0.0)]["angle"] for a in alphas], "o", color="tab:red",
            label="release, PIC (settled)")
    ax.plot(alphas, [rel[(a, DEFAULT_FLIP)]["angle"] for a in alphas], "s", mfc="none",
            color="tab:red", label="release, default FLIP 0.95 (t = 3 s, still creeping)")
    pa = sorted({a for a, _ in pours})
    ax.plot(pa, [pours[(a, 0.0)]["angle"] for a in pa], "^", color="tab:purple", label="pour, PIC")
    ax.plot(pa, [pours[(a, DEFAULT_FLIP)]["angle"] for a in pa], "v", mfc="none",
            color="tab:purple", label="pour, default FLIP")
    for (a, flip), (lo, hi) in wedges.items():
        if flip == 0.0:
            lo_, hi_ = (lo if np.isfinite(lo) else 0), (hi if np.isfinite(hi) else 90)
            ax.errorbar([a], [0.5 * (lo_ + hi_)], yerr=[[0.5 * (hi_ - lo_)]], fmt="D",
                        color="tab:orange", capsize=3,
                        label="steepest standing wedge, PIC" if a == min(x for x, f in wedges if f == 0) else None)
    ax.set_xlabel("alpha")
    ax.set_ylabel("slope angle [deg]")
    ax.set_ylim(0, 70)
    ax.set_title("2D pile angle vs alpha (h = 0.01 m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ctx.save_figure(fig, "repose_angle_vs_alpha.png")

    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for ax, flip, title in ((axs[0], 0.0, "PIC, settled"), (axs[1], DEFAULT_FLIP, "default FLIP 0.95, t = 3 s")):
        for a in alphas:
            d = rel[(a, flip)]
            line, = ax.plot(d["x"], d["H"], lw=1, label=f"alpha = {a}: {d['angle']:.1f} deg")
            for s, c0, x0, x1 in d["lines"]:
                xx = np.array([x0, x1])
                ax.plot(xx, s * xx + c0, color=line.get_color(), lw=2.5, alpha=0.5)
        ax.set_ylabel("H(x) [m]")
        ax.set_title(f"release deposits, {title} (thick: fitted flanks; heights exaggerated)", fontsize=9)
        ax.legend(fontsize=6, ncol=2)
        ax.set_ylim(0, 0.17)
    axs[1].set_xlabel("x [m]")
    ctx.save_figure(fig, "repose_profiles.png")

    fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
    ax = axs[0]
    for flip in flips:
        d = rel[(0.5, flip)]
        ax.plot(d["hist"]["t"], d["hist"]["angle"], label=f"flip_ratio {flip}")
    if creep is not None:
        ax.plot(creep["hist"]["t"], creep["hist"]["angle"], "k:", label="flip_ratio 0.95, to 6 s")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("flank angle [deg]")
    ax.set_title("alpha = 0.5: flank angle during and after the release", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax = axs[1]
    hs = sorted(conv)
    ax.plot(hs, [conv[h]["angle"] for h in hs], "o-", color="tab:red", label="release, PIC, alpha = 0.5")
    ax.axhline(theory.box_flowing(0.5), color="k", label="box theory (45 deg)")
    ax.axhline(theory.cone_flowing(0.5), color="tab:blue", label="cone (old friction_angle mapping)")
    ax.axhline(theory.coulomb_axis(0.5), color="tab:green", ls="--", label="tan(beta) = alpha")
    ax.set_xscale("log")
    ax.set_xlabel("cell size h [m] (block 0.15 m high)")
    ax.set_ylabel("flank angle [deg]")
    ax.set_title("grid refinement", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ctx.save_figure(fig, "repose_flip_and_resolution.png")


def _section(rel, pours, wedges, conv, creep, m, alphas, flips, use, r3):
    L = []
    L.append("### The box yield set in detail\n")
    L.append("Everything in this subsection is measured with `[material] yield = \"box\"` "
             "(thesis eq. 5.15), which was the only yield set when it was written; its findings "
             "are the box's.\n")
    L.append("Scenes `validation/scenes/repose_2d.toml` (release of a 0.4 m x 0.15 m block), "
             "`repose_pour_2d.toml` (pour from a 2 cm spout at 0.01 m^2/s for 3 s, then 1 s "
             "to settle) and `repose_wedge_2d.toml` (a wedge cut at angle beta, left for 1 s; it "
             "counts as standing if no column height changed by more than one cell; bisection on "
             "beta to 2 deg); analysis `validation/repose.py`. h = 0.01 m unless stated. A release "
             "run stops once 99% of the grains have been slower than 5 mm/s for 0.3 s (PIC runs "
             "do within 1-3 s; default-FLIP runs never do and are measured at 3 s). The slope is a "
             "straight-line fit to the phi-weighted column heights between 20% and 80% of the "
             "crest height on each flank; the table gives the mean of the two flanks.\n")
    L.append("![pile angle vs alpha](repose_angle_vs_alpha.png)\n")
    L.append("![deposits](repose_profiles.png)\n")
    L.append("![FLIP ratio and resolution](repose_flip_and_resolution.png)\n")
    L.append("### What the model should give (derivation)\n")
    L.append(THEORY_TEXT)
    L.append("\n### Measured\n")
    L.append(f"Release with PIC and with the default FLIP ratio: mean of the jitter seeds "
             f"{list(SEEDS)} (each value is the mean of the two flanks); the other measurements are "
             "one run each.\n")
    L.append("| alpha | release PIC [deg] (seeds) | release default FLIP, t = 3 s [deg] | pour PIC | pour FLIP | "
             "steepest standing wedge, PIC | box arrest | box static | cone arrest (= old friction_angle mapping) | atan(alpha) |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    for a in alphas:
        p0 = pours.get((a, 0.0), {}).get("angle")
        p1 = pours.get((a, DEFAULT_FLIP), {}).get("angle")
        w = wedges.get((a, 0.0))
        wtxt = f"{fmt(w[0])} - {fmt(w[1])}" if w else "-"
        sd = rel[(a, 0.0)].get("seeds", [])
        stxt = f" ({', '.join(f'{v:.1f}' for v in sd)})" if len(sd) > 1 else ""
        L.append(f"| {a} | {rel[(a, 0.0)]['angle']:.1f}{stxt} | {rel[(a, DEFAULT_FLIP)]['angle']:.1f} | "
                 f"{fmt(p0)} | {fmt(p1)} | {wtxt} | {theory.box_flowing(a):.1f} | "
                 f"{theory.box_static(a):.1f} | {theory.cone_flowing(a):.1f} | {theory.coulomb_axis(a):.1f} |")
    if (1.0, 0.0) in wedges or (0.5, DEFAULT_FLIP) in wedges:
        w = wedges.get((0.5, DEFAULT_FLIP))
        if w:
            L.append(f"\nWedge with the default FLIP ratio, alpha = 0.5: stood at {fmt(w[0])} deg, "
                     f"failed at {fmt(w[1])} deg.")
    L.append("\nFLIP ratio at alpha = 0.5 (release, t = 3 s unless settled earlier): " + ", ".join(
        f"{f}: {rel[(0.5, f)]['angle']:.1f} deg" + (" (settled at %.2f s)" % rel[(0.5, f)]["t_end"]
                                                    if rel[(0.5, f)]["settled"] else " (still moving)")
        for f in flips) + ".")
    if creep is not None:
        h = creep["hist"]
        L.append(f" With the default ratio the flanks keep relaxing: {h['angle'][2]:.1f} deg at "
                 f"{h['t'][2]:.2f} s, {creep['angle']:.1f} deg at {creep['t_end']:.1f} s; the 99% "
                 f"quantile of the grain speed is still {creep['v99']:.3f} m/s at the end "
                 f"(surface grains flowing, not rattling).")
    L.append("\nGrid refinement (release, PIC, alpha = 0.5): " + ", ".join(
        f"h = {h}: {conv[h]['angle']:.1f} deg" for h in sorted(conv, reverse=True)) + ".\n")
    L.append("### Findings\n")
    L.append(_findings(rel, pours, wedges, conv, creep, m, alphas, use))
    if r3:
        L.append("### 3D (coarse, box)\n")
        L.append("Scene `validation/scenes/repose_3d.toml`: a 0.32 m x 0.32 m x 0.16 m block, h = 0.02 m "
                 "(40 x 40 x 12 cells, 8 cells high, so +-2 deg is the best one can read), PIC. Flank "
                 "slopes from the column heights along the x and y mid-lines and along the two "
                 "diagonals (which start at the block's corners, so geometry and friction anisotropy "
                 "are mixed there):\n")
        for a, d in r3.items():
            f = d["fits"]
            L.append(f"- alpha = {a}: " + ", ".join(f"{k} {v['mean']:.1f} deg" for k, v in f.items())
                     + f" (2D at h = 0.02: {conv.get(0.02, {}).get('angle', float('nan')):.1f} deg).")
        L.append("")
    return "\n".join(L)


def _findings(rel, pours, wedges, conv, creep, m, alphas, use):
    F = []
    pic = {a: rel[(a, 0.0)]["angle"] for a in alphas}
    dflt = {a: rel[(a, DEFAULT_FLIP)]["angle"] for a in alphas}
    main = [a for a in MAIN_ALPHAS if a in pic]
    F.append("- **Settled piles are much flatter than the implemented yield set predicts.** For alpha = "
             + " / ".join(str(a) for a in main) + " the box predicts "
             + " / ".join(f"{theory.box_flowing(a):.1f}" for a in main) + " deg (arrest of a flowing "
             "layer); the released block settles (PIC) at " + " / ".join(f"{pic[a]:.1f}" for a in main)
             + " deg and, with the default FLIP ratio at t = 3 s, at "
             + " / ".join(f"{dflt[a]:.1f}" for a in main) + " deg. It is also below the method text's "
             "cone (" + " / ".join(f"{theory.cone_flowing(a):.1f}" for a in main) + " deg), the "
             "relation the scene key `friction_angle` assumed until it became a measured calibration.")
    F.append(f"- **Shape of the measured relation (PIC).** Between alpha = 0.3 and 0.5 the settled "
             f"angle is within {m['tan_dev']:.1f} deg of tan(beta) = alpha (the line one gets if only "
             f"the grid-aligned shear s_xy acted); at alpha = {m['low'][0]:g} it is lower "
             f"({m['low'][1]:.1f} vs {m['low'][2]:.1f} deg); from alpha = 0.6 on it saturates at "
             f"{m['saturation']:.0f} deg (default FLIP: {m['saturation_default']:.0f} deg) however large "
             f"alpha is. The jitter seed moves a PIC angle by about 1-2 deg; refining the grid raises "
             "it slowly (alpha = 0.5: " + ", ".join(f"{conv[h]['angle']:.1f} deg at h = {h}" for h in
                                                    sorted(conv, reverse=True)) + "), so the deficit "
             "is not a coarse-grid effect that disappears at practical resolutions.")
    w = {a: v for (a, f), v in wedges.items() if f == 0.0}
    if w:
        parts = [f"alpha = {a}: stands at {lo:.1f}, fails at {hi:.1f} deg (box static bound "
                 f"{theory.box_static(a):.1f}, cone static bound {theory.cone_static(a):.1f})"
                 for a, (lo, hi) in sorted(w.items())]
        F.append("- **Static stability (cut wedges, PIC):** " + "; ".join(parts) + ". For small alpha "
                 "the box's static bound is reached; for larger alpha the steepest standing slope "
                 "stops rising near 40-42 deg. A slope steeper than 45 deg is a staircase of steps "
                 "more than one cell high, i.e. small vertical cliffs of cohesionless material, which "
                 "no friction coefficient holds; this grid-scale limit is our best explanation of the "
                 "static saturation (not verified).")
        wd = wedges.get((0.5, DEFAULT_FLIP))
        if wd:
            F.append(f"- **FLIP noise destabilises static slopes:** with the default FLIP ratio the "
                     f"alpha = 0.5 wedge already fails at {wd[1]:.1f} deg (stands at {wd[0]:.1f}), "
                     f"against {w.get(0.5, (float('nan'),) * 2)[1]:.1f} deg with PIC.")
    pa = sorted({a for a, _ in pours})
    lower = [a for a in pa if pours[(a, 0.0)]["angle"] < pic[a]]
    F.append("- **Pouring** (least inertia) gives " + ", ".join(
        f"{pours[(a, 0.0)]['angle']:.1f} deg at alpha = {a}" for a in pa) + " (PIC): "
        + ("lower than the release for alpha = " + ", ".join(str(a) for a in lower) + ", "
           if lower else "") + "so the low angles are not momentum left over from the collapse of "
        "the block.")
    if creep is not None:
        hist = creep["hist"]
        F.append(f"- **The default FLIP ratio 0.95 does not let a pile come to rest:** at alpha = 0.5 "
                 f"the flanks relax from {hist['angle'][2]:.1f} deg at {hist['t'][2]:.1f} s to "
                 f"{creep['angle']:.1f} deg at {creep['t_end']:.0f} s, with the fastest 1% of the grains "
                 f"still at {creep['v99']:.3f} m/s (a slow surface flow, several cells per second). "
                 "With flip_ratio 0 or 0.5 the piles stop within 1.5 s; 0.8 creeps too. So with the "
                 "default settings the pile angle depends on when one looks.")
    F.append(f"- **Mapping alpha <-> angle.** The old `friction_angle` mapping, alpha = sqrt(2/3) "
             f"tan(angle) (the cone's arrest relation), gave {m['got30']:.1f} deg (PIC) and "
             f"{m['got30_default']:.1f} deg (default FLIP, t = 3 s) for 30 deg. `friction_angle` "
             "now inverts a measured table per flip_ratio instead: see the friction_angle "
             "calibration section; why the piles are flat is in the friction_diagnosis section.")
    fl, rs = use["flow"], use["rest"]
    F.append(f"- **Where the stress is during the avalanche** (`stress_use`: release, PIC, alpha = 0.5; "
             f"cells 0.5-3 cells below the surface on the flanks). At t = 0.25 s ({fl['cells']} cells): "
             f"|s_xx| / (alpha p) median {fl['u_median']:.2f} ({fl['u_sat']:.0%} at the bound), "
             f"|s_xy| / (alpha p_edge) median {fl['w_median']:.2f} ({fl['w_sat']:.0%} at the bound), "
             f"{fl['corner_sign']:.0%} of the cells with the signs of the corner that maximum "
             f"dissipation picks; p / (rho g depth) median {fl['p_ratio_median']:.2f}. At rest: "
             f"{rs['u_median']:.2f} / {rs['w_median']:.2f} of the bounds, p / (rho g depth) "
             f"{rs['p_ratio_median']:.2f}. So the bound is applied as designed where the sand flows; "
             "what does not match the analysis is the slope at which that stress stops the layer. "
             "Places to look (hypotheses, not verified): part-filled surface cells have p = 0 (the "
             "unilateral constraint is inactive there), so the top cell of every column carries no "
             "friction and the bound on s_xy at a surface node averages p over four cells of which "
             "one or two are empty; faces whose donor phi < 0.3 take their neighbour's velocity "
             "change outside the QPs; the staircase surface itself (a slope of angle b is a run of "
             "one-cell steps every 1/tan(b) cells).")
    return "\n".join(F) + "\n"


THEORY_TEXT = r"""
In 2D the deviatoric stress is s_xx = -s_yy = u, s_xy = w, and sigma = -p I + s. The method
text's criterion ||s||_F <= sqrt(3) alpha p is, with ||s||_F = sqrt(2 (u^2 + w^2)), the disc
sqrt(u^2 + w^2) <= eta p, eta = sqrt(3/2) alpha ("cone"). sandflow applies the box |u| <= alpha p,
|w| <= alpha p: radius alpha along the axes, sqrt(2) alpha at the corners.

Take an infinite slope at angle beta descending along +x, t = (cos b, -sin b) downhill and
n = (sin b, cos b) the outward normal. Rotating s into the slope frame,

    s_tn = u sin 2b + w cos 2b,      s_nn = -u cos 2b + w sin 2b.

Equilibrium of the layer above a slope-parallel plane at normal depth z gives
sigma_tn = gamma z sin b and sigma_nn = -p + s_nn = -gamma z cos b; the along-slope normal
stress is free. Two limits follow.

*Static bound* (lower-bound theorem: the steepest slope for which some stress field in the yield
set is in equilibrium). Per unit load, with k the free horizontal stress, the conditions are
linear in k. Cone: sin(beta) = eta. Box: tan(beta) = alpha / (1 - alpha) (the corner of the
square is reached), or cos 2beta = -alpha where that is smaller (alpha > 0.72).

*Arrest of a flowing layer* (what ends the avalanches that build a pile). A layer in simple shear
down the slope has D_tn > 0, D_tt = D_nn = 0, i.e. D_xx = (g'/2) sin 2b and D_xy = (g'/2) cos 2b
in the grid frame. Maximum dissipation puts s at the point of the yield set that maximises
s : D. Cone: s parallel to D, so s_nn = 0, p = gamma z cos b and the layer stops when
tan(beta) <= eta, i.e. beta = atan(sqrt(3/2) alpha): this is REFERENCES.md's relation and the
one the scene key `friction_angle` used to invert (alpha = sqrt(2/3) tan(angle)). Box: s is the corner
u = alpha p, w = alpha p sgn(cos 2b). Then p = gamma z cos b / (1 - s_nn / p) and the layer stops
when s_tn >= gamma z sin b. With T = tan(beta), for beta < 45 deg the equality is
(1 + T^2)((1 - alpha) T - alpha) = 0, so tan(beta) = alpha / (1 - alpha); for beta > 45 deg it is
(1 + T^2)((1 - alpha) T + alpha) = 0, which has no positive root: a layer steeper than 45 deg
never stops. So the box predicts beta = atan(alpha / (1 - alpha)) for alpha <= 1/2 and exactly
45 deg for every alpha >= 1/2 (at 45 deg the slope-parallel shear maps onto u alone). The box and
the method text's disc cross: along the grid axes the box allows alpha p, less than the disc's
sqrt(3/2) alpha p; along the diagonals sqrt(2) alpha p, more. Which one a slope feels depends on
its angle to the grid: the shear of a slope at angle b points at angle 2b in the (u, w) plane.
For the arrest angle the box is the stronger set up to alpha = 0.82 (where atan(sqrt(3/2) alpha)
reaches 45 deg) and the weaker one above.

A third line is drawn for reference: if only the grid-aligned shear w acted (u = 0), the slope
would obey |sigma_xy| <= alpha p on horizontal planes, i.e. exactly tan(beta) = alpha.

*Grid-aligned shear that also extends* (measured in friction_diagnosis with a tilted layer). For
a slope along a grid axis (b = 0 in the grid frame, gravity tilted by theta), pure shear leaves
u undetermined by the dissipation; any extension along the flow, D_xx > 0, however small, makes
maximum dissipation pick the corner u = +alpha p, w = alpha p. Then sigma_nn = -(1 + alpha) p
carries the weight, and the layer stops only for tan(theta) <= alpha / (1 + alpha), below both
the static bound alpha / (1 - alpha) and the grid-aligned Coulomb line alpha.

All closed forms are checked against brute force in `validation/theory.py` (`python -m
validation.theory`; agreement to 1e-10 deg).
"""
