"""Side by side with Newton's implicit MPM (issue 6): the same sand block collapsing onto the
floor, in Newton 1.8 on the CPU and in sandflow, for the same simulated time, in one run.

    python benchmarks/compare_newton.py [--block LX LY LZ] [--voxel 0.1] [--sim-time 0.5]
        [--friction 0.68] [--density 1000] [--per-cell 3] [--only newton|sandflow]
        [--newton-python PATH] [--no-save]

Newton is an optional benchmark dependency, in its own virtual environment (never the
project's; see benchmarks/README.md):

    python3 -m venv /tmp/newton-venv
    /tmp/newton-venv/bin/pip install newton==1.8.0 warp-lang usd-core

and is run as ``$NEWTON_PYTHON benchmarks/newton_driver.py`` (default
/tmp/newton-venv/bin/python); sandflow runs in this interpreter's environment. Each code runs
in its own process, one after the other, so they do not compete for the cores; with
--repeats R they alternate R times and each code's fastest run is kept (a shared machine's
load varies by several times within minutes).

The scene (Newton's ``mpm_granular`` example, with its box collider removed and the block put
on the ground, see newton_driver.py): a block LX x LY x LZ (default 1 m cube) of sand of
density 1000 kg/m^3 resting on the floor, gravity 10 m/s^2, voxel (cell) 0.1 m, friction
coefficient mu = 0.68, simulated for --sim-time seconds (Newton: fixed dt = 1/60 s).

Mapping to sandflow:
- friction: Newton's yield surface is sqrt(J2) = |dev sigma|_F / sqrt(2) <= mu p (its stress
  dofs use the half-Frobenius norm, and the spherical dof is p sqrt(3/2): see
  YieldParamVec and SymmetricTensorMapper in Newton/Warp). sandflow's set is
  |s|_F <= sqrt(3) alpha p, so alpha = sqrt(2/3) mu (0.555 for mu = 0.68), which is also
  what [material] friction_angle = atan(mu) = 34.2 deg gives. sandflow applies it as the box
  |s_ij| <= alpha p (docs/scene-format.md), which is not isotropic.
- particles: Newton seeds 3 per voxel per axis on a jittered lattice including both ends
  (ceil(3 L / dx) + 1 per axis: 29,791 for the 1 m cube); sandflow --per-cell 3 seeds 27 per
  cell (27,000): the same density of samples, 9% fewer particles.
- boundary: Newton's ground plane (friction 0.5) and no walls; sandflow's domain is a closed box
  with Coulomb walls of friction alpha, 3 block widths wide (the sand must not reach the side
  walls: the script says how close it came) and 1.5 block heights tall.
- time step: Newton 1/60 s fixed; sandflow adaptive (CFL 0.5 cell, at most 1/60 s).
- Newton's other settings are its example's defaults: Young's modulus 1e15 Pa, yield pressure
  1e12 Pa (a rigid-plastic material like sandflow's), air drag 1 (a small numerical mass added
  to grid nodes), APIC transfer.

Timing: the first step of each code (Warp's kernel compilation or loading from its cache;
sandflow: Numba's, after a compile warm-up on a tiny scene) is reported apart and left out;
the rest gives wall seconds per simulated second. The ratio newton / sandflow > 1 means
sandflow is faster. The final shapes are compared with the same measures (particles' height,
half-width of the deposit along the axes from the block's centre, runout beyond the block's
half-width, height profile), so that "equal validation" can be judged.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import _common as C

DEFAULT_NEWTON_PYTHON = "/tmp/newton-venv/bin/python"


def alpha_from_mu(mu: float) -> float:
    return math.sqrt(2.0 / 3.0) * mu


def sandflow_scene(block, voxel, friction, density, per_cell, width_factor=3.0,
                   height_factor=1.5):
    lx, ly, lz = block
    nx = int(math.ceil(width_factor * lx / voxel / 2)) * 2
    ny = int(math.ceil(width_factor * ly / voxel / 2)) * 2
    nz = int(math.ceil(height_factor * lz / voxel))
    size = [nx * voxel, ny * voxel, nz * voxel]
    cx, cy = size[0] / 2, size[1] / 2
    data = {"domain": {"size": size, "cell_size": voxel, "gravity": [0.0, 0.0, -10.0]},
            "material": {"density": density, "alpha": alpha_from_mu(friction)},
            "time": {"end": 100.0},
            "particles": {"per_cell": per_cell},
            "sand": [{"shape": "box", "min": [cx - lx / 2, cy - ly / 2, 0.0],
                      "max": [cx + lx / 2, cy + ly / 2, lz]}]}
    return data, (cx, cy)


def sandflow_worker(a) -> dict:
    from sandflow.scene import parse_scene
    from sandflow.simulation import build
    from sandflow.solver.step import step, time_step

    compile_s = C.compile_warmup(3)
    data, center = sandflow_scene(a.block, a.voxel, a.friction, a.density, a.per_cell)
    t0 = time.perf_counter()
    model, state = build(parse_scene(data))
    setup = time.perf_counter() - t0
    x0 = state.x.copy()
    T = a.sim_time
    walls, dts, rows = [], [], []
    while T - state.t > 1e-9:
        t = time.perf_counter()
        dt = time_step(model, state, T - state.t)
        st = step(model, state, dt)
        walls.append(time.perf_counter() - t)
        dts.append(dt)
        rows.append(st)
        if not np.isfinite(state.x).all():
            raise FloatingPointError(f"non-finite positions at t = {state.t}")
    w = a.warmup
    timed, tdt, trow = walls[w:], dts[w:], rows[w:]
    n = len(timed)
    phases = {k: sum(r.times[k] for r in trow) / n for k in trow[0].times} if n else {}
    np.savez(a.out, x=state.x, x0=x0)
    domain = data["domain"]["size"]
    return {
        "code": "sandflow", "particles": state.count, "voxel_size": a.voxel,
        "grid": list(model.grid.shape), "alpha": model.material.alpha,
        "steps": len(walls), "warmup_steps": w, "warmup_step_seconds": walls[:w],
        "compile_warmup_seconds": compile_s, "setup_seconds": setup,
        "sim_time": state.t, "timed_sim_time": float(sum(tdt)),
        "dt_mean": float(np.mean(tdt)) if n else None,
        "seconds_per_step": float(np.mean(timed)) if n else None,
        "seconds_per_simulated_second": float(sum(timed) / sum(tdt)) if n else None,
        "phase_seconds_per_step": phases,
        "pressure_iterations_per_step": float(np.mean([r.pressure_iterations for r in trow])) if n else None,
        "friction_iterations_per_step": float(np.mean([r.friction_iterations for r in trow])) if n else None,
        "density_iterations_per_step": float(np.mean([r.density_iterations for r in trow])) if n else None,
        "region_cells_mean": float(np.mean([r.region_cells for r in trow])) if n else None,
        "step_seconds": walls, "step_dt": dts, "peak_rss_bytes": C.peak_rss_bytes(),
        "center": list(center), "domain": domain,
        "wall_clearance": float(min(state.x[:, 0].min(), state.x[:, 1].min(),
                                    domain[0] - state.x[:, 0].max(),
                                    domain[1] - state.x[:, 1].max())),
        "numba_threads": C.machine()["numba_threads"],
    }


def shape(x, center, voxel, half_width) -> dict:
    """Measures of a deposit: heights, the half-width along the axes (Chebyshev distance from
    the block's centre axis), runout beyond the block's half-width, and a height profile."""
    dx, dy, z = x[:, 0] - center[0], x[:, 1] - center[1], x[:, 2]
    cheb = np.maximum(np.abs(dx), np.abs(dy))
    r = np.hypot(dx, dy)
    edges = np.arange(0.0, cheb.max() + voxel, voxel)
    profile = []
    for lo in edges:
        sel = (cheb >= lo) & (cheb < lo + voxel)
        profile.append(float(np.percentile(z[sel], 95)) if sel.sum() >= 20 else 0.0)
    return {"height_max": float(z.max()), "height_p99": float(np.percentile(z, 99)),
            "z_centroid": float(z.mean()),
            "half_width_p99": float(np.percentile(cheb, 99)),
            "half_width_max": float(cheb.max()),
            "radius_p99": float(np.percentile(r, 99)),
            "runout_p99": float(np.percentile(cheb, 99) - half_width),
            "profile_bin": voxel, "height_profile_p95": profile}


def run_worker(cmd, label, env=None):
    print(f"running {label}: {' '.join(cmd[:2])} ...", flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, env=env)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        print(f"  {label} failed (exit status {proc.returncode})", flush=True)
        return None
    rec = json.loads(lines[-1][len("RESULT "):])
    rec["process_seconds"] = time.perf_counter() - t0
    print(f"  done in {rec['process_seconds']:.1f} s", flush=True)
    return rec


def fmt(v, f="{:.3f}"):
    return "-" if v is None else f.format(v)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--block", type=float, nargs=3, default=[1.0, 1.0, 1.0],
                    metavar=("LX", "LY", "LZ"), help="sand block [m] (default 1 m cube)")
    ap.add_argument("--voxel", type=float, default=0.1)
    ap.add_argument("--sim-time", type=float, default=0.5)
    ap.add_argument("--friction", type=float, default=0.68, help="Newton's mu")
    ap.add_argument("--density", type=float, default=1000.0)
    ap.add_argument("--per-cell", type=int, default=3, help="sandflow particles per cell per axis")
    ap.add_argument("--warmup", type=int, default=1, help="untimed first steps of each code")
    ap.add_argument("--only", choices=["newton", "sandflow"])
    ap.add_argument("--repeats", type=int, default=1,
                    help="run the two codes alternately R times; keep each one's fastest run")
    ap.add_argument("--sandflow-threads", type=int,
                    help="NUMBA_NUM_THREADS for sandflow (default: Numba's, all cores)")
    ap.add_argument("--newton-python",
                    default=os.environ.get("NEWTON_PYTHON", DEFAULT_NEWTON_PYTHON))
    ap.add_argument("--results")
    ap.add_argument("--no-save", action="store_true")
    ap.add_argument("--sandflow-worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    # Newton runs whole 1/60 s steps: simulate the same whole number of them in both codes
    a.sim_time = max(a.warmup + 1, round(a.sim_time * 60)) / 60.0

    if a.sandflow_worker:
        print("RESULT " + json.dumps(sandflow_worker(a)), flush=True)
        return 0

    m = C.machine()
    print(f"compare_newton, commit {C.git_commit()}, {C.machine_line(m)}")
    print(f"block {a.block} m on the floor, voxel {a.voxel} m, mu {a.friction} "
          f"(sandflow alpha {alpha_from_mu(a.friction):.4f}), density {a.density}, "
          f"{a.sim_time:.4f} s simulated\n", flush=True)
    tmp = Path(tempfile.mkdtemp(prefix="compare_newton_"))
    common = ["--block", *map(str, a.block), "--voxel", str(a.voxel), "--sim-time",
              str(a.sim_time), "--friction", str(a.friction), "--density", str(a.density),
              "--warmup", str(a.warmup)]
    env = dict(os.environ)
    if a.sandflow_threads:
        env["NUMBA_NUM_THREADS"] = str(a.sandflow_threads)
    runs = {"newton": [], "sandflow": []}
    have_newton = Path(a.newton_python).exists()
    if a.only != "sandflow" and not have_newton:
        print(f"Newton's python {a.newton_python} not found: install Newton as "
              f"benchmarks/README.md says, or pass --newton-python; running sandflow only\n")
    for rep in range(a.repeats):
        if a.only != "sandflow" and have_newton:
            r = run_worker([a.newton_python, str(C.HERE / "newton_driver.py"),
                            "--out", str(tmp / f"newton{rep}.npz"), *common], "Newton")
            if r:
                r["npz"] = str(tmp / f"newton{rep}.npz")
                runs["newton"].append(r)
        if a.only != "newton":
            r = run_worker([sys.executable, __file__, "--sandflow-worker", "--out",
                            str(tmp / f"sandflow{rep}.npz"), "--per-cell", str(a.per_cell),
                            *common], "sandflow", env)
            if r:
                r["npz"] = str(tmp / f"sandflow{rep}.npz")
                runs["sandflow"].append(r)
    res = {}
    for k, rs in runs.items():
        if rs:
            res[k] = min(rs, key=lambda r: r["seconds_per_simulated_second"])
            res[k]["all_seconds_per_simulated_second"] = [r["seconds_per_simulated_second"]
                                                          for r in rs]
    res = {k: v for k, v in res.items() if v}
    half = a.block[0] / 2
    for k, r in res.items():
        d = np.load(r.pop("npz"))
        r["shape_initial"] = shape(d["x0"], r["center"], a.voxel, half)
        r["shape_final"] = shape(d["x"], r["center"], a.voxel, half)
        r.pop("step_seconds", None) if len(r.get("step_seconds", [])) > 400 else None
    shutil.rmtree(tmp, ignore_errors=True)

    names = list(res)
    col = 24
    print("\n" + " " * 36 + "".join(f"{n:>{col}}" for n in names))

    def row(label, get, f="{:.3f}"):
        vals = []
        for n in names:
            try:
                vals.append(fmt(get(res[n]), f))
            except (KeyError, TypeError):
                vals.append("-")
        print(f"{label:<36}" + "".join(f"{v:>{col}}" for v in vals))

    row("particles", lambda r: r["particles"], "{:d}")
    row("threads", lambda r: 1 if r["code"] == "newton" else r["numba_threads"], "{:d}")
    row("steps (untimed first)", lambda r: r["steps"], "{:d}")
    row("mean dt [s]", lambda r: r.get("dt_mean", r.get("dt")), "{:.4f}")
    row("first step (compile) [s]", lambda r: r["warmup_step_seconds"][0], "{:.2f}")
    row("wall s per step", lambda r: r["seconds_per_step"], "{:.3f}")
    row("wall s per simulated s", lambda r: r["seconds_per_simulated_second"], "{:.2f}")
    if a.repeats > 1:
        row("  (all runs)", lambda r: " ".join(f"{v:.1f}" for v in
                                               r["all_seconds_per_simulated_second"]), "{}")
    row("peak RSS [MiB]", lambda r: C.mib(r["peak_rss_bytes"]), "{:.0f}")
    for key, label in [("height_max", "height, max [m]"), ("height_p99", "height, 99th pct [m]"),
                       ("z_centroid", "centroid height [m]"),
                       ("half_width_p99", "half-width, 99th pct [m]"),
                       ("runout_p99", "runout beyond block, 99th pct [m]")]:
        row(f"initial {label}", lambda r, k=key: r["shape_initial"][k])
        row(f"final {label}", lambda r, k=key: r["shape_final"][k])
    if "sandflow" in res:
        s = res["sandflow"]
        print(f"\nsandflow phases [s/step]: " + "  ".join(
            f"{k} {v:.3f}" for k, v in s["phase_seconds_per_step"].items())
            + f"; QP iterations/step: pressure {s['pressure_iterations_per_step']:.0f}, "
            f"friction {s['friction_iterations_per_step']:.0f}; closest approach to a side wall "
            f"{s['wall_clearance']:.2f} m")
    for n in names:
        p = res[n]["shape_final"]["height_profile_p95"]
        print(f"{n} final height profile (95th pct z per {a.voxel} m of half-width): "
              + " ".join(f"{v:.2f}" for v in p))
    rec = {"block": a.block, "voxel": a.voxel, "sim_time": a.sim_time, "friction_mu": a.friction,
           "alpha": alpha_from_mu(a.friction), "density": a.density, "results": res}
    if len(res) == 2:
        ratio = (res["newton"]["seconds_per_simulated_second"]
                 / res["sandflow"]["seconds_per_simulated_second"])
        rec["ratio_newton_over_sandflow"] = ratio
        print(f"\nratio of wall time per simulated second, Newton / sandflow: {ratio:.3f} "
              f"({'sandflow' if ratio > 1 else 'Newton'} faster; target >= 3)")
    if not a.no_save and res:
        C.append_result(C.stamp(rec, "compare_newton"), a.results)
    return 0 if res else 1


if __name__ == "__main__":
    sys.exit(main())
