"""Issue 13's probe of the released pile's angle against the time step: the 2D release of
validation.repose (the 0.4 m x 0.15 m block of validation/scenes/repose_2d.toml, h = 1 cm, PIC,
cone) with scene overrides, optionally with the step capped for the first seconds only, and
the flank fit of validation.repose (``measures.flank_fit``).

    PYTHONPATH=src .venv/bin/python dev/probes/release_dt.py ALPHA [KEY=VALUE ...]
    e.g. ... release_dt.py 0.7 solver.max_dt=0.002 particles.seed=1
    CAP_UNTIL=0.05 CAP_DT=0.0005 ... release_dt.py 0.7      (dt <= CAP_DT while t < CAP_UNTIL)

Prints one JSON line: the overrides, the mean flank angle and each flank's [deg], the time the
pile settled [s], the wall seconds.

Findings (2026-12-21, main at 0d8334f; docs/method.md, the cone's released piles): at alpha
0.7 the particle seed moves the angle by 0.2 deg (seeds 0-3: 33.5-33.7) but max_dt 1/60 s / 8 /
4 / 2 / 1 / 0.5 ms gives 33.6 / 32.4 / 33.8 / 36.4 / 34.2 / 37.5 deg (2 ms, seeds 1-3: 36.3 /
36.4 / 36.1), cfl 0.1 33.5 and cfl 0.1 with max_dt 2 ms 36.0; CAP_DT 0.5 ms until 0.01 /
0.02 / 0.05 s: 33.9 / 33.1 / 37.7. alpha 0.5 over the same six max_dt: 33.8 / 34.1 / 33.8 /
34.5 / 34.5 / 33.2.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import sandflow.simulation as simulation  # noqa: E402
from sandflow.measures import column_heights  # noqa: E402
from validation import repose  # noqa: E402
from validation.common import scene, simulate  # noqa: E402


def capped_time_step(until: float, cap: float):
    """The step rule with dt <= cap while t < until."""
    rule = simulation.time_step

    def time_step(model, state, remaining):
        dt = rule(model, state, remaining)
        return min(dt, cap) if state.t < until else dt
    return time_step


def main(argv) -> int:
    alpha, overrides = float(argv[0]), list(argv[1:])
    until = float(os.environ.get("CAP_UNTIL", "0"))
    if until > 0:
        simulation.time_step = capped_time_step(until, float(os.environ.get("CAP_DT", "0.0005")))
    sc = scene("repose_2d", [f"material.alpha={alpha}", "solver.flip_ratio=0.0",
                             "domain.cell_size=0.01", "time.end=3.0", "particles.seed=0",
                             "material.yield=cone"] + overrides)
    t0 = time.perf_counter()
    run = simulate(sc, sample_dt=0.05, settle_speed=repose.SETTLE_SPEED, settle_time=0.3,
                   min_time=0.5)
    fit = repose.flank_fit(repose.cell_centres(run.model), column_heights(run.model, run.state))
    print(json.dumps({"alpha": alpha, "overrides": overrides, "cap_until": until,
                      "angle": round(fit["mean"], 2), "left": round(fit["left"], 2),
                      "right": round(fit["right"], 2), "settled_at": round(float(run.state.t), 2),
                      "wall_seconds": round(time.perf_counter() - t0, 1)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
