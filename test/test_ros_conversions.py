"""Round trips and boundary validation of slq_mpc.ros.conversions (no DDS needed)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from slq_mpc.core.errors import PolicyError
from slq_mpc.core.policy import Policy
from slq_mpc.models.planar import wrap_angle
from slq_mpc.ros import conversions as cv
from slq_mpc.ros import plan_message as pmsg


def _policy(n=7, nx=9, nu=9, t0=1.7e9 + 0.25, seed=0):
    rng = np.random.default_rng(seed)
    times = t0 + np.cumsum(rng.uniform(0.01, 0.2, n)) - 0.01
    return Policy(times, rng.normal(size=(n, nx)), rng.normal(size=(n, nu)),
                  rng.normal(size=(n, nu)), rng.normal(size=(n, nu, nx)))


def test_ros_plan_round_trip_through_cdr():
    pol = _policy()
    msg = deserialize_message(serialize_message(pmsg.plan_to_msg(pol, seq=42)), Float64MultiArray)
    back = pmsg.plan_from_msg(msg)
    assert back.seq == 42
    # absolute times survive to float64 resolution of the absolute stamp
    np.testing.assert_allclose(back.policy.times, pol.times, rtol=0, atol=1e-6)
    for f in ('x_nom', 'u_nom', 'u_ff', 'K'):
        np.testing.assert_array_equal(getattr(back.policy, f), getattr(pol, f))
    # the labelled layout, independently of the decoder
    labels = [d.label for d in msg.layout.dim]
    assert labels == ['nodes', 'nx', 'nu', 'plan_start', 'seq', 'times', 'x_nom', 'u_nom',
                      'u_ff', 'K']
    d = {x.label: x for x in msg.layout.dim}
    assert (d['nodes'].size, d['nx'].size, d['nu'].size) == (7, 9, 9)
    data = np.array(msg.data)
    assert data.size == 2 + 7 + 7 * 9 * 3 + 7 * 81
    assert data[d['plan_start'].stride] == pol.times[0]
    k = d['K'].stride
    assert data[k + 1 * 81 + 2 * 9 + 3] == pol.K[1, 2, 3]       # row-major (N, nu, nx)
    x = d['x_nom'].stride
    assert data[x + 4 * 9 + 5] == pol.x_nom[4, 5]


def _tampered(**kw):
    msg = pmsg.plan_to_msg(_policy(n=4, nx=3, nu=2), seq=1)
    data = np.array(msg.data)
    d = {x.label: x for x in msg.layout.dim}
    if 'nan_in' in kw:
        data[d[kw['nan_in']].stride + 1] = np.nan
    if 'times' in kw:
        data[d['times'].stride:d['times'].stride + 4] = kw['times']
    if 'label' in kw:
        d['u_ff'].label = 'uff'
    if 'size' in kw:
        d['K'].size = d['K'].size - 1
    if 'truncate' in kw:
        data = data[:-1]
    msg.data = data.tolist()
    return msg


@pytest.mark.parametrize('kw, field', [
    (dict(nan_in='x_nom'), "'x_nom'"),
    (dict(nan_in='K'), "'K'"),
    (dict(nan_in='times'), "'times'"),
    (dict(times=[0.0, 0.1, 0.1, 0.3]), "'times' is not strictly increasing"),
    (dict(times=[0.1, 0.2, 0.3, 0.4]), "'times' must start at 0"),
    (dict(label=True), "label is 'uff'"),
    (dict(size=True), "'K' has size"),
    (dict(truncate=True), 'data has'),
])
def test_ros_plan_from_msg_names_the_bad_field(kw, field):
    with pytest.raises(PolicyError, match=field.replace('(', r'\(')):
        pmsg.plan_from_msg(_tampered(**kw))


def test_ros_plan_from_msg_rejects_empty_message():
    with pytest.raises(PolicyError, match='layout.dim'):
        pmsg.plan_from_msg(Float64MultiArray())


def test_ros_odometry_joint_goal_round_trips():
    pose = cv.BasePose(t=12.5, frame_id='world', x=1.25, y=-0.5, yaw=2.9)
    back = cv.odometry_from_msg(cv.odometry_to_msg(pose))
    assert back.frame_id == 'world' and back.t == pytest.approx(12.5, abs=1e-9)
    assert (back.x, back.y) == (1.25, -0.5) and back.yaw == pytest.approx(2.9, abs=1e-12)
    # a quaternion built by hand (yaw about z), not through yaw_to_quaternion
    m = cv.odometry_to_msg(pose)
    m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(-1.2), math.cos(-1.2)
    assert cv.odometry_from_msg(m).yaw == pytest.approx(-2.4, abs=1e-12)
    m.pose.pose.orientation.w = float('nan')
    with pytest.raises(ValueError, match='orientation'):
        cv.odometry_from_msg(m)

    names = ['joint_3', 'joint_1', 'joint_2']
    js = cv.joint_state_to_msg(1.0, names, [0.3, 0.1, 0.2])
    np.testing.assert_array_equal(
        cv.joint_positions_from_msg(js, ['joint_1', 'joint_2', 'joint_3']), [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="'joint_4'"):
        cv.joint_positions_from_msg(js, ['joint_4'])
    # optional velocities (track encoders): None when absent, by name when present
    assert cv.joint_velocities_from_msg(js, ['joint_1']) is None          # no velocities
    js = cv.joint_state_to_msg(1.0, names, [0.3, 0.1, 0.2], [3.0, 1.0, 2.0])
    np.testing.assert_array_equal(cv.joint_velocities_from_msg(js, ['joint_2', 'joint_3']),
                                  [2.0, 3.0])
    assert cv.joint_velocities_from_msg(js, ['joint_2', 'track_left']) is None
    js.velocity = [3.0, float('inf'), 2.0]
    with pytest.raises(ValueError, match="'joint_1' is NaN/Inf"):
        cv.joint_velocities_from_msg(js, ['joint_1'])
    js.velocity = [3.0, 1.0]
    with pytest.raises(ValueError, match='2 velocities'):
        cv.joint_velocities_from_msg(js, ['joint_1'])

    g = cv.goal_pose_from_msg(cv.goal_pose_to_msg(3.0, 'map', 1.0, 2.0, -0.5))
    assert g.frame_id == 'map'
    np.testing.assert_allclose(g.waypoints, [[1.0, 2.0, -0.5]], atol=1e-12)
    wps = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.4], [2.0, 0.0, -0.4]])
    g = cv.goal_path_from_msg(cv.goal_path_to_msg(3.0, 'odom', wps))
    assert g.frame_id == 'odom'
    np.testing.assert_allclose(g.waypoints, wps, atol=1e-12)
    bad = cv.goal_path_to_msg(3.0, 'odom', wps)
    bad.poses[1].header.frame_id = 'map'
    with pytest.raises(ValueError, match='pose 1'):
        cv.goal_path_from_msg(bad)

    assert cv.time_to_sec(cv.sec_to_time(1.7e9 + 0.123456789)) == pytest.approx(
        1.7e9 + 0.123456789, abs=1e-9)


def test_ros_planned_path_follows_nominal_base():
    pol = _policy(n=50)
    path = cv.planned_path_to_msg(pol, 'world', max_poses=10)
    assert len(path.poses) == 10 and path.header.frame_id == 'world'
    last = path.poses[-1].pose
    assert (last.position.x, last.position.y) == tuple(pol.x_nom[-1, :2])
    assert cv.quaternion_to_yaw(last.orientation) == pytest.approx(
        wrap_angle(pol.x_nom[-1, 2]), abs=1e-12)
    assert cv.time_to_sec(path.poses[-1].header.stamp) == pytest.approx(pol.t_end, abs=1e-6)


def test_ros_inputs_or_reject_decode_or_report_the_reason():
    """A usable pose / joint state is decoded; an unusable one gives None and one
    ``reject(what, reason)`` call naming the field."""
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState

    rejected = []

    def reject(what, why):
        rejected.append((what, why))

    good = cv.pose_with_covariance_to_msg(cv.BasePose(t=3.5, frame_id='map', x=1.0, y=-2.0,
                                                      yaw=0.25))
    pose = cv.base_pose_or_reject(good, reject)
    assert (pose.t, pose.frame_id, pose.x, pose.y) == (3.5, 'map', 1.0, -2.0)
    assert pose.yaw == pytest.approx(0.25, abs=1e-15) and not rejected
    for bad in (Odometry(), PoseWithCovarianceStamped()):
        bad.pose.pose.position.x = math.nan
        assert cv.base_pose_or_reject(bad, reject) is None
    assert [w for w, _ in rejected] == ['base pose'] * 2
    assert 'odometry' in rejected[0][1] and 'pose' in rejected[1][1]
    rejected.clear()
    js = cv.joint_state_to_msg(2.0, ['a', 'b'], np.array([0.5, -0.5]))
    q, stamp = cv.joint_state_or_reject(js, ['b', 'a'], reject)
    np.testing.assert_array_equal(q, [-0.5, 0.5])
    assert stamp == 2.0 and not rejected
    assert cv.joint_state_or_reject(JointState(), ['a'], reject) is None
    assert len(rejected) == 1 and rejected[0][0] == 'joint state'


def test_ros_gate_passed_rejects_or_logs_the_note():
    """Rejected: ``reject`` called, nothing logged; accepted: the note (if any) logged."""
    from slq_mpc.ros.reject_log import gate_passed

    rejected, warnings = [], []

    class Logger:
        def warning(self, text):
            warnings.append(text)

    def reject(what, why):
        rejected.append((what, why))

    assert not gate_passed('base pose', 'stale', '', reject, Logger())
    assert rejected == [('base pose', 'stale')] and not warnings
    assert gate_passed('base pose', '', 're-initialised', reject, Logger())
    assert gate_passed('base pose', '', '', reject, Logger())
    assert warnings == ['base pose: re-initialised'] and len(rejected) == 1
