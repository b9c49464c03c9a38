"""Rotating kinematic colliders (issue 17): the prescribed paths of ``solver.kinematics``, the
oriented box a turning collider pushes grains out of, and the step's rigid velocity field."""
import numpy as np
import pytest

from sandflow.solver.bodies import Shape, push_particles_out
from sandflow.solver.colliders import MovingCollider
from sandflow.solver.kinematics import (Path, quat_from_rotvec, rotation_matrix,
                                        rotvec_from_quat, slerp)


def test_rotation_vectors_and_slerp():
    r = np.array([0.3, -0.2, 0.9])
    assert np.allclose(rotvec_from_quat(quat_from_rotvec(r)), r, atol=1e-14)
    q0, q1 = quat_from_rotvec([0, 0, 0.2]), quat_from_rotvec([0, 0, 1.4])
    # slerp about one axis: the angle is linear in s, whichever sign q1 is given with
    for s in (0.0, 0.25, 0.5, 1.0):
        assert np.allclose(rotvec_from_quat(slerp(q0, -q1, s)), [0, 0, 0.2 + 1.2 * s], atol=1e-12)


def test_constant_rates_about_a_pivot_2d():
    """c(t) = p + v t + R(w t)(c0 - p): a box turning about its end keeps the end fixed (plus
    the pivot's drift), and its orientation is w t."""
    col = MovingCollider(Shape.BOX, (0.3, 0.2), half=(0.1, 0.01), angular_velocity=2.0,
                         pivot=(0.2, 0.2), velocity=(0.1, 0.0))
    assert col.moves and col.rotates
    for t in (0.0, 0.3, 0.7):
        assert col.orientation(t) == pytest.approx(2.0 * t, abs=1e-15)
        expect = np.array([0.2 + 0.1 * t, 0.2]) + 0.1 * np.array([np.cos(2 * t), np.sin(2 * t)])
        assert np.allclose(col.centre(t), expect, atol=1e-15)
    # a point speed bound: the tip (|r| = 0.2 from the pivot) moves at 0.1 + 2 * 0.2 at most
    tip = 0.1 + 2.0 * 0.2
    assert tip <= col.max_speed(0.0, 0.1) <= np.sqrt(2) * tip + 0.1


def test_keyframed_orientation_3d_and_exact_step_end():
    qa = (1.0, 0.0, 0.0, 0.0)
    qb = tuple(quat_from_rotvec([0.0, np.pi / 2, 0.0]))
    rows = ((0.0, 0.5, 0.5, 0.5) + qa, (1.0, 0.6, 0.5, 0.5) + qb, (2.0, 0.6, 0.5, 0.4) + qb)
    col = MovingCollider(Shape.BOX, rows[0][1:4], half=(0.1, 0.05, 0.02), keyframes=rows)
    assert col.rotates
    assert np.allclose(col.orientation(0.5), quat_from_rotvec([0, np.pi / 4, 0]), atol=1e-14)
    assert np.allclose(col.orientation(1.5), qb) and np.allclose(col.centre(1.5), [0.6, 0.5, 0.45])
    assert np.allclose(col.orientation(3.0), qb) and np.allclose(col.orientation(-1.0), qa)
    # a step's body turns at the mean angular velocity and lands exactly on the path
    t, dt = 0.3, 0.013
    body = col.body(t, dt)
    assert np.allclose(body.omega, [0, np.pi / 2, 0], atol=1e-9)
    body.integrate(dt)
    assert np.array_equal(body.x, col.centre(t + dt))
    assert np.allclose(body.orientation, col.orientation(t + dt), atol=1e-15)


def test_position_only_keyframes_keep_their_old_path():
    rows = ((0.0, 0.1, 0.2), (1.0, 0.3, 0.2))
    col = MovingCollider(Shape.BOX, rows[0][1:], half=(0.02, 0.05), keyframes=rows)
    assert not col.rotates and col.orientation(0.5) == 0.0
    assert type(col.body(0.2, 0.01)).__name__ == "RigidBody"
    assert np.array_equal(col.centre(0.5), [0.2, 0.2])


def test_grains_are_pushed_out_of_a_turned_box_and_take_its_velocity():
    """A grain inside a box turned by 45 deg is pushed out of the turned box, not of its
    axis-aligned bounding box, and its velocity into the box relative to the rigid field
    v + w x r is removed."""
    col = MovingCollider(Shape.BOX, (0.5, 0.5), half=(0.2, 0.02), angular_velocity=3.0)
    t = np.pi / 4 / 3.0                                    # turned by 45 deg
    body = col.body(t, 1e-3)
    R = rotation_matrix(body.orientation, 2)
    # inside the turned box near its end, and a grain inside the bounding box but outside it
    x = np.array([np.array([0.5, 0.5]) + R @ [0.15, 0.01], [0.62, 0.45]])
    assert body.signed_distance(x[:1])[0] < 0 and body.signed_distance(x[1:])[0] > 0
    v = np.zeros((2, 2))
    x0 = x.copy()
    push_particles_out([body], x, v, 1e-6)
    assert body.signed_distance(x[:1])[0] > 0
    assert np.array_equal(x[1], x0[1]) and np.array_equal(v[1], [0, 0])
    n = body.normal(x[:1])[0]
    w_r = 3.0 * np.array([-(x[0, 1] - 0.5), x[0, 0] - 0.5])
    assert np.dot(v[0] - w_r, n) == pytest.approx(0.0, abs=1e-12) and np.dot(w_r, n) != 0


def test_a_turning_box_is_drawn_at_its_frame_pose():
    """Renders and previews take a turning box collider as an oriented body at the frame's
    collider_x / collider_q, and leave it out of the axis-aligned collider boxes."""
    from sandflow.io.run_record import frame_bodies, frame_colliders
    from sandflow.scene import parse_scene
    scene = parse_scene({
        "domain": {"size": [0.4, 0.4], "cell_size": 0.02}, "time": {"end": 0.1},
        "sand": [{"shape": "box", "min": [0.0, 0.0], "max": [0.1, 0.1]}],
        "collider": [{"shape": "box", "min": [0.3, 0.0], "max": [0.34, 0.04]},
                     {"shape": "box", "center": [0.2, 0.2], "size": [0.2, 0.02],
                      "angular_velocity": 1.0}]})
    frame = {"collider_x": np.array([[0.32, 0.02], [0.21, 0.2]]),
             "collider_q": np.array([0.0, 0.7])}
    (body,) = frame_bodies(scene, frame)
    assert body.shape == Shape.BOX and body.orientation == 0.7
    assert np.array_equal(body.x, [0.21, 0.2]) and np.allclose(body.half, [0.1, 0.01])
    boxes = [(np.array([0.3, 0.0]), np.array([0.34, 0.04]))]
    (moved,) = frame_colliders(scene, boxes, frame)
    assert np.allclose(moved[0], [0.3, 0.0]) and np.allclose(moved[1], [0.34, 0.04])


def test_constant_spin_in_3d_about_a_pivot():
    w = np.array([0.0, 0.0, 1.5])
    path = Path((0.6, 0.5, 0.3), angular_velocity=tuple(w), pivot=(0.5, 0.5, 0.3))
    for t in (0.2, 1.0):
        assert np.allclose(rotvec_from_quat(path.orientation(t)), w * t, atol=1e-14)
        assert np.allclose(path.centre(t), [0.5 + 0.1 * np.cos(1.5 * t), 0.5 + 0.1 * np.sin(1.5 * t),
                                            0.3], atol=1e-15)
    c0, o0, v, omega, c1, o1 = path.step_motion(0.2, 0.01)
    assert np.allclose(omega, w, atol=1e-12) and np.allclose(c0 + 0.01 * v, c1, atol=1e-16)
