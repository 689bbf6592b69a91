"""Marker builders (slq_mpc.ros.markers) and their Foxglove SceneUpdate (slq_mpc.ros.
foxglove_bridge): values, the field conventions RViz and Foxglove need, ROS serialisation."""
from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from slq_mpc.core.policy import Policy
from slq_mpc.models.robot import load_robot
from slq_mpc.ros import markers as mk
from slq_mpc.ros.conversions import MessageError, quaternion_to_yaw, time_to_sec

T0 = 1.5


@pytest.fixture(scope='module')
def robot():
    return load_robot('if1')


def make_policy(robot, n: int = 30, t0: float = T0) -> Policy:
    """A plan whose base drives 1 m along x and turns 0.5 rad while joint 1 swings."""
    s = np.linspace(0.0, 1.0, n)
    x = np.tile(robot.home_state(), (n, 1))
    x[:, 0], x[:, 1], x[:, 2] = 0.3 + s, 0.2, 0.1 + 0.5 * s
    x[:, 3] += 0.4 * s
    nu = robot.nu
    return Policy(t0 + 2.0 * s, x, np.zeros((n, nu)), np.zeros((n, nu)),
                  np.zeros((n, nu, robot.nx)))


def points(m: Marker) -> np.ndarray:
    return np.array([(p.x, p.y, p.z) for p in m.points])


def check_conventions(m: Marker, frame: str) -> None:
    """What RViz and Foxglove need of an ADD marker."""
    assert m.header.frame_id == frame
    assert m.ns and m.id >= 0
    q = m.pose.orientation
    assert math.isclose(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2, 1.0, abs_tol=1e-12)
    assert (m.lifetime.sec, m.lifetime.nanosec) == (0, 0)
    assert m.frame_locked is False
    if m.action != Marker.ADD:
        return
    assert 0.0 < m.color.a <= 1.0
    if m.type == Marker.LINE_STRIP:
        assert m.scale.x > 0 and len(m.points) >= 2
    else:
        assert min(m.scale.x, m.scale.y, m.scale.z) > 0
    assert all(math.isfinite(v) for p in m.points for v in (p.x, p.y, p.z))


def roundtrip(arr: MarkerArray) -> MarkerArray:
    return deserialize_message(serialize_message(arr), MarkerArray)


def test_plan_markers_values_and_conventions(robot):
    pol = make_policy(robot)
    hold = robot.ee_positions(pol.x_nom[:1])[0]
    arr = roundtrip(mk.plan_markers(pol, robot, 'world', hold))
    path, foot, sphere = arr.markers
    for m in arr.markers:
        check_conventions(m, 'world')
        assert time_to_sec(m.header.stamp) == pytest.approx(T0)
    assert (path.ns, path.id, path.type) == (mk.NS_EE_PATH, 0, Marker.LINE_STRIP)
    np.testing.assert_allclose(points(path), robot.ee_positions(pol.x_nom), atol=1e-9)
    assert (sphere.ns, sphere.type) == (mk.NS_EE_HOLD, Marker.SPHERE)
    p = sphere.pose.position
    np.testing.assert_allclose((p.x, p.y, p.z), hold)
    assert (foot.ns, foot.type) == (mk.NS_FOOTPRINT, Marker.LINE_STRIP)


def test_ee_path_is_strided_to_max_points(robot):
    pol = make_policy(robot, n=101)
    m = mk.ee_path_marker(pol, robot, 'odom', max_points=11)
    pts = points(m)
    assert len(pts) == 11
    ee = robot.ee_positions(pol.x_nom)
    np.testing.assert_allclose(pts[0], ee[0])
    np.testing.assert_allclose(pts[-1], ee[-1])
    np.testing.assert_allclose(pts[5], ee[50])


def test_footprint_is_the_rotated_base_rectangle_at_the_plan_start(robot):
    pol = make_policy(robot)
    m = mk.plan_markers(pol, robot, 'world').markers[1]
    pts = points(m)
    assert len(pts) == 5 and np.allclose(pts[0], pts[-1])      # closed
    assert np.allclose(pts[:, 2], 0.0)                         # on the ground
    x, y, yaw = pol.x_nom[0, :3]
    np.testing.assert_allclose(pts[:4, :2].mean(0), (x, y), atol=1e-12)
    length, width = robot.footprint_m
    side = np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1)
    np.testing.assert_allclose(sorted(side), sorted([length, width] * 2))
    front = pts[0, :2] - pts[1, :2]          # the side ahead of the base, along +x
    assert math.atan2(front[1], front[0]) == pytest.approx(yaw)


def test_no_footprint_and_no_hold_point_are_deletions(robot):
    bare = robot.with_(footprint_m=np.zeros(2))
    pol = make_policy(robot)
    arr = roundtrip(mk.plan_markers(pol, bare, 'world', None))
    _, foot, hold = arr.markers
    assert (foot.action, foot.ns, foot.id) == (Marker.DELETE, mk.NS_FOOTPRINT, 0)
    assert (hold.action, hold.ns, hold.id) == (Marker.DELETE, mk.NS_EE_HOLD, 0)
    for m in arr.markers:
        check_conventions(m, 'world')


def test_goal_markers_clear_then_one_arrow_per_waypoint():
    wps = np.array([[1.0, 2.0, 0.5], [3.0, -1.0, -2.0], [4.0, 0.0, math.pi]])
    arr = roundtrip(mk.goal_markers(wps, 'map', 7.25))
    clear, *arrows = arr.markers
    assert clear.action == Marker.DELETEALL
    assert [m.id for m in arrows] == [0, 1, 2]
    for m, (x, y, yaw) in zip(arrows, wps):
        check_conventions(m, 'map')
        assert (m.ns, m.type, m.action) == (mk.NS_GOAL, Marker.ARROW, Marker.ADD)
        assert (m.pose.position.x, m.pose.position.y) == (x, y)
        assert quaternion_to_yaw(m.pose.orientation) == pytest.approx(math.atan2(
            math.sin(yaw), math.cos(yaw)))
        assert time_to_sec(m.header.stamp) == pytest.approx(7.25)


def test_builders_reject_non_finite_input(robot):
    with pytest.raises(MessageError, match='goal waypoints'):
        mk.goal_markers([[0.0, math.nan, 0.0]], 'world', 0.0)
    with pytest.raises(MessageError, match='hold point'):
        mk.ee_hold_marker([0.0, math.inf, 1.0], 'world', 0.0)
    with pytest.raises(MessageError, match='at least 2 points'):
        mk.line_strip_marker('x', np.zeros((1, 3)), 'world', 0.0, mk.EE_PATH_RGBA)


def test_robot_description_is_the_urdf(robot):
    msg = mk.robot_description_msg(robot)
    assert msg.data == robot.urdf_text and '<robot' in msg.data
    assert mk.ROBOT_DESCRIPTION_QOS.durability.name == 'TRANSIENT_LOCAL'
    with pytest.raises(MessageError, match='no URDF'):
        mk.robot_description_msg(robot.with_(urdf_text=''))


# ----------------------------------------------------------------------------- Foxglove
def decode_scene(update):
    """Encode a foxglove.SceneUpdate and decode it from its advertised protobuf schema."""
    from foxglove_client import protobuf_class
    import base64
    schema = update.get_schema()
    cls = protobuf_class(schema.name, base64.b64encode(bytes(schema.data)).decode())
    return cls.FromString(update.encode())


def test_scene_update_of_the_markers(robot):
    pytest.importorskip('foxglove')
    pytest.importorskip('google.protobuf')
    from slq_mpc.ros.foxglove_bridge import scene_update
    pol = make_policy(robot)
    hold = np.array([1.0, 2.0, 1.8])
    arr = MarkerArray(markers=mk.goal_markers([[1.0, 0.0, 0.5]], 'world', 3.0).markers
                      + mk.plan_markers(pol, robot, 'world', hold).markers)
    scene = decode_scene(scene_update(arr))
    assert [d.type for d in scene.deletions] == [1]              # ALL
    by_id = {e.id: e for e in scene.entities}
    assert set(by_id) == {'goal/0', 'ee_path/0', 'footprint/0', 'ee_hold/0'}
    line = by_id['ee_path/0'].lines[0]
    np.testing.assert_allclose([(p.x, p.y, p.z) for p in line.points],
                               robot.ee_positions(pol.x_nom), atol=1e-9)
    assert line.thickness == pytest.approx(mk.LINE_WIDTH_M)
    assert by_id['ee_path/0'].frame_id == 'world'
    assert by_id['ee_path/0'].timestamp.seconds == 1 and by_id['ee_path/0'].timestamp.nanos \
        == 500_000_000
    arrow = by_id['goal/0'].arrows[0]
    assert arrow.shaft_length + arrow.head_length == pytest.approx(mk.GOAL_ARROW_M[0])
    assert arrow.color.a == 1.0
    sphere = by_id['ee_hold/0'].spheres[0]
    assert (sphere.pose.position.x, sphere.pose.position.z) == (1.0, 1.8)
    assert sphere.size.x == pytest.approx(mk.EE_HOLD_DIAMETER_M)
    gone = decode_scene(scene_update(mk.plan_markers(pol, robot, 'world', None)))
    assert [(d.type, d.id) for d in gone.deletions] == [(0, 'ee_hold/0')]


def test_missing_foxglove_says_how_to_install(monkeypatch, capsys):
    from slq_mpc.experiments import live_view
    from slq_mpc.ros import foxglove_bridge as fb
    monkeypatch.setattr(fb, 'foxglove', None)
    with pytest.raises(fb.FoxgloveMissing, match='pip install foxglove-sdk'):
        fb.require_foxglove()
    assert live_view.main(['--port', '0']) == 2
    assert 'pip install foxglove-sdk' in capsys.readouterr().err
