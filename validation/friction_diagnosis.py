"""Why friction comes out weak: controlled runs that test one suspect at a time.

1. Staggered splitting. Each step does ``staggered_iterations`` friction/pressure passes (3 by
   default; before the last one each QP only cuts its residual by ``staggered_inner_reduction``).
   Released piles (repose_2d, alpha = 0.5, PIC) and the a = 2 collapse (lube2005_collapse_2d,
   L0/h = 10, PIC and the default FLIP 0.95) with 3 / 6 / 12 / 24 passes, inexact (0.3) or exact
   (0) inner solves, jitter seeds 0-2.
2. Free-surface suspects, as *diagnostic variants* of the solver (monkeypatched here for the
   length of one run, never shipped): the bound on s_xy at a node averaged over the cells that
   carry pressure only ("edge: pressured cells"); partly filled top cells given a friction bound
   from the cell below ("top cells"); SURFACE_PHI 0.1 / 0.5 instead of 0.3; a floor 4x rougher
   ("rough floor"); every cell's friction bound at least the weight of the sand above it
   ("weight floor": the bound no longer vanishes where phi < 1 makes p = 0).
3. Grid-aligned slope without a staircase: a flat 10-cell layer on a (rough, 4x) floor under
   gravity tilted by theta; does the bulk below the top two rows move in 0.6 s?

The variants patch ``sandflow.solver.step`` / ``sandflow.solver.friction`` internals; if those change shape
the variant reports itself as not run rather than measure something else.
"""
from __future__ import annotations

import contextlib
import math

import numpy as np

from sandflow.scene import parse_scene

from sandflow.measures import cell_centres, column_heights, flank_fit
from sandflow.simulation import advance, build

from . import lube2005_collapse as lube
from . import theory
from .common import scene, simulate
from .framework import run_record
from .repose import SETTLE_SPEED, wedge_angle

CASE = "friction_diagnosis"
SEEDS = (0, 1, 2)
STAGGERED = ((3, 0.3), (3, 0.0), (6, 0.3), (6, 0.0), (12, 0.3), (12, 0.0))
COLLAPSE_STAGGERED = ((3, 0.3), (12, 0.0), (24, 0.0))
VARIANTS = {
    "none": "the shipped solver",
    "edge_pressured": "s_xy bound from the pressured cells around a node only",
    "top_cells": "partly filled top cells get a bound from the cell below (hydrostatic share)",
    "surface_phi_0.1": "SURFACE_PHI = 0.1",
    "surface_phi_0.5": "SURFACE_PHI = 0.5",
    "rough_floor": "wall friction bound x4",
    "weight_floor": "friction bound >= alpha x weight of the sand above the cell",
}
WEDGE_ALPHAS = (0.3, 0.5, 0.7)
WEDGE_STAGGERED = ((3, 0.3), (3, 0.0), (12, 0.0))
LAYER = {"alphas": (0.3, 0.5, 0.7), "offset": 2.5, "end": 0.6, "rows": 10}
SECTION = "why-friction-is-weak-friction_diagnosis"


# ---------------------------------------------------------------------------- variants

@contextlib.contextmanager
def variant(name: str):
    """Patch the solver for a diagnostic variant (see VARIANTS) and restore it afterwards."""
    import sandflow.solver.friction as fr
    import sandflow.solver.step as st
    from sandflow.solver.grid import pad_axis, take

    saved = {"phi": st.SURFACE_PHI, "solve": st.solve_stresses, "edge": fr.edge_pressure,
             "bounds": fr.FrictionProblem.bounds}
    cur = {}

    def solve(model, region, state, fields, vstar, dt, *a, **k):
        cur.update(phi=fields.phi, dt=dt, g=float(np.abs(model.gravity).sum()),
                   h=region.grid.cell_size, dim=region.grid.dim)
        return saved["solve"](model, region, state, fields, vstar, dt, *a, **k)

    def wall_edges(mask, i, j):
        grid = mask.grid
        wall = np.zeros(grid.edge_shape(i, j), bool)
        for face_axis, other in ((i, j), (j, i)):
            wf = pad_axis(mask.wall_face[face_axis].astype(float), other)
            n = grid.shape[other] + 1
            wall |= (take(wf, other, 0, n) + take(wf, other, 1, n + 1)) > 0
        return wall

    def edge_pressured(mask, p_cell, p_wall):
        base = saved["edge"](mask, p_cell, p_wall)
        grid, pos = mask.grid, (p_cell > 0).astype(float)
        out = []
        for k, (i, j) in enumerate(grid.edge_pairs):
            pc, fc = pad_axis(pad_axis(p_cell, i), j), pad_axis(pad_axis(pos, i), j)
            win = [(di, dj) for di in (0, 1) for dj in (0, 1)]
            cut = [lambda a, di=di, dj=dj: take(take(a, i, di, di + grid.shape[i] + 1), j, dj,
                                                dj + grid.shape[j] + 1) for di, dj in win]
            s, c = sum(f(pc) for f in cut), sum(f(fc) for f in cut)
            out.append(np.where(wall_edges(mask, i, j), base[k], s / np.maximum(c, 1)))
        return out

    def rough_floor(mask, p_cell, p_wall):
        base = saved["edge"](mask, p_cell, p_wall)
        return [np.where(wall_edges(mask, i, j), 4.0 * b, b)
                for b, (i, j) in zip(base, mask.grid.edge_pairs)]

    parts = name.split("+")

    def bounds(self, alpha, p_cell, p_wall):
        phi = np.clip(cur["phi"], 0.0, None)
        if "top_cells" in parts:
            below = np.zeros_like(p_cell)
            below[..., 1:] = p_cell[..., :-1]
            est = below * (0.5 * phi) / (phi + 0.5)
            p_cell = np.where((p_cell <= 0) & (phi > 0.05) & (below > 0), est, p_cell)
        if "weight_floor" in parts:
            above = np.cumsum(phi[..., ::-1], axis=-1)[..., ::-1] - 0.5 * phi   # cells of sand
            weight = cur["g"] * cur["dt"] ** 2 / cur["h"] * above      # scaled like p_hat
            p_cell = np.maximum(p_cell, np.where(phi > 0.05, weight, 0.0))
        return saved["bounds"](self, alpha, p_cell, p_wall)

    try:
        for part in parts:
            if part == "none":
                pass
            elif part.startswith("surface_phi_"):
                st.SURFACE_PHI = float(part.rsplit("_", 1)[1])
            elif part == "edge_pressured":
                fr.edge_pressure = edge_pressured
            elif part == "rough_floor":
                fr.edge_pressure = rough_floor
            elif part in ("top_cells", "weight_floor"):
                st.solve_stresses = solve
                fr.FrictionProblem.bounds = bounds
            else:
                raise KeyError(part)
        yield
    finally:
        st.SURFACE_PHI = saved["phi"]
        st.solve_stresses = saved["solve"]
        fr.edge_pressure = saved["edge"]
        fr.FrictionProblem.bounds = saved["bounds"]


# ---------------------------------------------------------------------------- runs

def pile(ctx, alpha=0.5, flip=0.0, stag=(3, 0.3), var="none", seed=0, end=3.0):
    """Release of repose_2d with solver overrides and a variant; angle history every 0.5 s."""
    label = (f"pile alpha={alpha} flip={flip} stag={stag[0]}/{stag[1]} var={var} seed={seed}"
             + (f" end={end}" if end != 3.0 else ""))
    params = {"alpha": alpha, "flip": flip, "stag": list(stag), "var": var, "seed": seed,
              "end": end, "v": 1}

    def fn():
        sc = scene("repose_2d", [f"material.alpha={alpha}", f"solver.flip_ratio={flip}",
                                 f"solver.staggered_iterations={stag[0]}",
                                 f"solver.staggered_inner_reduction={stag[1]}",
                                 f"particles.seed={seed}", f"time.end={end}",
                                 "material.yield=box"])     # a diagnosis of the box
        hist = {"t": [], "angle": [], "v99": []}

        def sample(model, state):
            if round(state.t / 0.05) % 10 == 0:
                hist["t"].append(state.t)
                hist["angle"].append(flank_fit(cell_centres(model), column_heights(model, state))["mean"])
                hist["v99"].append(float(np.quantile(np.linalg.norm(state.v, axis=1), 0.99)))

        with variant(var):
            r = simulate(sc, sample_dt=0.05, settle_speed=SETTLE_SPEED, settle_time=0.3,
                         min_time=0.5, on_sample=sample)
        f = flank_fit(cell_centres(r.model), column_heights(r.model, r.state))
        return {"angle": f["mean"], "t_end": float(r.state.t), "v99": float(r.v99[-1]),
                "hist": hist, "_runs": [run_record(CASE, label, r)]}

    return ctx.measure(CASE, label, params, fn)


def collapse(ctx, flip, stag, seed):
    extra = [f"solver.staggered_iterations={stag[0]}",
             f"solver.staggered_inner_reduction={stag[1]}", "material.yield=box"] \
        + ([f"particles.seed={seed}"] if seed else [])
    label = f"collapse a=2 flip={flip} stag={stag[0]}/{stag[1]} seed={seed}"
    return lube.collapse(ctx, 2.0, flip=flip, case=CASE, label=label, extra=extra)


def layer(ctx, alpha, theta, var="rough_floor"):
    """A flat layer (10 cells, 1.0 m long, free ends) on the floor under gravity tilted by theta;
    displacement of the middle 0.4 m by initial row after LAYER['end'] s (PIC)."""
    label = f"tilted layer alpha={alpha} theta={theta:.2f} var={var}"
    params = {"alpha": alpha, "theta": round(theta, 4), "var": var, "layer": LAYER, "v": 1}

    def fn():
        import time
        g, th, h = 9.81, math.radians(theta), 0.01
        data = {"domain": {"size": [1.6, 0.2], "cell_size": h,
                           "gravity": [g * math.sin(th), -g * math.cos(th)]},
                "material": {"alpha": alpha, "yield": "box"}, "time": {"end": LAYER["end"]},
                "sand": [{"shape": "box", "min": [0.3, 0.0], "max": [1.3, LAYER["rows"] * h]}],
                "solver": {"flip_ratio": 0.0}}
        model, state = build(parse_scene(data))
        x0 = state.x.copy()
        t0 = time.perf_counter()
        with variant(var):
            advance(model, state, LAYER["end"])
        wall = time.perf_counter() - t0
        mid = (x0[:, 0] > 0.6) & (x0[:, 0] < 1.0)
        rows = []
        for j in range(LAYER["rows"]):
            sel = mid & (x0[:, 1] >= j * h) & (x0[:, 1] < (j + 1) * h)
            rows.append(float((state.x[sel, 0] - x0[sel, 0]).mean()))

        class _R:
            pass
        r = _R()
        r.model, r.state, r.steps, r.wall = model, state, state.steps, wall
        return {"rows": rows, "_runs": [run_record(CASE, label, r)]}

    return ctx.measure(CASE, label, params, fn)


# ---------------------------------------------------------------------------- the case

def _stats(values):
    v = np.asarray(values, float)
    return float(v.mean()), float(v.min()), float(v.max())


def run(ctx):
    seeds = (0,) if ctx.quick else SEEDS
    stag_cfgs = STAGGERED[:1] + STAGGERED[-1:] if ctx.quick else STAGGERED
    piles = {c: [pile(ctx, stag=c, seed=s)["angle"] for s in seeds] for c in stag_cfgs}
    coll_cfgs = COLLAPSE_STAGGERED[:2] if ctx.quick else COLLAPSE_STAGGERED
    coll = {(f, c): [collapse(ctx, f, c, s) for s in seeds] for f in (0.0, 0.95) for c in coll_cfgs}
    variants = [v for v in VARIANTS if v != "none"]
    if ctx.quick:
        variants = ["weight_floor"]
    var = {v: [pile(ctx, var=v, seed=s)["angle"] for s in seeds] for v in variants}
    var["none"] = piles[(3, 0.3)]
    creep = {}
    for name, stag, v in (("default", (3, 0.3), "none"), ("12 exact passes", (12, 0.0), "none"),
                          ("weight floor", (3, 0.3), "weight_floor")):
        if ctx.quick and name != "default":
            continue
        creep[name] = [pile(ctx, flip=0.95, stag=stag, var=v, seed=s, end=6.0) for s in seeds]
    lay = {}
    for a in LAYER["alphas"] if not ctx.quick else (0.5,):
        crit = math.degrees(math.atan(a / (1 + a)))
        for th in (crit - LAYER["offset"], crit + LAYER["offset"]):
            lay[(a, th)] = layer(ctx, a, th)
    weight_layer = {th: layer(ctx, 0.5, th, var="weight_floor+rough_floor") for th in (15.0, 20.0)} \
        if not ctx.quick else {}
    wedges = {}
    for a in (0.5,) if ctx.quick else WEDGE_ALPHAS:
        for c in WEDGE_STAGGERED:
            wedges[(a, c)] = wedge_angle(ctx, a, 0.0, iterations=3 if ctx.quick else 5,
                                         extra=(f"solver.staggered_iterations={c[0]}",
                                                f"solver.staggered_inner_reduction={c[1]}"))
    _rows(ctx, piles, coll, var, creep, lay, wedges)
    _plot(ctx, piles, coll, var, creep, lay)
    ctx.sections[CASE] = _section(piles, coll, var, creep, lay, weight_layer, seeds, wedges)
    base = _stats(piles[(3, 0.3)])
    best = max(piles, key=lambda c: np.mean(piles[c]))
    fl = {c: _stats([d["runout"] for d in coll[(0.95, c)]])[0] for c in coll_cfgs}
    ctx.summary.append(
        "**Why friction is weak (friction_diagnosis).** Not the staggered splitting for piles: "
        f"released piles (alpha = 0.5, PIC) settle at {base[0]:.1f} deg with the default 3 passes "
        f"and {np.mean(piles[best]):.1f} deg at best ({best[0]} passes, inner {best[1]}), within "
        "the seed spread. It matters for the FLIP collapse: a = 2 runout "
        + " / ".join(f"{fl[c]:.2f}" for c in coll_cfgs) + " with "
        + " / ".join(f"{c[0]}" for c in coll_cfgs) + " passes (Lube 2.4). None of the "
        "free-surface variants moves the pile angle beyond the seed spread. What does show up: "
        "(1) in grid-aligned shear the bulk fails at tan(theta) = alpha / (1 + alpha) (tilted "
        "layer: holds 2.5 deg below, flows 2.5 deg above, alpha = 0.3 / 0.5 / 0.7), because the "
        "box lets maximum dissipation put s_xx at +alpha p as soon as the flow extends, which "
        "lowers p and with it the shear bound; (2) wherever phi < 1, p = 0 and there is no "
        "friction at all: surface rows creep at any tilt, and with FLIP 0.95 the piles keep "
        "flattening; a friction bound of at least the weight above (diagnostic only) stops the "
        "FLIP creep.")


def _rows(ctx, piles, coll, var, creep, lay, wedges):
    sec = SECTION
    for (a, c), (lo, hi) in sorted(wedges.items()):
        ctx.row(case=CASE, quantity=f"steepest standing wedge, alpha = {a}, PIC, {c[0]} passes, inner {c[1]}",
                reference="box static bound", ref_value=theory.box_static(a),
                value=0.5 * (lo + hi), unit="deg", tolerance="info (diagnosis)", status="info",
                error=f"stood {lo:.1f}, failed {hi:.1f}", section=sec)
    base = _stats(piles[(3, 0.3)])
    for c, vals in piles.items():
        m, lo, hi = _stats(vals)
        ctx.row(case=CASE, quantity=f"pile angle, alpha = 0.5, PIC, {c[0]} staggered passes, inner {c[1]}",
                reference="box arrest", ref_value=theory.box_flowing(0.5), value=m, unit="deg",
                tolerance="info (diagnosis)", status="info",
                error=f"{m - base[0]:+.1f} deg vs default [seeds {lo:.1f} - {hi:.1f}]", section=sec)
    for (f, c), runs in coll.items():
        m, lo, hi = _stats([d["runout"] for d in runs])
        ctx.row(case=CASE, quantity=f"collapse a = 2 runout, flip {f}, {c[0]} passes, inner {c[1]}",
                reference="Lube et al. 2005", ref_value=float(lube.lube_runout(2.0)), value=m,
                tolerance="info (diagnosis)", status="info",
                error=f"{(m / float(lube.lube_runout(2.0)) - 1) * 100:+.0f}% [seeds {lo:.2f} - {hi:.2f}]",
                section=sec)
    for v, vals in var.items():
        if v == "none":
            continue
        m, lo, hi = _stats(vals)
        ctx.row(case=CASE, quantity=f"pile angle, alpha = 0.5, PIC, variant: {VARIANTS[v]}",
                reference="box arrest", ref_value=theory.box_flowing(0.5), value=m, unit="deg",
                tolerance="info (diagnosis)", status="info",
                error=f"{m - base[0]:+.1f} deg vs shipped [seeds {lo:.1f} - {hi:.1f}]", section=sec)
    for (a, th), d in sorted(lay.items()):
        bulk = max(abs(x) for x in d["rows"][:-2]) * 1000
        crit = math.degrees(math.atan(a / (1 + a)))
        holds = bulk < 1.0
        expect = th < crit
        ctx.row(case=CASE, quantity=f"tilted layer, alpha = {a}, theta = {th:.1f} deg: largest mean "
                                    "displacement of rows 0-7 in 0.6 s",
                reference=f"tan(theta_c) = alpha / (1 + alpha), theta_c = {crit:.1f} deg",
                ref_value=None, value=bulk, unit="mm",
                tolerance="holds (< 1 mm in 0.6 s) iff theta < theta_c",
                status="pass" if holds == expect else "fail",
                error=("holds" if holds else "flows") + f"; box static bound {theory.box_static(a):.1f} deg",
                section=sec)


def _plot(ctx, piles, coll, var, creep, lay):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 3, figsize=(15, 4.2))
    ax = axs[0]
    labels = [f"{c[0]}/{c[1]}" for c in piles] + [v for v in var if v != "none"]
    vals = list(piles.values()) + [var[v] for v in var if v != "none"]
    for i, v in enumerate(vals):
        ax.plot([i] * len(v), v, "o", mfc="none", color="tab:red")
        ax.plot([i], [np.mean(v)], "_", ms=20, color="k")
    ax.axhline(theory.box_flowing(0.5), color="k", lw=0.8, label="box arrest 45 deg")
    ax.axhline(theory.cone_flowing(0.5), color="tab:blue", lw=0.8, label="cone arrest")
    ax.axhline(theory.coulomb_axis(0.5), color="tab:green", ls="--", lw=0.8, label="tan(beta) = alpha")
    ax.set_xticks(range(len(labels)))
    ax.set_xticklabels(labels, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("pile angle [deg]")
    ax.set_title("alpha = 0.5 pile, PIC: staggered passes/inner, variants", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax = axs[1]
    for name, runs in creep.items():
        for k, d in enumerate(runs):
            ax.plot(d["hist"]["t"], d["hist"]["angle"], color={"default": "tab:red",
                    "12 exact passes": "tab:orange", "weight floor": "tab:green"}[name],
                    lw=1, label=name if k == 0 else None)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("flank angle [deg]")
    ax.set_title("FLIP 0.95 pile, alpha = 0.5: creep (seeds 0-2)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax = axs[2]
    for (a, th), d in sorted(lay.items()):
        ax.plot(np.array(d["rows"]) * 1000, np.arange(len(d["rows"])) + 0.5, "o-",
                label=f"alpha {a}, theta {th:.1f}")
    ax.set_xscale("symlog", linthresh=0.1)
    ax.set_xlabel("displacement in 0.6 s [mm]")
    ax.set_ylabel("initial row (cells)")
    ax.set_title("tilted layer, theta_c -+ 2.5 deg (tan theta_c = alpha/(1+alpha))", fontsize=9)
    ax.legend(fontsize=6)
    ax.grid(alpha=0.3)
    ctx.save_figure(fig, "friction_diagnosis.png")


def _flip_text(coll):
    cfgs = [c for (f, c) in coll if f == 0.95]
    r = {c: np.mean([d["runout"] for d in coll[(0.95, c)]]) for c in cfgs}
    H = {c: np.mean([d["H_inf"] for d in coll[(0.95, c)]]) for c in cfgs}
    return ("runout (mean of the seeds) " + " / ".join(f"{r[c]:.2f}" for c in cfgs)
            + ", H_inf/L0 " + " / ".join(f"{H[c]:.2f}" for c in cfgs) + " with "
            + " / ".join(f"{c[0]} ({'inexact' if c[1] else 'exact'})" for c in cfgs)
            + f" passes (Lube et al.: {float(lube.lube_runout(2.0)):.1f} and "
            f"{float(lube.lube_height(2.0)):.2f}); the seed spread stays large.")


def _section(piles, coll, var, creep, lay, weight_layer, seeds, wedges):
    L = ["## Why friction is weak (friction_diagnosis)\n",
         "Analysis `validation/friction_diagnosis.py`. Piles: `validation/scenes/repose_2d.toml`, "
         "alpha = 0.5, PIC unless stated, h = 0.01 m (160 x 30 cells), jitter seeds "
         f"{list(seeds)}, measured when settled (or at the end time). Collapse: "
         "`lube2005_collapse_2d.toml`, a = 2, L0/h = 10, runout as in the collapse section. "
         "Variants are diagnostic patches of the solver for one run each, not shipped code.\n",
         "![friction diagnosis](friction_diagnosis.png)\n",
         "### 1. Staggered friction/pressure passes\n",
         "| passes | inner reduction | pile angle, PIC [deg] (seeds) |", "|---|---|---|"]
    for c, v in piles.items():
        L.append(f"| {c[0]} | {c[1]} | {np.mean(v):.1f} ({', '.join(f'{x:.1f}' for x in v)}) |")
    L.append("\n| flip | passes | inner | runout (L-L0)/L0 (seeds) | H_inf/L0 |")
    L.append("|---|---|---|---|---|")
    for (f, c), runs in coll.items():
        r = [d["runout"] for d in runs]
        L.append(f"| {f} | {c[0]} | {c[1]} | {np.mean(r):.2f} ({', '.join(f'{x:.2f}' for x in r)}) | "
                 f"{np.mean([d['H_inf'] for d in runs]):.2f} |")
    L.append("\nThe flux change between the last two passes (scaled flux units, median over the "
             "steps of a pile run) is about 4e-3 with 3 inexact passes, 1e-3 with 6 exact, 4e-4 "
             "with 12 exact and 2e-4 with 40 exact passes (alpha = 0.5 pile, seed 0; measured with "
             "StepStats.staggered_change in separate runs, not regenerated here): the splitting converges slowly, but the pile angle does "
             "not follow it (40 exact passes: 28.6 deg, seed 0). The PIC collapse does not move "
             "either. The FLIP collapse does: " + _flip_text(coll) + " FLIP carries each step's "
             "splitting error into the particle velocities, PIC discards it.\n")
    if wedges:
        L.append("Static stability needs converged passes. Steepest standing wedge (PIC; "
                 "`repose_wedge_2d`, stands if no column height moved by more than a cell in 1 s; "
                 "bisection) [deg], stood - failed:\n")
        L.append("| alpha | " + " | ".join(f"{c[0]} passes, inner {c[1]}" for c in WEDGE_STAGGERED)
                 + " | box static bound |")
        L.append("|---|" + "---|" * (len(WEDGE_STAGGERED) + 1))
        for a in sorted({a for a, _ in wedges}):
            L.append(f"| {a} | " + " | ".join(
                f"{wedges[(a, c)][0]:.1f} - {wedges[(a, c)][1]:.1f}" if (a, c) in wedges else "-"
                for c in WEDGE_STAGGERED) + f" | {theory.box_static(a):.1f} |")
        L.append("\nAt alpha = 0.5 passes inexact to staggered_inner_reduction = 0.3 (the default "
                 "from 6a7d848 until 0.01 replaced it) stand some 10 deg lower than exactly solved "
                 "ones; the default 0.01 stands where exact passes do (repose section: the same "
                 "wedges with the default settings); at alpha = 0.3 "
                 "and 0.7 there is no such gap, and 12 exact passes stand lower than 3 at 0.7. The "
                 "bisection assumes that a wedge failing at beta fails at every steeper one; with "
                 "the 0.3 passes at alpha = 0.5 the failures are slumps of 1-3 cells that do "
                 "not grow with beta (separate runs: 3.3 / 2.8 / 2.1 / 1.1 cells at 26.9 / 28.8 / "
                 "32.5 / 36.3 deg, against 0.4 / 0.6 / 0.7 cells at 28.8 / 32.5 / 36.3 deg with 3 "
                 "exact passes), so at this alpha the criterion sits at the solver's noise level. "
                 "Released piles do not show the difference (table above).\n")
    L.append("### 2. Free-surface suspects\n")
    L.append("| variant | pile angle, PIC [deg] (seeds) |")
    L.append("|---|---|")
    for v, vals in var.items():
        L.append(f"| {VARIANTS[v]} | {np.mean(vals):.1f} ({', '.join(f'{x:.1f}' for x in vals)}) |")
    L.append("\nNone moves the mean by more than the seed spread (one run scatters by several "
             "degrees); the pile stays 15-20 deg below the box arrest angle of 45 deg whatever is "
             "done at the surface.\n")
    if creep:
        L.append("FLIP 0.95 pile (alpha = 0.5) to 6 s, angle at 1 s -> 6 s [deg] and the speed of "
                 "the fastest 1% of the grains at the end:\n")
        for name, runs in creep.items():
            L.append(f"- {name}: " + "; ".join(
                f"{d['hist']['angle'][2]:.1f} -> {d['angle']:.1f} (v99 {d['v99']:.3f} m/s)"
                for d in runs))
        L.append("\nThe creep is the missing friction where phi < 1: FLIP noise loosens the "
                 "surface layer, p = 0 there, and it flows; with a bound of at least the weight "
                 "above the pile stops creeping. More exact passes help only partly.\n")
    L.append("### 3. Grid-aligned slope (tilted gravity, no staircase)\n")
    L.append("A flat layer 10 cells thick and 1 m long with free ends on a floor made 4x "
             "rougher (so that it cannot slide as a block), PIC, gravity tilted by theta along "
             "+x. Displacement of the middle 0.4 m after 0.6 s by initial row (row 0 on the "
             "floor, row 9 the surface) [mm]:\n")
    L.append("| alpha | theta [deg] | " + " | ".join(f"row {j}" for j in range(LAYER["rows"])) + " |")
    L.append("|---|---|" + "---|" * LAYER["rows"])
    for (a, th), d in sorted(lay.items()):
        L.append(f"| {a} | {th:.1f} | " + " | ".join(f"{x * 1000:.1f}" for x in d["rows"]) + " |")
    for th, d in weight_layer.items():
        L.append(f"| 0.5, weight floor | {th:.1f} | " + " | ".join(f"{x * 1000:.1f}" for x in d["rows"]) + " |")
    L.append("\nThe bulk holds 2.5 deg below and flows 2.5 deg above tan(theta) = alpha / (1 + "
             "alpha) (13.0 / 18.4 / 22.4 deg for alpha = 0.3 / 0.5 / 0.7), far below the box's "
             "static bound alpha / (1 - alpha) (23.2 / 45 / 67 deg). In the flowing rows the "
             "stored stress sits at the corner of the box: s_xx = +alpha p and s_xy = alpha "
             "p_edge (ratios 1.0-1.1 of the bound at t = 0.3 s, alpha = 0.5, 20 deg; a separate "
             "run, not regenerated here). "
             "Mechanism: a flow that extends along x (D_xx > 0, however little) makes maximum "
             "dissipation choose s_xx = +alpha p, because the box's components are independent "
             "(the method text's disc would tilt s towards s_xx only in proportion to D_xx). "
             "Then sigma_yy = -(1 + alpha) p must carry the weight, so p drops to gamma z / (1 + "
             "alpha) and the shear bound alpha p with it: the friction coefficient on horizontal "
             "planes becomes alpha / (1 + alpha). The top two rows (partly filled cells, p = 0) "
             "move at every tilt. With the weight floor (a bound of at least the weight above "
             "the cell) the layer holds at 15 and 20 deg.\n")
    L.append("### What it means\n")
    L.append("- The pile deficit is in the friction model as discretised, not in the solver's "
             "convergence: the box's corner in extending flow (item 3) and no friction where "
             "phi < 1 (items 2-3, FLIP creep). Piles end between the extension bound "
             "atan(alpha / (1 + alpha)) and the static bound, near tan(beta) = alpha.\n"
             "- Fixes to try in the solver (lead's call): bound the shear on a plane by the "
             "normal stress on it rather than by p (e.g. |s_xy| <= alpha (p + |s_xx|) or more "
             "facets towards the disc, so that a large s_xx is not free); a friction bound that "
             "does not vanish in loosened cells (the weight floor is a diagnostic, not a "
             "model); more, or better converged, staggered passes for FLIP runs.\n"
             "- Until then `friction_angle` uses the measured calibration (friction_angle "
             "calibration section).\n")
    return "\n".join(L)
