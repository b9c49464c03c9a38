"""The pile angle's convergence in the cell size, and what in a 3D pile is the grid's (issue 13).

The repose case measures at h = 1 cm (2D) and 2 cm (3D), where the released block is 15 and 8
cells tall and the poured heap about 10. Here the same scenes are refined:

- **2D release** (``repose.release``: the 0.4 m x 0.15 m block of validation/scenes/repose_2d.toml,
  PIC, seed 0, cone) at alpha ALPHAS for h = HS (15, 30 and 60 cells up the block).
- **2D pour** (``repose.pour``, PIC, cone) at POUR_ALPHAS for h = POUR_HS.
- **3D block, turned** (h = 0.02, cone, PIC, alpha TURN_ALPHA = friction_angle 40 deg): the
  square block of repose_3d.toml, and the same block turned by 45 deg (a diamond of equal area).
  A square block's slopes differ along its face normals and towards its corners for reasons of
  shape alone; turning it swaps which of those lies along the grid axes. With the four slopes
  (face / corner, along an axis / a diagonal) the difference splits into a part that follows the
  block (face minus corner) and a part that follows the grid (axis minus diagonal).

The checks: at the finest h the release and the pour lie in the cone's band [atan(mu), asin(mu)]
(``repose.band``); the grid's part of the 3D difference is under 2 deg. Rows at coarser h are for
information.
"""
from __future__ import annotations

import math

import numpy as np

from . import repose
from sandflow.measures import axis_and_diagonal_fits, column_heights

from .common import scene, simulate
from .framework import run_record
from sandflow.simulation import build
from sandflow.solver.state import State

CASE = "repose_resolution"
SECTION = "the-pile-angles-convergence-in-the-cell-size"
ALPHAS = (0.3, 0.5, 0.7, 1.0)
HS = (0.01, 0.005, 0.0025)
POUR_ALPHAS = (0.3, 0.5)
POUR_HS = (0.01, 0.005)
TURN_ALPHA = 0.685          # friction_angle = 40 deg with the cone (mu = tan 40 deg)
GRID_PART_DEG = 2.0


def turned_block(ctx, alpha, shape, h=0.02):
    """3D release of the repose_3d block ("square": faces along the axes; "diamond": the same
    area turned by 45 deg); slopes along the axes and the diagonals (as ``repose.release_3d``)."""
    label = f"3D block {shape} cone alpha={alpha} h={h}"
    params = {"alpha": alpha, "shape": shape, "h": h, "v": 1}

    def fn():
        sc = scene("repose_3d", [f"material.alpha={alpha}", "solver.flip_ratio=0",
                                 "material.yield=cone", f"domain.cell_size={h}",
                                 "sand.1.min=[0.1, 0.1, 0.0]", "sand.1.max=[0.7, 0.7, 0.16]"])
        model, state = build(sc)
        c, half = sc.size[0] / 2, 0.16
        dx, dy = state.x[:, 0] - c, state.x[:, 1] - c
        if shape == "square":
            keep = (np.abs(dx) <= half) & (np.abs(dy) <= half)
        else:
            keep = np.abs(dx) + np.abs(dy) <= half * math.sqrt(2)
        state = State(x=np.ascontiguousarray(state.x[keep]), v=np.ascontiguousarray(state.v[keep]),
                      m=state.m[keep].copy())
        r = simulate(sc, sample_dt=0.05, settle_speed=repose.SETTLE_SPEED, settle_time=0.3,
                     min_time=0.5, model_state=(model, state))
        fits = axis_and_diagonal_fits(column_heights(r.model, r.state), r.model.grid.cell_size)
        axes = [fits["x"]["mean"], fits["y"]["mean"]]
        diagonals = [fits["diagonal"]["mean"], fits["anti-diagonal"]["mean"]]
        return {"axes": float(np.nanmean(axes)), "diagonals": float(np.nanmean(diagonals)),
                "t_end": float(r.state.t), "_runs": [run_record(CASE, label, r)]}

    return ctx.measure(CASE, label, params, fn)


def run(ctx):
    alphas = (0.5, 0.7) if ctx.quick else ALPHAS
    hs = HS[:2] if ctx.quick else HS
    rel = {(a, h): repose.release(ctx, a, 0.0, h=h, yield_set="cone") for a in alphas for h in hs}
    pours = {} if ctx.quick else {(a, h): repose.pour(ctx, a, 0.0, h=h, yield_set="cone")
                                  for a in POUR_ALPHAS for h in POUR_HS}
    turn = {} if ctx.quick else {s: turned_block(ctx, TURN_ALPHA, s) for s in ("square", "diamond")}
    _rows(ctx, rel, pours, turn, alphas, hs)
    _plot(ctx, rel, pours, alphas, hs)
    ctx.sections[CASE] = _section(rel, pours, turn, alphas, hs)
    ctx.summary.append(_summary(rel, pours, turn, alphas, hs))


def _where(v, a):
    lo, hi = repose.band(a)
    return "in the band" if lo <= v <= hi else (
        f"{v - lo:+.1f} deg below atan(mu)" if v < lo else f"{v - hi:+.1f} deg above asin(mu)")


def _band_row(ctx, what, a, h, got, finest, note=""):
    lo, hi = repose.band(a)
    mu = math.sqrt(1.5) * a
    ctx.row(case=CASE, quantity=f"{what}, alpha = {a} (mu = {mu:.2f}), h = {h * 100:g} cm",
            reference=f"cone band [atan(mu), asin(mu)] = [{lo:.1f}, {hi:.1f}] deg",
            ref_value=lo, value=got, unit="deg",
            tolerance="inside the band" if finest else "info (coarser h)",
            status=("pass" if lo <= got <= hi else "fail") if finest else "info",
            error=_where(got, a) + note, section=SECTION)


def _turn_parts(turn):
    sq, di = turn["square"], turn["diamond"]
    # square: faces along the axes, corners along the diagonals; diamond: the other way round
    face_axis, corner_diag = sq["axes"], sq["diagonals"]
    corner_axis, face_diag = di["axes"], di["diagonals"]
    block = ((face_axis - corner_axis) + (face_diag - corner_diag)) / 2
    grid = ((face_axis - face_diag) + (corner_axis - corner_diag)) / 2
    return block, grid


def _rows(ctx, rel, pours, turn, alphas, hs):
    for a in alphas:
        for h in hs:
            r = rel[(a, h)]
            note = "" if r["settled"] else "; not settled at 3 s"
            _band_row(ctx, "released pile (PIC, seed 0)", a, h, r["angle"], h == hs[-1], note)
    for (a, h), p in sorted(pours.items()):
        _band_row(ctx, "poured pile (PIC)", a, h, p["angle"], h == POUR_HS[-1])
    if turn:
        block, grid = _turn_parts(turn)
        sq, di = turn["square"], turn["diamond"]
        ctx.row(case=CASE, quantity=f"3D block (h = 2 cm, cone, alpha = {TURN_ALPHA}): slope "
                                    "along an axis minus along a diagonal, the block's own "
                                    "orientation averaged out",
                reference="an isotropic discretisation: 0", ref_value=0.0, value=grid,
                unit="deg", tolerance=f"+-{GRID_PART_DEG} deg",
                status="pass" if abs(grid) <= GRID_PART_DEG else "fail",
                error=(f"{grid:+.1f} deg (square: axes {sq['axes']:.1f}, diagonals "
                       f"{sq['diagonals']:.1f}; turned: axes {di['axes']:.1f}, diagonals "
                       f"{di['diagonals']:.1f}); face minus corner {block:+.1f} deg"),
                section=SECTION)


def _plot(ctx, rel, pours, alphas, hs):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(alphas), figsize=(3.2 * len(alphas), 3.2), sharey=False)
    for ax, a in zip(np.atleast_1d(axes), alphas):
        lo, hi = repose.band(a)
        ax.axhspan(lo, min(hi, 80), color="tab:blue", alpha=0.15, label="cone band")
        cells = [0.15 / h for h in hs]
        ax.plot(cells, [rel[(a, h)]["angle"] for h in hs], "o-", color="k", label="release")
        if any((a, h) in pours for h in POUR_HS):
            ax.plot([0.15 / h for h in POUR_HS if (a, h) in pours],
                    [pours[(a, h)]["angle"] for h in POUR_HS if (a, h) in pours], "s--",
                    color="tab:orange", label="pour")
        ax.set_xscale("log")
        ax.set_xticks(cells, [f"{c:.0f}" for c in cells])
        ax.set_xlabel("cells up the released block (0.15 m / h)")
        ax.set_title(f"alpha = {a} (mu = {math.sqrt(1.5) * a:.2f})", fontsize=9)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("pile angle [deg]")
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.suptitle("2D pile angle against the cell size (cone, PIC, seed 0)", fontsize=10)
    fig.tight_layout()
    ctx.save_figure(fig, "repose_resolution.png")


def _section(rel, pours, turn, alphas, hs):
    L = ["## The pile angle's convergence in the cell size\n",
         "`validation/repose_resolution.py`. " + __doc__.split("\n\n", 1)[1].split("\n\nThe checks")[0]
         .replace("\n", " ") + "\n",
         "| alpha | mu | cone band [deg] | " + " | ".join(f"release, h = {h * 100:g} cm" for h in hs)
         + " | " + " | ".join(f"pour, h = {h * 100:g} cm" for h in POUR_HS) + " |",
         "|---|---|---|" + "---|" * (len(hs) + len(POUR_HS))]
    for a in alphas:
        lo, hi = repose.band(a)
        cells = [f"{rel[(a, h)]['angle']:.1f}" + ("" if rel[(a, h)]["settled"] else " (moving)")
                 for h in hs]
        cells += [f"{pours[(a, h)]['angle']:.1f}" if (a, h) in pours else "-" for h in POUR_HS]
        L.append(f"| {a} | {math.sqrt(1.5) * a:.2f} | {lo:.1f} - {hi:.1f} | " + " | ".join(cells)
                 + " |")
    L.append("\n![pile angle against the cell size](repose_resolution.png)\n")
    if turn:
        block, grid = _turn_parts(turn)
        sq, di = turn["square"], turn["diamond"]
        L.append(f"3D block, alpha = {TURN_ALPHA}, h = 2 cm: square (faces along the axes) axes "
                 f"{sq['axes']:.1f} / diagonals {sq['diagonals']:.1f} deg; turned by 45 deg "
                 f"(faces along the diagonals) axes {di['axes']:.1f} / diagonals "
                 f"{di['diagonals']:.1f} deg. Face minus corner (the block's shape): "
                 f"{block:+.1f} deg; axis minus diagonal (the grid): {grid:+.1f} deg.\n")
    return "\n".join(L) + "\n"


def _summary(rel, pours, turn, alphas, hs):
    fine = hs[-1]
    parts = [f"alpha = {a}: " + " / ".join(f"{rel[(a, h)]['angle']:.1f}" for h in hs)
             for a in alphas]
    t = (f"**Pile angle against the cell size (cone, PIC):** released 2D piles at h = "
         + " / ".join(f"{h * 100:g}" for h in hs) + " cm: " + "; ".join(parts) + " deg; at h = "
         f"{fine * 100:g} cm {sum(repose.band(a)[0] <= rel[(a, fine)]['angle'] <= repose.band(a)[1] for a in alphas)}"
         f" of {len(alphas)} lie in the cone's band.")
    if pours:
        t += (" Poured: " + "; ".join(f"alpha = {a}: " + " / ".join(
            f"{pours[(a, h)]['angle']:.1f}" for h in POUR_HS) for a in POUR_ALPHAS)
            + f" deg at h = " + " / ".join(f"{h * 100:g}" for h in POUR_HS) + " cm.")
    if turn:
        block, grid = _turn_parts(turn)
        t += (f" 3D block at alpha = {TURN_ALPHA}, h = 2 cm: of the axes-diagonals difference "
              f"{grid:+.1f} deg follows the grid and {block:+.1f} deg the block's faces.")
    return t
