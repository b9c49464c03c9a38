"""Shared helpers of the benchmark scripts: machine and commit records, peak memory, a timed
stepping loop that keeps warm-up (Numba compilation, first step) out of the timings, and the
results file.

Only the standard library, NumPy and sandflow are used (no psutil): peak RSS comes from
``resource.getrusage`` (Linux: KiB), current RSS from /proc/self/statm.
"""
from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import sandflow  # noqa: F401  (first: it asks for single-threaded BLAS before NumPy loads)
import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results.jsonl"


def git_commit() -> str:
    """Short commit of the working tree, with '+dirty' when tracked files differ from it (the
    results file itself, which the benchmarks append to, does not count)."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, cwd=ROOT, timeout=10).stdout.strip() or "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
                                ":(exclude)benchmarks/results.jsonl"],
                               capture_output=True, text=True, cwd=ROOT, timeout=10).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict:
    """CPU model, logical CPUs (and those this process may use), Numba threads, memory, load."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    try:
        import numba
        threads = numba.get_num_threads()
    except Exception:                                   # noqa: BLE001 - optional
        threads = None
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        mem = None
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {"cpu": cpu_model(), "arch": platform.machine(), "cores": os.cpu_count(),
            "usable_cores": usable, "numba_threads": threads,
            "memory_gib": round(mem / 2**30, 1) if mem else None,
            "loadavg_1min": round(load[0], 2) if load else None,
            "python": platform.python_version(), "numpy": np.__version__}


def machine_line(m: dict) -> str:
    return (f"{m['cpu']}, {m['cores']} cores ({m['usable_cores']} usable, "
            f"{m['numba_threads']} Numba threads), load {m['loadavg_1min']}")


def peak_rss_bytes() -> int:
    """Peak resident set size of this process so far [bytes]."""
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(r) * (1 if sys.platform == "darwin" else 1024)


def rss_bytes() -> int:
    """Current resident set size [bytes] (Linux; falls back to the peak)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return peak_rss_bytes()


def mib(b) -> float:
    return b / 2**20


def occupied_cells(x: np.ndarray, h: float) -> int:
    """Number of distinct grid cells holding at least one particle."""
    if len(x) == 0:
        return 0
    c = np.floor(x / h).astype(np.int64)
    c -= c.min(axis=0)
    n = c.max(axis=0) + 1
    lin = np.ravel_multi_index(c.T, tuple(n))
    return int(np.unique(lin).size)


def stamp(rec: dict, benchmark: str) -> dict:
    """Add the benchmark name, commit, date and machine to a result record."""
    m = machine()
    rec = {"benchmark": benchmark, **rec}
    rec.update(commit=git_commit(), date=time.strftime("%Y-%m-%d %H:%M:%S"),
               machine=f"{m['arch']} {m['cores']} cpus {m['cpu']}", machine_info=m)
    return rec


def append_result(rec: dict, path: Path | str | None = None) -> Path:
    path = Path(path) if path else RESULTS
    with open(path, "a") as fh:
        fh.write(json.dumps(rec) + "\n")
    return path


def compile_warmup(dim: int, bodies: bool = False, steps: int = 3) -> float:
    """Step a tiny scene of the same dimension (overlapping sand blocks, so that the density
    correction runs too; a sphere if ``bodies``) so that every Numba kernel a step may use is
    compiled, or loaded from the cache, before anything is timed. Returns its wall time [s]."""
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    from sandflow.solver.step import step, time_step

    n = 0.4
    data = {"domain": {"size": [n] * dim, "cell_size": 0.05}, "material": {"alpha": 0.5},
            "time": {"end": 1.0},
            "sand": [{"shape": "box", "min": [0.0] * dim, "max": [0.2] * dim},
                     {"shape": "box", "min": [0.05] * dim, "max": [0.15] * dim}]}
    if bodies:
        data["body"] = [{"shape": "sphere", "center": [0.3] * (dim - 1) + [0.25],
                         "radius": 0.06, "density": 800.0}]
    t0 = time.perf_counter()
    model, state = build(parse_scene(data))
    for _ in range(steps):
        step(model, state, time_step(model, state, 1e9))
    return time.perf_counter() - t0


def run_steps(model, state, steps: int, warmup: int = 1, budget: float | None = None,
              log=None) -> dict:
    """Step ``state``: ``warmup`` steps first (timed apart: the first one pays Numba's
    compilation or its loading from the cache, and the operators of the first region), then up
    to ``steps`` timed steps (fewer if ``budget`` seconds of timed stepping are spent, at least
    one). Returns the timings and solver statistics of the timed steps."""
    from sandflow.solver.step import step, time_step

    def one():
        t0 = time.perf_counter()
        dt = time_step(model, state, 1e9)
        st = step(model, state, dt)
        wall = time.perf_counter() - t0
        if not (np.isfinite(state.x).all() and np.isfinite(state.v).all()):
            raise FloatingPointError(f"non-finite particle state at step {state.steps}")
        return st, wall

    warm = []
    for k in range(warmup):
        st, wall = one()
        warm.append(wall)
        if log:
            log(f"  warm-up step {k + 1}: {wall:.3f} s")
    rows, walls = [], []
    t_start = time.perf_counter()
    for k in range(steps):
        st, wall = one()
        rows.append(st)
        walls.append(wall)
        if log:
            log(f"  step {k + 1}: {wall:.3f} s  (pressure {st.pressure_iterations}, "
                f"friction {st.friction_iterations} iterations)")
        if budget is not None and time.perf_counter() - t_start > budget and k + 1 < steps:
            if log:
                log(f"  budget of {budget:g} s spent after {k + 1} timed steps")
            break
    out = {"warmup_steps": warmup, "warmup_step_seconds": warm,
           "first_step_seconds": warm[0] if warm else None, "steps": len(rows),
           "steps_requested": steps, "sim_time_end": state.t}
    if not rows:
        return out
    n = len(rows)
    total = float(sum(walls))
    sim = float(sum(r.dt for r in rows))
    phases = {k: sum(r.times[k] for r in rows) / n for k in rows[0].times}
    phases["other"] = max(0.0, total / n - sum(phases.values()))
    qp_time = sum(r.times["pressure"] + r.times["friction"] for r in rows)
    qp_iters = sum(r.pressure_iterations + r.friction_iterations for r in rows)
    out.update({
        "seconds_per_step": total / n,
        "seconds_per_step_median": float(np.median(walls)),
        "seconds_per_step_min": float(min(walls)),
        "dt_mean": sim / n,
        "seconds_per_simulated_second": total / sim if sim > 0 else None,
        "sim_seconds_per_wall_second": sim / total if total > 0 else None,
        "phase_seconds_per_step": phases,
        "pressure_iterations_per_step": float(np.mean([r.pressure_iterations for r in rows])),
        "friction_iterations_per_step": float(np.mean([r.friction_iterations for r in rows])),
        "density_iterations_per_step": float(np.mean([r.density_iterations for r in rows])),
        "staggered_iterations": float(np.mean([r.staggered_iterations for r in rows])),
        "qp_seconds_per_iteration": qp_time / qp_iters if qp_iters else None,
        "pressure_residual_max": max(r.pressure_residual for r in rows),
        "friction_residual_max": max(r.friction_residual for r in rows),
        "region_cells_mean": float(np.mean([r.region_cells for r in rows])),
        "region_cells_max": int(max(r.region_cells for r in rows)),
        "max_phi": max(r.max_phi for r in rows),
    })
    return out


def loglog_slope(x, y) -> tuple[float, float]:
    """Least-squares slope and intercept of log(y) against log(x)."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    k, c = np.polyfit(lx, ly, 1)
    return float(k), float(c)
