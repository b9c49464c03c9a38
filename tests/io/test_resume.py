"""Checkpoint and restart: a run killed mid-way (SIGKILL, or interrupted) and resumed with
--resume writes the same frames, bit for bit, as a run that was never interrupted."""
import json
import signal
import subprocess
import time

import numpy as np
import pytest

import sandflow.simulation as simulation
from sandflow.io.checkpoint import load_checkpoint
from sandflow.cli import main

import sys

from tinyrun import SRC, cli, cli_env, tiny_scene

END, FPS = 1, 20            # 20 frames of a 20 x 10 grid: a few seconds


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of the tiny scene."""
    tmp = tmp_path_factory.mktemp("reference")
    scene = tiny_scene(tmp / "tiny.toml", end=END, fps=FPS)
    out = tmp / "run"
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 0
    return scene, out


def assert_same_frames(a, b):
    fa = sorted(p.name for p in (a / "frames").glob("*.npz"))
    fb = sorted(p.name for p in (b / "frames").glob("*.npz"))
    assert fa == fb and len(fa) == END * FPS + 1
    for name in fa:
        with np.load(a / "frames" / name) as da, np.load(b / "frames" / name) as db:
            assert sorted(da.files) == sorted(db.files)
            for key in da.files:
                assert np.array_equal(da[key], db[key]), (name, key)
    # the full float64 state at the end, warm starts included
    sa, sb = load_checkpoint(a).state, load_checkpoint(b).state
    for key in ("x", "v", "m"):
        assert np.array_equal(getattr(sa, key), getattr(sb, key)), key
    for key in ("pressure", "stress", "density_potential"):     # region.RegionArrays
        va, vb = getattr(sa, key), getattr(sb, key)
        assert (va is None and vb is None) or va.same(vb), key
    assert sa.t == sb.t and sa.steps == sb.steps


def test_sigkill_then_resume_is_bitwise_equal(reference, tmp_path):
    scene, ref = reference
    out = tmp_path / "run"
    proc = subprocess.Popen(cli("run", scene, "--out", out, "--quiet"), env=cli_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (out / "frames" / "00002.npz").exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.005)
    assert proc.poll() is None, "the run ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    killed_at = load_checkpoint(out).frame
    assert 1 <= killed_at < END * FPS      # frame 2 may be on disk before its checkpoint
    assert json.loads((out / "summary.json").read_text())["status"] == "running"

    res = subprocess.run(cli("run", scene, "--out", out, "--resume", "--quiet"), env=cli_env(),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert_same_frames(ref, out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["resumed_at_frames"] == [killed_at]
    ref_summary = json.loads((ref / "summary.json").read_text())
    for key in ("steps", "pressure_iterations", "friction_iterations", "density_iterations",
                "density_passes", "max_overfill"):
        assert summary[key] == ref_summary[key], key
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert [r["frame"] for r in log] == list(range(END * FPS + 1))


def test_interrupt_then_resume(reference, tmp_path, monkeypatch, capsys):
    """Ctrl-C (KeyboardInterrupt) mid-frame: exit 130, status 'interrupted', resumable."""
    scene, ref = reference
    out = tmp_path / "run"
    real_step, calls = simulation.step, [0]

    def step(model, state, dt):
        calls[0] += 1
        if calls[0] == 23:
            raise KeyboardInterrupt
        return real_step(model, state, dt)

    monkeypatch.setattr(simulation, "step", step)
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 130
    err = capsys.readouterr().err
    assert "--resume" in err and len(err.strip().splitlines()) == 1
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    monkeypatch.setattr(simulation, "step", real_step)
    assert main(["run", str(scene), "--out", str(out), "--quiet", "--resume"]) == 0
    assert_same_frames(ref, out)


def test_resume_of_a_finished_run_is_a_no_op(reference, tmp_path):
    scene, ref = reference
    before = (ref / "frames" / "00020.npz").read_bytes()
    assert main(["run", str(scene), "--out", str(ref), "--quiet", "--resume"]) == 0
    assert (ref / "frames" / "00020.npz").read_bytes() == before


def test_resume_refuses_another_scene(reference, tmp_path, capsys):
    scene, ref = reference
    code = main(["run", str(scene), "--out", str(ref), "--resume", "--quiet",
                 "--set", "material.alpha=0.7"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "material.alpha" in err and "0.7" in err and "differs" in err

    other = tiny_scene(tmp_path / "other.toml", end=END, fps=10)
    assert main(["run", str(other), "--out", str(ref), "--resume", "--quiet"]) == 2
    assert "time.fps" in capsys.readouterr().err


def test_resume_without_checkpoint(tmp_path, capsys):
    scene = tiny_scene(tmp_path / "tiny.toml")
    assert main(["run", str(scene), "--out", str(tmp_path / "none"), "--resume", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "checkpoint.npz" in err and "nothing to resume" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_at_a_step_end_with_a_checkpoint_and_resumes_bitwise(reference, tmp_path,
                                                                            sig):
    """SIGTERM / SIGINT: the run finishes its step, checkpoints that step (within a frame),
    exits 130; --resume writes the frames, totals and log of the uninterrupted run."""
    scene, ref = reference
    out = tmp_path / "run"
    proc = subprocess.Popen(cli("run", scene, "--out", out, "--quiet"), env=cli_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "frames" / "00002.npz").exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.005)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "checkpoint written" in err and "--resume" in err and len(err.strip().splitlines()) == 1
    ck = load_checkpoint(out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert ck.state.steps == summary["steps"] and ck.frame == summary["last_frame"]
    assert ck.state.t >= ck.frame / FPS          # the step it stopped at, possibly within a frame

    res = subprocess.run(cli("run", scene, "--out", out, "--resume", "--quiet"), env=cli_env(),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert_same_frames(ref, out)
    summary = json.loads((out / "summary.json").read_text())
    ref_summary = json.loads((ref / "summary.json").read_text())
    for key in ("steps", "pressure_iterations", "friction_iterations", "density_iterations",
                "density_passes", "max_overfill"):
        assert summary[key] == ref_summary[key], key
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    ref_log = [json.loads(line) for line in (ref / "log.jsonl").read_text().splitlines()]
    for a, b in zip(log, ref_log, strict=True):
        for key in ("frame", "t", "steps", "frame_steps", "dt_min", "dt_max",
                    "friction_iterations", "pressure_iterations"):
            assert a[key] == b[key], (a["frame"], key)


def test_stopping_within_a_frame_checkpoints_that_step(reference, tmp_path):
    """In-process: a stop asked for during step 23 (within frame 5 or so) takes effect when
    the step ends; the checkpoint holds t and steps of that step."""
    import threading

    from sandflow.scene import load_scene
    scene_file, ref = reference
    out = tmp_path / "run"
    stop = threading.Event()
    real_step, calls = simulation.step, [0]

    def step(model, state, dt):
        calls[0] += 1
        if calls[0] == 23:
            stop.set()
        return real_step(model, state, dt)

    simulation_step = simulation.step
    simulation.step = step
    try:
        with pytest.raises(simulation.Interrupted) as info:
            simulation.run(load_scene(scene_file), out, progress=False, stop=stop)
    finally:
        simulation.step = simulation_step
    ck = load_checkpoint(out)
    assert ck.state.steps == 23 == info.value.steps and ck.state.t == info.value.t
    assert ck.meta["partial_frame"]["steps"] == 23 - sum(
        json.loads(line)["frame_steps"] for line in (out / "log.jsonl").read_text().splitlines())
    assert main(["run", str(scene_file), "--out", str(out), "--quiet", "--resume"]) == 0
    assert_same_frames(ref, out)


def test_a_folder_in_use_is_refused(reference, tmp_path, capsys):
    from sandflow.io.lock import RunFolderLock
    scene, _ = reference
    out = tmp_path / "run"
    assert main(["run", str(scene), "--out", str(out), "--quiet", "--set", "time.end=0.1"]) == 0
    before = {p.name: p.read_bytes() for p in (out / "frames").iterdir()}
    holder = subprocess.Popen([sys.executable, "-c",
                               "import sys, time; sys.path.insert(0, sys.argv[1]); "
                               "from sandflow.io.lock import RunFolderLock; "
                               "l = RunFolderLock(sys.argv[2]); l.acquire(); print('held', flush=True); "
                               "time.sleep(60)", SRC, str(out)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        for extra in ([], ["--resume"]):
            code = main(["run", str(scene), "--out", str(out), "--quiet", "--set",
                         "time.end=0.1", *extra])
            err = capsys.readouterr().err
            assert code == 2 and "in use by another sandflow run" in err, err
            assert f"process {holder.pid}" in err and len(err.strip().splitlines()) == 1
        assert {p.name: p.read_bytes() for p in (out / "frames").iterdir()} == before
    finally:
        holder.kill()
        holder.wait()
    with RunFolderLock(out):            # released when its holder died
        pass


def test_out_on_a_foreign_folder_is_refused(reference, tmp_path, capsys):
    scene, _ = reference
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "chapter1.tex").write_text("precious")
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "not a sandflow run folder" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == ["chapter1.tex"]


def test_a_full_disk_stops_with_exit_3_and_the_run_resumes(reference, tmp_path, monkeypatch,
                                                           capsys):
    import errno
    scene, ref = reference
    out = tmp_path / "run"
    real = simulation.write_frame

    def write_frame(out_dir, index, **arrays):
        if index == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(out_dir))
        return real(out_dir, index, **arrays)

    monkeypatch.setattr(simulation, "write_frame", write_frame)
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 3
    err = capsys.readouterr().err
    assert "No space left on device" in err and "--resume" in err
    assert len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in (out / "frames").iterdir()) == [f"{i:05d}.npz" for i in range(3)]
    assert load_checkpoint(out).frame == 2
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"
    monkeypatch.setattr(simulation, "write_frame", real)
    assert main(["run", str(scene), "--out", str(out), "--quiet", "--resume"]) == 0
    assert_same_frames(ref, out)


def test_a_run_folder_written_before_the_solver_subpackage_resumes_bitwise(tmp_path):
    """tests/io/data/pre_move/run: written by sandflow at 621abda (checkpoint format 1, the body
    recorded as sandflow.bodies:RigidBody) and interrupted; today's sandflow resumes it, and
    every frame (those written then and those written now) equals a fresh run's, bit for bit."""
    import shutil
    from pathlib import Path
    data = Path(__file__).parent / "data" / "pre_move"
    old = tmp_path / "old"
    shutil.copytree(data / "run", old)
    assert load_checkpoint(old).frame == 5
    fresh = tmp_path / "fresh"
    # the run predates the multigrid pressure default and friction_step_share: it resumes as it
    # ran (MPRGP, no cap on the FISTA start), which a fresh run reproduces with those settings
    assert main(["run", str(data / "scene.toml"), "--out", str(fresh), "--quiet",
                 "--set", 'solver.pressure_solver="mprgp"',
                 "--set", "solver.friction_step_share=1"]) == 0
    assert main(["run", str(data / "scene.toml"), "--out", str(old), "--quiet", "--resume"]) == 0
    names = sorted(p.name for p in (fresh / "frames").glob("*.npz"))
    assert names == sorted(p.name for p in (old / "frames").glob("*.npz")) and len(names) == 11
    for name in names:
        with np.load(fresh / "frames" / name) as a, np.load(old / "frames" / name) as b:
            # frames 0-5 were written at 621abda, before the particle ids (issue 17); the
            # resumed ones carry them, equal to a fresh run's
            written_then = int(name[:5]) <= 5
            assert sorted(a.files) == sorted(set(b.files) | ({"id"} if written_then else set()))
            assert "body_x" in a.files and ("id" in b.files) != written_then
            for key in b.files:
                assert np.array_equal(a[key], b[key]), (name, key)


def test_a_run_recorded_before_a_setting_existed_resumes_only_with_its_old_value():
    """A key added to the settings later (``simulation.ADDED_LATER``) that the run's record
    lacks counts as the value that does what the run did; any other value is a difference."""
    from sandflow.simulation import ADDED_LATER, scene_difference, with_added_keys
    assert len(ADDED_LATER) >= 2
    recorded = {"solver": {"cfl": 0.5}}
    now = {"solver": {"cfl": 0.5}}
    for (table, key), old in ADDED_LATER.items():
        assert table == "solver"
        now[table][key] = old
    assert scene_difference(with_added_keys(recorded), now) is None
    for (table, key), old in ADDED_LATER.items():
        other = 0.05 if isinstance(old, float) else "other"
        changed = {table: {**now[table], key: other}}
        diff = scene_difference(with_added_keys(recorded), changed)
        shown = f'"{other}"' if isinstance(other, str) else other
        assert diff.startswith(f"{table}.{key}: ") and diff.endswith(f"in the run, {shown} now"), diff
    assert recorded == {"solver": {"cfl": 0.5}}        # the record itself is left as it was
    assert with_added_keys(None) is None


def test_a_run_recorded_before_a_default_changed_resumes_as_it_ran_unless_told_otherwise(
        tmp_path, capsys):
    """An ``ADDED_LATER`` setting the run's record lacks: the resume takes the run's old value
    (``simulation.as_it_ran``) when the scene does not set the key, and refuses, naming the
    key, when the scene sets another value."""
    import shutil
    from pathlib import Path
    data = Path(__file__).parent / "data" / "pre_move"
    old = tmp_path / "old"
    shutil.copytree(data / "run", old)
    assert main(["run", str(data / "scene.toml"), "--out", str(old), "--quiet", "--resume",
                 "--set", 'solver.pressure_solver="multigrid"']) == 2
    err = capsys.readouterr().err
    assert "solver.pressure_solver" in err and len(err.strip().splitlines()) == 1
    from sandflow.scene import load_scene
    from sandflow.simulation import as_it_ran
    from sandflow.solver.config import PressureSolver
    scene = load_scene(data / "scene.toml")
    assert scene.settings.pressure_solver == PressureSolver.MULTIGRID
    assert as_it_ran(scene, {"solver": {}}).settings.pressure_solver == PressureSolver.MPRGP
    kept = as_it_ran(scene, {"solver": {"pressure_solver": "multigrid"}})
    assert kept.settings.pressure_solver == PressureSolver.MULTIGRID
    # the friction step: runs recorded before friction_step_start took the fixed step (2)
    assert scene.settings.friction_step_start == 1.0
    assert as_it_ran(scene, {"solver": {}}).settings.friction_step_start == 2.0
    kept = as_it_ran(scene, {"solver": {"friction_step_start": 1.0}})
    assert kept.settings.friction_step_start == 1.0
    # the inexact passes' friction floor and the V-cycle's sweeps: runs recorded before them had
    # no floor and one sweep
    old_run = as_it_ran(scene, {"solver": {}}).settings
    assert (old_run.friction_inner_tol, old_run.pressure_mg_sweeps) == (0.0, 1)
    assert old_run.friction_step_share == 1.0
    kept = as_it_ran(scene, {"solver": {"friction_step_share": scene.settings.friction_step_share}})
    assert kept.settings.friction_step_share == scene.settings.friction_step_share
    kept = as_it_ran(scene, {"solver": {"friction_inner_tol": scene.settings.friction_inner_tol,
                                        "pressure_mg_sweeps": scene.settings.pressure_mg_sweeps}})
    assert kept.settings.friction_inner_tol == scene.settings.friction_inner_tol
    assert kept.settings.pressure_mg_sweeps == scene.settings.pressure_mg_sweeps
