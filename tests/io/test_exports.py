"""PLY and VTK exports read back by independent readers (meshio for PLY, VTK itself, the library
ParaView is built on, for .vtp and .pvd) give the npz frames' positions and velocities."""
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from sandflow.cli import main
from sandflow.io.export import ply_path, vtp_path, write_exports
from sandflow.io.frames import read_frame
from sandflow.scene import load_scene
from sandflow.simulation import run

from tinyrun import tiny_scene

meshio = pytest.importorskip("meshio")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("exports")
    scene = load_scene(tiny_scene(tmp / "tiny.toml", end=0.1, formats='["ply", "vtk"]'))
    out = tmp / "run"
    run(scene, out, progress=False)
    return out


def frames(run_dir):
    return sorted((run_dir / "frames").glob("*.npz"))


def padded(a):
    out = np.zeros((len(a), 3), np.float32)
    out[:, :a.shape[1]] = a
    return out


def vtk_read(path):
    vtk_xml = pytest.importorskip("vtkmodules.vtkIOXML")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    reader = vtk_xml.vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.GetErrorCode() == 0
    poly = reader.GetOutput()
    pts = vtk_to_numpy(poly.GetPoints().GetData())
    vel = vtk_to_numpy(poly.GetPointData().GetArray("velocity"))
    return poly, pts, vel


def test_every_frame_has_ply_and_vtp(run_dir):
    idx = [int(f.stem) for f in frames(run_dir)]
    assert idx == [0, 1, 2]
    assert sorted(int(p.stem) for p in (run_dir / "ply").glob("*.ply")) == idx
    assert sorted(int(p.stem) for p in (run_dir / "vtk").glob("*.vtp")) == idx


def test_ply_round_trip_through_meshio(run_dir):
    for f in frames(run_dir):
        d = read_frame(f)
        mesh = meshio.read(ply_path(run_dir, int(f.stem)))
        assert mesh.points.dtype == np.float32
        assert np.array_equal(mesh.points, padded(d["x"]))          # 2D: z = 0
        v = np.stack([mesh.point_data[k] for k in ("vx", "vy", "vz")], axis=1)
        assert np.array_equal(v, padded(d["v"]))


def test_vtp_round_trip_through_vtk(run_dir):
    for f in frames(run_dir):
        d = read_frame(f)
        poly, pts, vel = vtk_read(vtp_path(run_dir, int(f.stem)))
        assert poly.GetNumberOfVerts() == len(d["x"])
        assert np.array_equal(pts, padded(d["x"]))
        assert np.array_equal(vel, padded(d["v"]))
        from vtkmodules.util.numpy_support import vtk_to_numpy
        ids = vtk_to_numpy(poly.GetPointData().GetArray("id"))       # issue 17
        assert np.array_equal(ids, d["id"])


def test_pvd_lists_frames_with_their_times(run_dir):
    root = ET.parse(run_dir / "sand.pvd").getroot()
    assert root.get("type") == "Collection"
    sets = root.find("Collection").findall("DataSet")
    assert [s.get("file") for s in sets] == [f"vtk/{f.stem}.vtp" for f in frames(run_dir)]
    times = [float(read_frame(f)["t"]) for f in frames(run_dir)]
    assert [float(s.get("timestep")) for s in sets] == times
    for s in sets:
        _, pts, _ = vtk_read(run_dir / s.get("file"))
        assert len(pts) > 0


def test_3d_writers_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.random((500, 3)).astype(np.float32)
    v = rng.standard_normal((500, 3)).astype(np.float32)
    write_exports(tmp_path, 7, ["ply", "vtk"], 0.25, x, v)
    mesh = meshio.read(ply_path(tmp_path, 7))
    assert np.array_equal(mesh.points, x)
    assert np.array_equal(np.stack([mesh.point_data[k] for k in ("vx", "vy", "vz")], 1), v)
    _, pts, vel = vtk_read(vtp_path(tmp_path, 7))
    assert np.array_equal(pts, x) and np.array_equal(vel, v)


def test_empty_frame_exports(tmp_path):
    x = np.zeros((0, 2), np.float32)
    write_exports(tmp_path, 0, ["ply", "vtk"], 0.0, x, x)
    assert len(meshio.read(ply_path(tmp_path, 0)).points) == 0


def test_export_command_converts_an_npz_run(tmp_path, capsys):
    scene = load_scene(tiny_scene(tmp_path / "tiny.toml", end=0.05))
    out = tmp_path / "run"
    run(scene, out, progress=False)
    assert not (out / "ply").exists()
    assert main(["export", str(out), "--format", "ply", "--format", "vtk"]) == 0
    for f in frames(out):
        d = read_frame(f)
        assert np.array_equal(meshio.read(ply_path(out, int(f.stem))).points, padded(d["x"]))
        _, pts, _ = vtk_read(vtp_path(out, int(f.stem)))
        assert np.array_equal(pts, padded(d["x"]))
    assert (out / "sand.pvd").exists()
