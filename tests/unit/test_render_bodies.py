"""Renders draw rigid bodies where the frame puts them (2D and 3D), and colliders where a
frame's ``collider_x`` puts them."""
import json
from types import SimpleNamespace

import numpy as np
from PIL import Image

from sandflow.solver.bodies import RigidBody
from sandflow.solver.colliders import BoxCollider
from sandflow.io.frames import write_frame
from sandflow.view.camera import Camera
from sandflow.view.color import BACKGROUND, BODY_RGB, COLLIDER_RGB
from sandflow.view.render import render_run
from sandflow.view.view2d import View2D
from sandflow.view.view3d import View3D
from sandflow.io.run_record import frame_colliders

SIZE = (0.4, 0.3, 0.2)
# on the plane y = 0.15 - 0.6, looking along +y at the domain's middle: world x is image right,
# world z is image up
FRONT = Camera(position=np.array([0.2, -0.45, 0.1]), target=np.array([0.2, 0.15, 0.1]), fov=30)
W, H = 320, 240
GREEN = np.array([0.1, 0.8, 0.1])


def bare_view(colliders=()):
    return View3D(SIZE, list(colliders), radius=0.003, width=W, height=H, camera=FRONT,
                  floor=False, edges=False)


def block(lo, hi, spacing=0.004):
    axes = [np.arange(a + spacing / 2, b, spacing) for a, b in zip(lo, hi)]
    return np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], 1)


def body_mask(img):
    """Pixels of the body colour (red-brown: red well above green, green above blue), however
    dark the shading, occlusion and fog make it."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (r > g + 12) & (r > 1.3 * g) & (g >= b)


def green_mask(img):
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (g > r + 30) & (g > b + 30)


def pixel(p):
    px, py, _ = FRONT.project(np.asarray(p, float)[None], W, H)
    return int(py[0]), int(px[0])


def sphere(centre, radius):
    return RigidBody("sphere", 1.0, np.asarray(centre, float), np.zeros(3), radius=radius)


def box(centre, half, q=(1.0, 0.0, 0.0, 0.0)):
    return RigidBody("box", 1.0, np.asarray(centre, float), np.zeros(3), half=np.asarray(half),
                     orientation=np.asarray(q, float))


def test_2d_body_pixels_filled_at_its_frame_position():
    view = View2D(np.array([1.0, 0.5]), [], 0.005, width=400)
    disc = RigidBody("sphere", 1.0, np.array([0.3, 0.25]), np.zeros(2), radius=0.05)
    img = view.render(np.zeros((0, 2)), np.zeros((0, 3)), [disc])
    cx, cy = view.to_pixels(disc.x)
    assert np.allclose(img[int(cy), int(cx)] / 255.0, BODY_RGB, atol=0.01)
    fx, fy = view.to_pixels(np.array([0.7, 0.25]))          # far from it: background
    assert not np.allclose(img[int(fy), int(fx)] / 255.0, BODY_RGB, atol=0.05)
    painted = np.all(np.abs(img / 255.0 - BODY_RGB) < 0.01, axis=-1).sum()
    expected = np.pi * (0.05 * view.scale) ** 2
    assert 0.8 * expected < painted < 1.1 * expected


def test_3d_sphere_where_it_projects_with_its_silhouette_area():
    """A sphere of radius R at distance D on the camera axis projects to a disc of radius
    f R / sqrt(D^2 - R^2) around the image centre; it is shaded (lit side brighter)."""
    R, D = 0.03, 0.6
    img = bare_view().render(np.zeros((0, 3)), np.zeros((0, 3)), [sphere((0.2, 0.15, 0.1), R)])
    mask = body_mask(img)
    ys, xs = np.nonzero(mask)
    assert abs(xs.mean() + 0.5 - W / 2) < 1.0 and abs(ys.mean() + 0.5 - H / 2) < 1.0
    expected = np.pi * (FRONT.focal(H) * R / np.sqrt(D**2 - R**2)) ** 2
    assert 0.93 * expected < mask.sum() < 1.05 * expected
    assert (~mask & ~(img == BACKGROUND).all(axis=-1)).sum() < 0.1 * mask.sum()  # only edges
    # Lambert: the light comes from the upper left, so that side is brighter
    r0, c0 = pixel((0.2, 0.15, 0.1))
    off = int(0.5 * np.sqrt(expected / np.pi))
    assert img[r0 - off, c0 - off].sum() > img[r0 + off, c0 + off].sum() + 60


def test_3d_sphere_hides_sand_behind_it_and_is_hidden_by_sand_in_front():
    """Green sand in a slab behind the sphere (y > 0.2), and in a slab in front of it
    (y < 0.1) covering only its left half (x < 0.2): the sphere's right half shows body
    colour over the sand behind; its left half shows the sand in front."""
    behind = block((0.1, 0.22, 0.02), (0.3, 0.26, 0.18))
    front = block((0.1, 0.05, 0.02), (0.2, 0.08, 0.18))
    x = np.concatenate([behind, front])
    rgb = np.broadcast_to(GREEN, x.shape)
    view = bare_view()
    ball = sphere((0.2, 0.15, 0.1), 0.04)
    without = view.render(x, rgb)
    img = view.render(x, rgb, [ball])
    right, left = pixel((0.225, 0.11, 0.1)), pixel((0.175, 0.11, 0.1))
    assert green_mask(without)[right] and green_mask(without)[left]
    assert body_mask(img)[right] and not green_mask(img)[right]      # hides the sand behind
    assert green_mask(img)[left] and not body_mask(img)[left]        # hidden by the sand in front
    # no body pixel left of the slab's right edge (x = 0.2 projects near the image middle)
    assert not body_mask(img)[:, :W // 2 - 2].any()
    assert body_mask(img)[:, W // 2 + 2:].sum() > 1000


def bbox(mask):
    ys, xs = np.nonzero(mask)
    return xs.max() - xs.min() + 1, ys.max() - ys.min() + 1


def test_3d_box_silhouette_follows_body_q():
    """A box 0.12 x 0.04 x 0.04 m at the axis: wide when unrotated, tall when turned 90
    degrees about y, small when turned about z (its long side along the line of sight), and
    along the descending diagonal when turned 45 degrees about y (x goes to -z)."""
    view = bare_view()
    centre, half = (0.2, 0.15, 0.1), (0.06, 0.02, 0.02)
    fl, D = FRONT.focal(H), 0.6

    def mask_of(q):
        return body_mask(view.render(np.zeros((0, 3)), np.zeros((0, 3)), [box(centre, half, q)]))

    s, c = np.sin(np.pi / 4), np.cos(np.pi / 4)
    wide, tall, end_on = mask_of((1, 0, 0, 0)), mask_of((c, 0, s, 0)), mask_of((c, 0, 0, s))
    long_px, short_px = fl * 0.12 / (D - 0.02), fl * 0.04 / (D - 0.02)   # front face
    w, h = bbox(wide)
    assert abs(w - long_px) < 3 and abs(h - short_px) < 3
    w, h = bbox(tall)
    assert abs(w - short_px) < 3 and abs(h - long_px) < 3
    w, h = bbox(end_on)
    assert abs(w - h) < 3 and short_px - 2 < w < fl * 0.04 / (D - 0.06) + 2
    s8, c8 = np.sin(np.pi / 8), np.cos(np.pi / 8)
    diag = mask_of((c8, 0, s8, 0))
    d = 0.045 * np.sqrt(0.5)
    assert diag[pixel((0.2 + d, 0.1, 0.1 - d))] and diag[pixel((0.2 - d, 0.1, 0.1 + d))]
    assert not diag[pixel((0.2 + d, 0.1, 0.1 + d))] and not diag[pixel((0.2 - d, 0.1, 0.1 - d))]


def test_3d_bodies_are_depth_tested_against_colliders():
    """A collider box in front of part of a sphere hides that part."""
    col = (np.array([0.1, 0.05, 0.0]), np.array([0.2, 0.08, 0.2]))
    img = bare_view([col]).render(np.zeros((0, 3)), np.zeros((0, 3)),
                                  [sphere((0.2, 0.15, 0.1), 0.04)])
    left, right = pixel((0.175, 0.11, 0.1)), pixel((0.225, 0.11, 0.1))
    assert body_mask(img)[right] and not body_mask(img)[left]
    c = img[left].astype(int)
    assert c[2] > c[0]                                       # blue-grey collider


def test_collider_x_moves_colliders_in_2d_and_3d():
    """A frame's collider_x (centres, scene order) moves each drawn box by its centre's offset
    from the scene's; without the key the scene's boxes are drawn."""
    lo, hi = np.array([0.05, 0.0, 0.05]), np.array([0.1, 0.3, 0.1])
    scene = SimpleNamespace(dim=3, colliders=[BoxCollider(tuple(lo), tuple(hi))])
    boxes = [(lo, hi)]
    assert frame_colliders(scene, boxes, {}) is None
    moved = frame_colliders(scene, boxes, {"collider_x": np.array([[0.3, 0.15, 0.13]])})
    assert np.allclose(moved[0][0], [0.275, 0.0, 0.105]) and np.allclose(moved[0][1],
                                                                         [0.325, 0.3, 0.155])
    view = bare_view(boxes)
    old_px, new_px = pixel((0.075, 0.0, 0.075)), pixel((0.3, 0.0, 0.13))
    still = view.render(np.zeros((0, 3)), np.zeros((0, 3)))
    img = view.render(np.zeros((0, 3)), np.zeros((0, 3)), colliders=moved)
    assert (still[new_px] == BACKGROUND).all() and not (still[old_px] == BACKGROUND).all()
    assert (img[old_px] == BACKGROUND).all() and not (img[new_px] == BACKGROUND).all()

    scene2 = SimpleNamespace(dim=2, colliders=[BoxCollider((0.3, 0.0), (0.36, 0.06))])
    boxes2 = [(np.array([0.3, 0.0]), np.array([0.36, 0.06]))]
    view2 = View2D(np.array([0.4, 0.2]), boxes2, radius=0.003, width=400)
    moved2 = frame_colliders(scene2, boxes2, {"collider_x": np.array([[0.1, 0.1]])})
    img2 = view2.render(np.zeros((0, 2)), np.zeros((0, 3)), colliders=moved2)
    colour = (COLLIDER_RGB * 255 + 0.5).astype(np.uint8)
    (ax, bx), (ay, by) = view2.to_pixels(np.array([[0.1, 0.1], [0.33, 0.03]]))
    assert np.array_equal(img2[int(ay), int(ax)], colour)
    assert np.array_equal(img2[int(by), int(bx)], BACKGROUND)


def test_render_run_draws_3d_bodies_and_moving_colliders_from_the_frames(tmp_path):
    """``render_run`` on a (synthetic) 3D run: the body is drawn at each frame's body_x, the
    collider at each frame's collider_x."""
    scene = {"domain": {"size": list(SIZE), "cell_size": 0.02}, "time": {"end": 0.1, "fps": 10},
             "output": {"resolution": [W, H], "color": "sand",
                        "camera": {"position": [0.2, -0.45, 0.1], "target": [0.2, 0.15, 0.1],
                                   "fov": 30}},
             "sand": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [0.1, 0.1, 0.02]}],
             "body": [{"shape": "box", "center": [0.2, 0.15, 0.1], "size": [0.1, 0.04, 0.04],
                       "density": 500.0}],
             "collider": [{"shape": "box", "min": [0.02, 0.1, 0.1], "max": [0.06, 0.14, 0.14]}]}
    (tmp_path / "summary.json").write_text(json.dumps({"scene": scene}))
    sand = block((0.0, 0.0, 0.0), (0.1, 0.1, 0.02), 0.01).astype(np.float32)
    q_turned = [np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]
    poses = [([0.2, 0.15, 0.1], [1.0, 0, 0, 0], [0.04, 0.12, 0.12]),
             ([0.3, 0.15, 0.1], q_turned, [0.36, 0.12, 0.16])]
    for k, (bx, bq, cx) in enumerate(poses):
        write_frame(tmp_path, k, t=np.float64(0.1 * k), x=sand, v=np.zeros_like(sand),
                    body_x=np.array([bx]), body_q=np.array([bq]), body_v=np.zeros((1, 3)),
                    body_w=np.zeros((1, 3)), collider_x=np.array([cx]))
    res = render_run(tmp_path, movie=False, progress=False)
    first, second = (np.asarray(Image.open(p).convert("RGB")) for p in res.images)
    m0, m1 = body_mask(first), body_mask(second)
    assert m0[pixel((0.2, 0.13, 0.1))] and not m0[pixel((0.3, 0.13, 0.1))]
    assert m1[pixel((0.3, 0.13, 0.1))] and not m1[pixel((0.2, 0.13, 0.1))]
    w0, h0 = bbox(m0)
    w1, h1 = bbox(m1)
    assert w0 > 2 * h0 and h1 > 2 * w1                      # turned 90 degrees about y
    old_c, new_c = pixel((0.04, 0.1, 0.12)), pixel((0.36, 0.1, 0.16))
    assert not (first[old_c] == BACKGROUND).all() and (second[old_c] == BACKGROUND).all()
    assert (second[new_c].astype(int)[2] > second[new_c].astype(int)[0])   # blue-grey


def test_render_run_draws_sphere_colliders_as_discs_where_the_frames_put_them(tmp_path):
    """A moving sphere collider is drawn as a disc (not as its bounding box) at each frame's
    collider_x; a box collider beside it keeps its own entry of collider_x."""
    scene = {"domain": {"size": [0.4, 0.2], "cell_size": 0.02}, "time": {"end": 0.1, "fps": 10},
             "output": {"resolution": [400, 200], "color": "sand"},
             "sand": [{"shape": "box", "min": [0.0, 0.0], "max": [0.1, 0.04]}],
             "collider": [{"shape": "box", "min": [0.3, 0.0], "max": [0.34, 0.04]},
                          {"shape": "sphere", "radius": 0.04,
                           "keyframes": [[0.0, 0.1, 0.12], [0.1, 0.25, 0.12]]}]}
    (tmp_path / "summary.json").write_text(json.dumps({"scene": scene}))
    sand = block((0.0, 0.0), (0.1, 0.04), 0.01).astype(np.float32)
    centres = [[0.1, 0.12], [0.25, 0.12]]
    for k, c in enumerate(centres):
        write_frame(tmp_path, k, t=np.float64(0.1 * k), x=sand, v=np.zeros_like(sand),
                    collider_x=np.array([[0.32, 0.02], c]))
    res = render_run(tmp_path, movie=False, progress=False)
    view = View2D(np.array([0.4, 0.2]), [], radius=0.003, width=400, height=200)
    body = (BODY_RGB * 255 + 0.5).astype(np.uint8)
    for path, (cx, cy) in zip(res.images, centres):
        img = np.asarray(Image.open(path).convert("RGB"))
        (px, qx), (py, qy) = view.to_pixels(np.array([[cx, cy], [cx + 0.035, cy + 0.035]]))
        assert np.array_equal(img[int(py), int(px)], body)          # the disc's centre
        assert np.array_equal(img[int(qy), int(qx)], BACKGROUND)    # its bounding box's corner
    (ox,), (oy,) = view.to_pixels(np.array([centres[0]]))
    assert np.array_equal(img[int(oy), int(ox)], BACKGROUND)        # gone from frame 0's place
