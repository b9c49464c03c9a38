"""The bookkeeping of the suite: result rows, run timings, cached measurements, the context
each case receives. The cases measure; ``report`` writes what they recorded."""
from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs" / "validation"
CACHE = ROOT / "runs" / "validation"


@dataclass
class Row:
    """One line of the results table.

    status: "pass" / "fail" against ``tolerance``; "info" where there is no fair reference to
    pass or fail against (the row still shows the comparison)."""

    case: str
    quantity: str
    reference: str          # what it is compared with, and where that comes from
    ref_value: float | None
    value: float | None
    unit: str = ""
    tolerance: str = ""     # the pass criterion in words
    status: str = "info"
    error: str = ""         # the error in words (absolute or relative)
    section: str = ""       # anchor of the report section that explains it


@dataclass
class RunRecord:
    """What one simulation cost."""

    case: str
    label: str
    dim: int
    cells: list
    h: float
    particles: int
    per_cell: int
    sim_time: float
    steps: int
    wall: float


def json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    raise TypeError(type(obj))


def key_of(*parts) -> str:
    text = json.dumps(parts, sort_keys=True, default=json_default)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


@dataclass
class Context:
    """Passed to every case: settings, the collected rows/runs/sections, a measurement cache.

    quick: the smallest meaningful version of every case (a smoke test of the suite, minutes).
    reuse: take a measurement from ``runs/validation`` when the same one was made before
        (same scene, same settings, same code of the case) with the same simulator code
        (``simulator_fingerprint``: the src/ tree), instead of running it again; a measurement
        made with other code is made again (reusing one from another src/ once mixed
        measurements of different commits into one report).
    case_now: the case run_all is running; its measurements' commits and run records are
        counted under it even where it measures through another case's function (friction_angle
        runs repose.release), so the report names the code each case was measured with."""

    quick: bool = False
    reuse: bool = False
    out: Path = DOCS
    cache: Path = CACHE
    rows: list = field(default_factory=list)
    runs: list = field(default_factory=list)
    sections: dict = field(default_factory=dict)
    summary: list = field(default_factory=list)     # one-paragraph findings for the report's top
    summary_owner: list = field(default_factory=list)   # the case of each summary line (run_all)
    case_wall: dict = field(default_factory=dict)
    log_lines: list = field(default_factory=list)
    commits: dict = field(default_factory=dict)     # case -> {commit: number of measurements}
    case_now: str | None = None                     # set by run_all for each case it runs

    def log(self, msg: str) -> None:
        line = f"[{time.strftime('%H:%M:%S')}] {msg}"
        self.log_lines.append(line)
        print(line, flush=True)

    def row(self, **kw) -> Row:
        r = Row(**kw)
        self.rows.append(r)
        return r

    def measure(self, case: str, label: str, params: dict, fn):
        """``fn()`` -> dict of JSON-able results, with a "_runs" list of RunRecord dicts;
        cached under runs/validation/CASE/ by a hash of (case, label, params)."""
        path = self.cache / case / f"{key_of(case, label, params)}.json"
        data = None
        if self.reuse and path.exists():
            cached = json.loads(path.read_text())
            if cached.get("_src") == simulator_fingerprint() != "unknown":
                data = cached
                shown = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
                self.log(f"{case}: {label}: reused {shown}")
            else:
                self.log(f"{case}: {label}: cached at {cached.get('_commit', 'unrecorded')} "
                         "with other simulator code (src/): measured again")
        if data is None:
            t0 = time.perf_counter()
            data = fn()
            data["_wall_total"] = time.perf_counter() - t0
            data["_params"] = params
            data["_commit"] = code_version()
            data["_src"] = simulator_fingerprint()
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(data, default=json_default))
            self.log(f"{case}: {label}: {data['_wall_total']:.1f} s")
        owner = self.case_now or case
        for rec in data.get("_runs", []):
            self.runs.append(RunRecord(**dict(rec, case=owner)))
        made = self.commits.setdefault(owner, {})
        commit = data.get("_commit", "unrecorded")
        made[commit] = made.get(commit, 0) + 1
        return data

    def plot_path(self, name: str) -> Path:
        self.out.mkdir(parents=True, exist_ok=True)
        return self.out / name

    def save_figure(self, fig, name: str) -> None:
        """Lay out, write ``name`` into the report folder (110 dpi) and close the figure."""
        import matplotlib.pyplot as plt
        fig.tight_layout()
        fig.savefig(self.plot_path(name), dpi=110)
        plt.close(fig)


_VERSION = None


def _git(*args) -> str:
    import subprocess
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              timeout=10).stdout
    except Exception:
        return ""


def code_version() -> str:
    """Short commit of the working tree, with "+dirty" where src/ has uncommitted changes: the
    code a measurement was made with (recorded with each cached measurement)."""
    global _VERSION
    if _VERSION is None:
        head = _git("rev-parse", "--short", "HEAD").strip() or "unknown"
        _VERSION = head + ("+dirty" if _git("status", "--porcelain", "--", "src").strip() else "")
    return _VERSION


_FINGERPRINT = None


def simulator_fingerprint() -> str:
    """The simulator code a measurement depends on: git's tree hash of src/ at HEAD, plus a
    hash of the uncommitted changes under src/ (the diff and untracked files' contents), if any;
    "unknown" without git. Commits that leave src/ alone keep it."""
    global _FINGERPRINT
    if _FINGERPRINT is None:
        tree = _git("rev-parse", "HEAD:src").strip()
        if not tree:
            _FINGERPRINT = "unknown"
            return _FINGERPRINT
        dirty = _git("diff", "HEAD", "--", "src")
        for name in _git("ls-files", "--others", "--exclude-standard", "--", "src").split():
            try:
                dirty += name + (ROOT / name).read_text(errors="replace")
            except OSError:
                dirty += name
        _FINGERPRINT = tree[:12] + (("+" + hashlib.sha1(dirty.encode()).hexdigest()[:8])
                                    if dirty else "")
    return _FINGERPRINT


def run_record(case: str, label: str, run) -> dict:
    """RunRecord (as a dict) of a ``common.Run``."""
    sc_cells = list(run.model.grid.shape)
    per_cell = _per_cell(run)
    return asdict(RunRecord(case=case, label=label, dim=run.model.grid.dim, cells=sc_cells,
                            h=run.model.grid.cell_size, particles=int(run.state.count),
                            per_cell=per_cell, sim_time=float(run.state.t), steps=int(run.steps),
                            wall=float(run.wall)))


def _per_cell(run) -> int:
    """Particles per cell along an axis, from the particle mass (rho h^d / n^d)."""
    grid = run.model.grid
    full = run.model.material.density * grid.cell_size ** grid.dim
    return int(round((full / float(run.state.m[0])) ** (1.0 / grid.dim)))


def fmt(x, digits=3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}g}"
