"""Per-grain attributes (id, radius, source, and the grid fields of ``[output] fields``) in the
npz frames and in every export, read back by independent readers (meshio: PLY, VTK: VTP, pxr:
USD); the fields' interpolation checked on fields whose values at the grains are known; the
grid's cell fields ([output] grid) as VTK ImageData read back with VTK."""
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from sandflow.io.export import ply_path, vtp_path
from sandflow.io.frames import read_frame
from sandflow.scene import SceneError, load_scene, parse_scene
from sandflow.simulation import build, grain_sources, run
from sandflow.solver.fields import cell_fields, grain_fields

meshio = pytest.importorskip("meshio")

SCENE = """
[domain]
size = [0.4, 0.2]
cell_size = 0.02

[time]
end = 0.1
fps = 20

[output]
formats = ["ply", "vtk", "usd"]
fields = ["radius", "source", "pressure", "phi", "stress", "yield_ratio"]
grid = true

[[sand]]
shape = "box"
min = [0.0, 0.0]
max = [0.1, 0.12]

[[sand]]
shape = "box"
min = [0.2, 0.0]
max = [0.3, 0.06]
"""

ALL = ("id", "radius", "source", "pressure", "phi", "stress", "yield_ratio")


@pytest.fixture(scope="module")
def attr_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("attrs")
    (tmp / "s.toml").write_text(SCENE)
    out = tmp / "run"
    run(load_scene(tmp / "s.toml"), out, progress=False)
    return out


def last(out):
    paths = sorted((out / "frames").glob("*.npz"))
    return int(paths[-1].stem), read_frame(paths[-1])


def expected(d):
    """The npz frame's attributes as the exports must hold them (id: the row)."""
    out = {k: d[k] for k in ALL if k in d}
    out["id"] = np.arange(len(d["x"]))
    return out


def test_npz_frames_hold_the_fields(attr_run):
    k, d = last(attr_run)
    n = len(d["x"])
    assert d["radius"].dtype == np.float32 and np.all(d["radius"] == np.float32(0.005))
    assert d["stress"].shape == (n, 2, 2) and d["stress"].dtype == np.float32
    # the source: which block the grain was seeded in (frame 0's positions)
    x0 = read_frame(attr_run / "frames" / "00000.npz")["x"]
    assert np.array_equal(d["source"], (x0[:, 0] > 0.15).astype(np.int32))
    # sand settling under gravity: phi about 1 inside, pressure growing with depth
    tall = d["source"] == 0
    deep, high = tall & (d["x"][:, 1] < 0.03), tall & (d["x"][:, 1] > 0.08)
    assert np.median(d["phi"][deep]) > 0.8
    p_deep = float(np.median(d["pressure"][deep]))
    assert p_deep > 3 * float(np.median(d["pressure"][high])) >= 0
    assert p_deep < 1600 * 9.81 * 0.12                    # below the full column's weight
    assert np.allclose(d["stress"][:, 0, 1], d["stress"][:, 1, 0])
    assert np.all(d["yield_ratio"] >= 0) and np.nanmax(d["yield_ratio"]) > 0


def test_ply_holds_the_attributes(attr_run):
    k, d = last(attr_run)
    mesh = meshio.read(ply_path(attr_run, k))
    exp = expected(d)
    for name in ("id", "radius", "source", "pressure", "phi", "yield_ratio"):
        assert np.array_equal(mesh.point_data[name], exp[name]), name
    assert np.array_equal(mesh.point_data["stress_xy"], d["stress"][:, 0, 1])
    assert np.array_equal(mesh.point_data["stress_yy"], d["stress"][:, 1, 1])
    assert not mesh.point_data["stress_zz"].any()


def test_vtp_holds_the_attributes(attr_run):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader
    k, d = last(attr_run)
    reader = vtkXMLPolyDataReader()
    reader.SetFileName(str(vtp_path(attr_run, k)))
    reader.Update()
    pd = reader.GetOutput().GetPointData()
    exp = expected(d)
    for name in ("id", "radius", "source", "pressure", "phi", "yield_ratio"):
        assert np.array_equal(vtk_to_numpy(pd.GetArray(name)), exp[name]), name
    s = vtk_to_numpy(pd.GetArray("stress")).reshape(-1, 3, 3)
    assert np.array_equal(s[:, :2, :2], d["stress"]) and not s[:, 2].any()


def test_usd_holds_the_attributes(attr_run):
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom
    k, d = last(attr_run)
    stage = Usd.Stage.Open(str(attr_run / "sand.usdc"))
    api = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/World/Sand"))
    tc = float(d["t"]) * 20
    for name in ("source", "pressure", "phi", "yield_ratio"):
        assert np.array_equal(np.array(api.GetPrimvar(name).Get(tc)), d[name]), name
    s = np.array(api.GetPrimvar("stress").Get(tc)).reshape(-1, 3, 3)
    assert api.GetPrimvar("stress").GetElementSize() == 9
    # stood upright: the 2D y axis is the stage's z
    assert np.array_equal(s[:, [0, 2]][:, :, [0, 2]], d["stress"]) and not s[:, 1].any()


def test_grain_sources_follow_the_seeding():
    scene = parse_scene({"domain": {"size": [0.4, 0.2], "cell_size": 0.02},
                         "time": {"end": 0.1},
                         "sand": [{"shape": "box", "min": [0, 0], "max": [0.1, 0.1]},
                                  {"shape": "sphere", "center": [0.3, 0.1], "radius": 0.05}],
                         "collider": [{"shape": "box", "min": [0.0, 0.0], "max": [0.04, 0.04]}]})
    _, state = build(scene)
    src = grain_sources(scene)
    assert src.shape == (state.count,)
    assert np.all((state.x[:, 0] > 0.2) == (src == 1))
    assert not np.any((state.x[:, 0] < 0.04) & (state.x[:, 1] < 0.04))   # the collider's


def test_fields_interpolate_known_grid_fields():
    # a linear pressure and a constant stress on the grid: multilinear interpolation gives
    # them exactly at grains away from the walls; the yield ratio follows from both
    scene = parse_scene({"domain": {"size": [0.4, 0.2], "cell_size": 0.02},
                         "time": {"end": 0.1}, "material": {"yield": "box", "alpha": 0.5},
                         "particles": {"jitter": 0.0},
                         "sand": [{"shape": "box", "min": [0.1, 0.05], "max": [0.3, 0.15]}]})
    model, state = build(scene)
    grid = model.grid
    centres = grid.cell_centres()
    p_cell = 100.0 + 2000.0 * centres[..., 0] + 5000.0 * centres[..., 1]
    walls = [np.zeros(grid.face_shape(a)) for a in range(2)]
    state.pressure = model.pressure.packing.pack([p_cell, *walls])
    u = np.full((1, *grid.shape), 30.0)                     # s_xx = -s_yy = 30 Pa
    s_xy = np.full(grid.edge_shape(0, 1), -40.0)
    state.stress = model.friction.packing.pack([u, s_xy])
    got = grain_fields(model, state, ["pressure", "stress", "yield_ratio", "phi"])
    x = state.x
    assert np.allclose(got["pressure"], 100 + 2000 * x[:, 0] + 5000 * x[:, 1], rtol=1e-12)
    assert np.allclose(got["stress"], [[30.0, -40.0], [-40.0, -30.0]], rtol=1e-12)
    norm = np.sqrt(2 * 30.0**2 + 2 * 40.0**2)
    assert np.allclose(got["yield_ratio"], norm / (np.sqrt(3) * 0.5 * got["pressure"]))
    cells = cell_fields(model, state)
    # seeded packed, no jitter: phi = 1 in the block's inner cells, 0 outside
    assert np.allclose(cells["phi"][6:14, 3:7], 1.0) and cells["phi"][0, 0] == 0
    assert np.allclose(got["phi"][(x[:, 0] > 0.13) & (x[:, 0] < 0.27)
                                  & (x[:, 1] > 0.08) & (x[:, 1] < 0.12)], 1.0)


def test_unknown_field_is_a_scene_error():
    with pytest.raises(SceneError, match="unknown field 'sigma'"):
        parse_scene({"domain": {"size": [0.4, 0.2], "cell_size": 0.02}, "time": {"end": 0.1},
                     "sand": [{"shape": "box", "min": [0, 0], "max": [0.1, 0.1]}],
                     "output": {"fields": ["pressure", "sigma"]}})


def read_vti(path):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLImageDataReader
    reader = vtkXMLImageDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.GetErrorCode() == 0
    img = reader.GetOutput()
    dims = img.GetDimensions()
    pd = img.GetPointData()
    arrays = {}
    for name in ("pressure", "phi", "velocity", "stress"):
        a = vtk_to_numpy(pd.GetArray(name))
        # VTK: x fastest -> (nx, ny, nz, ...)
        arrays[name] = a.reshape(dims[::-1] + a.shape[1:]).transpose(
            (2, 1, 0) + tuple(range(3, a.ndim + 2)))
    return img, arrays


def test_grid_fields_as_image_data(attr_run):
    from scipy.interpolate import RegularGridInterpolator
    from sandflow.solver import transfer
    from sandflow.solver.grid import Grid
    k, d = last(attr_run)
    img, cells = read_vti(attr_run / "grid" / f"{k:05d}.vti")
    assert img.GetDimensions() == (20, 10, 1)
    assert np.allclose(img.GetOrigin(), 0.01) and np.allclose(img.GetSpacing(), 0.02)
    # phi and velocity: the splat of the frame's (float32) particles
    grid = Grid((20, 10), 0.02)
    x, v = d["x"].astype(float), d["v"].astype(float)
    m = np.full(len(x), 1600 * 0.02**2 / 4)
    cell_mass, face_mass, face_mom = transfer.splat(grid, x, m, v)
    assert np.allclose(cells["phi"][..., 0], cell_mass / (1600 * 0.02**2), atol=1e-5)
    vy_num = face_mom[1][:, :-1] + face_mom[1][:, 1:]
    vy_den = face_mass[1][:, :-1] + face_mass[1][:, 1:]
    vy = np.divide(vy_num, vy_den, out=np.zeros_like(vy_num), where=vy_den > 0)
    assert np.allclose(cells["velocity"][..., 0, 1], vy, atol=1e-4)
    assert not cells["velocity"][..., 2].any()
    # the grains' pressure and stress: the image's, interpolated between the cell centres
    inner = np.all((x > 0.01) & (x < np.array([0.39, 0.19])), axis=1)
    axes = ((np.arange(20) + 0.5) * 0.02, (np.arange(10) + 0.5) * 0.02)
    p = RegularGridInterpolator(axes, cells["pressure"][..., 0].astype(float))(x[inner])
    assert np.allclose(d["pressure"][inner], p, rtol=1e-4, atol=1e-2)
    sxy = RegularGridInterpolator(axes, cells["stress"][..., 0, 1].astype(float))(x[inner])
    assert np.allclose(d["stress"][inner, 0, 1], sxy, rtol=1e-4, atol=1e-2)
    assert np.abs(d["stress"][inner, 0, 1]).max() > 1.0          # not all zero
    sets = ET.parse(attr_run / "grid.pvd").getroot().find("Collection").findall("DataSet")
    assert [s.get("file") for s in sets] == [f"grid/{i:05d}.vti" for i in range(k + 1)]
