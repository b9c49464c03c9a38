"""Archimedes: bodies floating in frictionless sand (REFERENCES.md, Statics).

With alpha = 0 the sand is a granular liquid, and a body of density ratio r = rho_body /
rho_max floats with the share r of its volume submerged: the submerged depth over the diameter
is 0.298 / 0.500 / 0.702 for a disc (2D) and 0.326 / 0.500 / 0.674 for a sphere (3D) at
r = 0.25 / 0.5 / 0.75. A disc twice as dense as the sand sinks to the floor.

The depth is measured from the mean sand surface away from the body (columns farther than its
radius plus 3 cells in 2D, 2 in 3D) to the body's lowest point, averaged over the second half of
the run (the body bobs); the band is one cell, as in the issue's criterion.
"""
from __future__ import annotations

import math

import numpy as np

from sandflow.measures import surface_height

from .common import scene, simulate
from .framework import run_record

CASE = "archimedes"
RATIOS = (0.25, 0.5, 0.75)
QUICK_RATIOS = (0.5,)
FINE_2D = 0.005             # cell size of the 2D refinement [m]


def expected_depth(ratio: float, dim: int) -> float:
    """Submerged depth / diameter of a floating disc (2D) or sphere (3D) whose submerged share
    of its volume (area) is ``ratio``: the root of the cap's share (bisection)."""
    def share(x):           # submerged fraction of the volume at depth x diameters
        if dim == 2:
            a = 2.0 * math.acos(1.0 - 2.0 * x)        # segment angle
            return (a - math.sin(a)) / (2.0 * math.pi)
        return x * x * (3.0 - 2.0 * x)                # spherical cap / sphere volume
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if share(mid) < ratio else (lo, mid)
    return 0.5 * (lo + hi)


def _measure(ctx, dim, ratio, cell=None):
    name = f"archimedes_{dim}d"
    label = f"{dim}D ratio={ratio}" + (f" h={cell}" if cell else "")
    params = {"scene": name, "ratio": ratio, "cell": cell, "v": 1}

    def fn():
        sc = scene(name, [f"body.1.density={ratio * 1600.0}"]
                   + ([f"domain.cell_size={cell}"] if cell else []))
        ts, depth = [], []
        far_cells = 3 if dim == 2 else 2

        def sample(model, state):
            body = state.bodies[0]
            surface = surface_height(model, state, body.x, body.radius,
                                     far_cells * model.grid.cell_size)
            ts.append(float(state.t))
            depth.append(float((surface - (body.x[-1] - body.radius)) / (2.0 * body.radius)))
        r = simulate(sc, sample_dt=0.05, on_sample=sample)
        t, dep = np.array(ts), np.array(depth)
        late = t >= 0.5 * sc.end
        body = r.state.bodies[0]
        return {"dim": dim, "ratio": ratio, "h_over_D": r.h / (2 * body.radius),
                "depth": float(dep[late].mean()), "bob": float(dep[late].max() - dep[late].min()),
                "bottom_above_floor_cells": float((body.x[-1] - body.radius) / r.h),
                "t": t, "depth_t": dep, "_runs": [run_record(CASE, label, r)]}

    return ctx.measure(CASE, label, params, fn)


def _sink(ctx):
    label = "2D ratio=2 (sinks)"
    params = {"scene": "archimedes_2d", "ratio": 2.0, "v": 1}

    def fn():
        r = simulate(scene("archimedes_2d", ["body.1.density=3200.0"]), sample_dt=0.05)
        body = r.state.bodies[0]
        return {"bottom_above_floor_cells": float((body.x[-1] - body.radius) / r.h),
                "_runs": [run_record(CASE, label, r)]}
    return ctx.measure(CASE, label, params, fn)


def run(ctx):
    ratios = QUICK_RATIOS if ctx.quick else RATIOS
    res = {(d, q, 1): _measure(ctx, d, q) for d in (2, 3) for q in ratios}
    if not ctx.quick:           # the 2D disc at twice the resolution (16 cells across)
        res.update({(2, q, 2): _measure(ctx, 2, q, FINE_2D) for q in ratios})
    sink = _sink(ctx)
    worst = 0.0
    for (d, q, _), m in res.items():
        ref = expected_depth(q, d)
        err_cells = (m["depth"] - ref) / m["h_over_D"]
        worst = max(worst, abs(err_cells))
        shape = "disc" if d == 2 else "sphere"
        ctx.row(case=CASE, quantity=f"submerged depth / diameter, {d}D {shape} "
                f"{1 / m['h_over_D']:.0f} cells across, density ratio {q}, alpha = 0",
                reference="Archimedes", ref_value=ref, value=m["depth"],
                tolerance=f"+-1 cell ({m['h_over_D']:.3f})",
                status="pass" if abs(err_cells) <= 1.0 else "fail",
                error=f"{err_cells:+.2f} cell", section=CASE)
    ctx.row(case=CASE, quantity="disc twice as dense as the sand, alpha = 0: bottom above the "
            "floor at 1.5 s [cells]", reference="sinks to the floor", ref_value=0.0,
            value=sink["bottom_above_floor_cells"], tolerance="< 1 cell",
            status="pass" if sink["bottom_above_floor_cells"] < 1.0 else "fail",
            error=f"{sink['bottom_above_floor_cells']:+.2f} cell", section=CASE)
    _plot(ctx, res)
    ctx.sections[CASE] = _section(res, sink)
    ctx.summary.append(f"**Archimedes** (alpha = 0): discs and spheres float at the depth their "
                       f"density gives within {worst:.2f} cell; a disc twice as dense as the "
                       "sand sinks to the floor.")


def _plot(ctx, res):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, d in zip(axes, (2, 3)):
        for (dd, q, k), m in sorted(res.items()):
            if dd != d or k != 1:
                continue
            line, = ax.plot(m["t"], m["depth_t"], label=f"ratio {q}")
            fine = res.get((d, q, 2))
            if fine is not None:
                ax.plot(fine["t"], fine["depth_t"], color=line.get_color(), lw=0.8, ls=":",
                        label=f"ratio {q}, {1 / fine['h_over_D']:.0f} cells across")
            ax.axhline(expected_depth(q, d), color=line.get_color(), ls="--", lw=0.8)
            ax.axhspan(expected_depth(q, d) - m["h_over_D"], expected_depth(q, d) + m["h_over_D"],
                       color=line.get_color(), alpha=0.08)
        ax.set_title(f"{d}D ({'disc' if d == 2 else 'sphere'}), dashed: Archimedes, band: 1 cell",
                     fontsize=9)
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("submerged depth / diameter")
    ctx.save_figure(fig, "archimedes.png")


def _section(res, sink):
    L = ["## Archimedes\n",
         "Scenes `validation/scenes/archimedes_2d.toml` and `archimedes_3d.toml` (alpha = 0, the "
         "body's density set per run), analysis `validation/archimedes.py`. The body is let go "
         "at rest 5 mm (2D) / 3 mm (3D) above the bed; the depth is its lowest point below the "
         "mean surface away from it, averaged over the second half of the run.\n",
         "![archimedes](archimedes.png)\n",
         "| dim | ratio | cells across | depth / D | Archimedes | error [cells] | bob (max - min, late) |",
         "|---|---|---|---|---|---|---|"]
    for (d, q, _), m in sorted(res.items()):
        ref = expected_depth(q, d)
        L.append(f"| {d}D | {q} | {1 / m['h_over_D']:.0f} | {m['depth']:.3f} | {ref:.3f} | "
                 f"{(m['depth'] - ref) / m['h_over_D']:+.2f} | {m['bob']:.3f} |")
    fine = [(q, res[(2, q, 1)], res[(2, q, 2)]) for (d, q, k) in sorted(res) if d == 2 and k == 2]
    if fine:
        errs = "; ".join(f"ratio {q}: {c['depth'] - expected_depth(q, 2):+.3f} -> "
                         f"{f['depth'] - expected_depth(q, 2):+.3f}" for q, c, f in fine)
        L.append(f"\nThe 2D disc's error in diameters, 8 -> 16 cells across: {errs}. The bob "
                 "(the late range) is the body's slow oscillation on the granular liquid, larger "
                 "at the finer resolution (less numerical damping).")
    L.append(f"\nA disc twice as dense as the sand ends {sink['bottom_above_floor_cells']:.2f} "
             "cell above the floor (it sinks through the frictionless bed).\n")
    return "\n".join(L)
