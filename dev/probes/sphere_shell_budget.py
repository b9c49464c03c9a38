"""Probe: sand volume budget of the shell under a resting 3D sphere, per step: the QP's
predicted sand change vs advection, push-out and the density correction (full-grid splats)."""
import os
import numpy as np
import sandflow.solver.step as S
from sandflow.solver.bodies import RigidBody
from sandflow.scene import parse_scene
from sandflow.simulation import advance, build
from sandflow.solver.operators import divergence
E = os.environ.get
h = 0.025; D = float(E("D", 4)); ratio = float(E("RATIO", 4)); r = D * h / 2
L = h * max(12, int(D + 8)); bed = 8 * h
data = {"domain": {"size": [L, L, bed + 2 * r + 2 * h], "cell_size": h}, "material": {"alpha": 0.5},
        "time": {"end": 3.0}, "particles": {"seed": int(E("SEED", 0))},
        "sand": [{"shape": "box", "min": [0, 0, 0], "max": [L, L, bed]}]}
model, state = build(parse_scene(data))
state.bodies = [RigidBody("sphere", model.material.density * ratio * 4 / 3 * np.pi * r**3,
                          np.array([L / 2, L / 2, bed + r + 0.002]), np.zeros(3), radius=r)]
b = state.bodies[0]
g = model.grid
ax = [(np.arange(n) + 0.5) * h for n in g.shape]
P = np.stack(np.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)
phi_full = lambda: S.particles_to_grid(model, state).phi
cur = {}
rows = []
solve, cd, pp = S.solve_stresses, S.correct_density, S.push_particles_out
def rec_solve(model, region, state, fields, vstar, dt, stats, coupling=None):
    out = solve(model, region, state, fields, vstar, dt, stats, coupling)
    impulse, donor, dV = out
    W = coupling.W
    qs = [w * dn * v * dt / h + w * f for w, dn, v, f in zip(W, donor, vstar, impulse)]
    V = coupling.v_pred[0] + dV[0]
    div_s = divergence(region.mask, qs)
    # map region cells to full grid
    o = np.round(region.origin / h).astype(int)
    full = np.zeros(g.shape); sl = tuple(slice(a, a + n) for a, n in zip(o, region.grid.shape))
    full[sl] = -div_s
    cur["pred"] = full.ravel()[cur["shell"]].sum()
    sd = b.signed_distance(P) / h
    f = full.ravel()
    cur["cats"] = [f[(sd < -1.5)].sum(), f[(np.abs(sd) < 1.5) & (P[:, 2] >= b.x[2])].sum(), f[(sd > 1.5) & (sd < 3.5)].sum(), f[sd >= 3.5].sum()]
    cur["vz"] = V[2] * dt / h
    return out
def rec_cd(model, region, state, fields, stats, coupling=None):
    sd = b.signed_distance(P) / h
    cur["shell"] = (np.abs(sd) < 1.5) & (P[:, 2] < b.x[2])
    cur["phi0"] = phi_full().ravel()
    out = cd(model, region, state, fields, stats, coupling)
    cur["after_density"] = phi_full().ravel()
    return out
def rec_pp(bodies, x, *a, **k):
    cur["after_adv"] = phi_full().ravel()
    pp(bodies, x, *a, **k)
    cur["after_push"] = phi_full().ravel()
S.solve_stresses, S.correct_density, S.push_particles_out = rec_solve, rec_cd, rec_pp
def on_step(*a):
    s = cur["shell"]
    rows.append((cur["after_density"][s].sum() - cur["phi0"][s].sum(), cur["pred"],
                 cur["after_adv"][s].sum() - cur["after_density"][s].sum(),
                 cur["after_push"][s].sum() - cur["after_adv"][s].sum(), cur["vz"], *cur["cats"]))
advance(model, state, float(E("TS", 0.3)))
rows.clear()
advance(model, state, float(E("TE", 0.5)), on_step)
a = np.array(rows)
print(f"D={D} ratio={ratio}: per step, sand volume (cells) in the lower shell |sdf| < 1.5 h:")
print(f"  QP predicted change inside (sdf < -1.5 h) {a[:,5].mean():+.4f}, upper shell {a[:,6].mean():+.4f}, outer shell (1.5-3.5 h) {a[:,7].mean():+.4f}, beyond {a[:,8].mean():+.4f}")
print(f"  density correction {a[:,0].mean():+.4f}; QP predicted {a[:,1].mean():+.4f}; advection {a[:,2].mean():+.4f}; push-out {a[:,3].mean():+.4f}; body dz (QP) {a[:,4].mean():+.5f} cell/step")
