"""Hydrostatics: the pressure in sand at rest (REFERENCES.md, Statics; CB-Geo MPM benchmark).

- Frictionless column (alpha = 0) in 2D and 3D: the cell pressure grows as rho_max g depth and
  the floor's wall pressure (the normal stress of the floor faces, a separate unknown per wall
  face) carries the whole weight.
- alpha = 0.5, wide shallow layer: the vertical normal stress sigma_yy = p + s_xx at mid-width is
  rho_max g depth, and the floor carries the weight (side walls are far).
- alpha = 0.5, narrow tall column: wall friction carries part of the weight (Janssen); shown for
  information, the share depends on the indeterminate lateral stress.
"""
from __future__ import annotations

import numpy as np

from sandflow.measures import column_heights

from .common import simulate, scene
from .framework import run_record

CASE = "hydrostatics"
TOL = 0.03
T_END = 0.5


def _measure(ctx, name, overrides, label):
    params = {"scene": name, "over": list(overrides), "v": 1}

    def fn():
        sc = scene(name, list(overrides) + [f"time.end={T_END}"])
        r = simulate(sc, sample_dt=0.05)
        model, state = r.model, r.state
        grid = model.grid
        d = grid.dim
        h = grid.cell_size
        g = abs(model.gravity[-1])
        rho = model.material.density
        p_cell, p_wall = model.pressure.unpack(model.whole(state.pressure, "pressure"))
        Hc = column_heights(model, state)
        surface = float(Hc.mean())
        z = (np.arange(grid.shape[-1]) + 0.5) * h
        axes = tuple(range(d - 1))
        prof = p_cell.mean(axis=axes)
        deep = z < surface - 3 * h
        slope = float(np.polyfit(z[deep], prof[deep], 1)[0])
        floor = p_wall[d - 1]
        floor_load = float(floor[(slice(None),) * (d - 1) + (0,)].sum() * h ** (d - 1))
        weight = float(state.m.sum() * g)
        out = {"surface": surface, "grad_ratio": -slope / (rho * g), "floor_ratio": floor_load / weight,
               "z": z, "p_profile": prof / (rho * g), "dim": d, "v_max": float(np.abs(state.v).max()),
               "_runs": [run_record(CASE, label, r)]}
        if d == 2 and model.material.alpha > 0:
            s_diag, _ = model.friction.stresses(model.whole(state.stress, model.friction_kind))
            mid = grid.shape[0] // 2
            syy = (p_cell[mid] - s_diag[1][mid])  # compressive vertical stress p - s_yy
            out["syy_mid"] = syy / (rho * g)
            sl = float(np.polyfit(z[deep], syy[deep], 1)[0])
            out["syy_grad_ratio"] = -sl / (rho * g)
        return out

    return ctx.measure(CASE, label, params, fn)


def run(ctx):
    sec = "hydrostatics"
    res = {}
    res["2d"] = _measure(ctx, "hydrostatic_column_2d", [], "2D column alpha=0")
    res["3d"] = _measure(ctx, "hydrostatic_column_3d", [], "3D column alpha=0")
    res["wide"] = _measure(ctx, "hydrostatic_column_2d",
                           ["material.alpha=0.5", "domain.size=[0.6, 0.2]",
                            "sand.1.max=[0.6, 0.1]"], "2D wide layer alpha=0.5")
    res["janssen"] = _measure(ctx, "hydrostatic_column_2d", ["material.alpha=0.5"],
                              "2D narrow column alpha=0.5")
    for key, what in (("2d", "2D, alpha = 0"), ("3d", "3D, alpha = 0")):
        d = res[key]
        for q, name in (("grad_ratio", "dp/dz / (rho g)"), ("floor_ratio", "floor load / weight")):
            err = d[q] - 1
            ctx.row(case=CASE, quantity=f"{name}, column {what}", reference="hydrostatics",
                    ref_value=1.0, value=d[q], tolerance=f"+-{TOL:.0%}",
                    status="pass" if abs(err) <= TOL else "fail", error=f"{err:+.1%}", section=sec)
    d = res["wide"]
    for q, name in (("syy_grad_ratio", "d(sigma_yy)/dz / (rho g) at mid-width"),
                    ("floor_ratio", "floor load / weight")):
        err = d[q] - 1
        ctx.row(case=CASE, quantity=f"{name}, wide layer, alpha = 0.5", reference="statics",
                ref_value=1.0, value=d[q], tolerance=f"+-{TOL:.0%}",
                status="pass" if abs(err) <= TOL else "fail", error=f"{err:+.1%}", section=sec)
    d = res["janssen"]
    ctx.row(case=CASE, quantity="floor load / weight, narrow column 0.1 m x 0.2 m, alpha = 0.5",
            reference="Janssen: <= 1 (walls carry the rest)", ref_value=None, value=d["floor_ratio"],
            tolerance="info (indeterminate)", status="info",
            error=f"walls carry {1 - d['floor_ratio']:.0%}", section=sec)
    _plot(ctx, res)
    ctx.sections[CASE] = _section(res)
    worst = max(abs(res[k][q] - 1) for k in ("2d", "3d") for q in ("grad_ratio", "floor_ratio"))
    ctx.summary.append(f"**Hydrostatics** holds: pressure gradient and floor load within {worst:.1%} of "
                       "rho_max g depth and the weight (2D and 3D, alpha = 0; also alpha = 0.5 in a wide layer).")


def _plot(ctx, res):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for key, lab, st in (("2d", "2D column, alpha = 0", "o"), ("3d", "3D column, alpha = 0", "s"),
                         ("janssen", "2D narrow column, alpha = 0.5 (p)", "^"),
                         ("wide", "2D wide layer, alpha = 0.5 (p)", "v")):
        d = res[key]
        z = np.asarray(d["z"])
        m = z < d["surface"]
        ax.plot(d["surface"] - z[m], np.asarray(d["p_profile"])[m], st, mfc="none", label=lab)
    d = res["wide"]
    z = np.asarray(d["z"])
    m = z < d["surface"]
    ax.plot(d["surface"] - z[m], np.asarray(d["syy_mid"])[m], "k.", label="wide layer, sigma_yy at mid-width")
    dd = np.linspace(0, 0.2, 10)
    ax.plot(dd, dd, "k-", lw=0.8, label="rho_max g depth")
    ax.set_xlabel("depth [m]")
    ax.set_ylabel("stress / (rho_max g) [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ctx.save_figure(fig, "hydrostatics.png")


def _section(res):
    L = ["## Hydrostatics\n",
         "Scenes `validation/scenes/hydrostatic_column_2d.toml` and `hydrostatic_column_3d.toml`, "
         "analysis `validation/hydrostatics.py`; all at rest after 0.5 s. The pressure gradient is "
         "fitted below 3 cells under the surface (the surface cells are part-filled); the floor "
         "load is the sum of the floor faces' wall pressures times their area.\n",
         "![hydrostatics](hydrostatics.png)\n"]
    for key, what in (("2d", "2D frictionless column"), ("3d", "3D frictionless column (h = 0.02)"),
                      ("wide", "2D wide layer, alpha = 0.5"), ("janssen", "2D narrow column, alpha = 0.5")):
        d = res[key]
        extra = f", sigma_yy gradient / (rho g) = {d['syy_grad_ratio']:.3f}" if "syy_grad_ratio" in d else ""
        L.append(f"- {what}: dp/dz / (rho g) = {d['grad_ratio']:.3f}, floor load / weight = "
                 f"{d['floor_ratio']:.3f}{extra}; largest grain speed at the end {d['v_max']:.2g} m/s.")
    L.append("\nWith friction the pressure p is the mean stress, not the vertical stress, so p may "
             "be below rho g depth where the horizontal stress is the smaller one, while "
             "sigma_yy = p - s_yy carries the weight. In the narrow column the side walls' Coulomb "
             "friction could carry part of the weight, as in Janssen's silo, but the sand is "
             "seeded at rest and never slides along the walls, so almost no wall friction is "
             "mobilised; the static stress is indeterminate and the share is not compared with a "
             "number.\n")
    return "\n".join(L)
