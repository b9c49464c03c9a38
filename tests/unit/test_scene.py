"""Scene validation: malformed scenes give one-line errors naming the key, and exit status 2."""
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sandflow.cli import main
from sandflow.solver.calibration import PILE_ANGLE_TABLE, PILE_ANGLE_TABLE_3D, CalibrationRangeError
from sandflow.solver.config import Material, SolverSettings
from sandflow.scene import SceneError, load_scene, parse_scene
from sandflow.simulation import build

BASE = """
[domain]
size = [0.4, 0.2]
cell_size = 0.02
[time]
end = 0.05
[[sand]]
shape = "box"
min = [0.0, 0.0]
max = [0.1, 0.1]
"""

BASE3D = """
[domain]
size = [0.2, 0.2, 0.2]
cell_size = 0.02
[time]
end = 0.05
[[sand]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.1]
"""

BAD = [
    ("[domain]\ncell_size = 0.02\n[time]\nend=1\n", "[domain] size"),
    (BASE.replace("size = [0.4, 0.2]", "size = [0.4]"), "[domain] size"),
    (BASE.replace("cell_size = 0.02", "cell_size = -1"), "[domain] cell_size"),
    (BASE.replace("cell_size = 0.02", "cell_size = 0.03"), "[domain] cell_size"),
    (BASE.replace("cell_size = 0.02", "cell_size = 0.00001"), "[domain] cell_size"),
    (BASE.replace("end = 0.05", "end = 0.05\nfsp = 30"), "did you mean 'fps'"),
    (BASE + "[material]\nalpha = -0.5\n", "[material] alpha"),
    (BASE + "[material]\nalpha = 0.5\nfriction_angle = 30\n", "friction_angle"),
    (BASE + "[material]\nyield = \"box\"\nfriction_angle = 35\n", "[material] friction_angle = 35"),
    (BASE + "[material]\nfriction_angle = 85\n", "[material] friction_angle = 85"),
    (BASE + "[material]\nyield = \"disc\"\n", "[material] yield"),
    (BASE + "[material]\nwall_friction = -1\n", "[material] wall_friction"),
    (BASE.replace("max = [0.1, 0.1]", "max = [0.6, 0.1]"), "[[sand]] #1 max"),
    (BASE.replace('shape = "box"', 'shape = "cone"'), "[[sand]] #1 shape"),
    (BASE.replace("max = [0.1, 0.1]", "max = [0.1, 0.1, 0.1]"), "[[sand]] #1 max"),
    (BASE + '[[collider]]\nshape = "box"\nmin = [0.2, 0.0]\nmax = [0.1, 0.1]\n', "[[collider]] #1"),
    (BASE + "[solver]\nflip_ratio = 2\n", "[solver] flip_ratio"),
    (BASE + '[solver]\nflip_blend = "linear"\n', "[solver] flip_blend = 'linear'"),
    (BASE + "[solver]\nflip_blend = 1\n", "[solver] flip_blend = 1"),
    (BASE + '[solver]\npressure_solver = "amg"\n', "[solver] pressure_solver = 'amg'"),
    (BASE + "[solver]\nflip_time = 0\n", "[solver] flip_time"),
    (BASE + "[solver]\nflip_time = -0.01\n", "[solver] flip_time"),
    (BASE + "[solver]\nflip_loose_phi = 2\n", "[solver] flip_loose_phi"),
    (BASE.replace("[time]\nend = 0.05", "[time]\nend = 'soon'"), "[time] end"),
    ("not toml [", "not valid TOML"),
    # [output]
    (BASE + '[output]\nformats = "ply"\n', "[output] formats"),
    (BASE + '[output]\nformats = ["ply", "obj"]\n', "unknown format 'obj'"),
    (BASE + '[output]\nfromats = ["ply"]\n', "did you mean 'formats'"),
    (BASE + '[output]\ncolor = "vz"\n', "[output] color"),
    (BASE + '[output]\nresolution = [1280]\n', "[output] resolution"),
    (BASE + '[output]\nresolution = [8, 8]\n', "[output] resolution"),
    (BASE + '[output]\ncamera = {position = [1, 1, 1], target = [0, 0, 0]}\n', "[output] camera"),
    (BASE3D + '[output]\ncamera = {position = [1, 1, 1]}\n', "[output] camera target"),
    (BASE3D + '[output]\ncamera = {position = [1, 1, 1], target = [0, 0]}\n',
     "[output] camera target"),
    (BASE3D + '[output]\ncamera = {position = [1, 1, 1], target = [0, 0, 0], fov = 200}\n',
     "[output] camera fov"),
    (BASE3D + '[output]\ncamera = {position = [1, 1, 1], target = [1, 1, 1]}\n',
     "must differ from target"),
    (BASE3D + '[output]\ncamera = {position = [1, 1, 1], target = [0, 0, 0], zoom = 2}\n',
     "[output] camera zoom"),
]

# (scene text, --set arguments, what the message must name)
BAD_SET = [
    (BASE, ["material.alpha"], "KEY=VALUE"),
    (BASE, ["=0.7"], "KEY=VALUE"),
    (BASE, ["material..alpha=1"], "KEY=VALUE"),
    (BASE, ["material.alpha=0.7 0.8"], "not a TOML value"),
    (BASE, ["material.alpha=7"], "[material] alpha = 7"),
    (BASE, ["material.alpha=soft"], "[material] alpha = 'soft'"),
    (BASE, ["material.alpah=0.7"], "did you mean 'alpha'"),
    (BASE, ["materials.alpha=0.7"], "did you mean 'material'"),
    (BASE, ["domain.size=[1]"], "[domain] size"),
    (BASE, ["domain.cell_size.x=1"], "is a value, not a table"),
    (BASE, ["sand.2.min=[0, 0]"], "numbered 1 to 1"),
    (BASE, ["sand.first.min=[0, 0]"], "numbered 1 to 1"),
    (BASE, ["sand.1.max=[0.6, 0.1]"], "[[sand]] #1 max"),
    (BASE, ["time.end=-1"], "[time] end"),
    (BASE, ["solver.cfl=true"], "[solver] cfl"),
    (BASE, ["solver.flip_blend=daily"], "[solver] flip_blend = 'daily'"),
    (BASE, ['output.formats=["ply", "stl"]'], "unknown format 'stl'"),
    (BASE, ["output.color=pink"], "[output] color = 'pink'"),
    (BASE, ["output.camera={position=[1,1,1], target=[0,0,0]}"], "[output] camera"),
]


@pytest.mark.parametrize("text,key", BAD)
def test_bad_scene_exit_2_one_line(tmp_path, capsys, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert key in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize("text,overrides,key", BAD_SET)
def test_bad_override_exit_2_one_line(tmp_path, capsys, text, overrides, key):
    path = tmp_path / "scene.toml"
    path.write_text(text)
    args = [a for o in overrides for a in ("--set", o)]
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet", *args])
    err = capsys.readouterr().err
    assert code == 2
    assert key in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_overrides_set_values_like_the_file(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(BASE)
    sc = load_scene(path, ["material.alpha=0.7", "domain.size=[0.6, 0.2]", "domain.size.2=0.3",
                           "sand.1.velocity=[1, 0]", "output.color=height",
                           'output.formats=["vtk"]', "solver.density_correction=false"])
    assert sc.material.alpha == 0.7 and sc.size == (0.6, 0.3)
    assert sc.sand[0]["velocity"] == (1.0, 0.0)
    assert sc.output.color == "height" and sc.output.formats == ("npz", "vtk")
    assert sc.settings.density_correction is False
    assert sc.source["solver"] == {"density_correction": False}
    assert sc.overrides[0] == "material.alpha=0.7"
    # the file's data is not modified
    assert "output" not in load_scene(path).source


def test_output_defaults_and_camera():
    import tomllib
    sc = parse_scene(tomllib.loads(BASE))
    assert sc.output.formats == ("npz",) and sc.output.camera is None
    sc = parse_scene(tomllib.loads(BASE3D + "[output]\nformats = ['ply']\nresolution = [640, 360]\n"
                                   "camera = {position = [1, -1, 1], target = [0.1, 0.1, 0]}\n"))
    assert sc.output.formats == ("npz", "ply") and sc.output.resolution == (640, 360)
    assert sc.output.camera == {"position": (1.0, -1.0, 1.0), "target": (0.1, 0.1, 0.0),
                                "fov": 40.0}


@pytest.mark.parametrize("argv,key", [
    (["run", "scene.toml"], "--out"),
    (["walk"], "invalid choice"),
    (["render"], "dir"),
    (["export", "d", "--format", "obj"], "--format"),
])
def test_bad_command_line_exit_2_one_line(capsys, argv, key):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert key in err and len(err.strip().splitlines()) == 1


def test_friction_angle_maps_to_the_cone_by_tan():
    """With the cone (the default) friction_angle = theta is the internal friction angle:
    mu = sqrt(3/2) alpha = tan(theta), for either dimension and any flip_ratio."""
    import math
    import tomllib
    for base in (BASE, BASE3D):
        for extra in ("", "[solver]\nflip_ratio = 0.0\n"):
            sc = parse_scene(tomllib.loads(base + "[material]\nfriction_angle = 35\n" + extra))
            assert sc.material.yield_set == "cone"
            assert sc.material.mu == pytest.approx(math.tan(math.radians(35.0)), rel=1e-12)
    sc = parse_scene(tomllib.loads(BASE + "[material]\nwall_friction = 0.2\n"))
    assert sc.material.wall_mu == 0.2
    sc = parse_scene(tomllib.loads(BASE + "[material]\nalpha = 0.4\n"))
    assert sc.material.wall_mu == pytest.approx(math.sqrt(1.5) * 0.4)


def test_friction_angle_maps_to_alpha():
    """With the box, friction_angle goes through the measured calibration
    (Material.alpha_for_pile_angle); angles the model cannot reach are rejected with a one-line
    message naming the key."""
    import tomllib
    from sandflow.solver.config import Material
    box = "[material]\nyield = \"box\"\n"
    sc = parse_scene(tomllib.loads(BASE + box + "friction_angle = 20\n"))
    assert sc.material.alpha == Material.alpha_for_pile_angle(20)
    assert 0.3 < sc.material.alpha < 0.5
    with pytest.raises(SceneError, match="friction_angle = 35"):
        parse_scene(tomllib.loads(BASE + box + "friction_angle = 35\n"))
    # the calibration row follows the scene's own flip_ratio (a PIC pile needs less friction)
    pic = parse_scene(tomllib.loads(BASE + box + "friction_angle = 20\n"
                                    "[solver]\nflip_ratio = 0.0\n"))
    assert pic.material.alpha == Material.alpha_for_pile_angle(20, 0.0)
    assert pic.material.alpha < sc.material.alpha


def test_same_seed_same_particles_other_seed_differs():
    import tomllib
    data = tomllib.loads(BASE)
    x1 = build(parse_scene(data))[1].x
    x2 = build(parse_scene(data))[1].x
    data["particles"] = {"seed": 3}
    x3 = build(parse_scene(data))[1].x
    assert np.array_equal(x1, x2) and not np.array_equal(x1, x3)


def test_cli_run_writes_contract(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text(BASE.replace("end = 0.05", "end = 0.1\nfps = 20"))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "sandflow.cli", "run", str(path), "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    frames = sorted((out / "frames").glob("*.npz"))
    assert [f.name for f in frames] == ["00000.npz", "00001.npz", "00002.npz"]
    with np.load(frames[-1]) as d:
        assert np.isclose(float(d["t"]), 0.1)
        assert d["x"].shape == d["v"].shape and d["x"].shape[1] == 2
    import json
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] > 0 and summary["status"] == "ok" and "phase_times" in summary


BODY = BASE + """
[[body]]
shape = "sphere"
center = [0.3, 0.15]
radius = 0.02
density = 800
"""


@pytest.mark.parametrize("text,key", [
    (BODY.replace("density = 800", "density = 800\nmass = 1"), "[[body]] #1"),
    (BODY.replace("center = [0.3, 0.15]", "center = [0.39, 0.15]"), "[[body]] #1 center"),
    (BODY.replace('shape = "sphere"', 'shape = "torus"'), "[[body]] #1 shape"),
    (BODY.replace("radius = 0.02", "radius = -1"), "[[body]] #1 radius"),
    (BODY.replace("radius = 0.02", "radius = 0.02\nsize = [1, 1]"), "[[body]] #1 size"),
])
def test_bad_body_exit_2(tmp_path, capsys, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert key in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err


def test_body_mass_from_density_and_frames_carry_bodies(tmp_path):
    import tomllib
    sc = parse_scene(tomllib.loads(BODY))
    assert np.isclose(sc.bodies[0].mass, 800 * np.pi * 0.02**2)
    path = tmp_path / "b.toml"
    path.write_text(BODY.replace("end = 0.05", "end = 0.05\nfps = 20"))
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    with np.load(tmp_path / "out" / "frames" / "00001.npz") as d:
        assert d["body_x"].shape == (1, 2) and d["body_v"].shape == (1, 2)
        assert d["body_q"].shape == (1,)
        assert d["body_x"][0, 1] < 0.15          # it fell


MOVER = BASE + """
[[collider]]
shape = "box"
min = [0.3, 0.0]
max = [0.32, 0.1]
velocity = [-0.5, 0.0]
"""

KEYED = BASE + """
[[collider]]
shape = "sphere"
radius = 0.02
keyframes = [[0.0, 0.3, 0.1], [0.02, 0.25, 0.1], [0.04, 0.25, 0.05]]
"""


@pytest.mark.parametrize("text,key", [
    (MOVER.replace('shape = "box"\nmin = [0.3', 'shape = "cone"\nmin = [0.3'),
     "[[collider]] #1 shape"),
    (MOVER.replace("velocity = [-0.5, 0.0]", "velocity = [-0.5]"), "[[collider]] #1 velocity"),
    (MOVER.replace("velocity = [-0.5, 0.0]", "velocity = [-0.5, 0.0]\nkeyframes = [[0, 1, 1]]"),
     "give velocity or keyframes"),
    (MOVER.replace("velocity = [-0.5, 0.0]", "velocity = [-9.0, 0.0]"),
     "[[collider]] #1 velocity: at t = 0.05 s"),
    (MOVER.replace("velocity = [-0.5, 0.0]", "velocty = [-0.5, 0.0]"), "did you mean 'velocity'"),
    (MOVER.replace("max = [0.32, 0.1]", "size = [0.02, 0.1]"), "not both"),
    (MOVER.replace("min = [0.3, 0.0]\nmax = [0.32, 0.1]", "center = [0.3, 0.05]"),
     "[[collider]] #1 size"),
    (MOVER.replace("max = [0.32, 0.1]", "max = [0.32, -0.1]"), "need min < max"),
    (KEYED.replace("radius = 0.02\n", ""), "missing key [[collider]] #1 radius"),
    (KEYED.replace("radius = 0.02", "radius = 0.02\ncenter = [0.1, 0.1]"),
     "[[collider]] #1 center: with keyframes"),
    (KEYED.replace("[0.04, 0.25, 0.05]", "[0.01, 0.25, 0.05]"), "strictly increasing"),
    (KEYED.replace("[0.04, 0.25, 0.05]", "[0.04, 0.25]"), "must be [t, x, y]"),
    (KEYED.replace("[0.04, 0.25, 0.05]", "[0.04, 0.25, 'low']"), "[[collider]] #1 keyframes"),
    (KEYED.replace("keyframes = [", "keyframes = 3 #"), "[[collider]] #1 keyframes = 3"),
    (KEYED.replace("[0.04, 0.25, 0.05]", "[0.04, 0.25, 0.01]"), "leaves the domain"),
    (KEYED.replace("radius = 0.02", "radius = 0"), "[[collider]] #1 radius"),
])
def test_bad_collider_exit_2_one_line(tmp_path, capsys, text, key):
    test_bad_body_exit_2(tmp_path, capsys, text, key)


def test_collider_kinds_and_paths():
    """A box with a non-zero velocity and any sphere are moving (kinematic) colliders; a box
    without one is static. Keyframed centres are piecewise linear and hold their ends."""
    import tomllib
    from sandflow.solver.colliders import BoxCollider, MovingCollider
    still = parse_scene(tomllib.loads(MOVER.replace("velocity = [-0.5, 0.0]", "velocity = [0, 0]")))
    assert isinstance(still.colliders[0], BoxCollider)
    box = parse_scene(tomllib.loads(MOVER)).colliders[0]
    assert isinstance(box, MovingCollider) and box.moves
    assert np.allclose(box.centre(0.04), [0.31 - 0.02, 0.05], rtol=0, atol=1e-15)
    assert np.allclose(box.half, [0.01, 0.05])
    sphere = parse_scene(tomllib.loads(KEYED)).colliders[0]
    assert np.allclose(sphere.centre(0.01), [0.275, 0.1], rtol=0, atol=1e-15)
    assert np.allclose(sphere.centre(0.03), [0.25, 0.075], rtol=0, atol=1e-15)
    assert np.allclose(sphere.centre(5.0), [0.25, 0.05], rtol=0, atol=0)
    assert np.isclose(sphere.max_speed(0.0, 0.01), 2.5) and np.isclose(sphere.max_speed(0.03, 1), 2.5)
    # the step's kinematic body: infinite mass, the step's mean velocity, lands on the path
    body = sphere.body(0.015, 0.01)
    assert body.kinematic and not body.mass_matrix_inverse().any()
    body.integrate(0.01)
    assert np.allclose(body.x, sphere.centre(0.025), rtol=0, atol=1e-15)
    fixed = parse_scene(tomllib.loads(BASE + '[[collider]]\nshape = "sphere"\ncenter = [0.3, 0.1]\n'
                                      'radius = 0.02\n')).colliders[0]
    assert isinstance(fixed, MovingCollider) and not fixed.moves


def test_frames_carry_collider_x_on_the_prescribed_path(tmp_path):
    """collider_x holds every [[collider]]'s centre in scene order (static ones as written);
    the moving one is exactly where its path puts it at each frame, whatever the sand does."""
    text = (MOVER.replace("velocity = [-0.5, 0.0]", "velocity = [-1.0, 0.0]")
            .replace("end = 0.05", "end = 0.06\nfps = 50")
            + '[[collider]]\nshape = "box"\nmin = [0.0, 0.16]\nmax = [0.04, 0.2]\n')
    path = tmp_path / "m.toml"
    path.write_text(text)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    frames = sorted((tmp_path / "out" / "frames").glob("*.npz"))
    assert len(frames) == 4
    for f in frames:
        with np.load(f) as d:
            t = float(d["t"])
            assert d["collider_x"].shape == (2, 2)
            assert np.array_equal(d["collider_x"][0], np.array([0.31, 0.05]) + np.array([-1.0, 0.0]) * t)
            assert np.array_equal(d["collider_x"][1], [0.02, 0.18])
            assert "body_x" not in d
    with np.load(frames[-1]) as d:           # no sand inside it (the sand ran into it)
        c = d["collider_x"][0]
        inside = np.all(np.abs(d["x"] - c) < [0.01, 0.05], axis=1)
        assert not inside.any()


# ---------------------------------------------------------------------------- friction_angle
# Each dimension inverts its own measured table (calibration.PILE_ANGLE_TABLE in 2D,
# PILE_ANGLE_TABLE_3D in 3D), and the scene loader passes the scene's dimension.

@pytest.mark.parametrize("flip", sorted(PILE_ANGLE_TABLE_3D))
def test_3d_mapping_inverts_its_table(flip):
    nodes = PILE_ANGLE_TABLE_3D[flip]
    assert [b for _, b in nodes] == sorted(b for _, b in nodes)     # monotone, invertible
    for alpha, angle in nodes:
        assert Material.alpha_for_pile_angle(angle, flip, dim=3) == pytest.approx(alpha, abs=1e-9)
    # between two nodes: linear in alpha
    (a0, b0), (a1, b1) = nodes[-2], nodes[-1]
    mid = Material.alpha_for_pile_angle(0.5 * (b0 + b1), flip, dim=3)
    assert mid == pytest.approx(0.5 * (a0 + a1), abs=1e-9)


def test_dim_is_honoured():
    flip = SolverSettings.flip_ratio
    angle = 0.5 * min(PILE_ANGLE_TABLE[flip][-1][1], PILE_ANGLE_TABLE_3D[flip][-1][1])
    two = float(np.interp(angle, *reversed(list(zip(*PILE_ANGLE_TABLE[flip])))))
    three = float(np.interp(angle, *reversed(list(zip(*PILE_ANGLE_TABLE_3D[flip])))))
    assert Material.alpha_for_pile_angle(angle) == pytest.approx(two)           # dim=2 default
    assert Material.alpha_for_pile_angle(angle, dim=2) == pytest.approx(two)
    assert Material.alpha_for_pile_angle(angle, dim=3) == pytest.approx(three)
    with pytest.raises(ValueError, match="dim"):
        Material.alpha_for_pile_angle(angle, dim=1)


@pytest.mark.parametrize("flip", [0.0, None])
def test_3d_scene_uses_the_3d_table(flip):
    solver = "" if flip is None else f"[solver]\nflip_ratio = {flip}\n"
    sc = parse_scene(tomllib.loads(BASE3D + "[material]\nyield = \"box\"\nfriction_angle = 15\n"
                                   + solver))
    want = Material.alpha_for_pile_angle(15, SolverSettings.flip_ratio if flip is None else flip,
                                         dim=3)
    assert sc.material.alpha == want


def test_unreachable_3d_angle_names_the_key_and_the_3d_limit():
    for flip in sorted(PILE_ANGLE_TABLE_3D):
        top = PILE_ANGLE_TABLE_3D[flip][-1][1]
        with pytest.raises(SceneError) as err:
            parse_scene(tomllib.loads(BASE3D + "[material]\nyield = \"box\"\n"
                                      f"friction_angle = {top + 0.5}\n"
                                      f"[solver]\nflip_ratio = {flip}\n"))
        msg = str(err.value)
        assert "[material] friction_angle" in msg and "3D" in msg and f"{top:.1f} deg" in msg
        assert len(msg.splitlines()) == 1
    # the 2D message names the 2D limit; the calibration itself raises a plain ValueError
    # (config does not know the scene format's SceneError; scene rewords it)
    top2 = PILE_ANGLE_TABLE[0.0][-1][1]
    with pytest.raises(CalibrationRangeError, match=rf"at most {top2:.1f} deg in 2D") as err:
        Material.alpha_for_pile_angle(top2 + 0.5, 0.0)
    assert not isinstance(err.value, SceneError)


BOX_BODY = BASE + """
[[body]]
shape = "box"
center = [0.3, 0.031]
size = [0.08, 0.06]
density = 2000
"""


def test_body_inside_check_uses_the_box_not_its_bounding_sphere():
    """A box resting 1 mm above the floor is inside the domain (its bounding sphere is not: the
    old check rejected scenes/box_into_pile_2d.toml); turned by 30 deg its corner pokes through
    the floor and the scene is refused, naming the key and the box's extent."""
    assert len(parse_scene(tomllib.loads(BOX_BODY)).bodies) == 1
    with pytest.raises(SceneError, match=r"\[\[body\]\] #1 center = \[0.3, 0.031\].*from \[") as e:
        parse_scene(tomllib.loads(BOX_BODY.replace("density = 2000", "density = 2000\nrotation = 30")))
    assert "np.float64" not in str(e.value)


ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("path", sorted((ROOT / "scenes").glob("*.toml"))
                         + sorted((ROOT / "validation" / "scenes").glob("*.toml")),
                         ids=lambda p: p.name)
def test_every_shipped_scene_builds(path):
    """Example and validation scenes must load and build (scenes/box_into_pile_2d.toml did not,
    and validation/scenes/uehara2003_impact_3d.toml stopped parsing when the 3D friction_angle
    limit arrived)."""
    model, state = build(load_scene(path))
    assert state.count > 0 or model.emitters         # a pour may start with no sand
    if model.emitters:
        assert all(len(e.sites(model.seeding.spacing)) for e in model.emitters)
    if path.parent == ROOT / "scenes":                # the comment header: what, how, how long
        head = path.read_text().split("\n[", 1)[0]
        assert head.startswith("# ") and "Run: sandflow run" in head
