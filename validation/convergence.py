"""Convergence of the collapse runout: grid refinement, time step (cfl), PIC/FLIP ratio,
particles per cell, and the run-to-run spread from the random jitter of the seeding
(particles.seed).

The 2D collapse of ``lube2005_collapse`` at a = 2 with L0 = 0.2 m (the scene of
scenes/collapse_2d.toml); the model has no length scale, so the resolution is the number of
cells across the column, L0/h = 5, 10, 20. The time step: cfl = CFLS (the default 0.5, then
halved twice) at L0/h = 10, PIC and the default FLIP ratio. Every setting is run with SEEDS different jitter
seeds; the table gives the mean and the spread (min - max), because a single run of a collapse
at these resolutions is not reproducible to better than tens of percent under a change of seed.
"""
from __future__ import annotations

import numpy as np

from . import lube2005_collapse as col
from .framework import fmt

CASE = "convergence"
A = 2.0
L0 = 0.2
SEEDS = (0, 1, 2)
CFLS = (0.5, 0.25, 0.125)   # 0.5 is SolverSettings.cfl: those runs are the L0/h = 10 ones


def _runs(ctx, h, flip=None, per_cell=None, seeds=SEEDS, cfl=None):
    out = []
    for s in seeds:
        label = (f"a=2 L0={L0} h={h} flip={0.95 if flip is None else flip}"
                 + (f" ppc={per_cell}" if per_cell else "") + (f" cfl={cfl}" if cfl else "")
                 + f" seed={s}")
        extra = [f"particles.seed={s}"] + ([f"solver.cfl={cfl}"] if cfl else [])
        out.append(col.collapse(ctx, A, L0=L0, h=h, flip=flip, per_cell=per_cell, case=CASE,
                                label=label, extra=extra))
    return out


def _stats(runs, key):
    v = np.array([r[key] for r in runs], float)
    return float(v.mean()), float(v.min()), float(v.max())


def run(ctx):
    seeds = SEEDS[:1] if ctx.quick else SEEDS
    hs = (0.04, 0.02) if ctx.quick else (0.04, 0.02, 0.01)
    flips = (0.0, 0.95) if ctx.quick else (0.0, 0.5, 0.8, 0.95)
    res_h = {(h, f): _runs(ctx, h, flip=f, seeds=seeds) for h in hs for f in (0.0, 0.95)}
    res_flip = {f: (res_h[(0.02, f)] if (0.02, f) in res_h else _runs(ctx, 0.02, flip=f, seeds=seeds))
                for f in flips}
    fine_flips = () if ctx.quick else (0.8,)
    for f in fine_flips:
        res_h[(0.01, f)] = _runs(ctx, 0.01, flip=f, seeds=seeds[:1])
    ppcs = (1, 3) if not ctx.quick else ()
    res_ppc = {2: res_h[(0.02, 0.95)]}
    for p in ppcs:
        res_ppc[p] = _runs(ctx, 0.02, flip=0.95, per_cell=p, seeds=seeds)
    cfls = () if ctx.quick else CFLS
    res_dt = {(c, f): res_h[(0.02, f)] if c == CFLS[0] else _runs(ctx, 0.02, flip=f, seeds=seeds,
                                                                     cfl=c)
              for f in (0.0, 0.95) for c in cfls}

    sec = "convergence"
    ref = float(col.lube_runout(A))
    for f in (0.0, 0.95):
        means = [_stats(res_h[(h, f)], "runout")[0] for h in hs]
        change = means[-1] / means[-2] - 1
        what = "PIC" if f == 0 else "default FLIP 0.95"
        ctx.row(case=CASE, quantity=f"runout a = 2 ({what}), L0/h = {L0 / hs[-2]:.0f} -> {L0 / hs[-1]:.0f}",
                reference="converged: change under 10%", ref_value=means[-2], value=means[-1],
                tolerance="+-10%", status="pass" if abs(change) <= 0.10 else "fail",
                error=f"{change:+.0%} (Lube: {ref:.2f})", section=sec)
    for f in (0.0, 0.95) if cfls else ():
        means = [_stats(res_dt[(c, f)], "runout")[0] for c in cfls]
        change = means[-1] / means[-2] - 1
        what = "PIC" if f == 0 else "default FLIP 0.95"
        ctx.row(case=CASE, quantity=f"runout a = 2 ({what}), L0/h = 10, cfl {cfls[-2]:g} -> "
                                    f"{cfls[-1]:g}",
                reference="converged: change under 10%", ref_value=means[-2], value=means[-1],
                tolerance="+-10%", status="pass" if abs(change) <= 0.10 else "fail",
                error=f"{change:+.0%} (cfl {cfls[0]:g}: {means[0]:.2f})", section=sec)
    spread = [(_stats(r, "runout")[2] - _stats(r, "runout")[1]) / max(_stats(r, "runout")[0], 1e-9)
              for r in res_h.values() if len(r) > 1]
    if spread:
        worst = max(spread)
        ctx.row(case=CASE, quantity="runout spread over jitter seeds (max - min)/mean, worst setting",
                reference="reproducible: under 10%", ref_value=0.1, value=worst, tolerance="< 10%",
                status="pass" if worst <= 0.1 else "fail", error=f"{worst:.0%}", section=sec)
    _plot(ctx, res_h, res_flip, res_ppc, hs, flips, res_dt, cfls)
    ctx.sections[CASE] = _section(res_h, res_flip, res_ppc, hs, flips, seeds, res_dt, cfls)
    mp = [_stats(res_h[(h, 0.0)], "runout")[0] for h in hs]
    md = [_stats(res_h[(h, 0.95)], "runout")[0] for h in hs]
    ctx.summary.append(
        "**Convergence (collapse a = 2, the default cone):** runout for L0/h = " + " / ".join(f"{L0 / h:.0f}" for h in hs)
        + ": PIC " + " / ".join(f"{v:.2f}" for v in mp) + ", default " + " / ".join(f"{v:.2f}" for v in md)
        + f" (Lube {float(col.lube_runout(A)):.2f})"
        + (f"; at L0/h = 10 for cfl {' / '.join(f'{c:g}' for c in cfls)}: " + ", ".join(
            ("PIC " if f == 0 else "default ")
            + " / ".join(f"{_stats(res_dt[(c, f)], 'runout')[0]:.2f}" for c in cfls)
            for f in (0.0, 0.95)) if cfls else "")
        + "; not converged in h"
        + (f", and one run's runout moves by up to {max(spread):.0%} of the mean with the jitter seed."
           if spread else "."))


def _plot(ctx, res_h, res_flip, res_ppc, hs, flips, res_dt=None, cfls=()):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    ref = float(col.lube_runout(A))
    fig, axs = plt.subplots(1, 4 if cfls else 3, figsize=(17 if cfls else 13, 4))
    for f, c in ((0.0, "tab:blue"), (0.95, "tab:red")):
        n = [L0 / h for h in hs]
        for key, mk in (("runout", "o"), ("runout_q999", "x")):
            st = [_stats(res_h[(h, f)], key) for h in hs]
            axs[0].errorbar(n, [s[0] for s in st], yerr=[[s[0] - s[1] for s in st], [s[2] - s[0] for s in st]],
                            fmt=mk + ("-" if key == "runout" else ":"), color=c, capsize=3,
                            label=f"{'PIC' if f == 0 else 'FLIP 0.95'}, "
                                  f"{'deposit front' if key == 'runout' else '99.9% quantile'}")
    for h, f in res_h:
        if f not in (0.0, 0.95):
            axs[0].plot([L0 / h], [_stats(res_h[(h, f)], "runout")[0]], "D", color="tab:green",
                        label=f"FLIP {f}, one seed")
    axs[0].axhline(ref, color="k", label="Lube et al. 2005 (1.2 a)")
    axs[0].set_xscale("log")
    axs[0].set_xticks([L0 / h for h in hs])
    axs[0].set_xticklabels([f"{L0 / h:.0f}" for h in hs])
    axs[0].xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    axs[0].set_xlabel("cells across the column L0/h")
    axs[0].set_ylabel("(L_inf - L0)/L0")
    axs[0].set_title("grid refinement (mean and min-max over seeds)", fontsize=9)
    st = [_stats(res_flip[f], "runout") for f in flips]
    axs[1].errorbar(flips, [s[0] for s in st], yerr=[[s[0] - s[1] for s in st], [s[2] - s[0] for s in st]],
                    fmt="o-", color="tab:purple", capsize=3, label="deposit front")
    st = [_stats(res_flip[f], "runout_q999") for f in flips]
    axs[1].errorbar(flips, [s[0] for s in st], yerr=[[s[0] - s[1] for s in st], [s[2] - s[0] for s in st]],
                    fmt="x:", color="tab:purple", capsize=3, label="99.9% quantile")
    axs[1].axhline(ref, color="k", label="Lube")
    axs[1].set_xlabel("flip_ratio")
    axs[1].set_title(f"PIC/FLIP ratio, L0/h = {L0 / 0.02:.0f}", fontsize=9)
    ps = sorted(res_ppc)
    st = [_stats(res_ppc[p], "runout") for p in ps]
    axs[2].errorbar([p * p for p in ps], [s[0] for s in st],
                    yerr=[[s[0] - s[1] for s in st], [s[2] - s[0] for s in st]],
                    fmt="o-", color="tab:red", capsize=3, label="FLIP 0.95, deposit front")
    axs[2].axhline(ref, color="k", label="Lube")
    axs[2].set_xlabel("particles per cell")
    axs[2].set_xticks([p * p for p in ps])
    axs[2].set_title(f"particles per cell, L0/h = {L0 / 0.02:.0f}", fontsize=9)
    if cfls:
        for f, c in ((0.0, "tab:blue"), (0.95, "tab:red")):
            st = [_stats(res_dt[(cf, f)], "runout") for cf in cfls]
            axs[3].errorbar(cfls, [s[0] for s in st], yerr=[[s[0] - s[1] for s in st],
                                                            [s[2] - s[0] for s in st]],
                            fmt="o-", color=c, capsize=3,
                            label=f"{'PIC' if f == 0 else 'FLIP 0.95'}, deposit front")
        axs[3].axhline(ref, color="k", label="Lube")
        axs[3].set_xscale("log")
        axs[3].set_xticks(list(cfls))
        axs[3].set_xticklabels([f"{c:g}" for c in cfls])
        axs[3].xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        axs[3].set_xlabel("cfl (time step ~ cfl h / speed)")
        axs[3].set_title(f"time step, L0/h = {L0 / 0.02:.0f}", fontsize=9)
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_ylim(0, None)
    ctx.save_figure(fig, "convergence.png")


def _fmt_stats(runs, key):
    m, lo, hi = _stats(runs, key)
    return f"{m:.2f} ({lo:.2f} - {hi:.2f})" if len(runs) > 1 else f"{m:.2f}"


def _section(res_h, res_flip, res_ppc, hs, flips, seeds, res_dt=None, cfls=()):
    L = ["## Convergence (collapse a = 2)\n",
         f"Analysis `validation/convergence.py` on `validation/scenes/lube2005_collapse_2d.toml` "
         f"with L0 = {L0} m, a = 2, alpha = 0.5, the default yield set (the cone) and default "
         f"solver settings otherwise; each setting run with jitter seeds "
         f"{list(seeds)} (FLIP 0.8 at L0/h = 20: seed 0 only); mean (min - max). Lube et al.: "
         f"(L-L0)/L0 = {float(col.lube_runout(A)):.2f}.\n",
         "![convergence](convergence.png)\n",
         "| L0/h | h [m] | flip_ratio | particles per cell | runout (front) | runout (99.9% quantile) | H_inf/L0 | front stops [sqrt(H0/g)] |",
         "|---|---|---|---|---|---|---|---|"]

    def line(h, f, ppc, runs):
        return (f"| {L0 / h:.0f} | {h} | {f} | {ppc} | {_fmt_stats(runs, 'runout')} | "
                f"{_fmt_stats(runs, 'runout_q999')} | {_fmt_stats(runs, 'H_inf')} | "
                f"{_fmt_stats(runs, 't_front99')} |")

    for (h, f), runs in sorted(res_h.items(), key=lambda kv: (-kv[0][0], kv[0][1])):
        L.append(line(h, f, 4, runs))
    for f in flips:
        if (0.02, f) not in res_h:
            L.append(line(0.02, f, 4, res_flip[f]))
    for p, runs in sorted(res_ppc.items()):
        if p != 2:
            L.append(line(0.02, 0.95, p * p, runs))
    if cfls:
        L.append(f"\nTime step (L0/h = 10, 4 particles per cell; cfl {cfls[0]:g} is the default, "
                 "the rows above): runout (front), mean (min - max)\n")
        L.append("| flip_ratio | " + " | ".join(f"cfl {c:g}" for c in cfls) + " |")
        L.append("|---|" + "---|" * len(cfls))
        for f in (0.0, 0.95):
            L.append(f"| {f} | " + " | ".join(_fmt_stats(res_dt[(c, f)], "runout") for c in cfls)
                     + " |")
    L.append("")
    L.append(_findings(res_h, res_flip, res_ppc, hs, flips, res_dt, cfls))
    return "\n".join(L) + "\n"


def _findings(res_h, res_flip, res_ppc, hs, flips, res_dt=None, cfls=()):
    ref = float(col.lube_runout(A))
    F = ["### Findings\n"]

    def trend(v):
        d = np.diff(v)
        return "grows" if np.all(d > 0) else "falls" if np.all(d < 0) else "has no monotone trend"

    for f, what in ((0.0, "PIC"), (0.95, "default FLIP 0.95")):
        st = [_stats(res_h[(h, f)], "runout") for h in hs]
        F.append(f"- **{what}:** runout " + " -> ".join(f"{s[0]:.2f}" for s in st)
                 + " for L0/h = " + " -> ".join(f"{L0 / h:.0f}" for h in hs)
                 + f" (Lube {ref:.2f}); seed ranges " + ", ".join(f"{s[1]:.2f}-{s[2]:.2f}" for s in st) + ".")
    mp = [_stats(res_h[(h, 0.0)], "runout")[0] for h in hs]
    md = [_stats(res_h[(h, 0.95)], "runout")[0] for h in hs]
    walls = [rec["wall"] for (h, f), runs in res_h.items() if h == hs[-1] for r in runs
             for rec in r.get("_runs", [])]
    slowest = f"up to {max(walls):.0f} s" if walls else "the longest of these runs"
    F.append(f"- **Not converged.** Under refinement the PIC runout {trend(mp)} and the default one "
             f"{trend(md)}; at the finest grid (L0/h = {L0 / hs[-1]:.0f}) the two still differ by "
             f"{md[-1] / mp[-1] - 1:.0%} and the PIC value changed by {mp[-1] / mp[-2] - 1:+.0%} from "
             "the previous grid. A runout known to 10% needs finer grids than these (a run at "
             f"L0/h = {L0 / hs[-1]:.0f} takes {slowest} of stepping here, each halving of h about "
             "eight times that: 4x the cells, 2x the steps), or the answer depends on h in a way "
             "refinement does not remove; these runs cannot tell which.")
    if cfls:
        parts = []
        for f, what in ((0.0, "PIC"), (0.95, "default FLIP 0.95")):
            m = [_stats(res_dt[(c, f)], "runout")[0] for c in cfls]
            parts.append(f"{what} " + " -> ".join(f"{v:.2f}" for v in m)
                         + f" ({m[-1] / m[0] - 1:+.0%} from cfl {cfls[0]:g} to {cfls[-1]:g})")
        F.append(f"- **Time step** (L0/h = 10, cfl " + " -> ".join(f"{c:g}" for c in cfls)
                 + "): runout " + "; ".join(parts) + ".")
    st = [(f, _stats(res_flip[f], "runout")) for f in flips]
    F.append("- **FLIP ratio** (L0/h = 10): " + ", ".join(f"{f}: {s[0]:.2f} ({s[1]:.2f}-{s[2]:.2f})"
             for f, s in st)
             + (". Every FLIP share spreads further than PIC" if all(s[0] > st[0][1][0] for f, s in st[1:]) else "")
             + f"; the dependence on the ratio {trend([s[0] for _, s in st])} within the seed spread. "
             "The 99.9% quantile is affected most (grains thrown ahead of the front).")
    ps = sorted(res_ppc)
    mpp = [_stats(res_ppc[p], "runout")[0] for p in ps]
    F.append("- **Particles per cell** (FLIP 0.95, L0/h = 10): " + ", ".join(
        f"{p * p}: {_stats(res_ppc[p], 'runout')[0]:.2f} ({_stats(res_ppc[p], 'runout')[1]:.2f}-"
        f"{_stats(res_ppc[p], 'runout')[2]:.2f})" for p in ps) + f"; the runout {trend(mpp)} with "
        "the particle count, and the differences are of the size of the seed spread.")
    brief = {0.0: 1.9, 0.8: 2.8, 0.95: 3.0}
    now = {f: _stats(res_h[(0.01, f)], "runout_q999") for f in brief if (0.01, f) in res_h}
    if now:
        above = [now[f][0] > brief[f] for f in now]
        how = ("lower than" if all(above) else "higher than" if not any(above) else
               "on both sides of")
        F.append("- The brief for this issue quoted, for L0 = 0.2 m, h = 0.01 m (99.9% quantile), "
                 "1.9 with PIC, 2.8 with 0.8 and 3.0 with 0.95 (the box yield set and older code). "
                 "With the present code and three seeds the same quantity is "
                 + ", ".join(f"{f}: {m:.2f} ({lo:.2f}-{hi:.2f})" for f, (m, lo, hi) in now.items())
                 + f"; the earlier numbers are {how} these. They came from another set-up as "
                 "well: scenes/collapse_2d.toml, whose 1.0 m wide domain caps (x - L0)/L0 at 4 "
                 "(grains pile up against the far wall) and which ends at 1 s; these runs use a "
                 "domain sized for the runout and go on to 10 sqrt(H0/g) = 2 s. The deposit front "
                 "is the robust measure; the quantile mostly measures how far single grains are "
                 "thrown.")
    return "\n".join(F) + "\n"
