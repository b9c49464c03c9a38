"""The run folder besides the frames: log.jsonl, summary.json with overrides, the progress bar,
and what a failed (NaN) run leaves."""
import json
import subprocess

import numpy as np
import pytest

import sandflow.simulation as simulation
from sandflow.cli import main
from sandflow.scene import load_scene
from sandflow.simulation import run

from tinyrun import cli, cli_env, tiny_scene

LOG_KEYS = {"frame", "t", "steps", "frame_steps", "dt_min", "dt_max", "pressure_iterations",
            "friction_iterations", "density_iterations", "staggered_iterations_max",
            "pressure_residual_max", "friction_residual_max", "density_residual_max", "max_phi",
            "max_phi_predicted", "yield_ratio_max", "max_overfill", "density_passes",
            "density_passes_max", "phase_times", "wall_time", "wall_total"}


def test_log_has_one_line_per_frame(tmp_path):
    scene = load_scene(tiny_scene(tmp_path / "tiny.toml", end=0.15, fps=20))
    out = tmp_path / "run"
    summary = run(scene, out, progress=False)
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert [r["frame"] for r in log] == [0, 1, 2, 3]
    for rec in log:
        assert set(rec) == LOG_KEYS
    assert np.allclose([r["t"] for r in log], [0, 0.05, 0.1, 0.15])
    steps = [r["steps"] for r in log]
    assert steps[0] == 0 and all(b > a for a, b in zip(steps, steps[1:]))
    assert steps[-1] == summary["steps"] == sum(r["frame_steps"] for r in log)
    for rec in log[1:]:
        assert 0 < rec["dt_min"] <= rec["dt_max"] <= scene.settings.max_dt + 1e-12
        assert rec["pressure_iterations"] > 0 and rec["max_phi"] > 0.5
        assert set(rec["phase_times"]) >= {"transfer", "density", "friction", "pressure"}
    assert sum(r["pressure_iterations"] for r in log) == summary["pressure_iterations"]
    assert sum(r["density_passes"] for r in log) == summary["density_passes"]
    assert max(r["max_overfill"] for r in log) == summary["max_overfill"]
    for rec in log[1:]:
        assert rec["density_passes"] <= rec["frame_steps"] * scene.settings.density_passes
        assert rec["density_passes_max"] <= scene.settings.density_passes
        assert 0.0 <= rec["max_overfill"] <= rec["max_phi"] - 1.0 + 1e-12 or rec["max_overfill"] == 0.0


def test_overrides_applied_and_recorded(tmp_path, capsys):
    scene = tiny_scene(tmp_path / "tiny.toml", end=0.05)
    out = tmp_path / "run"
    code = main(["run", str(scene), "--out", str(out), "--quiet", "--set", "material.alpha=0.7",
                 "--set", "domain.size=[0.4, 0.24]", "--set", "output.formats=['ply']",
                 "--set", "sand.1.velocity=[0.5, 0]"])
    assert code == 0, capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert s["overrides"] == ["material.alpha=0.7", "domain.size=[0.4, 0.24]",
                              "output.formats=['ply']", "sand.1.velocity=[0.5, 0]"]
    assert s["scene"]["material"]["alpha"] == 0.7 and s["material"]["alpha"] == 0.7
    assert s["scene"]["domain"]["size"] == [0.4, 0.24] and s["grid"] == [20, 12]
    assert s["scene"]["sand"][0]["velocity"] == [0.5, 0]
    assert s["scene_file"] == str(scene)
    assert (out / "ply" / "00000.ply").exists()
    with np.load(out / "frames" / "00000.npz") as d:
        assert np.allclose(d["v"], [0.5, 0.0])


def test_no_progress_bar_without_a_terminal(tmp_path):
    scene = tiny_scene(tmp_path / "tiny.toml", end=0.05)
    res = subprocess.run(cli("run", scene, "--out", tmp_path / "run"), env=cli_env(),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0 and res.stderr == "", res.stderr


def test_progress_bar_shows_frames_time_and_rate(tmp_path, capsys):
    scene = load_scene(tiny_scene(tmp_path / "tiny.toml", end=0.1))
    run(scene, tmp_path / "run", progress=True)
    err = capsys.readouterr().err
    assert "frame 2/2" in err and "t 0.100/0.1 s" in err and "steps/s" in err
    assert "100%" in err


def test_nan_exits_3_and_keeps_frames(tmp_path, monkeypatch, capsys):
    real_step, calls = simulation.step, [0]

    def step(model, state, dt):
        stats = real_step(model, state, dt)
        calls[0] += 1
        if calls[0] == 8:
            state.v[3, 0] = np.nan
        return stats

    monkeypatch.setattr(simulation, "step", step)
    scene = tiny_scene(tmp_path / "tiny.toml", end=0.5)
    out = tmp_path / "run"
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 3
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "non-finite" in err and str(out) in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "non-finite" in summary["error"]
    frames = sorted((out / "frames").glob("*.npz"))
    assert len(frames) == summary["frames_written"] >= 2
    for f in frames:
        with np.load(f) as d:
            assert np.isfinite(d["x"]).all() and np.isfinite(d["v"]).all()


def test_fresh_run_replaces_an_earlier_one(tmp_path):
    scene = tiny_scene(tmp_path / "tiny.toml", end=0.15, formats='["ply"]')
    out = tmp_path / "run"
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 0
    tiny_scene(scene, end=0.05)
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in (out / "frames").glob("*")) == ["00000.npz", "00001.npz"]
    assert not (out / "ply").exists() or not list((out / "ply").glob("*"))


@pytest.mark.parametrize("what, spoil, words", [
    ("a grain outside the domain", lambda st: st.x.__setitem__((5, 0), -1.0), "left the domain"),
    ("an infinite position", lambda st: st.x.__setitem__((2, 1), np.inf), "non-finite particle position"),
    ("a body's NaN velocity", lambda st: st.bodies[0].v.__setitem__(0, np.nan), "non-finite state of body 1"),
])
def test_an_invalid_state_exits_3_naming_step_time_and_quantity(tmp_path, monkeypatch, capsys,
                                                                what, spoil, words):
    real_step, calls = simulation.step, [0]

    def step(model, state, dt):
        stats = real_step(model, state, dt)
        calls[0] += 1
        if calls[0] == 8:
            spoil(state)
        return stats

    monkeypatch.setattr(simulation, "step", step)
    scene = tmp_path / "body.toml"
    scene.write_text(tiny_scene(tmp_path / "t.toml", end=0.5).read_text()
                     + '\n[[body]]\nshape = "sphere"\ncenter = [0.2, 0.15]\nradius = 0.02\n'
                       'density = 1000.0\n')
    out = tmp_path / "run"
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 3
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and words in err and "(step 8)" in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and words in summary["error"]
    from sandflow.io.checkpoint import load_checkpoint
    ck = load_checkpoint(out)                    # the last good frame's, and it is finite
    assert ck.frame == summary["last_frame"] and np.isfinite(ck.state.x).all()
    assert (ck.state.x >= 0).all() and ck.state.steps < 8
