"""tools/blender_import.py: its reader (NumPy only, no Blender) turns a run folder into the
animated scene's data; with a ``blender`` executable on PATH the whole script runs."""
import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

TOOL = Path(__file__).resolve().parents[2] / "tools" / "blender_import.py"


def load_tool():
    spec = importlib.util.spec_from_file_location("blender_import", TOOL)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def run_dir(tmp_path):
    """A 2D run folder written by hand: two frames, a disc body, a moving box collider."""
    scene = {"domain": {"size": [0.4, 0.2], "cell_size": 0.02}, "time": {"end": 0.05, "fps": 20},
             "particles": {"per_cell": 2},
             "body": [{"shape": "sphere", "center": [0.1, 0.1], "radius": 0.02, "density": 800}],
             "collider": [{"shape": "box", "center": [0.3, 0.1], "size": [0.04, 0.02],
                           "velocity": [-0.5, 0.0]}]}
    (tmp_path / "summary.json").write_text(json.dumps({"scene": scene, "dim": 2,
                                                       "cell_size": 0.02}))
    (tmp_path / "frames").mkdir()
    for k in range(2):
        np.savez(tmp_path / "frames" / f"{k:05d}.npz", t=np.float64(k * 0.05),
                 x=np.array([[0.1, 0.2], [0.3, 0.1 - 0.01 * k]], np.float32),
                 v=np.zeros((2, 2), np.float32), body_x=np.array([[0.1, 0.1 - 0.01 * k]]),
                 body_q=np.array([0.5 * k]), collider_x=np.array([[0.3 - 0.025 * k, 0.1]]))
    return tmp_path


def test_the_tool_imports_without_blender():
    mod = load_tool()
    assert "bpy" not in sys.modules
    args = mod.parse_args(["blender", "--background", "--python", "x.py", "--", "DIR",
                           "--out", "s.blend"])
    assert args.dir == Path("DIR") and args.out == Path("s.blend")


def test_read_run_stands_a_2d_run_upright(run_dir):
    run = load_tool().read_run(run_dir)
    assert run["fps"] == 20 and run["radius"] == 0.005 and run["times"] == [0.0, 0.05]
    assert np.allclose(run["points"][1], [[0.1, 0, 0.2], [0.3, 0, 0.09]])
    body, col = run["objects"]
    assert body["name"] == "body_1" and body["kind"] == "cylinder"
    assert np.allclose(body["location"][1], [0.1, 0, 0.09])
    # the angle 0.5 about -y: the x axis goes to (cos, 0, sin)
    w, x, y, z = body["rotation"][1]
    assert np.allclose([w, y], [np.cos(0.25), -np.sin(0.25)]) and x == z == 0
    assert col["kind"] == "cube" and np.allclose(col["size"], [0.04, 0.04, 0.02])
    assert np.allclose(col["location"][:, 0], [0.3, 0.275])


@pytest.mark.skipif(shutil.which("blender") is None, reason="no blender executable")
def test_blender_builds_the_scene(run_dir, tmp_path):
    out = tmp_path / "scene.blend"
    subprocess.run(["blender", "--background", "--factory-startup", "--python", str(TOOL),
                    "--", str(run_dir), "--out", str(out)], check=True, timeout=600)
    assert out.stat().st_size > 0


def test_read_run_turns_turning_colliders_and_skips_polygons(run_dir):
    """A turning collider's rotation follows the frames' collider_q; a polygon collider is not
    imported (named in ``skipped``) instead of failing the import."""
    summary = json.loads((run_dir / "summary.json").read_text())
    summary["scene"]["collider"].append({"shape": "polygon",
                                         "vertices": [[0.0, 0.0], [0.1, 0.0], [0.05, 0.05]]})
    (run_dir / "summary.json").write_text(json.dumps(summary))
    for k in range(2):
        path = run_dir / "frames" / f"{k:05d}.npz"
        with np.load(path) as d:
            data = {key: d[key] for key in d.files}
        data["collider_x"] = np.array([[0.3 - 0.025 * k, 0.1], [0.05, 0.02]])
        data["collider_q"] = np.array([0.4 * k, 0.0])
        np.savez(path, **data)
    run = load_tool().read_run(run_dir)
    assert run["skipped"] == ["collider_2"] and len(run["objects"]) == 2
    w, x, y, z = run["objects"][1]["rotation"][1]
    assert np.allclose([w, y], [np.cos(0.2), -np.sin(0.2)]) and x == z == 0
