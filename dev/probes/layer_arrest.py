"""Does a flowing layer arrest at the Coulomb rate? (issue 13)

A flat layer (ROWS cells of h = H m, 2 m long, PIC or FLIP = flip_ratio) under gravity tilted
DTHETA deg off atan(mu) (negative: below it), floor 4x rougher than the sand (as
validation/inclined_layer), starts sliding at v0 = 0.5 m/s. A rigid-plastic layer decelerates at
g (mu cos(theta) - sin(theta)); the mean velocity of its middle fifth, fitted between 0.1 and 0.9
v0, gives the measured rate. Prints both and their ratio.

    PYTHONPATH=src .venv/bin/python dev/probes/layer_arrest.py     # MU=0.86 DTHETA=-5 ROWS=12 H=0.01 FLIP=0

Measured (9347f75, 2D, cone; ratio = measured / Coulomb deceleration):
    PIC:       mu 0.86, -5 deg, 12 rows, h 1 cm: 1.43; 4 rows: 1.88; 24 rows at h 0.5 cm: 2.22;
               -10 deg: 1.19; -2.5 deg: 1.92; mu 0.61, -5 deg: 1.23
    FLIP 0.95: mu 0.86, -5 deg, 12 rows: 1.06; mu 0.61: 0.97
so with the default FLIP ratio a flowing layer arrests at the cone's rate within 6%, while PIC
(which the suite's pile cases use) over-damps it by 20-120%: its transfer smooths the shear
profile of the layer, a numerical viscosity. (The collapse runout's shortfall with FLIP 0.95,
0.45-0.70 of Lube's, is then not an over-damped arrest of this kind.)
"""
import math
import os
import sys

import numpy as np

sys.path.insert(0, ".")
from sandflow.scene import parse_scene  # noqa: E402
from sandflow.simulation import advance, build  # noqa: E402

MU = float(os.environ.get("MU", "0.86"))
DTHETA = float(os.environ.get("DTHETA", "-5"))
ROWS = int(os.environ.get("ROWS", "12"))
H = float(os.environ.get("H", "0.01"))
FLIP = float(os.environ.get("FLIP", "0"))
V0, LENGTH, G = 0.5, 2.0, 9.81

theta = math.atan(MU) + math.radians(DTHETA)
depth = ROWS * H
data = {"domain": {"size": [LENGTH + 0.6, depth + 6 * H], "cell_size": H,
                   "gravity": [G * math.sin(theta), -G * math.cos(theta)]},
        "material": {"alpha": MU / math.sqrt(1.5), "wall_friction": 4 * MU},
        "time": {"end": 1.0}, "solver": {"flip_ratio": FLIP},
        "sand": [{"shape": "box", "min": [0.3, 0.0], "max": [0.3 + LENGTH, depth],
                  "velocity": [V0, 0.0]}]}
model, state = build(parse_scene(data))
middle = np.abs(state.x[:, 0] - (0.3 + LENGTH / 2)) < 0.1 * LENGTH
ts, vs = [], []
t = 0.0
while t < 0.8:
    t += 0.02
    advance(model, state, t)
    ts.append(t)
    vs.append(float(state.v[middle, 0].mean()))
    if vs[-1] < 0.02:
        break
ts, vs = np.array(ts), np.array(vs)
coulomb = G * (MU * math.cos(theta) - math.sin(theta))
fit = (vs > 0.1 * V0) & (vs < 0.9 * V0)
measured = -np.polyfit(ts[fit], vs[fit], 1)[0] if fit.sum() >= 3 else float("nan")
print(f"mu {MU}, theta {math.degrees(theta):.2f} deg, {ROWS} rows of {H} m, flip {FLIP}: "
      f"deceleration {measured:.3f} m/s^2 against Coulomb {coulomb:.3f} (ratio "
      f"{measured / coulomb:.2f})")
