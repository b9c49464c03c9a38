"""The scene key ``friction_angle`` with the box yield set (``[material] yield = "box"``):
calibration of ``Material.alpha_for_pile_angle`` and a check that the shipped mapping gives
piles at the requested angle. Every run here uses the box (``repose.release`` and
``repose.release_3d`` default to it); the cone, the default yield set since 5c155e4, maps
``friction_angle`` by its own law mu = tan(theta) and is checked in ``friction_angle_cone``.

Calibration: released 2D piles (``repose.release``: validation/scenes/repose_2d.toml, a 0.4 m x
0.15 m block, h = 0.01 m) for alpha in CAL_ALPHAS and flip_ratio in CAL_FLIPS, jitter seeds
SEEDS; the pile angle is the mean flank slope once settled, or at 3 s where the pile still moves.
The means are what ``sandflow.solver.calibration.PILE_ANGLE_TABLE`` must hold; the case compares the two.

Check: for requested angles CHECK_ANGLES and flip_ratio 0 (PIC) and the default, run the same
release with alpha = Material.alpha_for_pile_angle(angle, flip_ratio) and compare the pile angle
with the request (mean of the seeds, and each seed).

3D: the same two steps for ``sandflow.solver.calibration.PILE_ANGLE_TABLE_3D`` with the coarse 3D release
(``repose.release_3d``: validation/scenes/repose_3d.toml, a 0.32 x 0.32 x 0.16 m block,
h = 0.02 m, jitter seeds CAL3D_SEEDS) for alpha in CAL3D_ALPHAS and flip_ratio in CAL3D_FLIPS;
the pile angle is the mean of the flank slopes along the grid axes and along the diagonals
(``pile_angle_3d``), both reported. The check requests CHECK3D_ANGLES in 3D (``dim=3``) with
the same tolerance. --quick leaves the 3D part out (minutes per run).
"""
from __future__ import annotations

import numpy as np

from sandflow.solver.calibration import PILE_ANGLE_TABLE, PILE_ANGLE_TABLE_3D
from sandflow.solver.config import Material, SolverSettings

from . import repose

CASE = "friction_angle"
CAL_ALPHAS = (0.2, 0.3, 0.4, 0.45, 0.5, 0.6)
CAL_FLIPS = (0.0, 0.5, 0.8, 0.95)
SEEDS = (0, 1, 2)
CHECK_ANGLES = {0.0: (10.0, 15.0, 20.0, 25.0), 0.95: (10.0, 15.0, 20.0, 23.0)}
TOLERANCE_DEG = 2.5         # on the mean of the seeds; stated in the docstring of the mapping
TABLE_TOLERANCE_DEG = 0.5   # shipped table vs re-measured means
SECTION = "friction_angle-calibration"
CAL3D_ALPHAS = (0.2, 0.25, 0.3, 0.4, 0.5, 0.6)
CAL3D_FLIPS = (0.0, SolverSettings.flip_ratio)
CAL3D_SEEDS = (0, 1, 2)
CHECK3D_ANGLES = (15.0, 20.0)   # bands: TOLERANCE_DEG, fixed before the 3D runs
FLOORS = (0.8, 1.2, 1.6)        # [m] floor sides tried in turn for a 3D run (wall_confined)


def table_from(cal, flip, alphas):
    """The calibration nodes for one flip_ratio: (0, 0) and the mean angle at each alpha, with
    adjacent nodes whose mean angle decreases pooled into one node at their mean alpha and mean
    angle (pool-adjacent-violators), so that the table is monotone and can be inverted."""
    nodes = [[0.0, 0.0, 1]]
    for a in alphas:
        nodes.append([a, float(np.mean(cal[(flip, a)])), 1])
        while len(nodes) > 1 and nodes[-1][1] <= nodes[-2][1]:
            (a2, b2, n2), (a1, b1, n1) = nodes.pop(), nodes.pop()
            nodes.append([(a1 * n1 + a2 * n2) / (n1 + n2), (b1 * n1 + b2 * n2) / (n1 + n2), n1 + n2])
    return tuple((round(a, 4), round(b, 2)) for a, b, _ in nodes)


def _angles(ctx, alpha, flip, seeds):
    runs = [repose.release(ctx, alpha, flip, seed=s) for s in seeds]
    return [r["angle"] for r in runs], runs


def run(ctx):
    default_flip = SolverSettings.flip_ratio
    flips = (0.0, default_flip) if ctx.quick else CAL_FLIPS
    alphas = (0.3, 0.5) if ctx.quick else CAL_ALPHAS
    seeds = (0,) if ctx.quick else SEEDS
    cal = {}
    for f in flips:
        for a in alphas:
            cal[(f, a)] = _angles(ctx, a, f, seeds)[0]
    table_dev = [] if ctx.quick else _table_rows(ctx, PILE_ANGLE_TABLE, cal, flips, alphas,
                                                 "PILE_ANGLE_TABLE")
    checks = {}
    for f, targets in CHECK_ANGLES.items():
        if ctx.quick and f != default_flip:
            continue
        for t in (targets if not ctx.quick else targets[2:3]):
            alpha = round(Material.alpha_for_pile_angle(t, f), 4)
            got, runs = _angles(ctx, alpha, f, seeds)
            checks[(f, t)] = (alpha, got, runs)
            _check_row(ctx, t, alpha, f, got, "")
    _plot(ctx, cal, checks, flips, alphas)
    ctx.sections[CASE] = _section(cal, checks, flips, alphas, seeds, table_dev)
    three = None if ctx.quick else _run_3d(ctx)
    if three is not None:
        ctx.sections[CASE] += "\n" + three["section"]
    ok = sum(abs(np.mean(g) - t) <= TOLERANCE_DEG for (f, t), (_, g, _) in checks.items())
    tops = {f: PILE_ANGLE_TABLE[f][-1][1] for f in PILE_ANGLE_TABLE}
    ctx.summary.append(
        f"**Box yield set: `friction_angle` is a measured calibration** (`Material.alpha_for_pile_angle`, "
        f"table per flip_ratio): {ok} of {len(checks)} requested angles land within "
        f"+-{TOLERANCE_DEG} deg on the mean of {len(seeds)} seed(s) ("
        + ", ".join(f"{t:g} -> {np.mean(g):.1f}" + (" PIC" if f == 0 else "")
                    for (f, t), (_, g, _) in sorted(checks.items())) + " deg). Reachable: up to "
        f"{tops[0.0]:.1f} deg with PIC, {tops[0.95]:.1f} deg with the default FLIP 0.95; larger "
        "angles are rejected with a message. Pile angles of real sand (30-35 deg) are out of reach "
        "until the friction weakness is fixed (see friction_diagnosis)."
        + ("" if three is None else " " + three["summary"]))


def _plot(ctx, cal, checks, flips, alphas):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2))
    ax = axs[0]
    for f in flips:
        m = [np.mean(cal[(f, a)]) for a in alphas]
        lo = [np.mean(cal[(f, a)]) - min(cal[(f, a)]) for a in alphas]
        hi = [max(cal[(f, a)]) - np.mean(cal[(f, a)]) for a in alphas]
        ax.errorbar(alphas, m, yerr=[lo, hi], fmt="o-", capsize=3, label=f"flip_ratio {f} (measured)")
        if f in PILE_ANGLE_TABLE:
            ax.plot(*zip(*PILE_ANGLE_TABLE[f]), ":", color=ax.lines[-1].get_color(), lw=1)
    ag = np.linspace(0, 0.65, 100)
    ax.plot(ag, np.degrees(np.arctan(np.sqrt(1.5) * ag)), color="tab:blue", lw=0.8, ls="--",
            label="cone theory, the old mapping")
    ax.plot(ag, np.degrees(np.arctan(ag)), color="tab:green", lw=0.8, ls="--", label="tan(beta) = alpha")
    ax.set_xlabel("alpha")
    ax.set_ylabel("pile angle [deg]")
    ax.set_title("calibration: released 2D piles, h = 0.01 m (bars: seed range; dotted: shipped table)",
                 fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax = axs[1]
    for f, marker in ((0.0, "o"), (SolverSettings.flip_ratio, "s")):
        ts = sorted(t for (ff, t) in checks if ff == f)
        if not ts:
            continue
        for t in ts:
            g = checks[(f, t)][1]
            ax.plot([t] * len(g), g, marker, mfc="none", color="tab:red" if f == 0 else "tab:purple",
                    alpha=0.6)
        ax.plot(ts, [np.mean(checks[(f, t)][1]) for t in ts], marker + "-",
                color="tab:red" if f == 0 else "tab:purple",
                label=("PIC" if f == 0 else f"default FLIP {f}") + ": mean (open: seeds)")
    _check_axes(ax, (5, 28), "pile angle obtained [deg]", "check of the shipped mapping", 7)
    ctx.save_figure(fig, "friction_angle_calibration.png")


def _check_axes(ax, span, ylabel, title, fontsize):
    """The request line, the tolerance band and the labels of a check panel."""
    t = np.linspace(*span, 10)
    ax.plot(t, t, "k-", lw=1, label="requested")
    ax.fill_between(t, t - TOLERANCE_DEG, t + TOLERANCE_DEG, color="k", alpha=0.1,
                    label=f"+-{TOLERANCE_DEG} deg")
    ax.set_xlabel("friction_angle requested [deg]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=fontsize)


def _section(cal, checks, flips, alphas, seeds, table_dev):
    L = ["## friction_angle calibration\n",
         "**Box yield set** (`[material] yield = \"box\"`): the measured tables below are what "
         "`friction_angle` inverts for the box only; with the cone (the default) it means "
         "mu = tan(theta) (section friction_angle with the cone).\n",
         "Analysis `validation/friction_angle.py`, using the release runs of `validation/repose.py` "
         "(scene `validation/scenes/repose_2d.toml`: a 0.4 m x 0.15 m block released on a 1.6 m "
         f"floor, h = 0.01 m, 160 x 30 cells, 2 x 2 particles per cell, jitter seeds {list(seeds)}). "
         "Pile angle: mean slope of the two flanks, fitted between 20% and 80% of the crest "
         "height, once 99% of the grains have been slower than 5 mm/s for 0.3 s, or at t = 3 s "
         "where that does not happen (flip_ratio >= 0.8: the piles keep relaxing).\n",
         "`friction_angle` used to map through the method text's cone, alpha = sqrt(2/3) "
         "tan(angle); piles came out 5-10 deg flatter (30 deg gave 25.4 deg with PIC and 20 deg "
         "with the default FLIP). It now inverts the measured table below "
         "(`sandflow.solver.calibration.PILE_ANGLE_TABLE`): linear in alpha between the nodes, linear in "
         "flip_ratio between the rows. Angles above the last node (alpha = 0.6) are rejected: "
         "from there on the angle barely rises with alpha (see the repose section).\n",
         "![friction_angle calibration](friction_angle_calibration.png)\n",
         "Measured pile angle [deg], mean of the seeds (range):\n",
         "| flip_ratio | " + " | ".join(f"alpha = {a}" for a in alphas) + " |",
         "|---|" + "---|" * len(alphas)]
    for f in flips:
        L.append(f"| {f} | " + " | ".join(
            f"{np.mean(cal[(f, a)]):.1f} ({min(cal[(f, a)]):.1f} - {max(cal[(f, a)]):.1f})"
            for a in alphas) + " |")
    L.append("\nShipped table (`PILE_ANGLE_TABLE`, alpha: angle [deg]; built from these means by "
             "`friction_angle.table_from`, which pools adjacent nodes whose mean angle decreases):\n")
    for f in sorted(PILE_ANGLE_TABLE):
        L.append(f"- flip_ratio {f}: " + ", ".join(f"{a:g}: {b:.2f}" for a, b in PILE_ANGLE_TABLE[f]))
    if table_dev:
        worst = max((abs(s - m) for _, _, s, m in table_dev), default=float("nan"))
        L.append(f"\nIt differs from the table re-derived from the measurements above by at most "
                 f"{worst:.2f} deg.")
    L.append("\nCheck of the shipped mapping (alpha from `Material.alpha_for_pile_angle`):\n")
    L.append("| flip_ratio | requested [deg] | alpha | pile angle, mean [deg] | seeds [deg] |")
    L.append("|---|---|---|---|---|")
    for (f, t), (alpha, got, _) in sorted(checks.items()):
        L.append(f"| {f} | {t:g} | {alpha:.3f} | {np.mean(got):.1f} | "
                 + ", ".join(f"{g:.1f}" for g in got) + " |")
    pic, flip = PILE_ANGLE_TABLE[0.0], PILE_ANGLE_TABLE[0.95]
    gap = {a: float(np.interp(a, *zip(*pic)) - np.interp(a, *zip(*flip))) for a in alphas}
    L.append("\nWhat this means for a user: `friction_angle` gives the requested slope to about "
             f"+-{TOLERANCE_DEG} deg in 2D at this resolution and for the flip_ratio it was "
             "calibrated with; the scene loader uses the row of the scene's own flip_ratio (in "
             "the table the PIC pile stands " + ", ".join(f"{g:+.1f}" for g in gap.values())
             + " deg against FLIP 0.95 at alpha = " + " / ".join(f"{a:g}" for a in gap)
             + ") and, in 3D, the 3D table below. With the default "
             "FLIP ratio the angle is the one 3 s after the release; the pile is steeper before "
             "and keeps flattening afterwards (repose section). Not calibrated: other "
             "resolutions (the repose section's resolution runs, alpha = 0.5, PIC, seed 0, at "
             "h = 0.02 / 0.01 / 0.005), other pile shapes (pouring gives flatter piles than the "
             "release at alpha <= 0.5).\n")
    return "\n".join(L)


# ---------------------------------------------------------------------------- shared rows

def _table_rows(ctx, table, cal, flips, alphas, name):
    """Compare the shipped ``table`` with the one ``table_from`` re-derives from ``cal`` (at the
    shipped nodes; linear between the re-derived ones where they differ, e.g. after pooling);
    one row for the worst node. Returns [(flip, alpha, shipped, re-derived), ...]."""
    dev = []
    for f in flips:
        if f not in table:
            continue
        measured = table_from(cal, f, alphas)
        dev.extend((f, a, shipped, float(np.interp(a, *zip(*measured))))
                   for a, shipped in table[f])
    if dev:
        worst = max(dev, key=lambda r: abs(r[2] - r[3]) if np.isfinite(r[3]) else np.inf)
        d = worst[3] - worst[2]
        ctx.row(case=CASE, quantity=f"{name} (calibration.py) vs the table re-derived from these "
                                    "measurements, worst node",
                reference=f"this measurement (flip {worst[0]}, alpha {worst[1]})",
                ref_value=worst[3], value=worst[2], unit="deg",
                tolerance=f"+-{TABLE_TOLERANCE_DEG} deg",
                status="pass" if abs(d) <= TABLE_TOLERANCE_DEG else "fail",
                error=f"{-d:+.2f} deg", section=SECTION)
    return dev


def _check_row(ctx, target, alpha, flip, got, where):
    mean = float(np.mean(got))
    what = "PIC" if flip == 0 else f"default FLIP {flip}"
    spread = f" [seeds {min(got):.1f} - {max(got):.1f}]" if len(got) > 1 else ""
    ctx.row(case=CASE, quantity=f"{where}pile angle of friction_angle = {target:g} "
                                f"(alpha = {alpha:.3f}), {what}",
            reference="the request", ref_value=target, value=mean, unit="deg",
            tolerance=f"mean +-{TOLERANCE_DEG} deg",
            status="pass" if abs(mean - target) <= TOLERANCE_DEG else "fail",
            error=f"{mean - target:+.1f} deg{spread}", section=SECTION)


# ---------------------------------------------------------------------------- 3D

def pile_angle_3d(d):
    """The angle ``PILE_ANGLE_TABLE_3D`` holds: the mean of the flank slopes along the grid axes
    and along the diagonals of a ``repose.release_3d`` result [deg]."""
    return float(np.nanmean([d["axis_angle"], d["diag_angle"]]))


def wall_confined(d):
    """True where the deposit of a ``repose.release_3d`` run reaches the domain walls inside the
    range the flank fit uses: sand in the outermost two columns higher than 0.2 of the crest."""
    H = np.asarray(d["H"], float)
    edge = max(H[:2].max(), H[-2:].max(), H[:, :2].max(), H[:, -2:].max())
    return bool(edge > 0.2 * H.max())


def release_3d_free(ctx, alpha, flip, seed=0, yield_set="box"):
    """``repose.release_3d`` on the first floor of FLOORS on which the deposit is not
    ``wall_confined`` (the scene's 0.8 m first); "floor" says which, "confined_at" lists the
    smaller floors' (floor, axes, diagonals) angles, "still_confined" is true where even the
    largest floor was too small."""
    confined = []
    for floor in FLOORS:
        d = repose.release_3d(ctx, alpha, flip, seed=seed, floor=floor, yield_set=yield_set)
        if not wall_confined(d) or floor == FLOORS[-1]:
            return dict(d, floor=floor, confined_at=confined, still_confined=wall_confined(d))
        confined.append((floor, d["axis_angle"], d["diag_angle"]))


def _mean3d(ds, key):
    """Mean over seeds of "axis_angle", "diag_angle" or "mean" (``pile_angle_3d``)."""
    return float(np.mean([pile_angle_3d(d) if key == "mean" else d[key] for d in ds]))


def _run_3d(ctx):
    flips, alphas, seeds = CAL3D_FLIPS, CAL3D_ALPHAS, CAL3D_SEEDS
    runs = {(f, a): [release_3d_free(ctx, a, f, seed=s) for s in seeds]
            for f in flips for a in alphas}
    cal = {k: [pile_angle_3d(d) for d in ds] for k, ds in runs.items()}
    table_dev = _table_rows(ctx, PILE_ANGLE_TABLE_3D, cal, flips, alphas, "PILE_ANGLE_TABLE_3D")
    checks = {}
    for f in flips:
        for t in CHECK3D_ANGLES:
            alpha = round(Material.alpha_for_pile_angle(t, f, dim=3), 4)
            ds = [release_3d_free(ctx, alpha, f, seed=s) for s in seeds]
            checks[(f, t)] = (alpha, [pile_angle_3d(d) for d in ds], ds)
            _check_row(ctx, t, alpha, f, checks[(f, t)][1], "3D: ")
    # against the 2D calibration: the 2D table's angle at the same alpha and flip_ratio
    vs2d = {(f, a): _mean3d(ds, "mean") - float(np.interp(a, *zip(*PILE_ANGLE_TABLE[f])))
            for (f, a), ds in runs.items() if f in PILE_ANGLE_TABLE}
    _plot_3d(ctx, runs, checks, flips, alphas)
    section = _section_3d(runs, checks, flips, alphas, seeds, table_dev, vs2d)
    ok = sum(abs(np.mean(g) - t) <= TOLERANCE_DEG for (f, t), (_, g, _) in checks.items())
    within = all(abs(v) <= TOLERANCE_DEG for v in vs2d.values())
    summary = (f"In 3D (coarse, h = 0.02, own table `PILE_ANGLE_TABLE_3D`, mean of the slopes "
               f"along the axes and the diagonals): {ok} of {len(checks)} requested angles land "
               f"within +-{TOLERANCE_DEG} deg on the mean of {len(seeds)} seed(s) ("
               + ", ".join(f"{t:g} -> {np.mean(g):.1f}" + (" PIC" if f == 0 else "")
                           for (f, t), (_, g, _) in sorted(checks.items()))
               + " deg); at the same alpha 3D piles stand "
               + ("within the 2D table's scatter" if within else
                  f"{min(vs2d.values()):+.1f} to {max(vs2d.values()):+.1f} deg off the 2D table")
               + "; reachable up to "
               + ", ".join(f"{PILE_ANGLE_TABLE_3D[f][-1][1]:.1f} deg"
                           + (" with PIC" if f == 0 else f" with FLIP {f}")
                           for f in sorted(PILE_ANGLE_TABLE_3D)) + ".")
    return {"section": section, "summary": summary}


def _plot_3d(ctx, runs, checks, flips, alphas):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2))
    ax = axs[0]
    for f, color in zip(flips, ("tab:red", "tab:purple")):
        what = "PIC" if f == 0 else f"FLIP {f}"
        for key, marker, name in (("axis_angle", "s", "along the axes"),
                                  ("diag_angle", "^", "along the diagonals")):
            ax.plot(alphas, [_mean3d(runs[(f, a)], key) for a in alphas], marker, mfc="none",
                    color=color, label=f"{what}: {name}")
        ax.plot(alphas, [_mean3d(runs[(f, a)], "mean") for a in alphas], "o-", color=color,
                label=f"{what}: mean (what the 3D table holds)")
        if f in PILE_ANGLE_TABLE_3D:
            ax.plot(*zip(*PILE_ANGLE_TABLE_3D[f]), "--", color=color, lw=0.8)
        if f in PILE_ANGLE_TABLE:
            ax.plot(*zip(*PILE_ANGLE_TABLE[f]), ":", color=color, lw=1.2)
    ax.set_xlabel("alpha")
    ax.set_ylabel("pile angle [deg]")
    ax.set_title("3D released piles, h = 0.02 m, mean of the seeds (dashed: shipped 3D table; "
                 "dotted: 2D table)", fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    ax = axs[1]
    for f, color in zip(flips, ("tab:red", "tab:purple")):
        ts = sorted(t for (ff, t) in checks if ff == f)
        if not ts:
            continue
        what = "PIC" if f == 0 else f"default FLIP {f}"
        for key, marker, name in (("axis_angle", "s", "axes"), ("diag_angle", "^", "diagonals")):
            ax.plot(ts, [_mean3d(checks[(f, t)][2], key) for t in ts], marker, mfc="none",
                    color=color, label=f"{what}: {name}")
        ax.plot(ts, [np.mean(checks[(f, t)][1]) for t in ts], "o-", color=color,
                label=f"{what}: mean")
    _check_axes(ax, (10, 25), "3D pile angle obtained [deg]", "check of the shipped 3D mapping", 6)
    ctx.save_figure(fig, "friction_angle_calibration_3d.png")


def _floor_mark(ds):
    floors = sorted({d["floor"] for d in ds})
    return "" if floors == [0.8] else " (" + " / ".join(f"{fl} m" for fl in floors) + " floor)"


def _section_3d(runs, checks, flips, alphas, seeds, table_dev, vs2d):
    L = ["### 3D\n",
         "Released 3D piles (`repose.release_3d`, scene `validation/scenes/repose_3d.toml`: a "
         "0.32 m x 0.32 m x 0.16 m block on a 0.8 m x 0.8 m floor, h = 0.02 m, 40 x 40 x 12 "
         "cells, 8 cells high, 2 x 2 x 2 particles per cell, jitter seeds "
         f"{list(seeds)}; settled as in 2D or stopped at 3 s). Flank slopes from the column "
         "heights along the x and y mid-lines (axes) and the two diagonals (which start at the "
         "block's corners, so geometry and the anisotropy of the box friction set are mixed "
         "there). `PILE_ANGLE_TABLE_3D` holds the mean of the axes and the diagonals (the "
         "direction average: a pile that is not aligned with the grid, or round, has flanks "
         "facing every way). One cell is 1/8 of the block height, so read +-2 deg.\n",
         "![friction_angle calibration, 3D](friction_angle_calibration_3d.png)\n",
         "Mean of the seeds [deg] (seeds in brackets for the table's angle):\n",
         "| flip_ratio | alpha | axes x / y | diagonals | axes | diagonals | mean, the table's "
         "angle (seeds) | 2D table at this alpha | 3D - 2D | t_end [s] |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for f in flips:
        for a in alphas:
            ds = runs[(f, a)]

            def fit(k):
                return float(np.mean([d["fits"][k]["mean"] for d in ds]))
            two = float(np.interp(a, *zip(*PILE_ANGLE_TABLE[f]))) if f in PILE_ANGLE_TABLE \
                else float("nan")
            mark = _floor_mark(ds)
            L.append(f"| {f} | {a}{mark} | {fit('x'):.1f} / {fit('y'):.1f} | "
                     f"{fit('diagonal'):.1f} / {fit('anti-diagonal'):.1f} | "
                     f"{_mean3d(ds, 'axis_angle'):.1f} | {_mean3d(ds, 'diag_angle'):.1f} | "
                     f"{_mean3d(ds, 'mean'):.1f} ("
                     + ", ".join(f"{pile_angle_3d(d):.1f}" for d in ds) + f") | {two:.1f} | "
                     f"{vs2d.get((f, a), float('nan')):+.1f} | "
                     + ", ".join(f"{d['t_end']:.2f}" for d in ds) + " |")
    wide = [(k, sd, d) for k, ds in list(runs.items()) + [(k, c[2]) for k, c in checks.items()]
            for sd, d in zip(seeds, ds) if d["confined_at"]]
    if wide:
        L.append("\nRuns marked with a floor: on the scene's 0.8 m floor their deposit reached the "
                 "walls inside the flank fit's range (sand in the outermost two columns above 0.2 "
                 "of the crest height; `wall_confined`), so they were run again on a wider square "
                 f"floor (the next of {list(FLOORS)} m, same block in the middle, 60 or 80 cells "
                 "across) and the first one that does not confine the deposit is used. On the "
                 "smaller floors they gave (axes / diagonals): "
                 + "; ".join(f"flip {k[0]}, {'alpha' if k in runs else 'request'} {k[1]:g}, "
                             f"seed {sd}: " + ", ".join(f"{fl} m {ax:.1f} / {dg:.1f} deg"
                                                        for fl, ax, dg in d["confined_at"])
                             for k, sd, d in wide) + "."
                 + ("" if not any(d["still_confined"] for *_, d in wide) else
                    f" Still confined on the {FLOORS[-1]} m floor: "
                    + ", ".join(f"flip {k[0]}, {k[1]:g}, seed {sd}" for k, sd, d in wide
                                if d["still_confined"]) + "."))
    L.append("\nShipped table (`PILE_ANGLE_TABLE_3D`, alpha: angle [deg], built by "
             "`friction_angle.table_from` from the means above):\n")
    for f in sorted(PILE_ANGLE_TABLE_3D):
        L.append(f"- flip_ratio {f}: "
                 + ", ".join(f"{a:g}: {b:.2f}" for a, b in PILE_ANGLE_TABLE_3D[f]))
    if table_dev:
        worst = max((abs(s - m) for _, _, s, m in table_dev), default=float("nan"))
        L.append(f"\nIt differs from the table re-derived from the measurements above by at most "
                 f"{worst:.2f} deg.")
    L.append("\nCheck of the shipped 3D mapping (alpha from `Material.alpha_for_pile_angle(angle, "
             f"flip_ratio, dim=3)`, band +-{TOLERANCE_DEG} deg on the mean of the seeds, fixed "
             "before the runs):\n")
    L.append("| flip_ratio | requested [deg] | alpha | pile angle, mean [deg] | seeds [deg] | "
             "axes [deg] | diagonals [deg] |")
    L.append("|---|---|---|---|---|---|---|")
    for (f, t), (alpha, got, ds) in sorted(checks.items()):
        mark = _floor_mark(ds)
        L.append(f"| {f} | {t:g}{mark} | {alpha:.3f} | {np.mean(got):.1f} | "
                 + ", ".join(f"{g:.1f}" for g in got)
                 + f" | {_mean3d(ds, 'axis_angle'):.1f} | {_mean3d(ds, 'diag_angle'):.1f} |")
    within = [k for k, v in vs2d.items() if abs(v) <= TOLERANCE_DEG]
    aniso = [_mean3d(ds, "axis_angle") - _mean3d(ds, "diag_angle") for ds in runs.values()]
    spread = {k: max(map(pile_angle_3d, ds)) - min(map(pile_angle_3d, ds)) for k, ds in runs.items()}
    wide_k = max(spread, key=spread.get)
    L.append("\n3D against 2D: " + (
        f"every 3D mean lies within +-{TOLERANCE_DEG} deg of the 2D table at the same alpha and "
        "flip_ratio (the 2D calibration's scatter); the 3D table is shipped anyway, so that a 3D "
        "scene gets a measured mapping." if len(within) == len(vs2d) else
        f"{len(vs2d) - len(within)} of {len(vs2d)} nodes lie outside +-{TOLERANCE_DEG} deg of the "
        f"2D table at the same alpha and flip_ratio (3D - 2D from {min(vs2d.values()):+.1f} to "
        f"{max(vs2d.values()):+.1f} deg): the 2D table does not carry over everywhere.")
        + f" Slope along the axes minus slope along the diagonals: {min(aniso):+.1f} to "
        f"{max(aniso):+.1f} deg; `friction_angle` sets the direction average, and a 3D pile of "
        f"this model is not round. Largest seed range: {spread[wide_k]:.1f} deg (flip_ratio "
        f"{wide_k[0]}, alpha = {wide_k[1]}). The 2D table is at h = 0.01, the 3D one at h = 0.02 (2D at "
        "h = 0.02 is about 2 deg flatter at alpha = 0.5, PIC; repose section), so part of the "
        "difference may be resolution. Not calibrated in 3D: finer grids, flip_ratio between 0 "
        "and 0.95 (interpolated between the two rows), other pile shapes.\n")
    return "\n".join(L)
