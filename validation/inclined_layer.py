"""A layer under tilted gravity: does it hold below atan(mu) and flow above it (issue 13)?

The cone yield set sqrt(J2) <= mu p (mu = sqrt(3/2) alpha) holds an infinite layer on a slope
up to tan(theta) = mu, whichever way the slope faces; the box (thesis eq. 5.15) in grid-aligned
shear lets maximum dissipation put s_xx at +alpha p as soon as the flow extends, which lowers p
and the layer fails at tan(theta) = alpha / (1 + alpha) (friction_diagnosis; ``theory``).

Set-up (``tilted_layer``; tests/physics/test_friction_cone.py uses the same function): a flat
layer on the floor of a box, gravity tilted by theta, PIC, floor 4x rougher than the sand
(``[material] wall_friction = 4 mu``, so that the layer's own friction decides, not the floor).
2D: 12 cells deep (h = 0.01 m), 2.0 m long, 0.6 s. A 1 m layer is too short: its free ends
slump whatever the friction and that reaches the middle within 0.6 s (mu = 0.3 at
atan(mu) - 2.5 deg: rows 7-9 of the middle moved 0.7-1.8 cells in a 1 m layer, at most 0.02 cell
in a 2 m one). 3D: h = 0.025 m, 6 cells deep, 1.5 m x 1.5 m, 0.8 s, tilted towards the x axis
(azimuth 0) and towards the diagonal (azimuth 45 deg). Measured: the displacement along the
tilt of the grains of the middle fifth (in x; in 3D in x and y), per initial row, in cells.

Criteria (fixed before the runs, issue 13): at atan(mu) - 2.5 deg every row below the top two
moves < 0.5 cell ("holds"); at atan(mu) + 2.5 deg their mean moves > 2 cells ("flows"). The top
two rows are left out: a part-filled surface row settles and creeps by a fraction of a cell at
any tilt. The criteria are the cone's law; the box's rows are shown beside them for
information (its own arrest law is not atan(mu)).
"""
from __future__ import annotations

import math
import time

import numpy as np

from .framework import fmt, run_record

CASE = "inclined_layer"
SECTION = "inclined-layer-tilted-gravity"
MUS = (0.3, 0.5, 0.7, 1.0)
OFFSET_DEG = 2.5
HOLD_CELLS = 0.5        # every row below the top two moves less than this at atan(mu) - 2.5 deg
FLOW_CELLS = 2.0        # their mean moves more than this at atan(mu) + 2.5 deg
YIELD_SETS = ("cone", "box")
MU_3D = 0.5
AZIMUTHS_3D = (0.0, 45.0)


class _Run:
    """What ``framework.run_record`` needs of a run."""

    def __init__(self, model, state, wall):
        self.model, self.state, self.wall, self.steps = model, state, wall, state.steps


def layer_run(mu, theta_deg, dim=2, azimuth_deg=0.0, yield_set="cone", end=None,
              geometry=None):
    """Run the tilted layer; returns (displacement per initial row [cells], run).
    geometry: (cell size [m], rows, length [m]) instead of the case's own."""
    from sandflow.scene import parse_scene
    from sandflow.simulation import advance, build

    end = (0.6 if dim == 2 else 0.8) if end is None else end
    g, th = 9.81, math.radians(theta_deg)
    if geometry is not None:
        h, rows, length = geometry
    else:
        h, rows, length = (0.01, 12, 2.0) if dim == 2 else (0.025, 6, 1.5)
    if dim == 2:
        size = [length + 0.6, (rows + 6) * h]
        gravity = [g * math.sin(th), -g * math.cos(th)]
        sand = {"shape": "box", "min": [0.3, 0.0], "max": [0.3 + length, rows * h]}
    else:
        az = math.radians(azimuth_deg)
        size = [length + 0.6, length + 0.6, (rows + 6) * h]
        gravity = [g * math.sin(th) * math.cos(az), g * math.sin(th) * math.sin(az),
                   -g * math.cos(th)]
        sand = {"shape": "box", "min": [0.3, 0.3, 0.0], "max": [0.3 + length] * 2 + [rows * h]}
    alpha = mu / math.sqrt(1.5)
    data = {"domain": {"size": size, "cell_size": h, "gravity": gravity},
            "material": {"alpha": alpha, "yield": yield_set, "wall_friction": 4 * mu},
            "time": {"end": end}, "sand": [sand], "solver": {"flip_ratio": 0.0}}
    model, state = build(parse_scene(data))
    x0 = state.x.copy()
    t0 = time.perf_counter()
    advance(model, state, end)
    wall = time.perf_counter() - t0
    centre = 0.3 + length / 2
    middle = np.all(np.abs(x0[:, :dim - 1] - centre) < 0.1 * length, axis=1)
    direction = np.array(gravity[:dim - 1] + [0.0])
    direction /= np.linalg.norm(direction)
    moved = (state.x - x0) @ direction / h
    per_row = np.array([moved[middle & (x0[:, -1] >= j * h) & (x0[:, -1] < (j + 1) * h)].mean()
                        for j in range(rows)])
    return per_row, _Run(model, state, wall)


def tilted_layer(mu, theta_deg, dim=2, azimuth_deg=0.0, yield_set="cone", end=0.6,
                 geometry=None):
    """Displacement [cells] along the tilt of the middle fifth of a layer, per initial row
    (the function the tests call; ``layer_run`` without the run)."""
    return layer_run(mu, theta_deg, dim=dim, azimuth_deg=azimuth_deg, yield_set=yield_set,
                     end=end, geometry=geometry)[0]


def measure(ctx, mu, offset, yield_set, dim=2, azimuth=0.0):
    theta = math.degrees(math.atan(mu)) + offset
    end = 0.6 if dim == 2 else 0.8
    label = (f"{dim}D mu={mu} theta=atan(mu){offset:+g} yield={yield_set}"
             + (f" azimuth={azimuth:g}" if dim == 3 else ""))
    params = {"mu": mu, "offset": offset, "yield": yield_set, "dim": dim, "azimuth": azimuth,
              "end": end, "v": 1}

    def fn():
        per_row, r = layer_run(mu, theta, dim=dim, azimuth_deg=azimuth, yield_set=yield_set,
                               end=end)
        return {"rows": per_row, "theta": theta, "_runs": [run_record(CASE, label, r)]}

    return ctx.measure(CASE, label, params, fn)


def _verdict(d_hold, d_flow):
    held = float(np.abs(np.asarray(d_hold["rows"])[:-2]).max())
    flowing = float(np.mean(np.asarray(d_flow["rows"])[:-2]))
    return held, flowing


def run(ctx):
    mus = (0.5,) if ctx.quick else MUS
    res2, res3 = {}, {}
    for ys in YIELD_SETS:
        for mu in mus:
            res2[(ys, mu)] = (measure(ctx, mu, -OFFSET_DEG, ys), measure(ctx, mu, OFFSET_DEG, ys))
    if not ctx.quick:
        for ys in YIELD_SETS:
            for az in AZIMUTHS_3D:
                res3[(ys, az)] = (measure(ctx, MU_3D, -OFFSET_DEG, ys, dim=3, azimuth=az),
                                  measure(ctx, MU_3D, OFFSET_DEG, ys, dim=3, azimuth=az))
    verdicts = {}
    for key, (dh, df) in list(res2.items()) + [((ys, f"3D az {az:g}"), v)
                                               for (ys, az), v in res3.items()]:
        verdicts[key] = _verdict(dh, df)
    for ys in YIELD_SETS:
        for mu in mus:
            _rows(ctx, ys, f"2D, mu = {mu}", mu, *verdicts[(ys, mu)])
        for az in (AZIMUTHS_3D if res3 else ()):
            what = "3D, mu = 0.5, tilt towards " + ("the x axis" if az == 0 else "the diagonal")
            _rows(ctx, ys, what, MU_3D, *verdicts[(ys, f"3D az {az:g}")])
    _plot(ctx, res2, res3, mus)
    ctx.sections[CASE] = _section(res2, res3, mus, verdicts)
    ctx.summary.append(_summary(verdicts, mus, bool(res3)))


def _ok(held, flowing):
    return held < HOLD_CELLS, flowing > FLOW_CELLS


def _rows(ctx, ys, what, mu, held, flowing):
    base = math.degrees(math.atan(mu))
    hold_ok, flow_ok = _ok(held, flowing)
    cone = ys == "cone"
    for quantity, ok, value, crit, ref in (
            (f"layer at atan(mu) - {OFFSET_DEG} deg = {base - OFFSET_DEG:.1f} deg, {what}: "
             f"largest displacement of the rows below the top two", hold_ok, held,
             f"< {HOLD_CELLS} cell (holds)", 0.0),
            (f"layer at atan(mu) + {OFFSET_DEG} deg = {base + OFFSET_DEG:.1f} deg, {what}: "
             f"mean displacement of the rows below the top two", flow_ok, flowing,
             f"> {FLOW_CELLS} cells (flows)", None)):
        status = ("pass" if ok else "fail") if cone else "info"
        ctx.row(case=CASE, quantity=f"{ys}: {quantity} (0.6 s in 2D, 0.8 s in 3D)",
                reference="cone yield set, tan(theta) = mu (eq. 5.4)", ref_value=ref,
                value=value, unit="cells", tolerance=crit, status=status,
                error=("criterion met" if ok else "criterion not met")
                + ("" if cone else " (box: for information)"), section=SECTION)


def _summary(verdicts, mus, three):
    parts = []
    for ys in YIELD_SETS:
        ok2 = [mu for mu in mus if all(_ok(*verdicts[(ys, mu)]))]
        t = (f"{ys}: {len(ok2)} of {len(mus)} mu hold at atan(mu) - {OFFSET_DEG} deg and flow at "
             f"+ {OFFSET_DEG} deg in 2D (largest held displacement "
             + " / ".join(f"{verdicts[(ys, mu)][0]:.2f}" for mu in mus) + " cells, flowing mean "
             + " / ".join(f"{verdicts[(ys, mu)][1]:.1f}" for mu in mus) + " cells at mu = "
             + " / ".join(f"{mu:g}" for mu in mus) + ")")
        if three:
            t += ("; 3D mu = 0.5 towards the axis / the diagonal: held "
                  + " / ".join(f"{verdicts[(ys, f'3D az {az:g}')][0]:.2f}" for az in AZIMUTHS_3D)
                  + ", flowing " + " / ".join(f"{verdicts[(ys, f'3D az {az:g}')][1]:.2f}"
                                              for az in AZIMUTHS_3D) + " cells")
        parts.append(t)
    return ("**Inclined layer (tilted gravity, PIC, floor 4x rougher):** criterion: rows below "
            f"the top two move < {HOLD_CELLS} cell at atan(mu) - {OFFSET_DEG} deg and > "
            f"{FLOW_CELLS} cells on average at atan(mu) + {OFFSET_DEG} deg. " + "; ".join(parts)
            + ".")


def _plot(ctx, res2, res3, mus):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(mus) + (2 if res3 else 0)
    fig, axs = plt.subplots(1, n, figsize=(2.6 * n, 3.8), sharey=False)
    axs = np.atleast_1d(axs)
    panels = [(mu, res2, mu, f"2D, mu = {mu}") for mu in mus]
    panels += [(az, res3, az, "3D, mu = 0.5, towards "
                + ("x" if az == 0 else "the diagonal")) for az in (AZIMUTHS_3D if res3 else ())]
    colors = {"cone": "tab:blue", "box": "tab:red"}
    for ax, (_, res, key, title) in zip(axs, panels):
        for ys in YIELD_SETS:
            dh, df = res[(ys, key)]
            for d, ls, what in ((dh, "-", f"-{OFFSET_DEG}"), (df, "--", f"+{OFFSET_DEG}")):
                rows = np.asarray(d["rows"])
                ax.plot(np.maximum(np.abs(rows), 1e-3), np.arange(len(rows)) + 0.5, ls,
                        marker="o", ms=3, color=colors[ys], label=f"{ys}, atan(mu) {what} deg")
        ax.axvline(HOLD_CELLS, color="k", lw=0.8, ls=":")
        ax.axvline(FLOW_CELLS, color="k", lw=0.8, ls="-.")
        ax.set_xscale("log")
        ax.set_xlim(1e-3, 100)
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("|displacement| [cells]")
        ax.grid(alpha=0.3)
    axs[0].set_ylabel("initial row (0 = floor)")
    axs[0].legend(fontsize=6)
    ctx.save_figure(fig, "inclined_layer.png")


def _section(res2, res3, mus, verdicts):
    L = ["## Inclined layer (tilted gravity)\n",
         "Analysis `validation/inclined_layer.py` (`tilted_layer`, also used by "
         "tests/physics/test_friction_cone.py). A flat layer on the floor, gravity tilted by "
         "theta, PIC, `[material] wall_friction = 4 mu` (the floor 4x rougher than the sand, so "
         "the layer's own friction decides). 2D: 12 cells deep, h = 0.01 m, 2.0 m long "
         "(260 x 18 cells), 0.6 s; a 1 m layer is too short: its free ends slump and that reaches "
         "the middle within 0.6 s. 3D: h = 0.025 m, 6 cells deep, 1.5 m x 1.5 m "
         "(84 x 84 x 12 cells), 0.8 s, mu = 0.5, tilted towards the x axis and towards the "
         "diagonal. Measured: displacement along the tilt of the grains of the middle fifth, per "
         "initial row, in cells. alpha = mu / sqrt(3/2) for both yield sets (same alpha, so the "
         "box's bounds are |s_ij| <= alpha p).\n",
         f"Criteria (issue 13, the cone's law tan(theta) = mu): at atan(mu) - {OFFSET_DEG} deg "
         f"every row below the top two moves < {HOLD_CELLS} cell; at atan(mu) + {OFFSET_DEG} deg "
         f"their mean is > {FLOW_CELLS} cells. The box is shown beside the cone for information; "
         "its own arrest law in grid-aligned shear is tan(theta) = alpha / (1 + alpha) "
         "(friction_diagnosis), i.e. "
         + ", ".join(f"{math.degrees(math.atan((mu / math.sqrt(1.5)) / (1 + mu / math.sqrt(1.5)))):.1f}"
                     f" deg at mu = {mu:g}" for mu in mus) + ".\n",
         "![inclined layer](inclined_layer.png)\n",
         "Solid: atan(mu) - 2.5 deg; dashed: atan(mu) + 2.5 deg; dotted line: 0.5 cell, "
         "dash-dotted: 2 cells. Displacements below 0.001 cell are drawn at 0.001.\n",
         "| setting | theta hold / flow [deg] | cone: largest held [cells] | cone: flowing mean "
         "[cells] | cone | box: largest held [cells] | box: flowing mean [cells] | box |",
         "|---|---|---|---|---|---|---|---|"]
    keys = [(mu, f"2D, mu = {mu:g}", mu) for mu in mus]
    keys += [(f"3D az {az:g}", "3D, mu = 0.5, towards " + ("x" if az == 0 else "the diagonal"),
              MU_3D) for az in (AZIMUTHS_3D if res3 else ())]

    def word(v):
        h, f = _ok(*v)
        return {(True, True): "holds / flows", (False, True): "**moves** / flows",
                (True, False): "holds / **holds**", (False, False): "**moves** / **holds**"}[(h, f)]
    for key, name, mu in keys:
        base = math.degrees(math.atan(mu))
        c, b = verdicts[("cone", key)], verdicts[("box", key)]
        L.append(f"| {name} | {base - OFFSET_DEG:.1f} / {base + OFFSET_DEG:.1f} | {fmt(c[0])} | "
                 f"{fmt(c[1])} | {word(c)} | {fmt(b[0])} | {fmt(b[1])} | {word(b)} |")
    L.append("\nPer row (cells, floor first):\n")
    for ys in YIELD_SETS:
        for key, name, mu in keys:
            res = res2 if not isinstance(key, str) else res3
            k = key if not isinstance(key, str) else float(key.split()[-1])
            dh, df = res[(ys, k)]
            L.append(f"- {ys}, {name}: held " + " ".join(f"{v:.2f}" for v in dh["rows"])
                     + "; flowing " + " ".join(f"{v:.2f}" for v in df["rows"]))
    L.append("")
    return "\n".join(L)
