"""The measured calibrations of the material: the box yield set's pile angle against alpha
(``PILE_ANGLE_TABLE`` in 2D, ``PILE_ANGLE_TABLE_3D`` in 3D, per flip_ratio) and their inverse
``alpha_for_pile_angle``, which ``config.Material.alpha_for_pile_angle`` (the scene's
``[material] friction_angle`` with ``yield = "box"``) asks. Measured data, not a theory:
docs/validation/README.md, "friction_angle calibration"."""
from __future__ import annotations

import numpy as np


class CalibrationRangeError(ValueError):
    """A request outside a measured calibration (``alpha_for_pile_angle``); its message
    names the scene key, and ``scene`` reports it as a ``SceneError``."""


def alpha_for_pile_angle(angle_deg: float, flip_ratio: float, dim: int = 2) -> float:
    """alpha that gives a pile of slope ``angle_deg`` [deg] in a ``dim``-D domain: a measured
    calibration, not a theory (docs/validation/README.md, "friction_angle calibration").
    ``dim = 2`` inverts ``PILE_ANGLE_TABLE``, ``dim = 3`` ``PILE_ANGLE_TABLE_3D`` (measured
    on 3D piles: near the 2D angle on average, but not round; see that table).

    Measured on 2D released piles (validation/scenes/repose_2d.toml: a 0.4 m x 0.15 m block,
    h = 0.01 m, 2 x 2 particles per cell, jitter seeds 0-2, default solver settings otherwise,
    commit d518948: the converged density correction, density_passes = 4 with relaxation):
    the mean flank slope once the pile has settled, or 3 s after the release
    where it has not (flip_ratio >= 0.8 piles keep relaxing: about 1-3 deg steeper at 1 s,
    several deg flatter by 6 s). ``PILE_ANGLE_TABLE`` holds the means per flip_ratio; the
    inverse is linear in alpha between its nodes and linear in flip_ratio between the rows
    (flip_ratio above 0.95 uses the 0.95 row, uncalibrated). The mean of three seeds lands
    within +-2.5 deg of the request (validation: friction_angle case); the seeds of one
    node span at most 1.2 deg (before sliver steps at frame boundaries were removed they
    spanned up to 6 deg, and the piles came out up to 6 deg flatter).

    Why it is not a formula: the method text's cone gives tan(angle) = sqrt(3/2) alpha and
    the implemented box |s_ij| <= alpha p gives tan(angle) = alpha / (1 - alpha) for a static
    slope, but flowing sand stops much flatter (piles come out near tan(angle) = alpha and
    level off at 24-31 deg however large alpha is; see docs/method.md, limitations). Angles
    above the table's last entry (2D: 30.2 deg with the default flip_ratio 0.95, 30.7 deg
    with PIC; 3D: 28.7 and 29.7 deg) cannot be reached and raise a
    ``CalibrationRangeError`` naming the key and the limit of that dimension (the scene
    parser reports it as a ``SceneError``).
    """
    if dim not in (2, 3):
        raise ValueError(f"dim = {dim!r}: must be 2 or 3")
    table = PILE_ANGLE_TABLE if dim == 2 else PILE_ANGLE_TABLE_3D
    rows = sorted(table)
    f = min(max(float(flip_ratio), rows[0]), rows[-1])
    k = max(i for i, r in enumerate(rows) if r <= f)
    w = 0.0 if k == len(rows) - 1 else (f - rows[k]) / (rows[k + 1] - rows[k])
    lo, hi = table[rows[k]], table[rows[min(k + 1, len(rows) - 1)]]
    # blend the two rows' angle(alpha) curves on the union of their alpha nodes
    alphas = np.union1d([a for a, _ in lo], [a for a, _ in hi])
    curve = ((1 - w) * np.interp(alphas, *zip(*lo)) + w * np.interp(alphas, *zip(*hi)))
    # a row that ends at a smaller alpha is flat beyond it: invert up to the first maximum
    top = int(np.argmax(curve))
    alphas, curve = alphas[:top + 1], curve[:top + 1]
    angle = float(angle_deg)
    if not 0.0 <= angle <= curve[-1]:
        raise CalibrationRangeError(
            f"[material] friction_angle = {angle_deg:g}: sandflow piles reach at most "
            f"{curve[-1]:.1f} deg in {dim}D with flip_ratio {flip_ratio:g} (measured "
            f"calibration, docs/validation/README.md); give an angle in [0, {curve[-1]:.1f}] "
            f"or set alpha")
    return float(np.interp(angle, curve, alphas))


PILE_ANGLE_TABLE = {
    # flip_ratio: (alpha, mean pile angle [deg]) nodes, from validation/friction_angle.py at
    # commit d518948 (the converged density correction: density_passes = 4, relaxation 2; box
    # yield set; `python -m validation.run_all --only friction_angle`), 3 jitter seeds per alpha
    # in (0.2, 0.3, 0.4, 0.45, 0.5, 0.6), built by friction_angle.table_from; FLIP 0.8 pools 0.5
    # and 0.6 (0.55). Seed ranges [deg] below. The table measured at e06fa5c (single-pass
    # density correction) was up to 2.3 deg flatter (FLIP 0.8 at alpha 0.6: 28.06 against 30.39
    # here; FLIP 0.95 at alpha 0.4: 23.72 against 25.79).
    0.0: ((0.0, 0.0), (0.2, 8.49), (0.3, 18.65), (0.4, 25.46), (0.45, 28.48), (0.5, 30.44),
          (0.6, 30.69)),
    # 8.4-8.5, 18.6-18.7, 25.4-25.5, 28.3-28.7, 30.4-30.5, 30.6-30.8
    0.5: ((0.0, 0.0), (0.2, 7.62), (0.3, 17.66), (0.4, 25.08), (0.45, 28.14), (0.5, 29.61),
          (0.6, 30.82)),
    # 7.6-7.6, 17.6-17.7, 25.0-25.1, 28.1-28.3, 29.5-29.7, 30.7-30.9
    0.8: ((0.0, 0.0), (0.2, 6.61), (0.3, 16.34), (0.4, 25.71), (0.45, 28.13), (0.55, 30.39)),
    # 6.6-6.7, 16.2-16.5, 25.0-26.2, 27.9-28.5, 30.4-30.6, 30.1-30.5
    0.95: ((0.0, 0.0), (0.2, 5.56), (0.3, 14.58), (0.4, 25.79), (0.45, 28.52), (0.5, 29.97),
           (0.6, 30.17)),
    # 5.5-5.6, 14.5-14.7, 25.7-25.8, 28.4-28.7, 29.8-30.1, 29.9-30.5
}
"""Measured 2D pile angle vs alpha per flip_ratio (see ``alpha_for_pile_angle``). Above
alpha = 0.6 the angle barely rises (commit 6a7d848, PIC: 29.0 / 30.7 / 30.6 deg at alpha = 0.7 /
0.85 / 1.0 with seed ranges of up to 7 deg), so the table stops there."""


PILE_ANGLE_TABLE_3D = {
    # flip_ratio: (alpha, mean 3D pile angle [deg]) nodes, from validation/friction_angle.py (3D
    # part) at commit d518948 (the converged density correction; see PILE_ANGLE_TABLE; same
    # command): jitter seeds 0-2 per alpha in (0.2, 0.25, 0.3, 0.4, 0.5, 0.6); the angle of a
    # run is the mean of its slopes along the grid axes and along the diagonals. alpha = 0.2 is
    # measured on a 1.2 m floor (PIC and FLIP), FLIP 0.25 on a 1.2 m one too: on the 0.8 m floor
    # their deposit reaches the walls (friction_angle.wall_confined). No node is pooled (at
    # e06fa5c PIC pooled 0.5 and 0.6); that table differed from this one by at most 1.2 deg (FLIP
    # 0.95 at alpha 0.4: 20.9 against 22.06 here). 0.25 was added after the check of
    # friction_angle = 15 with PIC between 0.2 and 0.3 gave 17.9 deg (alpha 0.2805).
    0.0: ((0.0, 0.0), (0.2, 10.83), (0.25, 15.71), (0.3, 19.78), (0.4, 26.95), (0.5, 29.05),
          (0.6, 29.72)),
    # seed ranges [deg]: 10.8-10.9, 15.7-15.8, 19.7-19.8, 26.9-27.1, 28.9-29.2, 29.6-29.8
    0.95: ((0.0, 0.0), (0.2, 6.79), (0.25, 10.69), (0.3, 14.46), (0.4, 22.06), (0.5, 26.87),
           (0.6, 28.65)),
    # 6.7-6.8, 10.7-10.7, 14.4-14.5, 22.0-22.1, 26.7-27.0, 28.5-28.8
}
"""Measured 3D pile angle vs alpha per flip_ratio (see ``alpha_for_pile_angle``, which
uses it for ``dim = 3``). Released 3D piles: validation/scenes/repose_3d.toml, a 0.32 m x 0.32 m
x 0.16 m block on a 0.8 m x 0.8 m floor, h = 0.02 m (8 cells high: read +-2 deg), 2 x 2 x 2
particles per cell, settled or stopped at 3 s as in 2D (most 3D piles, PIC too, still move at
3 s). Only the rows 0 (PIC) and the default 0.95 are measured; another flip_ratio is
interpolated between them.

The angle is the mean of the flank slopes along the grid axes and along the diagonals, not the
axes alone: the box friction set is anisotropic, so a 3D pile is not round (axes steeper than
diagonals by up to 5 deg at alpha = 0.5 with PIC, flatter by up to 4 deg at alpha = 0.2-0.3
with FLIP 0.95), and a pile the user sets up at any orientation, or round, has flanks facing every
way; the direction average is the slope such a pile has on average, with either extreme within a
few degrees. At the same alpha these means lay within +-2.5 deg of the 2D table (the 2D
calibration's scatter) at every node but one when measured at friction_tol = 1e-5: FLIP 0.95
at alpha = 0.6, 20.4 against 24.8 deg (two of three seeds flattened to 17.8 and 18.6 deg; at
1e-4 the seeds of that node range over 18.2-25.0 deg). With FLIP 0.95 at alpha >= 0.45 single 3D piles
are erratic: the same seed at commit 4446417 (solver changes since then are rounding-level for
sand alone) gave 22.6 instead of 17.8 deg at alpha = 0.6, and 20.3 instead of 16.5 deg at
alpha = 0.449; elsewhere the two commits agree within 1 deg. So FLIP requests above about 19 deg
in 3D are the least certain part of the table. Measured again at d518948 (the converged density
correction, the table above): the seeds of every node span at most 0.3 deg, FLIP 0.95 at
alpha >= 0.45 included, and the means lie within +-2.5 deg of the 2D table at 10 of 12 nodes;
FLIP 0.95 at alpha = 0.4 and 0.5 stand 3.7 and 3.1 deg below it (the 2D FLIP row rose more
with the new correction than the 3D one)."""
