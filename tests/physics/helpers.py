"""Small scenes and run helpers for the physical-invariant tests."""
import numpy as np

from sandflow.scene import parse_scene

from sandflow.simulation import advance, build
from sandflow.measures import column_heights  # noqa: F401  (the tests take it from here)


def make(size, h, sand, alpha=0.5, solver=None, particles=None, gravity=None, end=1.0,
         yield_set=None, wall_friction=None):
    dom = {"size": list(size), "cell_size": h}
    if gravity is not None:
        dom["gravity"] = list(gravity)
    material = {"alpha": alpha}
    if yield_set is not None:
        material["yield"] = yield_set
    if wall_friction is not None:
        material["wall_friction"] = wall_friction
    data = {"domain": dom, "material": material, "time": {"end": end},
            "sand": sand, "solver": solver or {}, "particles": particles or {}}
    return build(parse_scene(data))


def run_to(model, state, t_end, on_step=None):
    return advance(model, state, t_end, on_step)


def runout(state):
    return float(np.quantile(state.x[:, 0], 0.995))
