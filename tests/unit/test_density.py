"""Density correction (method text eq. 5.14) next to rigid bodies."""
import numpy as np

from sandflow.bodies import RigidBody
from sandflow.coupling import Coupling
from sandflow.density import DensityCorrection, occupied
from sandflow.grid import Grid, SolidMask


def test_occupied_counts_the_body_and_tolerates_smeared_overlap():
    phi = np.array([0.2, 0.7, 1.2])
    assert np.allclose(occupied(phi, np.array([0.5, 0.5, 0.5])), [0.7, 1.0, 1.2])


def _overfull_row_against_a_disc():
    """2D, 12 x 10 cells of 0.1 m: a disc of radius 0.25 m at rest at (0.35, 0.5), sand smeared
    half a cell into it (0.3 in the cells it covers in part), and a column of over-full cells
    (phi = 1.3) against its right side, with air beyond them."""
    grid = Grid((12, 10), 0.1)
    disc = RigidBody("sphere", 1.0, np.array([0.35, 0.5]), np.zeros(2), radius=0.25)
    coupling = Coupling(grid, SolidMask(grid), np.zeros(2), [disc], 0.01, 1600.0, np.zeros(2))
    phi = np.where((coupling.phi_solid > 0) & (coupling.phi_solid < 1), 0.3, 0.0)
    phi[6, 3:7] = 1.3
    return DensityCorrection(SolidMask(grid)), phi, coupling


def test_density_correction_counts_the_body_volume():
    """Blind to the disc, the correction sees room in the cells it covers (0.3 of sand) and
    fills them past full with sand and disc together (measured 1.136); counting the disc's
    volume, the QP's constraint holds there, and only the flux that passes through the disc's
    empty cells (where the particles cannot follow it) overfills them (measured 1.034). The
    over-fill is removed in both."""
    corr, phi, coupling = _overfull_row_against_a_disc()
    y0 = np.zeros(corr.problem.packing.size)
    _, blind = corr.face_displacement(phi, y0, 1e-10, 5000)
    res, seen = corr.face_displacement(phi, y0, 1e-10, 5000, coupling.phi_solid)
    assert res.converged

    def inflow(disp):
        """Net sand flux into each cell (cells): face displacements times donor phi."""
        net = np.zeros(phi.shape)
        for a, d in enumerate(disp):
            pad = np.pad(phi, [(1, 1) if k == a else (0, 0) for k in range(2)])
            lo = pad[tuple(slice(0, -1) if k == a else slice(None) for k in range(2))]
            hi = pad[tuple(slice(1, None) if k == a else slice(None) for k in range(2))]
            q = d * np.where(d > 0, lo, hi)
            n = phi.shape[a]
            net += np.take(q, range(n), axis=a) - np.take(q, range(1, n + 1), axis=a)
        return net
    covered = coupling.phi_solid > 0
    after_blind = occupied(phi, coupling.phi_solid) + inflow(blind)
    after_seen = occupied(phi, coupling.phi_solid) + inflow(seen)
    assert after_blind[covered].max() > 1.1
    assert after_seen[covered].max() < 1.05
    assert after_seen.max() < 1.05 and phi.max() > 1.25      # the over-fill is removed
