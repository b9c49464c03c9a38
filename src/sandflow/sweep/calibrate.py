"""Calibration: the value of one scene key that makes a measure of the run hit a target
(``sandflow calibrate SCENE.toml --param material.alpha --range 0.2,1.0 --target
pile_angle=32``), for users who measured their sand's angle of repose or runout.

Each round is a sweep (``runner.sweep``) of a few values run in parallel, into CALIBRATE/roundN/:

- round 1 brackets: ``per_round`` values evenly over the range, ends included; the target must
  lie between the measures of two neighbouring values (else the range is wrong, and the answer
  says what the measure spans);
- later rounds narrow the bracket [a, b]: the secant (false position) value of the bracket's
  ends and ``per_round - 1`` values splitting it evenly (bisection's points when per_round is
  2), so the new bracket, between two neighbouring values measured on either side of the
  target, is at most 1 / per_round of the old one, and a measure that is nearly linear in the
  key is hit by the secant at once.

It stops when a run's measure is within ``tol`` of the target (converged: that run's value and
measure are the answer), when the bracket is narrower than ``xtol`` or after ``rounds`` rounds
(not converged: the run closest to the target is reported). Runs whose case failed or whose
measure is NaN take no part in the bracketing. The measure need not be monotone over the whole
range, only change sides of the target within a bracket.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..io.folder import CALIBRATION_JSON_NAME
from ..io.frames import write_json
from ..measures import check_names
from .cases import Case, SweepError, label, parse_set
from .runner import FAILED, open_client, sweep


@dataclass
class Evaluation:
    """One run of the calibration: the key's value, the measure (None where the case failed),
    the case folder below the calibration folder, the round, and the case's status."""

    value: float
    measured: float | None
    case: str
    round: int
    status: str


@dataclass
class Calibration:
    """What ``calibrate`` found: ``value`` of ``param`` whose run measured ``measured`` (the
    closest of all runs to ``target``), whether that is within ``tol`` (``converged``), the
    last bracket, why it stopped, and every run."""

    param: str
    measure: str
    target: float
    tol: float
    converged: bool
    value: float | None
    measured: float | None
    bracket: tuple | None
    reason: str
    evaluations: list = field(default_factory=list)


def _text(x: float) -> str:
    return f"{x:.6g}"


def _bracket(evals, lo, hi, target):
    """The narrowest [a, b] within [lo, hi] between two neighbouring measured values whose
    measures lie on either side of the target (or on it), as ((a, fa), (b, fb)), or None."""
    pts = sorted({e.value: e.measured - target for e in evals
                  if e.measured is not None and lo <= e.value <= hi}.items())
    best = None
    for (a, fa), (b, fb) in zip(pts, pts[1:]):
        if fa * fb <= 0 and (best is None or b - a < best[1][0] - best[0][0]):
            best = ((a, fa), (b, fb))
    return best


def next_values(a: float, fa: float, b: float, fb: float, per_round: int) -> list[float]:
    """The values of the next round in the bracket [a, b] (module docstring): the secant
    value, kept a twentieth of the bracket away from its ends, and ``per_round - 1`` values
    splitting the bracket evenly (the midpoint alone when per_round is 2)."""
    w = b - a
    secant = a - fa * w / (fb - fa) if fb != fa else 0.5 * (a + b)
    secant = min(max(secant, a + 0.05 * w), b - 0.05 * w)
    even = [a + w * k / per_round for k in range(1, per_round)]
    out = [secant] + [x for x in even if abs(x - secant) > 0.05 * w]
    return sorted(set(float(_text(x)) for x in out))[:per_round]


def calibrate(scene_file, out, param: str, lo: float, hi: float, measure: str, target: float,
              tol: float | None = None, per_round: int = 3, rounds: int = 6, sets=(),
              workers=None, scheduler=None, client=None, progress=None, log=None,
              evaluate=None) -> Calibration:
    """Find the value of ``param`` in [lo, hi] whose run of ``scene_file`` (with the fixed
    ``sets``, ``KEY=VALUE`` items) has ``measure`` within ``tol`` (default 1% of |target|) of
    ``target`` (module docstring). Rounds run as sweeps into ``out``/roundN/ on ``client`` (or
    one opened from ``workers`` / ``scheduler`` for all rounds); writes
    ``out``/calibration.json. ``evaluate(round, cases) -> rows`` replaces the sweep (rows with
    "status" and "measures", as ``runner.sweep``'s; no Dask is started then). Raises
    SweepError for bad arguments."""
    log = log or (lambda line: print(line, flush=True))
    if evaluate is None:
        check_names([measure])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise SweepError(f"--range {lo},{hi}: must be LO,HI with LO < HI")
    if per_round < 2:
        raise SweepError(f"--per-round {per_round}: must be >= 2 (a bracket has two ends)")
    fixed = []
    for item in sets:
        key, values = parse_set(item)
        if len(values) != 1:
            raise SweepError(f"--set {item}: calibrate takes one value per key")
        if key == param:
            raise SweepError(f"--set {item}: {param} is the key being calibrated")
        fixed.append(f"{key}={values[0]}")
    tol = abs(target) * 0.01 if tol is None else float(tol)
    if not tol > 0:
        tol = 1e-6
    xtol = 1e-6 * (hi - lo)
    out = Path(out)
    short = param.rsplit(".", 1)[-1]
    evals: list[Evaluation] = []
    own = client is None and evaluate is None
    cluster = None
    if own:
        client, cluster = open_client(workers, scheduler)
    if evaluate is None:
        def evaluate(r, cases):
            return sweep(scene_file, out / f"round{r}", measures=[measure], client=client,
                         progress=progress, cases=cases,
                         log=lambda line: log(line) if "failed" in line else None).rows
    result = None
    try:
        values = [float(_text(lo + (hi - lo) * k / (per_round - 1))) for k in range(per_round)]
        bracket = None
        for r in range(1, rounds + 1):
            cases = [Case(name=label(f"{short}={_text(v)}"),
                          overrides=(*fixed, f"{param}={_text(v)}"), values={param: _text(v)})
                     for v in values]
            for v, c, row in zip(values, cases, evaluate(r, cases)):
                m = row.get("measures", {}).get(measure)
                ok = row["status"] != FAILED and m is not None and math.isfinite(m)
                evals.append(Evaluation(value=v, measured=m if ok else None,
                                        case=f"round{r}/{c.name}", round=r,
                                        status=row["status"]))
            log(f"calibrate round {r}: " + ", ".join(
                f"{param}={_text(e.value)} -> "
                + (f"{measure} {e.measured:.5g}" if e.measured is not None else e.status)
                for e in evals if e.round == r))
            best = min((e for e in evals if e.measured is not None),
                       key=lambda e: abs(e.measured - target), default=None)
            if best is not None and abs(best.measured - target) <= tol:
                result = (True, best, f"within {tol:g} of the target")
                break
            bracket = _bracket(evals, lo, hi, target)
            if bracket is None:
                got = sorted(e.measured for e in evals if e.measured is not None)
                span = f"{got[0]:.5g} to {got[-1]:.5g}" if got else "nothing (every case failed)"
                result = (False, best, f"the target is not bracketed: over {param} in "
                                       f"[{_text(lo)}, {_text(hi)}] {measure} measured {span}")
                break
            (a, fa), (b, fb) = bracket
            if b - a <= xtol:
                result = (False, best, f"the bracket [{_text(a)}, {_text(b)}] is narrower than "
                                       f"{xtol:g} without a measure within {tol:g}")
                break
            done = {e.value for e in evals}
            values = [v for v in next_values(a, fa, b, fb, per_round) if v not in done]
            if not values:
                result = (False, best, f"no new value left in the bracket [{_text(a)}, {_text(b)}]")
                break
        if result is None:
            result = (False, best, f"{rounds} rounds without a measure within {tol:g}")
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
    converged, best, reason = result
    cal = Calibration(param=param, measure=measure, target=target, tol=tol, converged=converged,
                      value=best.value if best else None,
                      measured=best.measured if best else None,
                      bracket=(bracket[0][0], bracket[1][0]) if bracket else None, reason=reason,
                      evaluations=evals)
    write_json(out / CALIBRATION_JSON_NAME, {**asdict(cal), "scene_file": str(scene_file),
                                             "sets": list(fixed), "range": [lo, hi]})
    return cal
