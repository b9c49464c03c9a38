"""Probe for issue 13's FLIP-blend slice: collapse runouts and pile creep, old blend vs new.

Run from the repository root:
    .venv/bin/python -m dev.probes.flip_blend collapse A N [--set KEY=VALUE ...]
    .venv/bin/python -m dev.probes.flip_blend creep [--set KEY=VALUE ...]

collapse: validation.lube2005_collapse's scene with L0 = 0.2 m, L0/h = N, aspect ratio A, run as
    that case runs it (to 10 sqrt(H0/g) or settled); prints the runout (L - L0)/L0 (front of the
    contiguous deposit), its 99.9% particle quantile, H_inf/L0, the step count and the dt spread.
    Environment: PROBE_L0 (column width, default 0.2 m); DC_RATE=t_c scales each step's
    density-correction displacement by min(1, dt / t_c) (a diagnostic, not a model).
    The "rebound removed" runs of docs/method.md use the friction review's prototype instead:
    CAP=1 SET="solver.max_dt=0.1 solver.cfl=0.5 particles.seed=0" PYTHONPATH=src:.
               .venv/bin/python ../shared/notes/friction_proto.py collapse box 2 10 0.0 (FLIP 0.95: last argument)
creep: tests/physics/test_piles.py's creep test (the alpha = 0.5 pile settled 1.5 s, then held
    1 s with alpha = 0.7): median, 99% and max particle displacement over that second [cells],
    mean speed at the end. ``--set`` applies to both parts (solver keys and particles.seed only).
"""
from __future__ import annotations

import copy
import dataclasses
import math
import os
import sys
import time

import numpy as np


def _solver_overrides(sets):
    out = {}
    from sandflow.scene import _toml_value
    for item in sets:
        key, _, text = item.partition("=")
        assert key.startswith("solver."), item
        out[key.split(".", 1)[1]] = _toml_value(key, text)
    return out


def collapse(a, n, sets):
    import validation.lube2005_collapse as lube
    from validation.common import simulate
    import sandflow.simulation as sim
    L0 = float(os.environ.get("PROBE_L0", "0.2"))   # column width [m]
    sc, tau = lube.collapse_scene(a, L0, L0 / n, None, None, 9.81, tuple(sets))
    dts = []
    orig = sim.step
    from sandflow.solver.density_correction import DensityCorrection
    disp0 = DensityCorrection.particle_displacement
    acc = {"path": 0.0, "n": 0}
    rate = float(os.environ.get("DC_RATE", "0"))

    def disp(self, pos, face_disp, max_cells):
        # DC_RATE=t_c: the correction per step scaled by min(1, dt / t_c) (a rate, not a step)
        scale = min(1.0, dts[-1] / rate) if rate > 0 else 1.0
        dx = scale * disp0(self, pos, face_disp, max_cells)
        acc["path"] += float(np.linalg.norm(dx, axis=1).mean()) / (L0 / n)
        acc["n"] += 1
        return dx

    def step(model, state, dt):
        dts.append(dt)
        return orig(model, state, dt)
    sim.step = step
    DensityCorrection.particle_displacement = disp
    t0 = time.perf_counter()
    try:
        r = simulate(sc, sample_dt=tau / 20, settle_speed=0.005 * math.sqrt(9.81 * a * L0),
                     settle_time=tau, min_time=4 * tau)
    finally:
        sim.step = orig
        DensityCorrection.particle_displacement = disp0
    d = lube.deposit(r.model, r.state)
    dts = np.array(dts) if dts else np.array([np.nan])
    print(f"collapse a={a} L0/h={n} {' '.join(sets)}: runout {(d['front'] - L0) / L0:.3f} "
          f"q999 {(d['q999'] - L0) / L0:.3f} H_inf/L0 {d['H_inf'] / L0:.3f} "
          f"t_end {r.state.t / tau:.1f} tau, {r.steps} steps, dt median {np.median(dts) * 1e3:.2f} ms "
          f"(10-90%: {np.quantile(dts, 0.1) * 1e3:.2f}-{np.quantile(dts, 0.9) * 1e3:.2f}), "
          f"wall {time.perf_counter() - t0:.0f} s; density correction in {acc['n']} steps, mean particle "
          f"path {acc['path']:.2f} cell" + (f" (DC_RATE={rate:g} s)" if rate else ""), flush=True)


def creep(sets):
    sys.path.insert(0, ".")
    from tests.physics.helpers import make, run_to
    H = 0.01
    solver = _solver_overrides([x for x in sets if not x.startswith("particles.")])
    particles = {k.split(".", 1)[1]: int(v) for k, _, v in
                 (x.partition("=") for x in sets if x.startswith("particles."))}
    model, state = make((0.4, 0.16), H, [{"shape": "box", "min": [0.16, 0.0], "max": [0.24, 0.1]}],
                        alpha=0.5, solver=solver, particles=particles)
    t0 = time.perf_counter()
    run_to(model, state, 1.5)
    model = dataclasses.replace(model, material=dataclasses.replace(model.material, alpha=0.7))
    state = copy.deepcopy(state)
    x0 = state.x.copy()
    run_to(model, state, state.t + 1.0)
    moved = np.linalg.norm(state.x - x0, axis=1) / H
    print(f"creep {' '.join(sets)}: median {np.median(moved):.4f} cell, q99 "
          f"{np.quantile(moved, 0.99):.3f}, max {moved.max():.3f} over 1 s; mean speed "
          f"{np.linalg.norm(state.v, axis=1).mean() * 1e3:.3f} mm/s; wall {time.perf_counter() - t0:.0f} s",
          flush=True)


def main(argv):
    if not argv:
        raise SystemExit(__doc__)
    cmd, rest = argv[0], argv[1:]
    sets = [rest[i + 1] for i in range(len(rest)) if rest[i] == "--set"]
    pos = [x for i, x in enumerate(rest) if x != "--set" and (i == 0 or rest[i - 1] != "--set")]
    if cmd == "collapse":
        collapse(float(pos[0]), int(pos[1]), sets)
    elif cmd == "creep":
        creep(sets)
    else:
        raise SystemExit(__doc__)


if __name__ == "__main__":
    main(sys.argv[1:])
