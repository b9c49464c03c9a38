"""The scene key ``friction_angle`` with the cone yield set (the default since 5c155e4):
``friction_angle = theta`` sets mu = tan(theta), alpha = sqrt(2/3) tan(theta)
(``Material.alpha_for_friction_angle``), no measured table. What pile does a request give?

For requests REQUESTS (deg): the 2D release of ``repose.release`` (validation/scenes/
repose_2d.toml, a 0.4 m x 0.15 m block, h = 0.01 m) with PIC and with the default FLIP ratio,
jitter seeds SEEDS; and the coarse 3D release (``friction_angle.release_3d_free``: the
0.32 m block of repose_3d.toml, h = 0.02 m, on the first floor of 0.8 / 1.2 / 1.6 m that does
not confine it), PIC, seed 0, pile angle the mean of the slopes along the axes and along the
diagonals (``friction_angle.pile_angle_3d``).

A request is "within 2 deg" if the mean pile angle is within TOLERANCE_DEG of it. It need not
be: the request fixes the arrest angle of a flowing layer, atan(mu) = theta; a pile may stand
anywhere between that and the static bound asin(mu) (``repose.band``). The rows say what was
measured and where it lies in that band.
"""
from __future__ import annotations

import math

import numpy as np

from sandflow.solver.config import Material, SolverSettings

from . import repose
from .friction_angle import pile_angle_3d, release_3d_free

CASE = "friction_angle_cone"
SECTION = "friction_angle-with-the-cone"
REQUESTS = (20.0, 25.0, 30.0, 35.0, 40.0, 45.0)
SEEDS = (0, 1, 2)
TOLERANCE_DEG = 2.0


def _static(theta):
    mu = math.tan(math.radians(theta))
    return 90.0 if mu >= 1 else math.degrees(math.asin(mu))


def run(ctx):
    requests = (30.0,) if ctx.quick else REQUESTS
    seeds = (0,) if ctx.quick else SEEDS
    flips = (0.0, SolverSettings.flip_ratio)
    two, three = {}, {}
    for t in requests:
        alpha = round(Material.alpha_for_friction_angle(t), 4)
        for f in flips:
            runs = [repose.release(ctx, alpha, f, seed=s, yield_set="cone") for s in seeds]
            two[(f, t)] = (alpha, [r["angle"] for r in runs], runs)
        if not ctx.quick:
            d = release_3d_free(ctx, alpha, 0.0, seed=0, yield_set="cone")
            three[t] = (alpha, pile_angle_3d(d), d)
    for (f, t), (alpha, got, _) in sorted(two.items()):
        _row(ctx, t, alpha, "2D, " + ("PIC" if f == 0 else f"default FLIP {f}"), got)
    for t, (alpha, got, d) in sorted(three.items()):
        _row(ctx, t, alpha, "3D (h = 0.02), PIC, seed 0", [got],
             extra=f"; axes {d['axis_angle']:.1f}, diagonals {d['diag_angle']:.1f}")
    _plot(ctx, two, three, flips, requests)
    ctx.sections[CASE] = _section(two, three, flips, requests, seeds)
    ctx.summary.append(_summary(two, three, flips, requests))


def _row(ctx, t, alpha, what, got, extra=""):
    mean = float(np.mean(got))
    spread = f" [seeds {min(got):.1f} - {max(got):.1f}]" if len(got) > 1 else ""
    hi = _static(t)
    where = ("in the band" if t <= mean <= hi else
             "below atan(mu)" if mean < t else "above asin(mu)")
    ctx.row(case=CASE, quantity=f"cone: pile angle of friction_angle = {t:g} (alpha = "
                                f"{alpha:.3f}, mu = {math.tan(math.radians(t)):.3f}), {what}",
            reference="the request (= atan(mu); the band goes up to asin(mu) = "
                      f"{hi:.1f} deg)", ref_value=t, value=mean, unit="deg",
            tolerance=f"mean +-{TOLERANCE_DEG} deg",
            status="pass" if abs(mean - t) <= TOLERANCE_DEG else "fail",
            error=f"{mean - t:+.1f} deg, {where}{spread}{extra}", section=SECTION)


def _plot(ctx, two, three, flips, requests):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.6))
    t = np.linspace(15, 50, 100)
    ax.fill_between(t, t, [_static(x) for x in t], color="tab:blue", alpha=0.12,
                    label="cone band [atan(mu), asin(mu)]")
    ax.plot(t, t, "k-", lw=1, label="requested")
    ax.fill_between(t, t - TOLERANCE_DEG, t + TOLERANCE_DEG, color="k", alpha=0.1,
                    label=f"+-{TOLERANCE_DEG} deg")
    for f, color, marker in ((flips[0], "tab:red", "o"), (flips[1], "tab:purple", "s")):
        ts = [x for x in requests if (f, x) in two]
        for x in ts:
            ax.plot([x] * len(two[(f, x)][1]), two[(f, x)][1], marker, mfc="none", color=color,
                    alpha=0.5)
        ax.plot(ts, [np.mean(two[(f, x)][1]) for x in ts], marker + "-", color=color,
                label="2D " + ("PIC" if f == 0 else f"default FLIP {f}") + " (open: seeds)")
    if three:
        ts = sorted(three)
        ax.plot(ts, [three[x][1] for x in ts], "D-", color="tab:green", label="3D PIC (h = 0.02)")
        ax.plot(ts, [three[x][2]["axis_angle"] for x in ts], "^", mfc="none", color="tab:green",
                label="3D: axes")
        ax.plot(ts, [three[x][2]["diag_angle"] for x in ts], "v", mfc="none", color="tab:green",
                label="3D: diagonals")
    ax.set_ylim(10, 70)
    ax.set_xlabel("friction_angle requested [deg] (mu = tan)")
    ax.set_ylabel("released pile angle [deg]")
    ax.set_title("friction_angle with the cone yield set", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ctx.save_figure(fig, "friction_angle_cone.png")


def _section(two, three, flips, requests, seeds):
    L = ["## friction_angle with the cone\n",
         "Analysis `validation/friction_angle_cone.py`. With the cone (the default yield set) "
         "`friction_angle = theta` means mu = tan(theta), alpha = sqrt(2/3) tan(theta) "
         "(`Material.alpha_for_friction_angle`): theta is the angle at which a flowing layer "
         "arrests (see inclined_layer); a pile may stand anywhere up to the static bound "
         "asin(mu). Measured: the released 2D block (`repose_2d.toml`, h = 0.01 m, jitter seeds "
         f"{list(seeds)}, PIC and default FLIP {flips[1]}; settled, or at 3 s) and the coarse 3D "
         "block (`repose_3d.toml`, h = 0.02 m, PIC, seed 0; floor widened to 1.2 / 1.6 m where "
         "the deposit reaches the walls; mean of the slopes along the axes and the diagonals). "
         f"'within {TOLERANCE_DEG} deg' is reported, not required.\n",
         "![friction_angle with the cone](friction_angle_cone.png)\n",
         "| requested [deg] | alpha | asin(mu) [deg] | 2D PIC, mean (seeds) | 2D FLIP "
         f"{flips[1]}, mean (seeds) | 3D PIC (axes / diagonals) |",
         "|---|---|---|---|---|---|"]
    for t in requests:
        a = two[(flips[0], t)][0]
        cells = []
        for f in flips:
            got = two[(f, t)][1]
            cells.append(f"{np.mean(got):.1f} (" + ", ".join(f"{g:.1f}" for g in got) + ")")
        if t in three:
            _, g3, d = three[t]
            floor = f", {d['floor']} m floor" if d["floor"] != 0.8 else ""
            c3 = f"{g3:.1f} ({d['axis_angle']:.1f} / {d['diag_angle']:.1f}{floor})"
        else:
            c3 = "-"
        L.append(f"| {t:g} | {a:.3f} | {_static(t):.1f} | {cells[0]} | {cells[1]} | {c3} |")
    L.append("")
    return "\n".join(L)


def _summary(two, three, flips, requests):
    parts = []
    for f in flips:
        ok = sum(abs(np.mean(two[(f, t)][1]) - t) <= TOLERANCE_DEG for t in requests)
        parts.append(f"2D {'PIC' if f == 0 else f'FLIP {f}'} {ok} of {len(requests)} within "
                     f"{TOLERANCE_DEG} deg (" + ", ".join(
                         f"{t:g} -> {np.mean(two[(f, t)][1]):.1f}" for t in requests) + ")")
    if three:
        ok = sum(abs(three[t][1] - t) <= TOLERANCE_DEG for t in three)
        parts.append(f"3D PIC {ok} of {len(three)} (" + ", ".join(
            f"{t:g} -> {three[t][1]:.1f}" for t in sorted(three)) + ")")
    return ("**`friction_angle` with the cone (mu = tan(theta), no table):** released piles "
            "against the request: " + "; ".join(parts) + " deg. The request is the arrest "
            "angle atan(mu); piles may stand up to asin(mu).")
