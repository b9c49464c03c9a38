"""The grid's fields at the end of a step, at the cell centres and at the grains (diagnostics
of ``[output] fields`` and ``[output] grid``; docs/output-format.md). Nothing here changes the
state: they are read from it after the step.

- pressure p [Pa]: the cell pressures the step's pressure QP ended with (``State.pressure``);
- phi [-]: the volume fraction of the particles where the step left them (a fresh splat);
- stress s [Pa]: the step's deviatoric stress (``State.stress``), the diagonal s_ii at the cell
  centres and each off-diagonal s_ab the mean of its 4 edge values around the centre;
- velocity [m/s] at the cell centres: the particles' momentum over their mass, splatted to the
  faces, summed over the two faces of each axis (0 in empty cells);
- at the grains: p, phi and s interpolated (multilinear, ``transfer.gather``) from the cell
  centres, and the yield ratio sqrt(J2) / (mu p) = ||s||_F / (sqrt(3) alpha p) from the grain's
  own s and p (1: on the yield surface, i.e. flowing; 0 where mu p = 0).
"""
from __future__ import annotations

import numpy as np

from . import transfer
from .grid import take


def cell_stress(model, state) -> np.ndarray:
    """(d, d, *cells) deviatoric stress at the cell centres [Pa] (0 before the first step)."""
    grid = model.grid
    d = grid.dim
    out = np.zeros((d, d, *grid.shape))
    stress = model.whole(state.stress, model.friction_kind)
    if stress is None:
        return out
    s_diag, s_off = model.friction.stresses(stress)
    for a in range(d):
        out[a, a] = s_diag[a]
    for (a, b), edge in zip(grid.edge_pairs, s_off):
        lo_a, hi_a = take(edge, a, 0, -1), take(edge, a, 1, None)
        mean = 0.25 * (take(lo_a, b, 0, -1) + take(lo_a, b, 1, None)
                       + take(hi_a, b, 0, -1) + take(hi_a, b, 1, None))
        out[a, b] = out[b, a] = mean
    return out


def cell_fields(model, state) -> dict:
    """The cell-centred fields of the module docstring: pressure (*cells), phi (*cells), stress
    (d, d, *cells), velocity (d, *cells)."""
    grid = model.grid
    unit = model.material.density * grid.cell_volume
    cell_mass, face_mass, face_momentum = transfer.splat(grid, state.x, state.m, state.v)
    phi = cell_mass / unit
    phi[model.mask.solid] = 0.0
    pressure = model.whole(state.pressure, "pressure")
    if pressure is None:
        p = np.zeros(grid.shape)
    else:
        p = np.array(model.pressure.unpack(pressure)[0], float)
    vel = np.zeros((grid.dim, *grid.shape))
    for a in range(grid.dim):
        mass = take(face_mass[a], a, 0, -1) + take(face_mass[a], a, 1, None)
        mom = take(face_momentum[a], a, 0, -1) + take(face_momentum[a], a, 1, None)
        vel[a] = np.divide(mom, mass, out=np.zeros_like(mom), where=mass > 0)
    return {"pressure": p, "phi": phi, "stress": cell_stress(model, state), "velocity": vel}


def grain_fields(model, state, names, cells: dict | None = None) -> dict:
    """name -> per-grain array for ``names`` among pressure (N,), phi (N,), stress (N, d, d),
    yield_ratio (N,), interpolated from ``cells`` (``cell_fields``; computed if None)."""
    names = set(names)
    if not names:
        return {}
    cells = cell_fields(model, state) if cells is None else cells
    d = model.grid.dim
    stack = [cells["pressure"], cells["phi"]] + [cells["stress"][a, b]
                                                 for a in range(d) for b in range(d)]
    at = transfer.gather(model.grid, np.ascontiguousarray(state.x, float), stack)
    p, phi, s = at[:, 0], at[:, 1], at[:, 2:].reshape(-1, d, d)
    out = {}
    if "pressure" in names:
        out["pressure"] = p
    if "phi" in names:
        out["phi"] = phi
    if "stress" in names:
        out["stress"] = s
    if "yield_ratio" in names:
        bound = np.sqrt(3.0) * model.material.alpha * p
        norm = np.sqrt((s * s).sum(axis=(1, 2)))
        out["yield_ratio"] = np.divide(norm, bound, out=np.zeros_like(norm), where=bound > 0)
    return out
