"""The USD stage (DIR/sand.usdc) read back with Pixar's own library (pxr) gives the npz frames'
values; it passes USD's validators (what ``usdchecker`` runs); a missing usd-core is one line
naming the extra."""
import shutil
import subprocess
import sys

import numpy as np
import pytest

from sandflow.cli import main
from sandflow.io.frames import read_frame
from sandflow.io.usd import write_usd
from sandflow.scene import SceneError, load_scene, parse_scene
from sandflow.simulation import run


pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom  # noqa: E402

SCENE = """
[domain]
size = [0.4, 0.2]
cell_size = 0.02

[time]
end = 0.1
fps = 20

[output]
formats = ["usd"]

[[sand]]
shape = "box"
min = [0.0, 0.0]
max = [0.1, 0.1]

[[sand]]
shape = "box"
min = [0.2, 0.0]
max = [0.26, 0.06]

[[collider]]
shape = "box"
min = [0.3, 0.0]
max = [0.34, 0.04]

[[collider]]
shape = "box"
center = [0.36, 0.15]
size = [0.04, 0.02]
velocity = [-0.5, 0.0]

[[body]]
shape = "sphere"
center = [0.05, 0.15]
radius = 0.02
density = 800.0
"""


@pytest.fixture(scope="module")
def usd_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("usd")
    (tmp / "s.toml").write_text(SCENE)
    out = tmp / "run"
    run(load_scene(tmp / "s.toml"), out, progress=False)
    return out


def frames(out):
    return [read_frame(p) for p in sorted((out / "frames").glob("*.npz"))]


def upright(a):
    a = np.asarray(a, np.float32)
    return np.stack([a[:, 0], np.zeros(len(a), np.float32), a[:, 1]], axis=1)


def test_stage_metadata(usd_run):
    stage = Usd.Stage.Open(str(usd_run / "sand.usdc"))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert stage.GetTimeCodesPerSecond() == 20.0
    assert stage.GetStartTimeCode() == 0.0 and stage.GetEndTimeCode() == 2.0
    assert stage.GetDefaultPrim().GetPath() == "/World"


def test_points_equal_the_frames_stood_upright(usd_run):
    stage = Usd.Stage.Open(str(usd_run / "sand.usdc"))
    pts = UsdGeom.Points(stage.GetPrimAtPath("/World/Sand"))
    assert pts
    fr = frames(usd_run)
    assert pts.GetPointsAttr().GetTimeSamples() == [0.0, 1.0, 2.0]
    for k, d in enumerate(fr):
        n = len(d["x"])
        assert np.array_equal(np.array(pts.GetPointsAttr().Get(k)), upright(d["x"]))
        assert np.array_equal(np.array(pts.GetVelocitiesAttr().Get(k)), upright(d["v"]))
        assert np.array_equal(np.array(pts.GetIdsAttr().Get(k)), np.arange(n))
        assert np.allclose(np.array(pts.GetWidthsAttr().Get(k)), 0.02 / 2)  # 2 x h / per_cell / 2


def test_bodies_and_colliders_follow_the_frames(usd_run):
    stage = Usd.Stage.Open(str(usd_run / "sand.usdc"))
    fr = frames(usd_run)
    body = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Bodies/body_1"))
    assert stage.GetPrimAtPath("/World/Bodies/body_1/Geom").GetTypeName() == "Cylinder"
    for k, d in enumerate(fr):
        m = np.array(body.ComputeLocalToWorldTransform(k))       # row vectors: m[3] = origin
        assert np.allclose(m[3, [0, 2]], d["body_x"][0], atol=1e-12) and m[3, 1] == 0
        th = float(d["body_q"][0])
        # the body's x axis turns by theta in the x-z plane
        assert np.allclose(m[0, :3], [np.cos(th), 0, np.sin(th)], atol=1e-9)
    static = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Colliders/collider_1"))
    assert static.GetOrderedXformOps()[0].GetAttr().GetTimeSamples() == [0.0]
    assert np.allclose(np.array(static.ComputeLocalToWorldTransform(0))[3, :3], [0.32, 0, 0.02])
    mover = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Colliders/collider_2"))
    assert mover.GetOrderedXformOps()[0].GetAttr().GetTimeSamples() == [0.0, 1.0, 2.0]
    for k, d in enumerate(fr):
        m = np.array(mover.ComputeLocalToWorldTransform(k))
        assert np.allclose(m[3, [0, 2]], d["collider_x"][1], atol=1e-12)
    cube = UsdGeom.Cube(stage.GetPrimAtPath("/World/Colliders/collider_2/Geom"))
    box = cube.ComputeLocalBound(0, UsdGeom.Tokens.default_).ComputeAlignedRange()
    assert np.allclose(np.array(box.GetSize()), [0.04, 0.04, 0.02])     # y: the 2-cell slab


def validation_errors(path):
    """The errors of USD's validators (what usdchecker reports), or of a usdchecker on PATH."""
    from pxr import UsdValidation
    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators())
    errors = [e.GetErrorAsString() for e in ctx.Validate(Usd.Stage.Open(str(path)))
              if e.GetType() == UsdValidation.ValidationErrorType.Error]
    exe = shutil.which("usdchecker")
    if exe:
        proc = subprocess.run([exe, str(path)], capture_output=True, text=True, timeout=120)
        if proc.returncode:
            errors.append(proc.stdout + proc.stderr)
    return errors


def test_stage_passes_the_usd_validators(usd_run):
    assert validation_errors(usd_run / "sand.usdc") == []


def test_validators_catch_a_stage_without_metadata(tmp_path):
    # the check can fail: a stage without upAxis / metersPerUnit is reported
    stage = Usd.Stage.CreateNew(str(tmp_path / "bad.usda"))
    UsdGeom.Points.Define(stage, "/World/Sand")
    stage.Save()
    assert validation_errors(tmp_path / "bad.usda")


def test_3d_frames_with_quaternions(tmp_path):
    scene = parse_scene({
        "domain": {"size": [0.4, 0.4, 0.4], "cell_size": 0.05}, "time": {"end": 0.1, "fps": 10},
        "sand": [{"shape": "box", "min": [0, 0, 0], "max": [0.2, 0.2, 0.1]}],
        "body": [{"shape": "box", "center": [0.2, 0.2, 0.3], "size": [0.1, 0.05, 0.02],
                  "density": 500.0}]})
    rng = np.random.default_rng(1)
    q = np.array([0.8, 0.2, -0.4, 0.4])
    q /= np.linalg.norm(q)
    fr = [(k, {"t": np.float64(k / 10), "x": rng.random((5, 3), dtype=np.float32),
               "v": rng.random((5, 3), dtype=np.float32), "id": np.array([7, 3, 9, 1, 2]),
               "body_x": np.array([[0.2, 0.2, 0.3 - 0.01 * k]]), "body_q": q[None]})
          for k in range(2)]
    path = write_usd(tmp_path, scene, fr)
    stage = Usd.Stage.Open(str(path))
    pts = UsdGeom.Points(stage.GetPrimAtPath("/World/Sand"))
    assert np.array_equal(np.array(pts.GetPointsAttr().Get(1)), fr[1][1]["x"])
    assert list(pts.GetIdsAttr().Get(1)) == [7, 3, 9, 1, 2]
    m = np.array(UsdGeom.Xformable(stage.GetPrimAtPath("/World/Bodies/body_1"))
                 .ComputeLocalToWorldTransform(1))
    w, x, y, z = q
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    assert np.allclose(m[:3, :3], rot.T, atol=1e-9)          # row-vector convention
    assert np.allclose(m[3, :3], [0.2, 0.2, 0.29])


def test_export_command_rewrites_the_stage(usd_run):
    (usd_run / "sand.usdc").unlink()
    assert main(["export", str(usd_run), "--format", "usd"]) == 0
    assert Usd.Stage.Open(str(usd_run / "sand.usdc")).GetPrimAtPath("/World/Sand")


def test_missing_usd_core_is_one_line_naming_the_extra(tmp_path, usd_run, monkeypatch, capsys):
    (tmp_path / "s.toml").write_text(SCENE)
    monkeypatch.setitem(sys.modules, "pxr", None)           # import pxr now fails
    with pytest.raises(SceneError, match=r"pip install sandflow\[usd\]"):
        run(load_scene(tmp_path / "s.toml"), tmp_path / "out", progress=False)
    capsys.readouterr()
    for argv in (["run", tmp_path / "s.toml", "--out", tmp_path / "out", "--quiet"],
                 ["export", usd_run, "--format", "usd"]):
        assert main([str(a) for a in argv]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and "pip install sandflow[usd]" in lines[0], lines
    assert not (tmp_path / "out").exists()              # refused before the run started


@pytest.mark.parametrize("dim", [2, 3])
def test_turning_polygon_and_mesh_colliders_are_meshes_on_their_path(tmp_path, dim):
    """A turning polygon (2D) / mesh (3D) collider is a Mesh gprim in its own frame under a
    time-sampled Xform whose orient follows the frames' collider_q (2D: the turn about -y of
    the upright stage) and whose points span the shape; the stage passes the validators."""
    from pathlib import Path
    from sandflow.io.usd import orientation
    if dim == 3:
        mesh = Path(__file__).resolve().parents[2] / "scenes/meshes/sand_block.stl"
        col = {"shape": "mesh", "file": str(mesh), "translate": [0.15, 0.15, 0.0],
               "angular_velocity": [0.0, 0.0, 2.0]}
    else:
        col = {"shape": "polygon", "vertices": [[0.1, 0.02], [0.2, 0.02], [0.15, 0.08]],
               "angular_velocity": 2.0}
    scene = {"domain": {"size": [0.3] * dim, "cell_size": 0.03}, "time": {"end": 0.1, "fps": 20},
             "output": {"formats": ["npz", "usd"]},
             "sand": [{"shape": "box", "min": [0.0] * (dim - 1) + [0.15],
                       "max": [0.3] * (dim - 1) + [0.24]}],
             "collider": [col]}
    run(parse_scene(scene), tmp_path / "run", progress=False)
    stage = Usd.Stage.Open(str(tmp_path / "run" / "sand.usdc"))
    geom = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Colliders/collider_1/Geom"))
    pts = np.array(geom.GetPointsAttr().Get())
    assert len(pts) >= 3 and len(geom.GetFaceVertexCountsAttr().Get()) >= 1
    assert np.allclose(pts.mean(axis=0)[[0, 2] if dim == 2 else [0, 1]], 0.0, atol=0.03)
    orient = next(op for op in UsdGeom.Xformable(stage.GetPrimAtPath("/World/Colliders/collider_1"))
                  .GetOrderedXformOps() if op.GetOpName() == "xformOp:orient")
    last = read_frame(sorted((tmp_path / "run" / "frames").glob("*.npz"))[-1])
    q = orient.Get(float(last["t"]) * 20)
    want = orientation(last["collider_q"][0], dim)
    assert np.allclose([q.GetReal(), *q.GetImaginary()], want, atol=1e-9)
    assert abs(want[0]) < 0.999                         # it did turn
    assert validation_errors(tmp_path / "run" / "sand.usdc") == []
