"""``sandflow calibrate``'s search (sweep/calibrate.py) on measures given as functions, no runs
and no Dask (tests/io/test_sweep.py calibrates a real run on a cluster): bracketing, then
secant and even splits, to within the tolerance; a target outside the range, failed cases."""
import json
import math

import pytest

from sandflow.io.folder import CALIBRATION_JSON_NAME
from sandflow.sweep.calibrate import calibrate, next_values
from sandflow.sweep.cases import SweepError


def evaluator(f, calls, fail=lambda x: False):
    """``evaluate`` of calibrate from a function of the key's value; records each round."""
    def evaluate(r, cases):
        xs = [float(c.overrides[-1].split("=")[1]) for c in cases]
        calls.append(xs)
        return [{"status": "failed", "measures": {}} if fail(x) else
                {"status": "ok", "measures": {"pile_angle": f(x)}} for x in xs]
    return evaluate


@pytest.mark.parametrize("per_round", [2, 3, 4])
@pytest.mark.parametrize("f, target", [(lambda x: 60 * x * x, 32.0),
                                       (lambda x: 40 - 30 * math.sqrt(x), 20.0),
                                       (lambda x: 20 + 15 * math.tanh(8 * (x - 0.6)), 30.0)])
def test_converges_to_the_target_within_tol(tmp_path, f, target, per_round):
    calls = []
    cal = calibrate("s.toml", tmp_path, "material.alpha", 0.2, 1.0, "pile_angle", target, tol=0.05,
                    per_round=per_round, rounds=12, evaluate=evaluator(f, calls),
                    log=lambda line: None)
    assert cal.converged, cal.reason
    assert abs(f(cal.value) - cal.target) <= 0.05 and cal.measured == f(cal.value)
    assert all(len(xs) <= per_round and all(0.2 <= x <= 1.0 for x in xs) for xs in calls)
    assert calls[0][0] == 0.2 and calls[0][-1] == 1.0 and len(calls) >= 2
    assert len(cal.evaluations) == sum(len(xs) for xs in calls)
    data = json.loads((tmp_path / CALIBRATION_JSON_NAME).read_text())
    assert data["converged"] and data["value"] == cal.value


def test_a_target_outside_the_range_is_not_bracketed(tmp_path):
    cal = calibrate("s.toml", tmp_path, "material.alpha", 0.2, 1.0, "pile_angle", 80.0,
                    evaluate=evaluator(lambda x: 60 * x, []), log=lambda line: None)
    assert not cal.converged and "not bracketed" in cal.reason and "12 to 60" in cal.reason
    assert cal.value == 1.0                     # the closest run


def test_failed_cases_take_no_part(tmp_path):
    calls = []
    cal = calibrate("s.toml", tmp_path, "material.alpha", 0.2, 1.0, "pile_angle", 32.0,
                    tol=0.01, per_round=4, rounds=10,
                    evaluate=evaluator(lambda x: 60 * x * x, calls, fail=lambda x: x > 0.95),
                    log=lambda line: None)
    assert cal.converged and abs(cal.value - math.sqrt(32 / 60)) < 1e-3
    assert any(e.status == "failed" and e.measured is None for e in cal.evaluations)


def test_next_values_lie_in_the_bracket():
    xs = next_values(0.2, -10.0, 0.6, 10.0, 3)
    assert 0.4 in xs and all(0.2 < x < 0.6 for x in xs) and len(xs) <= 3
    assert next_values(0.0, -1.0, 1.0, 3.0, 2) == [0.25, 0.5]


@pytest.mark.parametrize("kw, match", [({"lo": 1.0, "hi": 0.2}, "--range"),
                                       ({"per_round": 1}, "--per-round"),
                                       ({"sets": ["particles.seed=0:2"]}, "one value"),
                                       ({"sets": ["material.alpha=0.3"]}, "being calibrated")])
def test_bad_arguments(tmp_path, kw, match):
    args = {"lo": 0.2, "hi": 1.0, **kw}
    with pytest.raises(SweepError, match=match):
        calibrate("s.toml", tmp_path, "material.alpha", args.pop("lo"), args.pop("hi"),
                  "pile_angle", 32.0, evaluate=evaluator(lambda x: x, []), **args)
