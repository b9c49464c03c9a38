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

from tinyrun import cli, cli_env, tiny_scene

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
    for key in ("x", "v", "m", "pressure", "stress", "density_potential"):
        va, vb = getattr(sa, key), getattr(sb, key)
        assert (va is None and vb is None) or np.array_equal(va, vb), key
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
