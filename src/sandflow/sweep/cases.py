"""The cases of a sweep: ``--set KEY=VALUES`` items expanded into the cartesian product of
their values, each case a list of ``run``-style overrides and a folder name made from them; and
the sweep's table (SWEEP/sweep.csv, SWEEP/sweep.json), one row per case.

VALUES is ``run``'s TOML value (``--set material.alpha=0.7``, ``--set domain.size=[1,0.5]``),
a list of them separated by commas outside brackets, braces and quotes (``0.3,0.5,0.7``,
``[1,0.5],[2,0.5]``), or an integer range ``START:STOP`` (STOP excluded, as in Python:
``0:3`` is 0, 1, 2).
"""
from __future__ import annotations

import csv
import io
import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path

from ..io.folder import SWEEP_CSV_NAME, SWEEP_JSON_NAME
from ..io.frames import atomic_write_bytes, write_json


class SweepError(ValueError):
    """A bad ``--set`` of a sweep or calibration (exit status 2): one line naming the item."""


_RANGE = re.compile(r"^\s*(-?\d+)\s*:\s*(-?\d+)\s*$")


def split_values(text: str) -> list[str]:
    """The comma-separated values of ``text``, split at the commas outside [], {} and quotes."""
    out, depth, quote, start = [], 0, None, 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(text[start:i].strip())
            start = i + 1
    out.append(text[start:].strip())
    return out


def parse_set(item: str) -> tuple[str, list[str]]:
    """``KEY=VALUES`` -> (KEY, [VALUE, ...]) (module docstring); SweepError if malformed."""
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SweepError(f"--set {item!r}: must be KEY=VALUE, KEY=A,B,C or KEY=START:STOP, "
                         "e.g. --set material.alpha=0.3,0.5,0.7 or --set particles.seed=0:3")
    m = _RANGE.match(text)
    if m:
        values = [str(v) for v in range(int(m.group(1)), int(m.group(2)))]
        if not values:
            raise SweepError(f"--set {item}: the range {text.strip()} is empty (STOP is "
                             "excluded, as in Python: 0:3 is 0, 1, 2)")
        return key, values
    values = split_values(text)
    if any(v == "" for v in values):
        raise SweepError(f"--set {item}: an empty value in the list {text!r}")
    return key, values


@dataclass(frozen=True)
class Case:
    """One case of a sweep: its folder name (below the sweep folder), its overrides
    (``KEY=VALUE`` strings as ``sandflow run --set`` takes them) and the values of the keys the
    sweep varies (``{KEY: VALUE}``)."""

    name: str
    overrides: tuple[str, ...]
    values: dict

    def record(self) -> dict:
        return {"case": self.name, "overrides": list(self.overrides), **self.values}


def label(text: str) -> str:
    """``text`` with every character other than letters, digits and ``.+-=`` made ``-``."""
    return re.sub(r"[^A-Za-z0-9.+\-=]+", "-", text).strip("-") or "-"


def expand(sets) -> tuple[list[Case], list[str]]:
    """The cartesian product of the ``--set`` items (the last item varies fastest) as Cases,
    and the keys it varies (those with more than one value). A case's name joins
    ``KEY=VALUE`` of the varied keys with ``_`` (KEY the last part of the dotted key where
    that is unambiguous); a single case is named ``case``."""
    parsed = [parse_set(item) for item in sets]
    keys = [k for k, _ in parsed]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise SweepError(f"--set {dup[0]}: given twice; list its values once, e.g. "
                         f"--set {dup[0]}=A,B")
    varied = [k for k, vals in parsed if len(vals) > 1]
    short = {k: k.rsplit(".", 1)[-1] for k in varied}
    if len(set(short.values())) < len(short):
        short = {k: k for k in varied}
    cases, seen = [], {}
    for combo in itertools.product(*(vals for _, vals in parsed)):
        values = {k: v for k, v in zip(keys, combo) if k in varied}
        name = "_".join(label(f"{short[k]}={v}") for k, v in values.items()) or "case"
        n = seen.get(name, 0)
        seen[name] = n + 1
        if n:
            name = f"{name}~{n + 1}"
        cases.append(Case(name=name, overrides=tuple(f"{k}={v}" for k, v in zip(keys, combo)),
                          values=values))
    return cases, varied


ROW_FIELDS = ("case", "status", "exit_code", "wall_time", "particles", "resumed_at_frames",
              "error")
"""The columns of a case's row besides its varied keys and its measures."""


def write_table(out: Path, rows: list[dict], varied: list[str], measures: list[str],
                meta: dict) -> None:
    """SWEEP/sweep.csv (columns: case, the varied keys, status, exit_code, wall_time [s],
    particles, the measures, resumed_at_frames, error) and SWEEP/sweep.json ({**meta, "cases":
    rows}), each written to a temporary name and renamed."""
    columns = ["case", *varied, "status", "exit_code", "wall_time", "particles", *measures,
               "resumed_at_frames", "error"]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        flat = dict(row)
        flat.update(row.get("values", {}))
        flat.update(row.get("measures", {}))
        flat["resumed_at_frames"] = " ".join(str(f) for f in row.get("resumed_at_frames", []))
        writer.writerow({k: _cell(flat.get(k)) for k in columns})
    atomic_write_bytes(Path(out) / SWEEP_CSV_NAME, buf.getvalue().encode())
    write_json(Path(out) / SWEEP_JSON_NAME, {**meta, "cases": rows})


def _cell(value):
    if value is None:
        return ""
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    return value
