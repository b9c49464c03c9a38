"""Polygon (2D) and mesh (3D) shapes (issue 17): the inside tests, the signed-distance grids,
the watertightness check, the mesh readers and placement, and sand blocks filled from them."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from sandflow.meshfile import read_mesh
from sandflow.scene import SceneError, parse_scene
from sandflow.simulation import build
from sandflow.solver import polygon
from sandflow.solver.mesh_geometry import closed_mesh, place, signed_volume
from sandflow.solver.shaped import ShapeGeometry

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("make_meshes", ROOT / "scenes/meshes/make_meshes.py")
meshes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(meshes)


def circle(c, r, n=48):
    t = 2 * np.pi * np.arange(n) / n
    return [[c[0] + r * np.cos(a), c[1] + r * np.sin(a)] for a in t]


def ring_area(r_out, r_in, n=48):
    return 0.5 * n * np.sin(2 * np.pi / n) * (r_out**2 - r_in**2)


# ------------------------------------------------------------------------------ polygons

def test_even_odd_inside_and_area_of_a_ring():
    loops = polygon.as_loops([circle((0, 0), 1.0), circle((0, 0), 0.5)])
    assert polygon.area(loops) == pytest.approx(ring_area(1.0, 0.5), rel=1e-12)
    pts = np.array([[0.0, 0.0], [0.75, 0.0], [0.0, -0.8], [1.2, 0.0], [0.3, 0.3]])
    assert polygon.inside(loops, pts).tolist() == [False, True, True, False, False]
    sd = polygon.signed_distance(loops, np.array([[0.75, 0.0], [0.0, 0.0], [2.0, 0.0]]))
    c = np.cos(np.pi / 48)                                      # the edges' mid-points
    assert sd == pytest.approx([-0.25 * c, 0.5 * c, 1.0], abs=1e-12)


@pytest.mark.parametrize("loops, words", [
    ([[[0, 0], [1, 1], [1, 0], [0, 1]]], "cross"),                 # a bow tie
    ([[[0, 0], [1, 0]]], "at least 3"),
    ([[[0, 0], [1, 0], [1, 0], [0, 1]]], "consecutive vertices are equal"),
    ([[[0, 0], [1, 0], [2, 0]]], "folds back"),                     # collinear: zero area
    ([[[0, 0], [2, 0], [2, 2], [0, 2]], [[1, 1], [3, 1], [3, 3]]], "cross"),   # loops overlap
    ([[[0, 0], [1, 0], [0.5, float("nan")]]], "not finite"),
])
def test_invalid_polygons_are_named(loops, words):
    assert words in polygon.check_loops(polygon.as_loops(loops))


def test_the_polygon_distance_grid_matches_the_exact_distance():
    loops = polygon.as_loops([circle((0.2, 0.2), 0.15), circle((0.2, 0.2), 0.08)])
    geom = ShapeGeometry(0.01, loops=loops)
    rng = np.random.default_rng(1)
    local = rng.uniform(geom.lo, geom.hi, (2000, 2))
    exact = polygon.signed_distance(geom.loops, local)
    near = np.abs(exact) < 0.02                         # within 2 cells of the boundary
    assert np.abs(geom.signed_distance(local) - exact)[near].max() < 0.02 * 0.01
    n = geom.normal(local[near])
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)


POLY_2D = {"domain": {"size": [0.4, 0.4], "cell_size": 0.01}, "time": {"end": 0.1}}


@pytest.mark.parametrize("jitter", [0.0, 0.25])
def test_a_polygon_with_a_hole_is_filled_with_its_area(jitter):
    loops = [circle((0.2, 0.2), 0.15), circle((0.2, 0.2), 0.07)]
    data = dict(POLY_2D, particles={"jitter": jitter},
                sand=[{"shape": "polygon", "loops": loops}])
    scene = parse_scene(data)
    _, state = build(scene)
    area = ring_area(0.15, 0.07)
    assert scene.sand[0]["volume"] == pytest.approx(area, rel=1e-12)
    filled = len(state.x) * (0.01 / 2) ** 2
    assert filled == pytest.approx(area, rel=0.02)
    sd = polygon.signed_distance(polygon.as_loops(loops), state.x)
    assert sd.max() <= 0.5 * jitter * 0.005 * np.sqrt(2) + 1e-12
    assert not np.any(np.linalg.norm(state.x - 0.2, axis=1) < 0.07 - 0.002)


# ------------------------------------------------------------------------------ meshes

def test_watertightness_check_names_holes_flips_and_degenerate_meshes():
    V, F = meshes.sphere(1.0, 16)
    assert closed_mesh(V, F)[2] is None
    assert "not closed" in closed_mesh(V, F[1:])[2]
    flipped = F.copy()
    flipped[3] = flipped[3, ::-1]
    assert "same way" in closed_mesh(V, flipped)[2]
    flat = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])   # a tetrahedron, flat
    tetra = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    assert closed_mesh(flat + [0, 0, 1] * (np.arange(4) == 3)[:, None], tetra)[2] is None
    assert "no volume" in closed_mesh(flat, tetra)[2]
    bad = V.copy()
    bad[5, 1] = np.nan
    assert "not finite" in closed_mesh(bad, F)[2]
    V2, F2, problem = closed_mesh(V, F[:, ::-1])               # wound inwards: turned around
    assert problem is None and signed_volume(V2, F2) > 0


def test_readers_agree_and_stl_soups_are_merged(tmp_path):
    V, F = meshes.torus(1.0, 0.3, 24, 12)
    vols = []
    for ext, write in (("obj", meshes.write_obj), ("stl", meshes.write_stl),
                       ("ply", meshes.write_ply)):
        write(tmp_path / f"t.{ext}", V, F)
        V2, F2, digest = read_mesh(tmp_path / f"t.{ext}")
        V3, F3, problem = closed_mesh(V2, F2)
        assert problem is None and len(digest) == 64 and len(V3) == len(V)
        vols.append(signed_volume(V3, F3))
    assert vols == pytest.approx([signed_volume(V, F)] * 3, rel=1e-6)


def test_placement_scales_turns_and_moves():
    V, F = meshes.sphere(1.0, 16)
    q = [np.cos(0.3), np.sin(0.3) / np.sqrt(3)] + [np.sin(0.3) / np.sqrt(3)] * 2
    P = place(V, [2.0, 1.0, 0.5], q, [1.0, 2.0, 3.0])
    assert signed_volume(P, F) == pytest.approx(signed_volume(V, F), rel=1e-12)
    assert P.mean(axis=0) == pytest.approx([1.0, 2.0, 3.0], abs=1e-9)
    R = place(np.eye(3), 1.0, q)
    assert R @ R.T == pytest.approx(np.eye(3), abs=1e-12)


def test_the_mesh_distance_grid_of_a_sphere():
    V, F = meshes.sphere(0.1, 32)
    geom = ShapeGeometry(0.01, vertices=V, triangles=F)
    rng = np.random.default_rng(2)
    p = rng.uniform(-0.13, 0.13, (3000, 3))
    r = np.linalg.norm(p, axis=1)
    facet = 0.1 * (1 - np.cos(np.pi / 16))                      # the polyhedron's gap
    err = geom.signed_distance(p) - (r - 0.1)
    assert err.max() < facet + 0.02 * 0.01 and err.min() > -0.05 * 0.01
    n = geom.normal(p[np.abs(r - 0.1) < 0.02])
    radial = p[np.abs(r - 0.1) < 0.02] / r[np.abs(r - 0.1) < 0.02, None]
    assert np.sum(n * radial, axis=1).min() > 0.95


MESH_3D = {"domain": {"size": [0.3, 0.3, 0.3], "cell_size": 0.01}, "time": {"end": 0.05}}


@pytest.mark.parametrize("kind", ["sphere", "torus"])
def test_a_mesh_sand_block_holds_the_mesh_volume(tmp_path, kind):
    V, F = meshes.sphere(0.1, 48) if kind == "sphere" else meshes.torus(0.09, 0.04, 48, 24)
    meshes.write_obj(tmp_path / "m.obj", V, F)
    data = dict(MESH_3D, sand=[{"shape": "mesh", "file": "m.obj", "translate": [0.15] * 3}])
    scene = parse_scene(data, base=tmp_path)
    vol = signed_volume(V, F)
    assert scene.sand[0]["volume"] == pytest.approx(vol, rel=1e-6)      # 9 digits in the file
    _, state = build(scene)
    assert len(state.x) * (0.01 / 2) ** 3 == pytest.approx(vol, rel=0.02)
    r = np.linalg.norm(state.x - 0.15, axis=1)
    slack = 0.5 * 0.25 * 0.005 * np.sqrt(3)                      # the jitter's reach
    if kind == "sphere":
        assert r.max() <= 0.1 + slack
    else:
        tube = np.hypot(np.hypot(*(state.x[:, :2] - 0.15).T) - 0.09, state.x[:, 2] - 0.15)
        assert tube.max() <= 0.04 + slack


def test_lattice_parity_at_scale_matches_the_sphere(tmp_path):
    V, F = meshes.sphere(0.1, 24)
    geom = ShapeGeometry(0.01, vertices=V, triangles=F)
    pts = np.stack(np.meshgrid(*[np.arange(-0.12, 0.1201, 0.004)] * 3, indexing="ij"),
                   -1).reshape(-1, 3) + geom.centre
    inside = geom.inside_lattice(pts, 0.004)
    r = np.linalg.norm(pts - geom.centre, axis=1)
    facet = 0.1 * (1 - np.cos(np.pi / 12))
    assert inside[r < 0.1 - facet - 1e-6].all() and not inside[r > 0.1 + 1e-6].any()


# ------------------------------------------------------------------------------ drawing

def test_a_moving_polygon_collider_is_drawn_where_each_frame_has_it(tmp_path):
    """A synthetic 2D run with a ring collider moving right: the preview outlines are its
    loops at the frame's collider_x, and the 2D image fills its wall, not its hole."""
    import json
    from sandflow.io.frames import read_frame, write_frame
    from sandflow.io.run_record import frame_bodies, run_scene
    from sandflow.view.color import BODY_RGB
    from sandflow.view.preview import _frame_outlines, _scene_drawing, preview
    from sandflow.view.render import make_view
    ring = [circle((0.1, 0.15), 0.06, 24), circle((0.1, 0.15), 0.03, 24)]
    scene = dict(POLY_2D, sand=[{"shape": "box", "min": [0.2, 0.0], "max": [0.3, 0.05]}],
                 collider=[{"shape": "polygon", "loops": ring, "velocity": [0.5, 0.0]}])
    (tmp_path / "summary.json").write_text(json.dumps({"scene": scene}))
    sand = np.full((4, 2), 0.25, np.float32)
    for k, cx in enumerate([0.1, 0.15]):
        write_frame(tmp_path, k, t=np.float64(0.1 * k), x=sand, v=np.zeros_like(sand),
                    collider_x=np.array([[cx, 0.15]]))
    drawing = _scene_drawing(tmp_path)
    paths = sorted((tmp_path / "frames").glob("*.npz"))
    for path, cx in zip(paths, [0.1, 0.15]):
        (outline,) = _frame_outlines(drawing, read_frame(path))
        r = np.hypot(outline[:, 0] - cx, outline[:, 1] - 0.15)
        assert r.max() == pytest.approx(0.06) and r.min() == pytest.approx(0.03)
    assert preview(tmp_path, frames=2).is_file()
    parsed, boxes = run_scene(tmp_path)
    assert boxes == []                                   # not drawn as a box
    view = make_view(parsed, boxes)
    frame = read_frame(paths[1])
    img = view.render(sand, np.zeros((4, 3)), frame_bodies(parsed, frame))
    px, py = view.to_pixels(np.array([[0.15 + 0.045, 0.15], [0.15, 0.15]]))
    wall, hole = img[int(py[0]), int(px[0])], img[int(py[1]), int(px[1])]
    assert np.abs(wall / 255.0 - BODY_RGB).max() < 0.01
    assert np.abs(hole / 255.0 - BODY_RGB).max() > 0.1
