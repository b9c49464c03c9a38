"""Probe: a sphere/disc resting in a bed; sinking speed vs the sand's own creep.
env: DIM H D(cells) RATIO ALPHA TS TE BED(cells) SOLVER(json) DROP(m)"""
import sys, time, json, os
import numpy as np
from sandflow.solver.bodies import RigidBody
from sandflow.scene import parse_scene
from sandflow.simulation import advance, build
E = os.environ.get
dim = int(E("DIM", 3)); h = float(E("H", 0.025)); D = float(E("D", 6)); ratio = float(E("RATIO", 4))
alpha = float(E("ALPHA", 0.5)); ts = float(E("TS", 0.3)); te = float(E("TE", 1.0))
solver = json.loads(E("SOLVER", "{}")); drop = float(E("DROP", 0.002))
r = D * h / 2
L = h * max(12, int(D + 8)) if dim == 3 else float(E("L", 0.3))
bed = h * int(E("BED", 8)) if dim == 3 else float(E("BEDM", 0.15))
top = bed + 2 * r + 2 * h if dim == 3 else 0.3
size = [L] * (dim - 1) + [top]
data = {"domain": {"size": size, "cell_size": h}, "material": {"alpha": alpha},
        "time": {"end": 2.0}, "solver": solver, "particles": {"seed": int(E("SEED", 0))},
        "sand": [{"shape": "box", "min": [0] * dim, "max": [L] * (dim - 1) + [bed]}]}
model, state = build(parse_scene(data))
vol = 4 / 3 * np.pi * r**3 if dim == 3 else np.pi * r * r
c = np.array([L / 2] * (dim - 1) + [bed + r + drop])
state.bodies = [RigidBody("sphere", model.material.density * ratio * vol, c, np.zeros(dim), radius=r)]
b = state.bodies[0]
t0 = time.perf_counter()
advance(model, state, ts)
x0p = state.x.copy()
far = np.linalg.norm(x0p[:, :-1] - b.x[:-1], axis=1) > r + 2 * h
zs, tt, qs = [], [], []
def rec(*a):
    zs.append(b.x.copy()); tt.append(state.t); qs.append(np.ravel(b.orientation).copy())
advance(model, state, te, rec)
zs, tt = np.array(zs), np.array(tt)
z = zs[:, -1]
rate = np.polyfit(tt, z, 1)[0]
disp = np.linalg.norm(state.x - x0p, axis=1)
print(f"{dim}D h={h} D={D} ratio={ratio} alpha={alpha} {solver} {E('HACK_EFF','')}: bottom {(z[0]-r-bed)/h:+.2f} cells at t={ts}; "
      f"sink {rate/h:+.3f} cell/s; dz {(z[-1]-z[0])/h:+.3f}; max excursion {np.abs(zs - zs[0]).max()/h:.3f} cell; "
      f"sand median {np.median(disp[far])/h/(te-ts):.4f} cell/s, near {np.median(disp[~far])/h/(te-ts):.4f}; wall {time.perf_counter()-t0:.0f}s")
win = np.arange(ts, te + 1e-9, 0.1)
zi = np.interp(win, tt, z)
qs = np.array(qs)
print(f"  rotation over the window: {np.abs(qs - qs[0]).max():.4f} (2D rad / 3D quaternion comps)")
print("  windows cell/s:", " ".join(f"{v:+.2f}" for v in np.diff(zi) / 0.1 / h))
if E("TRACE"):
    for k in range(0, len(tt), max(1, len(tt)//20)):
        print(f"   t {tt[k]:.3f} x {(zs[k]-zs[0])/h} rot {qs[k]-qs[0]}")
