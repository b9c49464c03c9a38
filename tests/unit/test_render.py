"""The software renderer: sand lands where it should in the image; a run renders to PNGs and
a movie."""
import json

import numpy as np
import pytest
from PIL import Image

from sandflow.cli import main
from sandflow.view.camera import Camera
from sandflow.view.color import BACKGROUND, COLLIDER_RGB, Coloring
from sandflow.view.raster import ambient_occlusion
from sandflow.view.view2d import View2D
from sandflow.view.view3d import View3D
from sandflow.scene import parse_scene
from sandflow.simulation import run

SIZE = (0.4, 0.3, 0.2)
FRONT = Camera(position=np.array([0.2, -0.45, 0.1]), target=np.array([0.2, 0.15, 0.1]), fov=30)


def block(lo, hi, spacing=0.005):
    axes = [np.arange(a + spacing / 2, b, spacing) for a, b in zip(lo, hi)]
    return np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], 1)


def is_background(img):
    return (img == BACKGROUND).all(axis=-1)


def test_3d_block_on_the_left_fills_the_left_half_only():
    """A block of sand at x < 0.2 seen from the front (camera on the x = 0.2 plane): the sand
    covers the left half where it should, and the right half stays background."""
    view = View3D(SIZE, [], radius=0.004, width=320, height=240, camera=FRONT, floor=False,
                  edges=False)
    x = block((0.02, 0.05, 0.0), (0.18, 0.25, 0.15))
    img = view.render(x, np.broadcast_to([0.8, 0.6, 0.4], x.shape))
    bg = is_background(img)
    assert bg[:, 162:].all()                          # right half (and a margin): background
    # where the block's front face projects, every pixel is sand
    px, py, _ = FRONT.project(np.array([[0.03, 0.05, 0.01], [0.17, 0.05, 0.14]]), 320, 240)
    inner = bg[int(py[1]) + 2:int(py[0]) - 2, int(px[0]) + 2:int(px[1]) - 2]
    assert inner.size > 2000 and not inner.any()
    assert (~bg[:, :160]).mean() > 0.3


def test_3d_default_view_shows_sand_colliders_and_floor():
    """Default settings (floor, edges, a collider on the right): compared with the image of
    the empty domain, only the left half changes, and the collider is drawn."""
    collider = (np.array([0.26, 0.1, 0.0]), np.array([0.34, 0.2, 0.08]))
    view = View3D(SIZE, [collider], radius=0.003, width=320, height=240, camera=FRONT)
    x = block((0.02, 0.05, 0.0), (0.16, 0.25, 0.12))
    rgb = np.broadcast_to([0.8, 0.6, 0.4], x.shape)
    empty = view.render(np.zeros((0, 3)), np.zeros((0, 3))).astype(int)
    img = view.render(x, rgb).astype(int)
    changed = np.abs(img - empty).sum(axis=-1) > 6
    assert changed[:, :160].mean() > 0.15
    assert not changed[:, 175:].any()
    # the collider's front face: blue-grey, darker than the background, not sand-coloured
    px, py, _ = FRONT.project(np.array([[0.30, 0.1, 0.04]]), 320, 240)
    c = img[int(py[0]), int(px[0])]
    assert c[2] > c[0] and c.sum() < BACKGROUND.sum() - 60


def test_3d_million_particles_within_seconds():
    rng = np.random.default_rng(0)
    x = rng.random((1_000_000, 3)) * [0.2, 0.3, 0.1]
    view = View3D(SIZE, [], radius=0.0015)
    view.render(x[:10], np.ones((10, 3)))             # compile / load the kernels
    import time
    t0 = time.perf_counter()
    img = view.render(x, np.ones((len(x), 3)) * 0.7)
    assert time.perf_counter() - t0 < 10.0
    assert img.shape == (720, 1280, 3) and (~is_background(img)).mean() > 0.05


def test_ambient_occlusion_darkens_creases_not_planes():
    h, w = 60, 80
    yy, xx = np.mgrid[0:h, 0:w]
    plane = 1.0 + 0.01 * xx + 0.005 * yy
    assert np.allclose(ambient_occlusion(plane, [(5, 0.05, 0.5)])[10:-10, 10:-10], 1.0)
    crease = 1.0 + 0.01 * np.abs(xx - 40)            # a valley: the middle is farthest
    ao = ambient_occlusion(-crease + 3.0, [(5, 0.05, 0.5)])
    assert ao[30, 40] < 0.9 and ao[30, 10] > 0.99


def test_2d_particles_and_colliders_where_they_are():
    view = View2D(np.array([0.4, 0.2]), [(np.array([0.3, 0.0]), np.array([0.36, 0.06]))],
                  radius=0.003, width=400)
    x = block((0.0, 0.0), (0.1, 0.1), 0.004)
    img = view.render(x, np.broadcast_to([0.9, 0.2, 0.1], (len(x), 3)))
    px, py = view.to_pixels(np.array([[0.05, 0.05], [0.33, 0.03], [0.2, 0.15]]))
    sand, col, empty = (img[int(b), int(a)] for a, b in zip(px, py))
    assert sand[0] > 150 and sand[2] < 60
    assert np.array_equal(col, (COLLIDER_RGB * 255 + 0.5).astype(np.uint8))
    assert np.array_equal(empty, BACKGROUND)
    assert view.height % 16 == 0


def test_colorings_range_and_values():
    v = np.array([[3.0, 4.0], [0.0, 0.0]])
    x = np.array([[0.0, 0.1], [0.0, 0.2]])
    assert np.allclose(Coloring("speed").values(x, v), [5, 0])
    assert np.allclose(Coloring("height").values(x, v), [0.1, 0.2])
    assert np.allclose(Coloring("vy").values(x, v), [4, 0])
    assert np.allclose(Coloring("sand").rgb(x, v)[0], Coloring("sand").rgb(x, v)[1])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    data = {"domain": {"size": [0.4, 0.2], "cell_size": 0.02}, "time": {"end": 0.15, "fps": 20},
            "output": {"color": "height"},
            "sand": [{"shape": "box", "min": [0.0, 0.0], "max": [0.1, 0.12]}],
            "collider": [{"shape": "box", "min": [0.28, 0.0], "max": [0.32, 0.06]}]}
    out = tmp_path_factory.mktemp("render") / "run"
    run(parse_scene(data), out, progress=False)
    return out


def test_render_command_writes_pngs_and_movie(run_dir, capsys):
    ffmpeg = pytest.importorskip("imageio_ffmpeg")
    assert main(["render", str(run_dir), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert str(run_dir / "movie.mp4") in out
    pngs = sorted((run_dir / "render").glob("*.png"))
    assert [p.name for p in pngs] == ["00000.png", "00001.png", "00002.png", "00003.png"]
    size = Image.open(pngs[0]).size
    reader = ffmpeg.read_frames(str(run_dir / "movie.mp4"))
    meta = next(reader)
    assert tuple(meta["size"]) == size
    assert sum(1 for _ in reader) == 4


def test_render_options(run_dir, capsys):
    assert main(["render", str(run_dir), "--no-movie", "--color", "vx", "--size", "320x200",
                 "--every", "2", "--quiet"]) == 0
    pngs = sorted((run_dir / "render").glob("*.png"))
    assert [p.name for p in pngs] == ["00000.png", "00002.png", "00003.png"]
    assert Image.open(pngs[0]).size == (320, 200)


def test_render_set_changes_output_options(run_dir):
    assert main(["render", str(run_dir), "--no-movie", "--quiet", "--every", "9",
                 "--set", "output.resolution=[200, 100]"]) == 0
    assert Image.open(run_dir / "render" / "00000.png").size == (200, 100)


@pytest.mark.parametrize("args,key", [
    (["--set", "material.alpha=1"], "only output.* keys"),
    (["--set", "output.camera={position=[1,1,1], target=[0,0,0]}"], "[output] camera"),
    (["--set", "output.color=pink"], "[output] color"),
    (["--color", "vz"], "vz"),
    (["--color", "pink"], "--color"),
    (["--size", "big"], "--size"),
    (["--every", "0"], "--every"),
])
def test_render_bad_options_exit_2(run_dir, capsys, args, key):
    assert main(["render", str(run_dir), "--quiet", "--no-movie", *args]) == 2
    err = capsys.readouterr().err
    assert key in err and len(err.strip().splitlines()) == 1


def test_render_without_frames_exit_2(tmp_path, capsys):
    assert main(["render", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no frames" in err and len(err.strip().splitlines()) == 1


def test_summary_records_output_options(run_dir):
    s = json.loads((run_dir / "summary.json").read_text())
    assert s["output"]["color"] == "height" and s["output"]["formats"] == ["npz"]
