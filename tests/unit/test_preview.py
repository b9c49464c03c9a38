"""The preview strip outlines rigid bodies and colliders where each frame has them."""
import json

import numpy as np

from sandflow.solver.bodies import RigidBody
from sandflow.io.frames import read_frame, write_frame
from sandflow.view.preview import _frame_outlines, _scene_drawing, outlines, preview


def test_outlines_of_a_sphere_and_a_turned_box():
    sphere = RigidBody("sphere", 1.0, np.array([0.2, 0.1, 0.3]), np.zeros(3), radius=0.05)
    q = np.array([np.cos(np.pi / 8), 0.0, np.sin(np.pi / 8), 0.0])     # 45 deg about y
    box = RigidBody("box", 1.0, np.array([0.5, 0.1, 0.2]), np.zeros(3),
                    half=np.array([0.1, 0.05, 0.1]), orientation=q)
    circle, square = outlines([sphere, box])
    assert np.allclose(np.hypot(circle[:, 0] - 0.2, circle[:, 1] - 0.3), 0.05)
    # a square of side 0.2 turned by 45 degrees in the x-z plane: a diamond of half-diagonal
    # 0.1 sqrt(2) about (0.5, 0.2), four corners
    assert len(square) == 4
    assert np.allclose(np.sort(np.abs(square - [0.5, 0.2]).max(axis=1)), 0.1 * np.sqrt(2))


def test_preview_draws_the_frames_bodies_and_collider(tmp_path):
    """A (synthetic) 2D run: each frame's outlines are the disc at its body_x and the collider
    box; the strip is written, its y range reaching up to the disc above the sand."""
    scene = {"domain": {"size": [0.4, 0.3], "cell_size": 0.02}, "time": {"end": 0.1, "fps": 10},
             "sand": [{"shape": "box", "min": [0.0, 0.0], "max": [0.4, 0.06]}],
             "body": [{"shape": "sphere", "center": [0.2, 0.25], "radius": 0.03,
                       "density": 500.0}],
             "collider": [{"shape": "box", "min": [0.3, 0.0], "max": [0.34, 0.1]}]}
    (tmp_path / "summary.json").write_text(json.dumps({"scene": scene}))
    sand = np.stack(np.meshgrid(np.arange(0.005, 0.4, 0.01), np.arange(0.005, 0.06, 0.01),
                                indexing="ij"), -1).reshape(-1, 2).astype(np.float32)
    centres = [[0.2, 0.25], [0.1, 0.09]]
    for k, c in enumerate(centres):
        write_frame(tmp_path, k, t=np.float64(0.1 * k), x=sand, v=np.zeros_like(sand),
                    body_x=np.array([c]), body_q=np.array([0.0]), body_v=np.zeros((1, 2)),
                    body_w=np.zeros((1, 1)))
    drawing = _scene_drawing(tmp_path)
    paths = sorted((tmp_path / "frames").glob("*.npz"))
    for path, c in zip(paths, centres):
        disc, box = _frame_outlines(drawing, read_frame(path))
        assert np.allclose(disc.mean(axis=0), c, atol=1e-9)
        assert np.allclose(box.min(axis=0), [0.3, 0.0]) and np.allclose(box.max(axis=0), [0.34, 0.1])
    assert preview(tmp_path, frames=2).is_file()


def test_preview_of_a_run_without_a_scene_record_draws_the_particles(tmp_path):
    sand = np.random.default_rng(0).random((50, 2)).astype(np.float32)
    write_frame(tmp_path, 0, t=np.float64(0.0), x=sand, v=np.zeros_like(sand))
    assert _scene_drawing(tmp_path) is None
    assert preview(tmp_path).is_file()
