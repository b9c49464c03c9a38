"""The resource guard (issue 16): a scene is estimated before its first step (cells, particles,
memory, disk) and refused, exit 2 with the estimate and the limit, when it would not fit;
``--force`` runs it anyway."""
import shutil
import time
from collections import namedtuple

import pytest

import sandflow.simulation as simulation
from sandflow.cli import main
from sandflow.scene import load_scene
from sandflow.simulation import build, estimate_resources

from tinyrun import tiny_scene

SPHERES_3D = """
[domain]
size = [0.4, 0.4, 0.4]
cell_size = {h}

[time]
end = 0.1

[particles]
per_cell = {per_cell}

[[sand]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.4, 0.2, 0.1]

[[sand]]
shape = "sphere"
center = [0.2, 0.2, 0.3]
radius = 0.06
"""


@pytest.mark.parametrize("dim", [2, 3])
def test_the_particle_estimate_is_the_seeded_count_within_10_percent(tmp_path, dim):
    path = tiny_scene(tmp_path / "tiny.toml") if dim == 2 else tmp_path / "s.toml"
    if dim == 3:
        path.write_text(SPHERES_3D.format(per_cell=2, h=0.02))
    scene = load_scene(path)
    need = estimate_resources(scene)
    _, state = build(scene)
    assert abs(need.particles - state.count) <= 0.1 * state.count, (need, state.count)
    assert need.cells == 20 * 10 if dim == 2 else need.cells == 20 ** 3


def test_a_scene_that_would_not_fit_in_memory_is_refused_at_once(tmp_path, capsys):
    path = tmp_path / "huge.toml"
    path.write_text(SPHERES_3D.format(per_cell=6, h=0.002))   # 8M cells, 2.3e8 particles
    out = tmp_path / "run"
    t0 = time.perf_counter()
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 2
    assert time.perf_counter() - t0 < 5
    err = capsys.readouterr().err
    assert "of memory" in err and "particles" in err and "--force" in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_frames_that_would_not_fit_on_the_disk_are_refused(tmp_path, monkeypatch, capsys):
    path = tiny_scene(tmp_path / "tiny.toml")
    Usage = namedtuple("Usage", "total used free")
    monkeypatch.setattr(simulation.shutil, "disk_usage", lambda p: Usage(10**9, 10**9, 1000))
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "of disk" in err and "is free at" in err and "--force" in err
    assert not out.exists()
    # --force runs it (the disk is not really full)
    assert main(["run", str(path), "--out", str(out), "--quiet", "--force"]) == 0
    assert (out / "frames" / "00000.npz").exists()
