"""Matrix-free difference operators on the MAC grid and their adjoints.

All operators are *unit* differences (no 1/h): the solvers work in scaled variables
p_hat = p dt^2 / (rho_max h^2) and s_hat = s dt^2 / (rho_max h^2), in which the method text's
A1 = dt^2/rho_max D1^T D1 and A2 = dt^2/rho_max D2^T D2 become D1^T D1 and D2^T D2 with
integer stencils (see ``pressure`` and ``friction``).

D1 maps pressure unknowns to face gradients. The unknowns are the cell pressures p (shape of
the cells) and one wall pressure per wall face (stored in full face arrays, zero off walls):
    (D1 p)_f = p_right - p_left           on interior faces,
             = p_wall  - p_left           on wall faces whose solid side is +a,
             = p_right - p_wall           on wall faces whose solid side is -a,
             = 0                          elsewhere.
With walls=False the wall faces are left out (homogeneous Neumann: zero gradient, zero flux).

D2 maps stress components to the face vector div(s):
    (D2 s)_f (face normal to a) = sum_b  d_b s_ab,
with s_aa at cell centres (zero on solid and ghost cells) and s_ab (a != b) on edges.
"""
from __future__ import annotations

import numpy as np

from .grid import SolidMask, pad_axis, take


def grad(mask: SolidMask, p_cell: np.ndarray, p_wall: list[np.ndarray] | None = None,
         walls: bool = True) -> list[np.ndarray]:
    """D1: cell (and wall-face) pressures -> face gradients (unit difference)."""
    out = []
    for a in range(mask.grid.dim):
        padded = pad_axis(p_cell, a)
        left, right = take(padded, a, None, -1), take(padded, a, 1, None)
        g = np.where(mask.fluid_face[a], right - left, 0.0)
        if walls:
            g += np.where(mask.wall_plus[a], p_wall[a] - left, 0.0)
            g += np.where(mask.wall_minus[a], right - p_wall[a], 0.0)
        out.append(g)
    return out


def grad_adjoint(mask: SolidMask, g: list[np.ndarray], walls: bool = True):
    """D1^T: face field -> (cell field, wall-face fields). D1^T q = -div(q) on cells."""
    cell = np.zeros(mask.grid.shape)
    wall = []
    for a in range(mask.grid.dim):
        if walls:
            as_right = g[a] * (mask.fluid_face[a] | mask.wall_minus[a])
            as_left = g[a] * (mask.fluid_face[a] | mask.wall_plus[a])
            wall.append(g[a] * mask.wall_plus[a] - g[a] * mask.wall_minus[a])
        else:
            as_right = as_left = g[a] * mask.fluid_face[a]
        cell += take(as_right, a, None, -1) - take(as_left, a, 1, None)
    return (cell, wall) if walls else cell


def stress_div(mask: SolidMask, s_diag: np.ndarray, s_off: list[np.ndarray],
               masked: bool = True) -> list[np.ndarray]:
    """D2: stress components -> face vector div(s) (unit difference).

    s_diag: (d, *cells) diagonal entries s_aa; s_off: one edge array per pair in grid.edge_pairs.
    Output is zero on faces that are not open (``masked``; without, the differences on every
    face, as if all were open: ``forces``).
    """
    grid = mask.grid
    out = []
    for a in range(grid.dim):
        f = np.diff(pad_axis(s_diag[a], a), axis=a)
        for k, (i, j) in enumerate(grid.edge_pairs):
            if a == i:
                f = f + np.diff(s_off[k], axis=j)
            elif a == j:
                f = f + np.diff(s_off[k], axis=i)
        out.append(np.where(mask.open_face[a], f, 0.0) if masked else f)
    return out


def stress_div_adjoint(mask: SolidMask, f: list[np.ndarray]):
    """D2^T: face field -> (diagonal stress gradient (d, *cells), off-diagonal edge arrays)."""
    grid = mask.grid
    fm = [np.where(mask.open_face[a], f[a], 0.0) for a in range(grid.dim)]
    diag = np.stack([take(fm[a], a, None, -1) - take(fm[a], a, 1, None) for a in range(grid.dim)])
    off = []
    for i, j in grid.edge_pairs:
        # face i receives d_j s_ij, face j receives d_i s_ij
        off.append(-np.diff(pad_axis(fm[i], j), axis=j) - np.diff(pad_axis(fm[j], i), axis=i))
    return diag, off


def divergence(mask: SolidMask, q: list[np.ndarray]) -> np.ndarray:
    """Net outflow of a face flux from each cell (unit difference), including wall faces.

    Equals -(D1^T q) restricted to the cells.
    """
    return -grad_adjoint(mask, q)[0]
