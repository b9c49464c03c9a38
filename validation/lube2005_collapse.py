"""Granular column collapse in 2D against Lube et al. 2005 (Phys. Rev. E 72, 041301) and
Lajeunesse, Monnier & Homsy 2005 (Phys. Fluids 17, 103302).

A column L0 wide and H0 = a L0 high stands against the left wall and is released. Measured on
the deposit: the runout L_inf (from the wall), the final height H_inf (at the wall), and the
time the front takes to stop, in units of sqrt(H0/g).

Runout, robustly: H(x) is the phi-weighted column height; the front is where the deposit,
followed from the wall, first becomes thinner than RUNOUT_FRACTION of a cell (linear
interpolation between cell centres), so single grains thrown ahead do not count. The 99.9%
quantile of the particles' x is reported next to it for comparison.

Scene: validation/scenes/lube2005_collapse_2d.toml; the column height, domain size and end time
follow from a with overrides (the domain is sized in cells, so scaled scenes are exact copies).
"""
from __future__ import annotations

import math

import numpy as np

from sandflow.measures import RUNOUT_FRACTION, deposit

from .common import scene, simulate, stop_time
from .framework import fmt, run_record

CASE = "lube2005_collapse"
ASPECTS = (0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0)
L0 = 0.1
H = 0.01                       # 10 cells across the column
COARSE_H = 0.02                # L0/h = 5, for a >= COARSE_MIN_A: the resolution comparison
COARSE_MIN_A = 4.0
SEEDS = (0, 1, 2)              # jitter seeds: one run's runout varies by tens of percent
END_TAU = 10.0                 # run for END_TAU sqrt(H0/g) (or until settled)
TOLERANCE = 0.2                # relative, for runout and final height
TIME_TOLERANCE = 0.3


def lube_runout(a):
    """Lube et al. 2005, planar: (L_inf - L0)/L0 = 1.2 a for a <~ 2.3, 1.9 a^(2/3) above."""
    a = np.asarray(a, float)
    return np.where(a <= 2.3, 1.2 * a, 1.9 * a ** (2 / 3))


def lube_height(a):
    """H_inf/L0: the top of a short column is untouched (H_inf = H0, i.e. a) up to a ~ 1;
    above, a^0.4 (Lube et al. 2005 as quoted in REFERENCES.md from a secondary source)."""
    a = np.asarray(a, float)
    return np.where(a <= 1.0, a, a ** 0.4)


def lajeunesse_height(a):
    """Lajeunesse et al. 2005: H_f/L_i ~ a for a <~ 0.7, ~ a^(1/3) above (prefactor taken so
    the two branches meet; secondary source)."""
    a = np.asarray(a, float)
    return np.where(a <= 0.7, a, 0.7 ** (2 / 3) * a ** (1 / 3))


STOP_REF = 2.5 * math.sqrt(2.0)
"""Staron & Hinch 2005 (JFM 545): flow stops at t ~ 2.5 sqrt(2 H0/g), i.e. 3.5 sqrt(H0/g)."""


def collapse_scene(a, L0=L0, h=H, flip=None, per_cell=None, gravity=9.81, extra=()):
    """The scene for aspect ratio a, sized in cells so that scaled versions are exact copies."""
    n = L0 / h
    width = int(math.ceil(n * (2.0 + 2.5 * float(lube_runout(a)))))
    height = int(math.ceil(n * a)) + 4
    tau = math.sqrt(a * L0 / gravity)
    over = [f"domain.cell_size={h}", f"domain.size=[{width * h!r}, {height * h!r}]",
            f"domain.gravity=[0.0, {-gravity!r}]",
            f"sand.1.max=[{L0!r}, {a * L0!r}]", f"time.end={END_TAU * tau!r}"]
    if flip is not None:
        over.append(f"solver.flip_ratio={flip}")
    if per_cell is not None:
        over.append(f"particles.per_cell={per_cell}")
    return scene("lube2005_collapse_2d", over + list(extra)), tau


def collapse(ctx, a, L0=L0, h=H, flip=None, per_cell=None, gravity=9.81, case=CASE, label=None,
             extra=()):
    """Run one collapse; returns the deposit measures, the front history and the run record."""
    label = label or (f"a={a} L0={L0} h={h}" + (f" flip={flip}" if flip is not None else "")
                      + (f" ppc={per_cell}" if per_cell is not None else "")
                      + (f" g={gravity}" if gravity != 9.81 else ""))
    params = {"a": a, "L0": L0, "h": h, "flip": flip, "per_cell": per_cell, "g": gravity,
              "extra": list(extra), "v": 1}

    def fn():
        sc, tau = collapse_scene(a, L0, h, flip, per_cell, gravity, extra)
        hist = {"t": [], "front": [], "q999": []}

        def sample(model, state):
            d = deposit(model, state)
            hist["t"].append(state.t)
            hist["front"].append(d["front"])
            hist["q999"].append(d["q999"])

        r = simulate(sc, sample_dt=tau / 20, settle_speed=0.005 * math.sqrt(gravity * a * L0),
                     settle_time=tau, min_time=4 * tau, on_sample=sample)
        d = deposit(r.model, r.state)
        t = np.array(hist["t"])
        front = np.array(hist["front"])
        advance = front - L0
        final = advance[-1]
        t99 = float(t[np.nonzero(advance >= 0.99 * final)[0][0]]) if final > 0 else 0.0
        ke_stop = stop_time(r.t, r.ke, 0.01 * r.ke.max())
        return {"a": a, "L0": L0, "h": h, "tau": tau,
                "runout": (d["front"] - L0) / L0, "runout_q999": (d["q999"] - L0) / L0,
                "runout_farthest": (d["farthest"] - L0) / L0, "H_inf": d["H_inf"] / L0,
                "t_front99": t99 / tau, "t_ke1": ke_stop / tau, "t_end": float(r.state.t) / tau,
                "touches_wall": d["touches_wall"], "x": d["x"] / L0, "H": d["H"] / L0,
                "hist_t": t / tau, "hist_front": (front - L0) / L0,
                "hist_ke": r.ke / max(r.ke.max(), 1e-300), "hist_ke_t": r.t / tau,
                "_runs": [run_record(case, label, r)]}

    return ctx.measure(case, label, params, fn)


def at_wall(d):
    """Did the contiguous deposit reach the far wall (then the runout is a lower bound)?"""
    x = np.asarray(d["x"])
    width = x[-1] + 0.5 * (x[1] - x[0])
    return bool(d["runout"] + 1.0 >= width - (x[1] - x[0]))


def _mean(runs, key):
    return float(np.mean([r[key] for r in runs]))


def _spread(runs, key):
    v = [r[key] for r in runs]
    return float(min(v)), float(max(v))


def sweep(ctx, quick=False):
    """{(a, h, flip): [runs over seeds]}; flip None = the default ratio."""
    seeds = SEEDS[:1] if quick else SEEDS
    plan = []
    if quick:
        plan = [(a, 0.02, None, seeds) for a in (0.5, 2.0, 4.0)]
    else:
        for flip in (None, 0.0):
            plan += [(a, H, flip, seeds if (flip is None or a < 8) else seeds[:1]) for a in ASPECTS]
            plan += [(a, COARSE_H, flip, seeds) for a in ASPECTS if a >= COARSE_MIN_A]
    res = {}
    for a, h, flip, sd in plan:
        res[(a, h, flip)] = [collapse(ctx, a, h=h, flip=flip,
                                      extra=[f"particles.seed={s}"] if s else [],
                                      label=f"a={a} L0={L0} h={h}"
                                      + (f" flip={flip}" if flip is not None else "")
                                      + (f" seed={s}" if s else ""))
                             for s in sd]
    return res


def box_runs(ctx, aspects):
    """The same collapses with the box yield set (L0/h = 10, seed 0), default FLIP and PIC:
    {(a, flip): run} (flip None = the default ratio)."""
    return {(a, flip): collapse(ctx, a, flip=flip, extra=("material.yield=box",),
                                label=f"box a={a} L0={L0} h={H}"
                                + (f" flip={flip}" if flip is not None else ""))
            for a in aspects for flip in (None, 0.0)}


def best(res, a, flip):
    """The runs of aspect ratio a at the finest grid with more than one seed (else the finest)."""
    keys = sorted((k for k in res if k[0] == a and k[2] == flip), key=lambda k: (len(res[k]) > 1, -k[1]))
    return keys[-1] if keys else None


def run(ctx):
    res = sweep(ctx, ctx.quick)
    aspects = sorted({k[0] for k in res})
    sec = "granular-column-collapse-2d-lube-et-al-2005"
    for a in aspects:
        k = best(res, a, None)
        runs = res[k]
        ref = float(lube_runout(a))
        v = _mean(runs, "runout")
        lo, hi = _spread(runs, "runout")
        err = v / ref - 1
        note = f" [{len(runs)} seeds: {lo:.2f} - {hi:.2f}]" if len(runs) > 1 else ""
        wall = " (reached the far wall: lower bound)" if any(at_wall(r) for r in runs) else ""
        ctx.row(case=CASE, quantity=f"runout (L-L0)/L0, a = {a}, L0/h = {L0 / k[1]:.0f}{wall}",
                reference="Lube et al. 2005", ref_value=ref, value=v, tolerance=f"+-{TOLERANCE:.0%}",
                status="pass" if abs(err) <= TOLERANCE else "fail", error=f"{err:+.0%}{note}",
                section=sec)
    for a in aspects:
        k = best(res, a, None)
        runs = res[k]
        ref = float(lube_height(a))
        v = _mean(runs, "H_inf")
        err = v / ref - 1
        ctx.row(case=CASE, quantity=f"final height H/L0, a = {a}, L0/h = {L0 / k[1]:.0f}",
                reference="Lube et al. 2005 (a^0.4, secondary source)", ref_value=ref,
                value=v, tolerance=f"+-{TOLERANCE:.0%}",
                status="pass" if abs(err) <= TOLERANCE else "fail", error=f"{err:+.0%}", section=sec)
    for a in aspects:
        k = best(res, a, None)
        v = _mean(res[k], "t_front99")
        err = v / STOP_REF - 1
        ctx.row(case=CASE, quantity=f"time for the front to stop / sqrt(H0/g), a = {a}",
                reference="Staron & Hinch 2005 (2D DEM): 2.5 sqrt(2)", ref_value=STOP_REF,
                value=v, tolerance=f"+-{TIME_TOLERANCE:.0%}",
                status="pass" if abs(err) <= TIME_TOLERANCE else "fail", error=f"{err:+.0%}",
                section=sec)
    _plots(ctx, res, aspects)
    box = {} if ctx.quick else box_runs(ctx, aspects)
    for a in aspects:
        for flip, what in ((None, "default FLIP"), (0.0, "PIC")):
            if (a, flip) not in box:
                continue
            k = best(res, a, flip)
            b, c = box[(a, flip)], _mean(res[k], "runout")
            ref = float(lube_runout(a))
            ctx.row(case=CASE, quantity=f"box yield set: runout (L-L0)/L0, a = {a}, L0/h = "
                                        f"{L0 / H:.0f}, {what}, seed 0 (cone: {c:.2f})",
                    reference="Lube et al. 2005", ref_value=ref, value=b["runout"],
                    tolerance="info (the box, for comparison)", status="info",
                    error=f"{b['runout'] / ref - 1:+.0%}; final height H/L0 {b['H_inf']:.2f} "
                          f"(cone {_mean(res[k], 'H_inf'):.2f}, Lube {float(lube_height(a)):.2f})",
                    section=sec)
    pile = {}
    for r in ctx.rows:          # the repose case's angles at alpha = 0.5, if it ran before
        if r.case == "repose" and r.quantity.startswith("pile angle, release, alpha = 0.5 ("):
            pile["PIC" if "PIC" in r.quantity else "default"] = r.value
    ctx.sections[CASE] = _section(res, aspects, pile, box)
    fine = [a for a in aspects if (a, H, None) in res and a >= 1]
    rd = [_mean(res[(a, H, None)], "runout") / float(lube_runout(a)) for a in fine]
    rp = [_mean(res[(a, H, 0.0)], "runout") / float(lube_runout(a)) for a in fine if (a, H, 0.0) in res]
    hd = [_mean(res[(a, H, None)], "H_inf") / float(lube_height(a)) for a in fine]
    ts = [_mean(res[(a, H, None)], "t_front99") for a in fine]
    sp = [(lambda lo_hi, m: (lo_hi[1] - lo_hi[0]) / m)(_spread(res[(a, H, f)], "runout"),
                                                         _mean(res[(a, H, f)], "runout"))
          for a in fine for f in (None, 0.0) if (a, H, f) in res] or [0.0]
    if fine:
        ctx.summary.append(
            f"**Column collapse (2D, L0/h = {L0 / H:.0f}, alpha = 0.5):** for a = {fine[0]:g}-{fine[-1]:g} "
            f"the default settings run out {min(rd):.2f}-{max(rd):.2f} times Lube et al.'s law and leave "
            f"final heights {min(hd):.2f}-{max(hd):.2f} times theirs; PIC runs out "
            + (f"{min(rp):.2f}-{max(rp):.2f} times" if rp else "-")
            + f". Yield set: the default cone. The front stops after {min(ts):.1f}-{max(ts):.1f} "
            f"sqrt(H0/g) (DEM: about 3.5); one run's runout moves by up to {max(sp):.0%} of the "
            "mean with the jitter seed."
            + (" The box (same code, seed 0) runs out " + ", ".join(
                f"{box[(a, None)]['runout'] / float(lube_runout(a)):.2f}" for a in fine
                if (a, None) in box) + " times Lube (default FLIP, a = "
               + ", ".join(f"{a:g}" for a in fine if (a, None) in box) + ")." if box else ""))


def _plots(ctx, res, aspects):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ag = np.geomspace(0.3, 12, 200)
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5))
    styles = {(H, None): ("o", "tab:red", "default FLIP 0.95, L0/h = 10"),
              (COARSE_H, None): ("o", "salmon", "default FLIP 0.95, L0/h = 5"),
              (H, 0.0): ("s", "tab:blue", "PIC, L0/h = 10"),
              (COARSE_H, 0.0): ("s", "lightsteelblue", "PIC, L0/h = 5")}
    for ax, key, refs in ((axs[0], "runout", [(lube_runout, "k-", "Lube et al. 2005: 1.2 a, 1.9 a^(2/3)")]),
                          (axs[1], "H_inf", [(lube_height, "k-", "Lube et al. 2005: a, a^0.4 (secondary)"),
                                             (lajeunesse_height, "k--", "Lajeunesse et al. 2005: a, a^(1/3) (secondary)")])):
        for f, ls, lab in refs:
            ax.loglog(ag, f(ag), ls, label=lab)
        ax.fill_between(ag, refs[0][0](ag) * (1 - TOLERANCE), refs[0][0](ag) * (1 + TOLERANCE),
                        color="k", alpha=0.08, label=f"+-{TOLERANCE:.0%}")
        for (hh, flip), (mk, c, lab) in styles.items():
            pts = [(a, res[(a, hh, flip)]) for a in aspects if (a, hh, flip) in res]
            if not pts:
                continue
            xs = np.array([a for a, _ in pts]) * (1.03 if hh == COARSE_H else 1.0)
            m = [_mean(r, key) for _, r in pts]
            lo = [m_ - _spread(r, key)[0] for m_, (_, r) in zip(m, pts)]
            hi = [_spread(r, key)[1] - m_ for m_, (_, r) in zip(m, pts)]
            ax.errorbar(xs, m, yerr=[lo, hi], fmt=mk, color=c, mfc=c if flip is None else "none",
                        capsize=2, label=lab)
        if key == "runout":
            pts = [(a, res[(a, hh, None)]) for a in aspects for hh in (H,) if (a, hh, None) in res]
            ax.loglog([a for a, _ in pts], [_mean(r, "runout_q999") for _, r in pts], "x",
                      color="tab:red", label="default, L0/h = 10, 99.9% quantile of x")
        ax.set_xlabel("a = H0/L0")
        ax.set_ylabel("(L_inf - L0)/L0" if key == "runout" else "H_inf/L0")
        if key == "H_inf":
            ax.set_ylim(0.2, 5)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6.5)
    fig.suptitle("2D column collapse, alpha = 0.5 (mean and min-max over jitter seeds)", fontsize=10)
    ctx.save_figure(fig, "collapse_scaling.png")

    fig, axs = plt.subplots(1, 2, figsize=(11, 4.3))
    for a in aspects:
        k = best(res, a, None)
        kp = best(res, a, 0.0)
        d = res[k][0]
        line, = axs[0].plot(d["x"], d["H"], lw=1.2, label=f"a = {a} (L0/h = {L0 / k[1]:.0f})")
        axs[1].plot(d["hist_t"], d["hist_front"], color=line.get_color(), label=f"a = {a}")
        if kp:
            p = res[kp][0]
            axs[0].plot(p["x"], p["H"], lw=0.8, ls="--", color=line.get_color())
            axs[1].plot(p["hist_t"], p["hist_front"], ls="--", color=line.get_color())
    axs[0].set_xlabel("x/L0")
    axs[0].set_ylabel("H/L0")
    axs[0].set_title("deposits, seed 0 (solid: default FLIP 0.95, dashed: PIC)", fontsize=9)
    axs[0].legend(fontsize=7)
    axs[0].set_xlim(0, None)
    axs[1].axvline(STOP_REF, color="k", ls=":", label="Staron & Hinch stop time")
    axs[1].set_xlabel("t / sqrt(H0/g)")
    axs[1].set_ylabel("(L(t) - L0)/L0")
    axs[1].set_title("front position, seed 0", fontsize=9)
    axs[1].legend(fontsize=7)
    for ax in axs:
        ax.grid(alpha=0.3)
    ctx.save_figure(fig, "collapse_deposits.png")


def _cell(runs, key, digits=2):
    if not runs:
        return "-"
    m = _mean(runs, key)
    if len(runs) == 1:
        return f"{m:.{digits}f}"
    lo, hi = _spread(runs, key)
    return f"{m:.{digits}f} ({lo:.{digits}f}-{hi:.{digits}f})"


def _section(res, aspects, pile=None, box=None):
    L = ["## Granular column collapse (2D, Lube et al. 2005)\n"]
    L.append(f"Scene `validation/scenes/lube2005_collapse_2d.toml`, analysis "
             f"`validation/lube2005_collapse.py`. L0 = {L0} m, h = {H} m (L0/h = {L0 / H:.0f}); for "
             f"a >= {COARSE_MIN_A:g} also h = {COARSE_H} m (L0/h = {L0 / COARSE_H:.0f}) to show the "
             f"effect of resolution (the table rows use L0/h = {L0 / H:.0f}); alpha = 0.5, the "
             f"default yield set (the cone); default solver settings (FLIP ratio 0.95) unless marked PIC. Each setting is run with the "
             f"jitter seeds {list(SEEDS)} (PIC at a = 8: seed 0 only, to save time): mean "
             f"(min-max). Runs end at {END_TAU:g} sqrt(H0/g) or when 99% of the grains are slower "
             f"than 0.5% of sqrt(g H0) for sqrt(H0/g). The runout is the front of the contiguous "
             f"deposit (thinner than {RUNOUT_FRACTION} cell beyond it); the 99.9% quantile of the "
             f"grains' x is given too.\n")
    L.append("![collapse scaling](collapse_scaling.png)\n")
    L.append("![collapse deposits](collapse_deposits.png)\n")
    L.append("| a | L0/h | runout, default | 99.9% quantile, default | runout, PIC | Lube | "
             "H_inf/L0, default | H_inf/L0, PIC | Lube | front stops, default [sqrt(H0/g)] | PIC | "
             "KE < 1% of peak, default |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for a in aspects:
        for hh in sorted({k[1] for k in res if k[0] == a}):
            d, p = res.get((a, hh, None), []), res.get((a, hh, 0.0), [])
            L.append(f"| {a} | {L0 / hh:.0f} | {_cell(d, 'runout')} | {_cell(d, 'runout_q999')} | "
                     f"{_cell(p, 'runout')} | {float(lube_runout(a)):.2f} | {_cell(d, 'H_inf')} | "
                     f"{_cell(p, 'H_inf')} | {float(lube_height(a)):.2f} | {_cell(d, 't_front99', 1)} | "
                     f"{_cell(p, 't_front99', 1)} | {_cell(d, 't_ke1', 1)} |")
    walls = sorted({(k[0], k[1]) for k, runs in res.items() if any(at_wall(r) for r in runs)})
    if walls:
        L.append(f"\nThe deposit reached the far wall in (a, h) = {walls}: those runouts are lower bounds.")
    if box:
        L.append("\nThe same collapses with the box yield set (`material.yield=box`, L0/h = "
                 f"{L0 / H:.0f}, seed 0), against the cone's mean above:\n")
        L.append("| a | runout default: cone / box | runout PIC: cone / box | H_inf/L0 default: "
                 "cone / box | H_inf/L0 PIC: cone / box | Lube runout / H_inf |")
        L.append("|---|---|---|---|---|---|")
        for a in aspects:
            kd, kp = (a, H, None), (a, H, 0.0)
            if kd not in res or (a, None) not in box:
                continue
            cells = []
            for key in ("runout", "H_inf"):
                for k, f in ((kd, None), (kp, 0.0)):
                    c = _mean(res[k], key) if k in res else float("nan")
                    cells.append(f"{c:.2f} / {box[(a, f)][key]:.2f}")
            L.append(f"| {a} | " + " | ".join(cells)
                     + f" | {float(lube_runout(a)):.2f} / {float(lube_height(a)):.2f} |")
        L.append("")
    L.append(_findings(res, aspects, pile or {}))
    L.append(COLLAPSE_NOTES)
    return "\n".join(L)


def _exponent(res, aspects, key, flip, amin=2.0):
    pts = [(a, _mean(res[(a, H, flip)], key)) for a in aspects if a >= amin and (a, H, flip) in res]
    if len(pts) < 3:
        return float("nan")
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def _findings(res, aspects, pile):
    F = ["### Findings\n"]
    fine = [a for a in aspects if (a, H, None) in res]
    ratio_d = {a: _mean(res[(a, H, None)], "runout") / float(lube_runout(a)) for a in fine}
    ratio_p = {a: _mean(res[(a, H, 0.0)], "runout") / float(lube_runout(a)) for a in fine if (a, H, 0.0) in res}
    big = [a for a in fine if a >= 1]
    F.append("- **Runout with the default settings, against Lube.** For a >= 1 the default FLIP ratio "
             "gives " + ", ".join(f"{ratio_d[a]:.2f}" for a in big) + " times Lube's runout (a = "
             + ", ".join(f"{a:g}" for a in big) + "). With PIC the same columns give "
             + ", ".join(f"{ratio_p[a]:.2f}" for a in big if a in ratio_p) + " times. At a = 0.5: "
             f"{ratio_d.get(0.5, float('nan')):.2f} and {ratio_p.get(0.5, float('nan')):.2f} "
             "(the column is 5 cells high, and only its corner fails).")
    ed, ep = _exponent(res, aspects, "runout", None), _exponent(res, aspects, "runout", 0.0)
    hd, hp = _exponent(res, aspects, "H_inf", None), _exponent(res, aspects, "H_inf", 0.0)
    F.append(f"- **Scaling with a (a >= 2, L0/h = {L0 / H:.0f}):** runout ~ a^{ed:.2f} (default) and "
             f"a^{ep:.2f} (PIC), against Lube's a^(2/3) for a > 2.3; final height ~ a^{hd:.2f} "
             f"(default) and a^{hp:.2f} (PIC), against a^0.4 (Lube) or a^(1/3) (Lajeunesse). The "
             "final heights are " + ", ".join(
                 f"{_mean(res[(a, H, None)], 'H_inf') / float(lube_height(a)):.2f}" for a in fine)
             + " times Lube's a^0.4 curve with the default settings (a = "
             + ", ".join(f"{a:g}" for a in fine) + "); both references for H_inf are from "
             "secondary sources, and Lajeunesse's curve (drawn with the prefactor that joins its "
             "two branches) lies lower.")
    F.append("- **Yield set.** These runs use the default yield set, the cone (`yield = \"cone\"`, "
             "sqrt(J2) <= mu p, mu = sqrt(3/2) alpha = 0.61 at alpha = 0.5, since 5c155e4), and the "
             "converging density correction (ba1353d); the report before measured the box and the "
             "old density correction (a = 8, default settings: runout 10.9, final height 1.97; "
             "a = 2: 2.42 and 1.18).")
    F.append("- **One run is not a measurement.** A different jitter seed moves the runout by up to "
             "the min-max ranges in the table (tens of percent, most with the default FLIP ratio and "
             "at large a); grains thrown ahead of the front make the 99.9% quantile much larger and "
             "noisier than the deposit front. And the runout is not converged in the cell size "
             "(see Convergence: at a = 2 it changes by tens of percent from L0/h = 10 to 20). The "
             "agreement of PIC with Lube at L0/h = 10 should therefore not be taken as validation "
             "of the model: it is one point of a curve that is still moving with resolution.")
    F.append("- **The flow stops at about 3 sqrt(H0/g)** (front within 1% of its final advance) for "
             "a >= 1, as in Staron & Hinch's DEM. With the default FLIP ratio the kinetic energy takes "
             "about twice as long as the front to fall to 1% of its peak: grains keep rattling and "
             "creeping after the front has stopped (compare the pile case).")
    return "\n".join(F) + "\n"


COLLAPSE_NOTES = """
Notes on the comparison
- The experiments are quasi-2D (glass walls a few centimetres apart); a plane-strain run has
  no side-wall friction, which makes runouts somewhat longer (REFERENCES.md).
- alpha = 0.5 is a typical sand; the experimental runout laws hardly depend on the material,
  whereas a rate-independent continuum's runout does (Kumar 2015: Mohr-Coulomb MPM matches the
  linear regime and over-spreads at large a).
- The stop time is compared with the 2D DEM of Staron & Hinch, whose definition (end of the
  motion) is close to ours (front within 1% of its final advance); it is a loose comparison.
"""
