"""Sphere impact into a sand bed, 3D, against Uehara et al. 2003 (Phys. Rev. Lett. 90, 194301)
and Ambroso et al. 2005 (Phys. Rev. E 71, 051305; stopping time: Ambroso, Kamien & Durian 2005,
Phys. Rev. E 72, 041305).

A sphere of diameter D and density rho_b falls from a height h onto the free surface of a bed
at rho_max. The run starts just above the surface with the speed of that fall,
v0 = sqrt(2 g h), which costs no empty cells and no steps. Measured:

- the penetration depth d: the depth of the sphere's bottom below the initial free surface once
  it has stopped, as Uehara et al. measure it. "Stopped" is the first sample after contact at
  which the sphere's speed is below STOP_FRACTION of v0; the run goes on for POST_STOP seconds
  to show it stays slow (the base run longer, to measure the creep that follows);
- the total drop distance H = h + d;
- the stopping time t_stop (contact to stop), compared with 3 d / v0;
- the crater diameter: twice the radius of the highest point of the rim (azimuthal mean of the
  phi-weighted column heights around the sphere's final position).

The law is d = (0.14 / mu) (rho_b / rho_g)^(1/2) D^(2/3) H^(1/3) with mu = tan(repose angle) and
rho_g the grains' density. The exponents are fitted by least squares on log d against log rho_b,
log D and log H over all runs at once (each sweep varies one of them around a base point; H also
moves with d). The model has no length scale (validation.invariance), so d/D can depend only on
rho_b/rho_max, H/D and the friction; the D exponent is then 1 minus the H exponent at fixed
resolution, and a D sweep at fixed cell size measures that plus the effect of D in cells.

Scene: validation/scenes/uehara2003_impact_3d.toml; cell size, sphere size, density and speed are
set with overrides.
"""
from __future__ import annotations

import math
import time

import numpy as np

from sandflow.solver.config import Material

from sandflow.measures import column_heights, surface_height

from .common import Run, scene
from .framework import fmt, run_record

CASE = "uehara2003_impact"
SCENE = "uehara2003_impact_3d"
G = 9.81
GAP = 0.002                 # sphere bottom above the surface at the start [m]
PACKING = 0.6               # rho_g = rho_max / PACKING: grain density in Uehara's prefactor
ALPHA = 0.494               # the scene's [material] alpha
# mu = tan(repose angle) in Uehara's prefactor: the friction coefficient of the scene's yield set,
# the cone (the default): sqrt(J2) <= mu p with mu = sqrt(3/2) alpha, the angle atan(mu) at which a
# flowing layer arrests (validation.inclined_layer) and what `friction_angle` maps to. (Until
# session 10 this was the box's measured 3D pile angle, calibration.PILE_ANGLE_TABLE_3D, 25.5 deg
# with FLIP 0.95, although the runs use the cone; the cone's round 3D piles stand at 35-36 deg at
# alpha = 0.5, validation.repose.)
FRICTION_ANGLE = math.degrees(math.atan(Material(alpha=ALPHA).mu))
UEHARA_PREFACTOR = 0.14
STOP_FRACTION = 0.05        # stopped: speed below this fraction of v0
POST_STOP = 0.04            # run on after the stop [s]
CREEP_TIME = 0.4            # the base run goes on this long after the stop [s]
SAMPLE_DT = 0.005
T_CAP = 0.6                 # longest run [s]
EXP_TOL = 0.15              # exponent band (fixed before the first run)
STOP_BAND = (2.0, 4.0)      # t_stop / (d / v0), Ambroso et al.: about 3

BASE = {"ratio": 4.0, "drop": 0.1, "D": 0.06}        # rho_b / rho_max, fall height [m], D [m]
# h: cell size [m]; width, bed: the bed's width and depth [m] (the domain is 0.08 m taller,
# or D + 0.02 m);
# the full sweep is the scene as written (20 x 20 x 14 cells), the quick one a smaller bed and
# only the density pair (about 3 min on 2 cores).
FULL = {"h": 0.01, "width": 0.2, "bed": 0.14, "creep": True,
        "points": [(2.0, 0.1, 0.06), (4.0, 0.1, 0.06), (8.0, 0.1, 0.06),
                   (4.0, 0.025, 0.06), (4.0, 0.4, 0.06),
                   (4.0, 0.1, 0.04), (4.0, 0.1, 0.08)],
        # the base point at three cell sizes in one bed 0.18 m wide and 0.12 m deep: D = 4 / 6 /
        # 8 cells with the same physics (not in the fit)
        "resolution": {"width": 0.18, "bed": 0.12, "h": (0.015, 0.01, 0.0075)},
        "seeds": (0, 1, 2)}        # every point with three jitter seeds (one run scatters by tens of %)
QUICK = {"h": 0.01, "width": 0.16, "bed": 0.12, "creep": False,
         "points": [(2.0, 0.1, 0.06), (8.0, 0.1, 0.06)]}


def impact_scene(ratio, drop, D, h, width, bed, seed=0, extra=()):
    rho = 1600.0                                    # the scene's rho_max (checked below)
    R = 0.5 * D
    v_start = math.sqrt(2 * G * (drop - GAP))       # speed at the surface: sqrt(2 g drop)
    top = bed + h * math.ceil(max(0.08, D + 0.02) / h - 1e-9)     # room above the sphere
    over = [f"domain.cell_size={h}", f"domain.size=[{width!r}, {width!r}, {top!r}]",
            f"sand.1.max=[{width!r}, {width!r}, {bed!r}]", f"body.1.radius={R!r}",
            f"body.1.center=[{width / 2!r}, {width / 2!r}, {bed + GAP + R!r}]",
            f"body.1.density={ratio * rho!r}", f"body.1.velocity=[0.0, 0.0, {-v_start!r}]",
            f"time.end={T_CAP}"] + ([f"particles.seed={seed}"] if seed else [])
    sc = scene(SCENE, over + list(extra))
    if abs(sc.material.density - rho) > 1e-9:
        raise ValueError(f"{SCENE}: rho_max {sc.material.density} changed; update {CASE}.py")
    return sc, v_start


def _late_creep(b):
    """Least-squares rate of the depth [m/s] over the second half of the time the base run goes
    on after its stop (from t_stop + CREEP_TIME / 2 to the end), or None without samples there."""
    t, depth = np.asarray(b["t"]), np.asarray(b["depth"])
    if b.get("t_stop") is None:
        return None
    window = t >= b["t_stop"] + b["t_contact"] + 0.5 * CREEP_TIME - 1e-9
    if window.sum() < 3:
        return None
    return float(np.polyfit(t[window], depth[window], 1)[0])


def impact(ctx, ratio, drop, D, h, width, bed, creep=False, seed=0):
    label = (f"rho_b/rho={ratio:g} h_drop={drop:g} D={D:g} h={h:g} bed={width / h:.0f}x"
             f"{bed / h:.0f}" + (" +creep" if creep else "") + (f" seed={seed}" if seed else ""))
    params = {"ratio": ratio, "drop": drop, "D": D, "h": h, "width": width, "bed": bed,
              "creep": creep, "gap": GAP, "stop": STOP_FRACTION, "post": POST_STOP,
              "creep_t": CREEP_TIME, "v": 1}
    if seed:
        params["seed"] = seed

    def fn():
        from sandflow.simulation import advance, build

        sc, v_start = impact_scene(ratio, drop, D, h, width, bed, seed)
        model, state = build(sc)
        R = 0.5 * D
        v0 = math.sqrt(2 * G * drop)
        surface0 = surface_height(model, state, state.bodies[0].x, state.bodies[0].radius,
                                  2 * model.grid.cell_size)
        t_contact = (v0 - v_start) / G              # ballistic over the gap
        ts, zb, vz, speed, off = [], [], [], [], []

        def sample():
            b = state.bodies[0]
            ts.append(float(state.t))
            zb.append(float(b.x[2] - R))
            vz.append(float(b.v[2]))
            speed.append(float(np.linalg.norm(b.v)))
            off.append(float(np.hypot(b.x[0] - width / 2, b.x[1] - width / 2)))

        sample()
        t0 = time.perf_counter()
        t_stop = None
        k = 0
        bad = None
        while True:
            k += 1
            advance(model, state, min(k * SAMPLE_DT, T_CAP))
            sample()
            if not np.all(np.isfinite(state.bodies[0].x)) or not np.all(np.isfinite(state.x)):
                bad = "non-finite state"
                break
            if t_stop is None and ts[-1] > t_contact + SAMPLE_DT and speed[-1] < STOP_FRACTION * v0:
                t_stop = ts[-1]
            wait = CREEP_TIME if creep else POST_STOP
            if (t_stop is not None and ts[-1] >= t_stop + wait - 1e-9) or ts[-1] >= T_CAP - 1e-9:
                break
        wall = time.perf_counter() - t0
        ts_a, zb_a = np.array(ts), np.array(zb)
        i_stop = int(np.searchsorted(ts_a, t_stop)) if t_stop is not None else len(ts) - 1
        d = surface0 - zb_a[i_stop]
        d_end = surface0 - zb_a[-1]
        after = np.array(speed)[i_stop:]
        crater = _crater(model, state, state.bodies[0].x, surface0, width)
        run = Run(model, state, wall, state.steps, ts_a, np.zeros(len(ts)), np.zeros(len(ts)),
                  np.zeros(len(ts)))
        return {"ratio": ratio, "drop": drop, "D": D, "h": h, "v0": v0, "surface0": surface0,
                "d": float(d), "H": float(drop + d), "d_end": float(d_end),
                "t_stop": (t_stop - t_contact) if t_stop is not None else None,
                "stopped": t_stop is not None, "bad": bad,
                "max_speed_after": float(after.max()) if len(after) else None,
                "creep_rate": float((d_end - d) / (ts_a[-1] - ts_a[i_stop]))
                if ts_a[-1] > ts_a[i_stop] else 0.0,
                "offset": float(off[-1]), "lowest_bottom": float(zb_a.min()),
                "through_floor": bool(zb_a.min() < -0.05 * h), "crater_D": crater["D"], "rim": crater["rim"],
                "t": ts_a, "depth": surface0 - zb_a, "vz": np.array(vz), "t_contact": t_contact,
                "_runs": [run_record(CASE, label, run)]}

    return ctx.measure(CASE, label, params, fn)


def _crater(model, state, centre, surface0, width):
    """Rim-to-rim crater diameter [m] from the azimuthal mean of the column heights (sand only;
    the sphere is not counted), and the rim height above the initial surface [m]."""
    Hc = column_heights(model, state)
    h = model.grid.cell_size
    c = (np.arange(Hc.shape[0]) + 0.5) * h
    X, Y = np.meshgrid(c, (np.arange(Hc.shape[1]) + 0.5) * h, indexing="ij")
    r = np.hypot(X - centre[0], Y - centre[1])
    edges = np.arange(0.0, r.max() + h, h)
    idx = np.digitize(r.ravel(), edges) - 1
    prof = np.array([Hc.ravel()[idx == i].mean() if np.any(idx == i) else np.nan
                     for i in range(len(edges) - 1)])
    rc = 0.5 * (edges[:-1] + edges[1:])
    inside = rc <= 0.5 * width - h        # rings that lie wholly inside the bed
    j = int(np.nanargmax(np.where(inside, prof, -np.inf)))
    return {"D": float(2 * rc[j]), "rim": float(prof[j] - surface0)}


def fit(points):
    """Least squares of log d on log ratio, log D, log H (+ constant): exponents, prefactor and
    the rms residual. A parameter whose set value does not vary is left out (exponent None);
    where the drop height does not vary, H (which still moves with d) is held at the law's 1/3
    (``H_held``)."""
    d = np.array([p["d"] for p in points])
    y = np.log(d)
    cols, names = [], []
    held = len({p["drop"] for p in points}) < 2
    for key, design in (("ratio", "ratio"), ("D", "D"), ("H", "drop")):
        v = np.array([p[key] for p in points], float)
        if key == "H" and held:
            y = y - np.log(v) / 3
            continue
        if len({p[design] for p in points}) > 1:
            cols.append(np.log(v))
            names.append(key)
    A = np.column_stack(cols + [np.ones(len(d))])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - A @ coef
    out = {k: None for k in ("ratio", "D", "H")}
    out.update(dict(zip(names, coef[:-1].tolist())))
    out["log_c"] = float(coef[-1])
    out["H_held"] = held
    out["rms"] = float(np.sqrt(np.mean(res**2))) if len(d) > len(coef) else None
    return out


def uehara_depth(ratio_g, D, H, mu):
    """Uehara et al. 2003: d = (0.14/mu) (rho_b/rho_g)^(1/2) D^(2/3) H^(1/3)."""
    return UEHARA_PREFACTOR / mu * np.sqrt(ratio_g) * D ** (2 / 3) * H ** (1 / 3)


def run(ctx):
    cfg = QUICK if ctx.quick else FULL
    h = cfg["h"]
    res = []
    for sd in cfg.get("seeds", (0,)):
        for ratio, drop, D in cfg["points"]:
            base = (ratio, drop, D) == (BASE["ratio"], BASE["drop"], BASE["D"])
            r = impact(ctx, ratio, drop, D, h, cfg["width"], cfg["bed"],
                       creep=base and cfg["creep"] and sd == 0, seed=sd)
            r["seed"] = sd
            res.append(r)
    ok = [r for r in res if r["stopped"] and r["bad"] is None and r["d"] > 0
          and not r["through_floor"]]
    mu = math.tan(math.radians(FRICTION_ANGLE))
    sec = "sphere-impact-3d-uehara-et-al-2003"
    f = fit(ok)
    for key, ref, what in (("ratio", 0.5, "rho_b"), ("D", 2 / 3, "D"), ("H", 1 / 3, "H")):
        v = f[key]
        if v is None:
            continue
        err = v - ref
        held = ", H^(1/3) held" if f["H_held"] else ""
        ctx.row(case=CASE, quantity=f"exponent of {what} in d (3D, joint log-log fit, "
                f"{len(ok)} runs{held}, h = {h:g} m)", reference="Uehara et al. 2003, Ambroso et al. 2005",
                ref_value=ref, value=v, tolerance=f"+-{EXP_TOL}",
                status="pass" if abs(err) <= EXP_TOL else "fail", error=f"{err:+.2f}", section=sec)
    # prefactor: d / ((rho_b/rho_g)^(1/2) D^(2/3) H^(1/3)) against 0.14/mu
    x = np.array([_scaling(r) for r in ok])
    dd = np.array([r["d"] for r in ok])
    c_model = float(np.exp(np.mean(np.log(dd / x))))
    c_ref = UEHARA_PREFACTOR / mu
    ctx.row(case=CASE, quantity="prefactor d / ((rho_b/rho_g)^(1/2) D^(2/3) H^(1/3)) "
            f"[m^0], geometric mean, rho_g = rho_max/{PACKING}",
            reference=f"Uehara 0.14/mu, mu = tan {FRICTION_ANGLE:.1f} deg (loose beds)",
            ref_value=c_ref, value=c_model, tolerance="info (bed at rho_max: shallower expected)",
            status="info", error=f"{c_model / c_ref - 1:+.0%}", section=sec)
    ts = [r for r in ok if r["t_stop"] is not None]
    if ts:
        ratio_t = np.array([r["t_stop"] * r["v0"] / r["d"] for r in ts])
        m = float(np.mean(ratio_t))
        ctx.row(case=CASE, quantity=f"stopping time / (d/v0), mean of {len(ts)} runs "
                f"[{ratio_t.min():.2f} - {ratio_t.max():.2f}]",
                reference="Ambroso, Kamien & Durian 2005", ref_value=3.0, value=m,
                tolerance=f"{STOP_BAND[0]:g} - {STOP_BAND[1]:g}",
                status="pass" if STOP_BAND[0] <= m <= STOP_BAND[1] else "fail",
                error=f"{m / 3 - 1:+.0%}", section=sec)
    crat = [r for r in ok if r["crater_D"] > 0]
    if len(crat) >= 3:
        e = np.array([r["ratio"] * r["D"] ** 3 * r["H"] for r in crat])
        dc = np.array([r["crater_D"] for r in crat])
        slope = float(np.polyfit(np.log(e), np.log(dc), 1)[0]) if np.ptp(np.log(e)) > 0 else None
        if slope is not None:
            ctx.row(case=CASE, quantity="exponent of rho_b D^3 H in the crater diameter",
                    reference="Uehara et al. 2003", ref_value=0.25, value=slope,
                    tolerance=f"info (rim on a {h:g} m grid, bed {cfg['width'] / h:.0f} cells wide)",
                    status="info", error=f"{slope - 0.25:+.2f}", section=sec)
    base = [r for r in res if (r["ratio"], r["drop"], r["D"]) == (BASE["ratio"], BASE["drop"], BASE["D"])
            and r.get("seed", 0) == 0]
    if base and base[0]["stopped"]:
        b = base[0]
        ctx.row(case=CASE, quantity=f"creep after the stop, base run, over {CREEP_TIME:g} s",
                reference="experiment: at rest", ref_value=0.0, value=b["creep_rate"] * 1000,
                unit="mm/s", tolerance="info (creep)", status="info",
                error=f"{(b['d_end'] - b['d']) / b['d']:+.0%} of d", section=sec)
        late = _late_creep(b)
        if late is not None:
            ctx.row(case=CASE, quantity=f"sinking rate from {CREEP_TIME / 2:g} s after the stop to "
                    f"{CREEP_TIME:g} s after it (base run; the row above takes in the end of the "
                    "deceleration)", reference="experiment: at rest", ref_value=0.0,
                    value=late * 1000, unit="mm/s", tolerance="info (creep)", status="info",
                    error=f"{late * 1000:+.2f} mm/s", section=sec)
    conv = [impact(ctx, BASE["ratio"], BASE["drop"], BASE["D"], hh, cfg["resolution"]["width"],
                   cfg["resolution"]["bed"]) for hh in cfg["resolution"]["h"]] \
        if "resolution" in cfg else []
    notes = []
    b0 = [r for r in res if (r["ratio"], r["drop"], r["D"]) == tuple(BASE.values())]
    seed_spread = None
    if len(b0) > 1:
        dd_ = [r["d"] for r in b0]
        ctx.row(case=CASE, quantity=f"d [mm] at the base point, jitter seeds 0-{len(dd_) - 1}",
                reference="-", ref_value=None, value=float(np.mean(dd_)) * 1000, unit="mm",
                tolerance="info (seed spread)", status="info",
                error=" / ".join(f"{x * 1000:.1f}" for x in dd_) + " mm: spread "
                f"{(max(dd_) - min(dd_)) / np.mean(dd_):.0%} of the mean", section=sec)
        sd_log = float(np.std(np.log(dd_), ddof=1))
        seed_spread = (max(dd_) - min(dd_)) / float(np.mean(dd_))
        notes.append(f"- Jitter seeds: at the base point d = "
                     + " / ".join(f"{x * 1000:.1f}" for x in dd_) + " mm (seeds 0-"
                     f"{len(dd_) - 1}); the standard deviation of log d is {sd_log:.2f}, so two "
                     f"single runs a factor 4 apart fix an exponent only to about "
                     f"+-{sd_log * math.sqrt(2) / math.log(4):.2f}, means of {len(dd_)} seeds to "
                     f"+-{sd_log * math.sqrt(2 / len(dd_)) / math.log(4):.2f}; the fit uses every "
                     "run of every seed.")
    if conv:
        cells = " / ".join(f"{r['D'] / r['h']:.0f}" for r in conv)
        depths = " / ".join(f"{r['d'] * 1000:.1f}" for r in conv)
        ctx.row(case=CASE, quantity=f"d [mm] at the base point with D = {cells} cells (same "
                f"physics, bed {cfg['resolution']['width']:g} m wide)",
                reference="converged: the same d", ref_value=None, value=conv[-1]["d"] * 1000,
                unit="mm", tolerance="info (resolution)", status="info",
                error=f"{depths} mm; last step {conv[-1]['d'] / conv[-2]['d'] - 1:+.0%}", section=sec)
    _plot(ctx, res, ok, f, mu, h)
    ctx.sections[CASE] = _section(res, ok, f, mu, cfg, c_model, c_ref, conv, notes)
    if ok:
        ctx.summary.append(
            f"**Sphere impact (3D, h = {h:g} m, D = {BASE['D'] / h:.0f} cells):** penetration depth "
            f"d ~ rho_b^{fmt(f['ratio'], 2)} D^{fmt(f['D'], 2)} H^{fmt(f['H'], 2)} "
            "(Uehara et al. 2003: 1/2, 2/3, 1/3; band +-0.15); prefactor "
            f"{c_model / c_ref:.2f} times Uehara's 0.14/mu"
            + (f"; stopping time {m:.1f} d/v0 (Ambroso et al.: about 3)" if ts else "")
            + ". " + _verdict(f) + (f" One run's d scatters by {seed_spread:.0%} of the mean "
                                    "with the jitter seed." if seed_spread else ""))


def _verdict(f):
    """Which fitted exponents lie in the band, in words."""
    refs = {"ratio": ("rho_b", 0.5), "D": ("D", 2 / 3), "H": ("H", 1 / 3)}
    inside = [refs[k][0] for k in refs if f[k] is not None and abs(f[k] - refs[k][1]) <= EXP_TOL]
    outside = [refs[k][0] for k in refs if f[k] is not None and abs(f[k] - refs[k][1]) > EXP_TOL]
    txt = (f"Within the band: {', '.join(inside)}" if inside else "No exponent within the band")
    if outside:
        txt += f"; outside: {', '.join(outside)}"
        if "D" in outside:
            txt += " (at a fixed cell size the D sweep changes the resolution too)"
    return txt + "."


def _scaling(r):
    """(rho_b/rho_g)^(1/2) D^(2/3) H^(1/3) [m]."""
    return math.sqrt(r["ratio"] * PACKING) * r["D"] ** (2 / 3) * r["H"] ** (1 / 3)


def _plot(ctx, res, ok, f, mu, h):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 3, figsize=(15, 4.6))
    ax = axs[0]
    x = np.array([_scaling(r) for r in ok])
    xs = np.linspace(0, 1.15 * x.max(), 10)
    ax.plot(xs, UEHARA_PREFACTOR / mu * xs, "k-",
            label=f"Uehara et al. 2003: (0.14/mu) x, mu = tan {FRICTION_ANGLE:.1f} deg")
    for key, mk, c in (("ratio", "o", "tab:red"), ("drop", "s", "tab:blue"), ("D", "^", "tab:green")):
        sel = [r for r in ok if _varies(r, key)]
        if sel:
            ax.plot([_scaling(r) for r in sel], [r["d"] for r in sel], mk, color=c, mfc="none",
                    label={"ratio": "density sweep", "drop": "drop-height sweep",
                           "D": "diameter sweep"}[key])
    b = [r for r in ok if not any(_varies(r, k) for k in ("ratio", "drop", "D"))]
    if b:
        ax.plot([_scaling(x) for x in b], [x["d"] for x in b], "k*", ms=10, label="base point")
    ax.set_xlabel("(rho_b/rho_g)^(1/2) D^(2/3) H^(1/3) [m]")
    ax.set_ylabel("d [m] (sphere's bottom below the initial surface)")
    ax.set_xlim(0, None)
    ax.set_ylim(0, None)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax = axs[1]
    for r in res:
        if r.get("seed", 0):
            continue                  # seed 0 only
        t = np.asarray(r["t"]) - r["t_contact"]
        ax.plot(t, np.asarray(r["depth"]) / r["D"], lw=1,
                label=f"rho_b/rho {r['ratio']:g}, h {r['drop']:g} m, D {r['D']:g} m")
    ax.set_xlabel("time after contact [s]")
    ax.set_ylabel("depth of the sphere's bottom / D (seed 0)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    ax = axs[2]
    ts = [r for r in ok if r["t_stop"] is not None]
    if ts:
        x = np.array([3 * r["d"] / r["v0"] for r in ts])
        ax.plot(x, [r["t_stop"] for r in ts], "o", mfc="none")
        xx = np.linspace(0, 1.1 * x.max(), 5)
        ax.plot(xx, xx, "k-", label="t_stop = 3 d / v0 (Ambroso et al. 2005)")
        ax.set_xlim(0, None)
        ax.set_ylim(0, None)
    ax.set_xlabel("3 d / v0 [s]")
    ax.set_ylabel(f"stopping time (speed < {STOP_FRACTION:.0%} of v0) [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ctx.save_figure(fig, "uehara2003_impact.png")


def _findings(res, h):
    """What the sweeps show beyond the fit: d (mean over seeds) along the drop-height and
    diameter sweeps."""
    L = []

    def means(rows, key):
        vals = sorted({r[key] for r in rows})
        return vals, [float(np.mean([r["d"] for r in rows if r[key] == v])) for v in vals]

    n_seed = len({r.get("seed", 0) for r in res})
    per = f" (mean of {n_seed} seeds)" if n_seed > 1 else ""
    hs = [r for r in res if r["ratio"] == BASE["ratio"] and r["D"] == BASE["D"]]
    drops, dm = means(hs, "drop")
    if len(drops) >= 3:
        mono = all(b > a for a, b in zip(dm, dm[1:]))
        L.append(f"- Drop height (rho_b/rho_max = {BASE['ratio']:g}, D = {BASE['D']:g} m): d = "
                 + " / ".join(f"{x * 1000:.1f}" for x in dm) + f" mm{per} for h_drop = "
                 + " / ".join(f"{v:g}" for v in drops) + " m"
                 + (", increasing." if mono else ": not monotonic."))
    ds_ = [r for r in res if r["ratio"] == BASE["ratio"] and r["drop"] == BASE["drop"]]
    Ds, dm = means(ds_, "D")
    if len(Ds) >= 2:
        L.append("- Diameter at fixed h: d = " + " / ".join(f"{x / h:.1f}" for x in dm)
                 + f" cells{per} for D = " + " / ".join(f"{v / h:.0f}" for v in Ds) + " cells "
                 "(d/D = " + " / ".join(f"{x / v:.2f}" for x, v in zip(dm, Ds)) + "). At a "
                 "fixed cell size the D sweep also changes the sphere's resolution; with the "
                 "resolution row it shows that d at 4-8 cells per diameter is not yet a "
                 "function of D alone.")
    return L


def _varies(r, key):
    return {"ratio": r["ratio"], "drop": r["drop"], "D": r["D"]}[key] != BASE[key]


def _section(res, ok, f, mu, cfg, c_model, c_ref, conv=(), notes=()):
    h = cfg["h"]
    L = ["## Sphere impact (3D, Uehara et al. 2003)\n",
         f"Scene `validation/scenes/{SCENE}.toml`, analysis `validation/uehara2003_impact.py`. "
         f"A sphere falls onto a bed {cfg['width'] / h:.0f} x {cfg['width'] / h:.0f} cells wide and "
         f"{cfg['bed'] / h:.0f} cells deep (h = {h:g} m, alpha = {ALPHA:g}, the cone: mu = "
         f"sqrt(3/2) alpha = tan {FRICTION_ANGLE:.1f} deg, default FLIP solver); it starts {GAP * 1000:g} mm above the surface "
         "with the speed of the whole fall. d is the depth of the sphere's bottom below the "
         "initial free surface (Uehara et al.'s measure) when its speed first drops below "
         f"{STOP_FRACTION:.0%} of the impact speed v0; H = h_drop + d. "
         + (f"Sweeps through the base point (rho_b/rho_max = {BASE['ratio']:g}, h_drop = "
            f"{BASE['drop']:g} m, D = {BASE['D']:g} m = {BASE['D'] / h:.0f} cells): the density, "
            "the drop height and the diameter one at a time. " if cfg["creep"] else
            "Quick version (`--quick`): a smaller bed and only the density pair, so only the "
            "density exponent is fitted (H^(1/3) held). ")
         + "The bands (exponents +-0.15, stopping time 2-4 d/v0) were fixed before the first "
         "run.\n",
         "![sphere impact](uehara2003_impact.png)\n",
         "| seed | rho_b/rho_max | h_drop [m] | D [m] (cells) | v0 [m/s] | d [m] | d/D | H [m] | "
         "t_stop [s] | t_stop v0/d | crater diameter [m] | end: d [m], sphere off axis [m] |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(res, key=lambda r: (r["drop"] != BASE["drop"], r["D"] != BASE["D"],
                                        r["ratio"], r["drop"], r["D"], r.get("seed", 0))):
        ts = r["t_stop"]
        L.append(f"| {r.get('seed', 0)} | {r['ratio']:g} | {r['drop']:g} | {r['D']:g} ({r['D'] / h:.0f}) | "
                 f"{r['v0']:.2f} | {r['d']:.4f} | {r['d'] / r['D']:.2f} | {r['H']:.3f} | "
                 f"{fmt(ts)} | {fmt(ts * r['v0'] / r['d']) if ts else '-'} | "
                 f"{r['crater_D']:.3f} | {r['d_end']:.4f}, {r['offset']:.4f}"
                 + (f" ({r['bad']})" if r['bad'] else "")
                 + (f" (through the floor: bottom at {r['lowest_bottom']:.4f} m)" if r["through_floor"] else "") + (" (not stopped)" if not r["stopped"] else "")
                 + " |")
    fr = ", ".join(f"{k} {fmt(f[k], 3)}" for k in ("ratio", "D", "H") if f[k] is not None)
    fr += " (H held at 1/3: the drop height was not varied)" if f["H_held"] else ""
    L.append(f"\nJoint fit of log d: exponents {fr} (Uehara: 0.5, 0.667, 0.333), rms residual "
             f"{fmt(f['rms'], 2)} in log d. Prefactor with rho_g = rho_max / {PACKING} "
             f"(grains at packing fraction {PACKING}): {c_model:.3f}; Uehara's 0.14/mu with "
             f"mu = tan {FRICTION_ANGLE:.1f} deg: {c_ref:.3f}."
             + (f" At a fixed number of cells per diameter the model's scale invariance makes "
                f"the D exponent 1 minus the H exponent: {1 - f['H']:.2f} (Uehara 2/3)."
                if f["H"] is not None else "") + "\n")
    L += _findings(res, h)
    L += list(notes)
    if conv:
        L.append("- Resolution, same physics (rho_b/rho_max = {:g}, h_drop = {:g} m, D = {:g} m, "
                 "bed {:g} m wide and {:g} m deep): d = {} mm at D = {} cells (h = {} m). "
                 "Single runs (seed 0): within the seed scatter for 6 and 8 cells, far "
                 "deeper for 4 cells.".format(
                     BASE["ratio"], BASE["drop"], BASE["D"], cfg["resolution"]["width"], cfg["resolution"]["bed"],
                     " / ".join(f"{r['d'] * 1000:.1f}" for r in conv),
                     " / ".join(f"{r['D'] / r['h']:.0f}" for r in conv),
                     " / ".join(f"{r['h']:g}" for r in conv)))
    L.append("")
    L.append(
        "What the comparison means:\n\n"
        "- Sources: the exponents 1/2, 2/3, 1/3 and d ~ (rho_b^(3/2) D^2 H)^(1/3) are in the "
        "abstracts of Uehara et al. 2003 (PRL 90, 194301) and "
        "Ambroso et al. 2005 (PRE 71, 051305, arXiv cond-mat/0411231: \"penetration depth is "
        "proportional to the 1/2 power of sphere density, the 2/3 power of sphere diameter, and "
        "the 1/3 power of total drop distance\"); the stopping time \"a factor of three longer "
        "than d/v0\" is Ambroso, Kamien & Durian 2005 (PRE 72, 041305, arXiv cond-mat/0503454; "
        "abstracts as listed at http://arxiver.lazybrains.com/author/518563). "
        "The prefactor 0.14/mu (mu = tan of the repose angle, rho_g the grains' density; here mu "
        "is the cone's own coefficient sqrt(3/2) alpha, the arrest angle's tangent, which is "
        "what `friction_angle` sets; the model's round 3D piles stand steeper, 35-36 deg at "
        "alpha = 0.5, validation.repose) is "
        "quoted from REFERENCES.md; it was not found in a source reachable here, so its row is "
        "for information only, as is the choice rho_g = rho_max / 0.6.\n"
        "- The experiments used loose, uncompacted beds (packing about 0.59); here the bed is at "
        "rho_max and cannot compact, so a shallower d is expected. The model has no rate "
        "dependence (no mu(I)): the stopping force is friction and the pressure needed to move "
        "sand out of the way, so any H dependence comes from the inertia of the displaced sand.\n"
        f"- Resolution: the sphere is {BASE['D'] / h:.0f} cells across at the base point "
        + (f"({min(r['D'] for r in res) / h:.0f} to {max(r['D'] for r in res) / h:.0f} in the "
           "diameter sweep) " if len({r['D'] for r in res}) > 1 else "")
        + "and d is a few cells, so one cell of d is 15-30% of it. A sphere 3 cells across "
        "(tried at h = 0.02 m while the case was set up, rho_b/rho_max = 4 and 8) sank through "
        "an 8-cell bed to the floor and 0.4-0.6 cell into it. "
        "The D exponent at fixed h mixes the physical D dependence with the resolution of the "
        "sphere; by the model's scale invariance (validation.invariance) d/D depends only on "
        "rho_b/rho_max, H/D and alpha at a fixed number of cells per D, so the D exponent "
        "at fixed resolution is 1 minus the H exponent.\n"
        f"- The bed is {cfg['width'] / h:.0f} cells ({cfg['width'] / BASE['D']:.1f} base diameters) "
        "wide: the crater rim reaches close to the walls for the larger impacts, so the crater "
        "diameter is a rough, wall-limited measure (information only).\n"
        "- After the stop (speed below 5% of v0) the base run goes on 0.4 s: the creep rows give "
        "how far the sphere still sinks, over the whole 0.4 s (it takes in the end of the "
        "deceleration) and over its second half. Sampled every 5 ms, as here, it sank on at "
        "4-5 mm/s until the faces normal to gravity went fully upwind at a share of the gravity "
        "kick (docs/method.md, Known limitations; coupling.GRAVITY_KICK_SHARE); d is taken at "
        "the stop.\n")
    return "\n".join(L)
