"""The test_a_dense_body_dropped_on_the_floor_stays_on_it[2-2] scene: time series."""
import os, sys
import numpy as np
sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[2] / "tests" / "physics"))
from helpers import make, run_to
from sandflow.solver.bodies import RigidBody
dim = int(os.environ.get("DIM", 2)); bed = int(os.environ.get("BEDC", 2))
h, D = (0.01, 8) if dim == 2 else (0.02, 3)
L = 0.3 if dim == 2 else 0.24
r = D * h / 2
top = bed * h if bed else 2 * h
sand = [{"shape": "box", "min": [0.0] * dim, "max": ([L] * (dim - 1) if bed else [2 * h] * (dim - 1)) + [top]}]
import json
model, state = make((L,) * dim, h, sand, alpha=0.5, solver=json.loads(os.environ.get("SOLVER", "{}")))
volume = np.pi * r * r if dim == 2 else 4 / 3 * np.pi * r**3
centre = np.full(dim, L / 2); centre[-1] = r + (bed * h + 0.01 if bed else 0.02)
v = np.zeros(dim); v[-1] = -1.0
vx0 = float(os.environ.get("VX", 0.0)); v[0] = vx0
state.bodies = [RigidBody("sphere", 8 * model.material.density * volume, centre, v, radius=r)]
body = state.bodies[0]
rec = []
run_to(model, state, float(os.environ.get("TE", 0.5)), on_step=lambda *a: rec.append(
    (state.t, (body.x[-1] - r) / h, body.x[0] / h, body.v[0], body.v[-1], np.ravel(body.omega)[-1])))
rec = np.array(rec)
for t0 in np.arange(0.0, rec[-1, 0], 0.05):
    m = (rec[:, 0] >= t0) & (rec[:, 0] < t0 + 0.05)
    s = rec[m]
    print(f"t {t0:.2f}: bottom {s[:,1].min():+.3f}..{s[:,1].max():+.3f} cells  x {s[-1,2]:.2f} cells  vx {s[:,3].min()*1000:+.1f}..{s[:,3].max()*1000:+.1f}  vz {s[:,4].min()*1000:+.1f}..{s[:,4].max()*1000:+.1f} mm/s  w {s[:,5].min():+.3f}..{s[:,5].max():+.3f}")
