"""What the model predicts for the slope of a pile: infinite-slope analysis of the yield sets.

Notation (2D, plane): Cauchy stress sigma = -p I + s, s traceless, s_xx = -s_yy = u, s_xy = w,
x horizontal, y up. A slope of angle beta descends along +x; t = (cos b, -sin b) points
downhill, n = (sin b, cos b) is the outward surface normal. For the deviatoric stress

    s_tn = u sin 2b + w cos 2b,        s_nn = -u cos 2b + w sin 2b.

Infinite slope (material at normal depth z, weight gamma per unit volume): equilibrium of the
slab above a slope-parallel plane gives sigma_tn = gamma z sin b, sigma_nn = -gamma z cos b;
the along-slope normal stress sigma_tt is not fixed by equilibrium (one free parameter).

Yield sets, normalised by p:
- ``cone``: the method text's Drucker-Prager set ||s||_F <= sqrt(3) alpha p. In 2D
  ||s||_F = sqrt(2 (u^2 + w^2)), so it is the disc sqrt(u^2 + w^2) <= eta p, eta = sqrt(3/2) alpha.
- ``box``: what sandflow implements, |u| <= alpha p and |w| <= alpha p (a square in (u, w);
  radius alpha along the axes, sqrt(2) alpha at the corners).

Two angles for each set:
- static (lower-bound theorem): the largest beta for which some stress field (some sigma_tt)
  satisfies equilibrium inside the yield set. A slope steeper than this cannot stand.
  disc: sin b = eta.   box: tan b = alpha / (1 - alpha), the square's corner (both bounds
  active), or cos 2b = -alpha (|u| <= alpha p with the horizontal stress unbounded) if that is
  smaller (alpha > 0.72).
- flowing layer (arrest): a layer in simple shear down the slope (D_tn > 0, D_tt = D_nn = 0)
  takes the maximum-dissipation stress, the point of the yield set that maximises s : D, i.e.
  maximises s_tn; it decelerates (and the pile stops growing flatter) when that stress exceeds
  the gravitational shear. disc: s = eta p along D, s_nn = 0, so tan b = eta (the mu(I)
  literature's tan b = mu). box: the corner u = alpha p, w = alpha p sgn(cos 2b). Normal
  balance -p + s_nn = -gamma z cos b fixes p, and the arrest condition s_tn >= gamma z sin b is
  at equality, with T = tan b,
      beta < 45 deg:  tan b = alpha (sin 2b + cos 2b) / (1 - alpha (sin 2b - cos 2b))
                      <=>  (1 + T^2) ((1 - alpha) T - alpha) = 0,  T = alpha / (1 - alpha);
      beta > 45 deg:  tan b = alpha (sin 2b - cos 2b) / (1 + alpha (sin 2b + cos 2b))
                      <=>  (1 + T^2) ((1 - alpha) T + alpha) = 0,  no root with T > 0.
  A flowing layer steeper than 45 deg never stops whatever alpha, so beta = 45 deg for every
  alpha >= 1/2 (at 45 deg the shear maps onto u alone, and u = alpha p suffices).
- grid-aligned Coulomb (only w acts, u = 0): |sigma_xy| <= alpha p on horizontal planes gives
  exactly tan b = alpha (static and flowing alike); listed because the measurements follow it.

Everything here is checked numerically against brute force in ``check()``.
"""
from __future__ import annotations

import math

import numpy as np


def eta(alpha: float) -> float:
    """Drucker-Prager coefficient sqrt(J2) <= eta p of the method text's criterion."""
    return math.sqrt(1.5) * alpha


def cone_static(alpha: float) -> float:
    e = eta(alpha)
    return 90.0 if e >= 1 else math.degrees(math.asin(e))


def cone_flowing(alpha: float) -> float:
    return math.degrees(math.atan(eta(alpha)))


def box_static(alpha: float) -> float:
    if alpha >= 1:
        return 90.0
    return min(math.degrees(math.atan(alpha / (1 - alpha))), 0.5 * math.degrees(math.acos(-alpha)))


def box_flowing(alpha: float) -> float:
    return 45.0 if alpha >= 0.5 else math.degrees(math.atan(alpha / (1 - alpha)))


def coulomb_axis(alpha: float) -> float:
    return math.degrees(math.atan(alpha))


def mapping_angle(alpha: float) -> float:
    """The angle the scene key friction_angle assumed for alpha until it became a measured
    calibration (calibration.PILE_ANGLE_TABLE): alpha = sqrt(2/3) tan(angle)."""
    return cone_flowing(alpha)


PREDICTIONS = {
    "box, flowing layer (arrest)": box_flowing,
    "box, static bound": box_static,
    "cone, flowing layer = old friction_angle mapping": cone_flowing,
    "cone, static bound": cone_static,
    "tan(beta) = alpha (grid-aligned Coulomb)": coulomb_axis,
}


# ---------------------------------------------------------------- brute-force checks

def _in_set(u, w, p, alpha, kind):
    if kind == "box":
        return abs(u) <= alpha * p * (1 + 1e-12) and abs(w) <= alpha * p * (1 + 1e-12)
    return math.hypot(u, w) <= eta(alpha) * p * (1 + 1e-12)


def _static_ok(beta, alpha, kind):
    """Is there a horizontal normal stress A (the free parameter) that puts the infinite-slope
    stress inside the yield set? Compressive stress [[A, B], [B, C]] with the traction on the
    slope plane equal to a unit vertical load: B = A tan b, C = 1/cos b + A tan^2 b. Per unit
    cos b: p = (k + 1)/2, u = (k cos 2b - 1)/2, w = (k sin 2b)/2 with k = A / cos b."""
    s2, c2 = math.sin(2 * beta), math.cos(2 * beta)
    if kind == "box":
        # |k c2 - 1| <= alpha (k + 1) and |k s2| <= alpha (k + 1): linear in k >= 0
        lo, hi = 0.0, math.inf
        for a_k, b in ((c2 - alpha, 1 + alpha), (-c2 - alpha, alpha - 1),
                       (s2 - alpha, alpha), (-s2 - alpha, alpha)):
            if abs(a_k) < 1e-15:
                if b < 0:
                    return False
            elif a_k > 0:
                hi = min(hi, b / a_k)
            else:
                lo = max(lo, b / a_k)
        return lo <= hi
    ks = np.concatenate([np.linspace(0.0, 50.0, 50001), np.geomspace(50.0, 1e6, 20001)])
    return bool(np.any(np.hypot(ks * c2 - 1, ks * s2) <= eta(alpha) * (ks + 1) * (1 + 1e-12)))


def _flowing_arrests(beta, alpha, kind):
    """Does the maximum-dissipation stress of down-slope simple shear exceed gravity's shear?"""
    s2, c2 = math.sin(2 * beta), math.cos(2 * beta)
    if kind == "box":
        u, w = 1.0, math.copysign(1.0, c2) if abs(c2) > 1e-15 else 0.0
        u, w = alpha * u, alpha * w          # per unit p
    else:
        u, w = eta(alpha) * s2, eta(alpha) * c2
    s_tn, s_nn = u * s2 + w * c2, -u * c2 + w * s2
    # sigma_nn = -p + p s_nn = -gamma z cos b  ->  p = gamma z cos b / (1 - s_nn)
    ratio = s_tn / (1 - s_nn)                # s_tn p / (gamma z cos b)
    return ratio >= math.tan(beta)


def _bisect(pred, lo=1e-4, hi=math.radians(89.9)):
    if not pred(lo):
        return 0.0
    if pred(hi):
        return 90.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if pred(mid) else (lo, mid)
    return math.degrees(lo)


def check(alphas=(0.2, 0.3, 0.5, 0.7, 0.9)) -> float:
    """Largest difference [deg] between the closed forms and brute force."""
    worst = 0.0
    for a in alphas:
        worst = max(worst,
                    abs(_bisect(lambda b: _static_ok(b, a, "box")) - box_static(a)),
                    abs(_bisect(lambda b: _static_ok(b, a, "cone")) - cone_static(a)),
                    abs(_bisect(lambda b: _flowing_arrests(b, a, "box")) - box_flowing(a)),
                    abs(_bisect(lambda b: _flowing_arrests(b, a, "cone")) - cone_flowing(a)))
    return worst


if __name__ == "__main__":
    print("largest difference closed form vs brute force [deg]:", check())
    for a in (0.2, 0.3, 0.5, 0.7, 1.0):
        print(a, {k: round(f(a), 2) for k, f in PREDICTIONS.items()})
