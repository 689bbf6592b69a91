"""Controller node over real rclpy/DDS, driven by /clock (use_sim_time) for exact times.

Domains 10-14, 18-19.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseWithCovarianceStamped, TwistStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from ros_support import Spinner, clock_msg, ros_context
from slq_mpc.config import config_path
from slq_mpc.core.policy import Policy
from slq_mpc.ros import conversions as cv
from slq_mpc.ros import plan_message as pmsg
from slq_mpc.ros.controller_node import ControllerNode
from slq_mpc.ros.qos import PLAN_QOS

pytestmark = pytest.mark.ros

JOINTS = [f'joint_{i}' for i in range(1, 7)]
T0 = 100.0


def synthetic_plan() -> Policy:
    """Two nodes at T0 and T0 + 2 s with distinct, hand-checkable u_ff and K."""
    times = np.array([T0, T0 + 2.0])
    x_nom = np.zeros((2, 9))
    x_nom[:, 2] = 0.3
    u_nom = np.zeros((2, 9))
    u_ff = np.zeros((2, 9))
    u_ff[0, :3] = [0.10, 0.02, 0.05]
    u_ff[1, :3] = [0.20, 0.06, -0.05]
    u_ff[0, 3:] = [0.01, 0.02, 0.03, 0.04, 0.05, 0.06]
    u_ff[1, 3:] = [0.03, 0.02, 0.01, 0.00, -0.01, -0.02]
    K = np.zeros((2, 9, 9))
    K[0, 0, 0] = -0.5
    K[1, 0, 0] = -1.5
    K[0, 2, 2] = -0.2
    K[1, 2, 2] = -0.4
    K[0, 3, 3] = -1.0
    K[1, 3, 3] = -3.0
    return Policy(times, x_nom, u_nom, u_ff, K)


class Harness(Node):
    """Publishes /clock, plan, odom and joint states; records the commands."""

    def __init__(self, ctx):
        super().__init__('controller_test_harness', context=ctx)
        self.clock_pub = self.create_publisher(Clock, '/clock', 10)
        self.plan_pub = self.create_publisher(Float64MultiArray, '/plan', PLAN_QOS)
        self.odom_pub = self.create_publisher(PoseWithCovarianceStamped, '/pose', 10)
        self.js_pub = self.create_publisher(JointState, '/joint_states', 10)
        self.tracks, self.arm, self.estimates = [], [], []
        q1 = QoSProfile(depth=10)
        self.create_subscription(Odometry, '/base_estimate', self.estimates.append, q1)
        self.create_subscription(Float64MultiArray, '/track_controller/commands',
                                 lambda m: self.tracks.append(np.array(m.data)), q1)
        self.create_subscription(Float64MultiArray, '/arm_controller/commands',
                                 lambda m: self.arm.append(np.array(m.data)), q1)
        self.twists = []
        self.create_subscription(TwistStamped, '/cmd_vel', self.twists.append, q1)

    def send_state(self, t, pose, q):
        self.odom_pub.publish(cv.pose_with_covariance_to_msg(cv.BasePose(t, 'map', *pose)))
        self.js_pub.publish(cv.joint_state_to_msg(t, JOINTS, q))


def _setup(ctx, **overrides):
    params = [Parameter('use_sim_time', value=True)]
    params += [Parameter(k, value=v) for k, v in overrides.items()]
    ctrl = ControllerNode(context=ctx, parameter_overrides=params)
    h = Harness(ctx)
    sp = Spinner(ctx, ctrl, h)
    _wrap_step(ctrl)
    assert sp.until(lambda: h.clock_pub.get_subscription_count() > 0
                    and h.odom_pub.get_subscription_count() > 0
                    and h.js_pub.get_subscription_count() > 0
                    and h.plan_pub.get_subscription_count() > 0
                    and ctrl.track_pub.get_subscription_count() > 0
                    and ctrl.arm_pub.get_subscription_count() > 0, 10.0)
    return ctrl, h, sp


def _wrap_step(ctrl):
    """Record the time of each controller step or hold (the node's own stay untouched)."""
    ctrl._stepped = None

    def recorded(orig):
        def call(t, *args):
            cmd = orig(t, *args)
            ctrl._stepped = t
            return cmd
        return call

    ctrl.controller.step = recorded(ctrl.controller.step)
    ctrl.controller.hold = recorded(ctrl.controller.hold)


def _tick(sp, h, ctrl, t):
    """Set the clock to t and spin until the controller stepped at t and its output arrived.

    With use_sim_time the clock is frozen between /clock messages, so exactly one step
    happens at t.
    """
    n_tracks, n_arm = len(h.tracks), len(h.arm)
    h.clock_pub.publish(clock_msg(t))
    ok = sp.until(lambda: ctrl._stepped is not None and abs(ctrl._stepped - t) < 1e-9
                  and len(h.tracks) > n_tracks and len(h.arm) > n_arm, 5.0)
    assert ok, f'controller did not step at t={t}'


def _send_state(sp, h, ctrl, t, pose, q):
    """Publish a base pose and joint state and spin until the controller took both."""
    h.send_state(t, pose, q)
    c = ctrl.controller
    assert sp.until(lambda: c.estimator.t_meas is not None and abs(c.estimator.t_meas - t)
                    < 1e-9 and c._t_q is not None and abs(c._t_q - t) < 1e-9, 5.0)


@pytest.fixture
def params_file_args():
    return ['test', '--ros-args', '--params-file', str(config_path('slq_mpc'))]


def test_control_node_interpolated_command(params_file_args):
    plan = synthetic_plan()
    pose = (0.4, -0.2, 0.3 + 0.1)          # yaw 0.1 rad off the nominal heading
    q = np.array([0.2, 0.1, 0.0, 0.0, 0.0, 0.0])
    with ros_context(10, params_file_args) as ctx:
        ctrl, h, sp = _setup(ctx)
        try:
            _tick(sp, h, ctrl, T0 + 0.5)
            h.plan_pub.publish(pmsg.plan_to_msg(plan, seq=3))
            assert sp.until(lambda: ctrl.plan_seq == 3, 5.0)
            _send_state(sp, h, ctrl, T0 + 0.5, pose, q)
            _tick(sp, h, ctrl, T0 + 0.75)
            assert ctrl.last_command.ok, ctrl.last_command.reason
            # hand computation: w = 0.75 / 2 = 0.375 between the nodes at T0 and T0 + 2
            w = 0.375
            x = np.array([0.4, -0.2, 0.4, 0.2, 0.1, 0, 0, 0, 0])
            xd = (1 - w) * 0.10 + w * 0.20 + ((1 - w) * -0.5 + w * -1.5) * x[0]
            yd = (1 - w) * 0.02 + w * 0.06
            td = (1 - w) * 0.05 + w * -0.05 + ((1 - w) * -0.2 + w * -0.4) * x[2]
            qd1 = (1 - w) * 0.01 + w * 0.03 + ((1 - w) * -1.0 + w * -3.0) * x[3]
            qd_rest = [(1 - w) * a + w * b for a, b in
                       zip([0.02, 0.03, 0.04, 0.05, 0.06], [0.02, 0.01, 0.0, -0.01, -0.02])]
            th = 0.4
            v_fwd = xd * math.cos(th) + yd * math.sin(th)
            b = 0.475                          # config/if1.yaml base.half_gauge_b
            expect_tracks = [v_fwd - b * td, v_fwd + b * td]   # [left, right]
            np.testing.assert_allclose(h.tracks[-1], expect_tracks, atol=1e-9)
            np.testing.assert_allclose(h.arm[-1], [qd1] + qd_rest, atol=1e-9)
        finally:
            sp.shutdown()
            ctrl.destroy_node()
            h.destroy_node()


def test_control_node_cmd_vel_matches_the_track_speeds(params_file_args):
    """base_output both: the body twist on cmd_vel, stamped with the tick, gives the track
    speeds of track_controller/commands through eq. (10)."""
    with ros_context(18, params_file_args) as ctx:
        ctrl, h, sp = _setup(ctx, base_output='both')
        try:
            _tick(sp, h, ctrl, T0 + 0.5)
            h.plan_pub.publish(pmsg.plan_to_msg(synthetic_plan(), seq=1))
            assert sp.until(lambda: ctrl.plan_seq == 1, 5.0)
            _send_state(sp, h, ctrl, T0 + 0.5, (0.4, -0.2, 0.4), np.zeros(6))
            _tick(sp, h, ctrl, T0 + 0.75)
            assert sp.until(lambda: h.twists and cv.time_to_sec(h.twists[-1].header.stamp)
                            == pytest.approx(T0 + 0.75), 5.0)
            tw = h.twists[-1]
            assert tw.header.frame_id == 'base_link'
            b = 0.475                          # config/if1.yaml base.half_gauge_b
            v, w = tw.twist.linear.x, tw.twist.angular.z
            assert abs(w) > 0.01 and abs(v) > 0.01
            np.testing.assert_allclose(h.tracks[-1], [v - b * w, v + b * w], atol=1e-12)
        finally:
            sp.shutdown()
            ctrl.destroy_node()
            h.destroy_node()


def _change_state(sp, h, transition_id):
    """Request a lifecycle transition of /controller with a real service client."""
    client = h.create_client(ChangeState, '/controller/change_state')
    try:
        assert sp.until(client.service_is_ready, 5.0)
        future = client.call_async(ChangeState.Request(transition=Transition(id=transition_id)))
        assert sp.until(future.done, 5.0)
        return future.result().success
    finally:
        h.destroy_client(client)


def test_control_node_commands_only_while_active(params_file_args):
    """autostart false: zero commands while unconfigured and inactive; configure + activate
    through the lifecycle services: it commands; deactivate: zero again."""
    plan = synthetic_plan()
    with ros_context(18, params_file_args) as ctx:
        ctrl, h, sp = _setup(ctx, autostart=False)
        try:
            h.plan_pub.publish(pmsg.plan_to_msg(plan, seq=2))
            assert sp.until(lambda: ctrl.plan_seq == 2, 5.0)
            t = T0 + 0.5

            def tick_with_state():
                nonlocal t
                _tick(sp, h, ctrl, t)
                _send_state(sp, h, ctrl, t, (0.4, -0.2, 0.4), np.zeros(6))
                t += 0.004
                _tick(sp, h, ctrl, t)
                t += 0.004
                return ctrl.last_command

            cmd = tick_with_state()
            assert not cmd.ok and 'unconfigured' in cmd.reason
            assert not np.any(h.tracks[-1]) and not np.any(h.arm[-1])
            assert _change_state(sp, h, Transition.TRANSITION_CONFIGURE)
            h.plan_pub.publish(pmsg.plan_to_msg(plan, seq=3))   # configure forgets plans
            assert sp.until(lambda: ctrl.plan_seq == 3, 5.0)
            cmd = tick_with_state()
            assert not cmd.ok and 'inactive' in cmd.reason
            assert _change_state(sp, h, Transition.TRANSITION_ACTIVATE)
            cmd = tick_with_state()
            assert cmd.ok, cmd.reason
            assert np.any(h.tracks[-1])
            assert _change_state(sp, h, Transition.TRANSITION_DEACTIVATE)
            cmd = tick_with_state()
            assert not cmd.ok and 'inactive' in cmd.reason
            assert not np.any(h.tracks[-1]) and not np.any(h.arm[-1])
        finally:
            sp.shutdown()
            ctrl.destroy_node()
            h.destroy_node()


def test_control_node_reset_statistics_service(params_file_args):
    with ros_context(18, params_file_args) as ctx:
        ctrl, h, sp = _setup(ctx)
        client = h.create_client(Trigger, '/controller/reset_statistics')
        try:
            for k in range(5):
                _tick(sp, h, ctrl, T0 + 0.004 * k)
            assert ctrl.stats.ticks == 5
            assert sp.until(lambda: client.service_is_ready(), 5.0)
            future = client.call_async(Trigger.Request())
            assert sp.until(future.done, 5.0) and future.result().success
            _tick(sp, h, ctrl, T0 + 0.02)
            assert ctrl.stats.ticks == 1
            assert ctrl.stats.lateness.count == 1
        finally:
            sp.shutdown()
            h.destroy_client(client)
            ctrl.destroy_node()
            h.destroy_node()


def test_control_node_stale_plan_gives_zero(params_file_args):
    plan = synthetic_plan()
    q = np.zeros(6)
    with ros_context(11, params_file_args) as ctx:
        ctrl, h, sp = _setup(ctx, plan_timeout_s=0.5)
        try:
            _tick(sp, h, ctrl, T0 + 0.1)
            h.plan_pub.publish(pmsg.plan_to_msg(plan, seq=1))
            assert sp.until(lambda: ctrl.plan_seq == 1, 5.0)
            _send_state(sp, h, ctrl, T0 + 0.1, (0.0, 0.0, 0.3), q)
            _tick(sp, h, ctrl, T0 + 0.2)
            assert ctrl.last_command.ok
            assert np.max(np.abs(h.tracks[-1])) > 0.05     # moving while the plan is fresh
            # the plan becomes 0.6 s old (> 0.5 s), still inside its 2 s horizon; state fresh
            _tick(sp, h, ctrl, T0 + 0.6)
            _send_state(sp, h, ctrl, T0 + 0.6, (0.0, 0.0, 0.3), q)
            _tick(sp, h, ctrl, T0 + 0.61)
            assert not ctrl.last_command.ok
            assert 'plan is' in ctrl.last_command.reason and 'old' in ctrl.last_command.reason
            np.testing.assert_array_equal(h.tracks[-1], [0.0, 0.0])
            np.testing.assert_array_equal(h.arm[-1], np.zeros(6))
            # a plan past its horizon (ended at T0 + 2) is refused too
            _tick(sp, h, ctrl, T0 + 2.1)
            assert not ctrl.last_command.ok
            np.testing.assert_array_equal(h.tracks[-1], [0.0, 0.0])
        finally:
            sp.shutdown()
            ctrl.destroy_node()
            h.destroy_node()


def test_control_node_missing_state_gives_zero(params_file_args):
    plan = synthetic_plan()
    with ros_context(12, params_file_args) as ctx:
        ctrl, h, sp = _setup(ctx)
        try:
            _tick(sp, h, ctrl, T0 + 0.1)
            h.plan_pub.publish(pmsg.plan_to_msg(plan, seq=1))
            # only joint states, never a base pose
            h.js_pub.publish(cv.joint_state_to_msg(T0 + 0.1, JOINTS, np.zeros(6)))
            assert sp.until(lambda: ctrl.plan_seq == 1 and ctrl.controller._q is not None, 5.0)
            _tick(sp, h, ctrl, T0 + 0.2)
            assert not ctrl.last_command.ok
            assert 'no base pose' in ctrl.last_command.reason
            np.testing.assert_array_equal(h.tracks[-1], [0.0, 0.0])
            np.testing.assert_array_equal(h.arm[-1], np.zeros(6))
            # a pose arrives -> commands; then the state goes stale (> 0.5 s) -> zero again
            _send_state(sp, h, ctrl, T0 + 0.2, (0.0, 0.0, 0.3), np.zeros(6))
            _tick(sp, h, ctrl, T0 + 0.25)
            assert ctrl.last_command.ok
            assert np.max(np.abs(h.tracks[-1])) > 0.05
            _tick(sp, h, ctrl, T0 + 0.9)
            assert not ctrl.last_command.ok and 'base pose is' in ctrl.last_command.reason
            np.testing.assert_array_equal(h.tracks[-1], [0.0, 0.0])
            # a NaN pose is rejected and never reaches the estimate or a command
            bad = cv.pose_with_covariance_to_msg(cv.BasePose(T0 + 0.9, 'map', 0.0, 0.0, 0.3))
            bad.pose.pose.position.x = float('nan')
            n_rej = ctrl.controller.rejected_inputs
            h.odom_pub.publish(bad)
            assert sp.until(lambda: ctrl.controller.rejected_inputs > n_rej, 5.0)
            assert np.all(np.isfinite(ctrl.controller.estimator.pose))
            _tick(sp, h, ctrl, T0 + 0.95)
            assert not ctrl.last_command.ok
            np.testing.assert_array_equal(h.tracks[-1], [0.0, 0.0])
        finally:
            sp.shutdown()
            ctrl.destroy_node()
            h.destroy_node()


def test_control_node_stale_joint_state_alone_gives_zero(params_file_args):
    """Plan and base pose fresh, joint states stopped: zero commands published once the
    joint state is older than state_timeout_s (0.5 s)."""
    plan = synthetic_plan()
    with ros_context(19, params_file_args) as ctx:
        ctrl, h, sp = _setup(ctx)
        try:
            _tick(sp, h, ctrl, T0 + 0.1)
            h.plan_pub.publish(pmsg.plan_to_msg(plan, seq=1))
            assert sp.until(lambda: ctrl.plan_seq == 1, 5.0)
            _send_state(sp, h, ctrl, T0 + 0.1, (0.0, 0.0, 0.3), np.zeros(6))
            _tick(sp, h, ctrl, T0 + 0.15)
            assert ctrl.last_command.ok and np.max(np.abs(h.tracks[-1])) > 0.05
            _tick(sp, h, ctrl, T0 + 0.7)
            h.odom_pub.publish(cv.pose_with_covariance_to_msg(
                cv.BasePose(T0 + 0.7, 'map', 0.0, 0.0, 0.3)))
            est = ctrl.controller.estimator
            assert sp.until(lambda: abs(est.t_meas - (T0 + 0.7)) < 1e-9, 5.0)
            _tick(sp, h, ctrl, T0 + 0.71)
            assert not ctrl.last_command.ok
            assert ctrl.last_command.reason.startswith('joint state is'), \
                ctrl.last_command.reason
            np.testing.assert_array_equal(h.tracks[-1], [0.0, 0.0])
            np.testing.assert_array_equal(h.arm[-1], np.zeros(6))
        finally:
            sp.shutdown()
            ctrl.destroy_node()
            h.destroy_node()


def test_control_node_publishes_estimate_while_fresh(params_file_args):
    """The filtered pose goes out on /slq_mpc/base_estimate (the planner's input) with the
    node-clock stamp, variances and body twist; none once the last pose is stale."""
    plan = synthetic_plan()
    with ros_context(14, params_file_args) as ctx:
        ctrl, h, sp = _setup(ctx, estimate_rate_hz=250.0)
        try:
            _tick(sp, h, ctrl, T0 + 0.1)
            assert not h.estimates, 'an estimate before any base pose'
            h.plan_pub.publish(pmsg.plan_to_msg(plan, seq=1))
            assert sp.until(lambda: ctrl.plan_seq == 1, 5.0)
            _send_state(sp, h, ctrl, T0 + 0.1, (0.4, -0.2, 0.3), np.zeros(6))
            _tick(sp, h, ctrl, T0 + 0.2)
            _tick(sp, h, ctrl, T0 + 0.25)
            assert sp.until(lambda: any(abs(cv.time_to_sec(m.header.stamp) - (T0 + 0.25))
                                        < 1e-9 for m in h.estimates), 5.0)
            m = [m for m in h.estimates
                 if abs(cv.time_to_sec(m.header.stamp) - (T0 + 0.25)) < 1e-9][0]
            est = ctrl.controller.estimator
            pose = cv.odometry_from_msg(m)
            assert (pose.frame_id, m.child_frame_id) == ('map', 'base_link')
            np.testing.assert_allclose([pose.x, pose.y, pose.yaw], est.pose, atol=1e-12)
            assert abs(pose.x - 0.4) > 1e-4, 'not dead-reckoned between poses'
            cov = np.array(m.pose.covariance).reshape(6, 6)
            np.testing.assert_allclose(np.diag(cov)[[0, 1, 5]], est.var, rtol=1e-12)
            np.testing.assert_array_equal(np.diag(cov)[2:5], [1e6] * 3)   # z, roll, pitch
            assert np.count_nonzero(cov - np.diag(np.diag(cov))) == 0
            assert np.all(est.var > 0)
            # body twist = the estimator's world-frame velocity rotated by -yaw
            u = est.rate
            c, s = math.cos(pose.yaw), math.sin(pose.yaw)
            np.testing.assert_allclose(
                [m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z],
                [c * u[0] + s * u[1], -s * u[0] + c * u[1], u[2]], atol=1e-12)
            # the pose goes stale (0.6 s > state_timeout_s 0.5 s): no estimate is published
            n = len(h.estimates)
            _tick(sp, h, ctrl, T0 + 0.7)
            _tick(sp, h, ctrl, T0 + 0.71)
            sp.for_(0.2)
            assert len(h.estimates) == n, 'a stale estimate was published'
        finally:
            sp.shutdown()
            ctrl.destroy_node()
            h.destroy_node()


@pytest.mark.parametrize('use_encoders', [True, False])
def test_control_node_dead_reckons_from_track_encoders(params_file_args, use_encoders):
    """Track encoder speeds in /joint_states (track_left/right velocity) move the estimate
    even with zero commands (no plan); with use_track_encoders off they are ignored; NaN
    encoder speeds are rejected while the arm positions of the same message are kept."""
    with ros_context(18, params_file_args) as ctx:
        ctrl, h, sp = _setup(ctx, estimate_rate_hz=250.0, use_track_encoders=use_encoders)
        try:
            names = JOINTS + ['track_left', 'track_right']
            _tick(sp, h, ctrl, T0)
            _send_state(sp, h, ctrl, T0, (0.4, -0.2, 0.0), np.zeros(6))
            c = ctrl.controller
            for k in range(1, 26):                  # 0.1 s at 250 Hz, belts at 0.2 m/s
                t = T0 + 0.004 * k
                _tick(sp, h, ctrl, t)               # predicts with the speeds received so far
                h.js_pub.publish(cv.joint_state_to_msg(t, names, np.zeros(8),
                                                       [0.0] * 6 + [0.2, 0.2]))
                assert sp.until(lambda: abs(c._t_q - t) < 1e-9, 5.0)   # receipt time
            assert all(np.all(v == 0.0) for v in h.tracks), 'commands without a plan'
            moved = c.estimator.pose[0] - 0.4
            if use_encoders:
                assert moved == pytest.approx(0.2 * 0.096, abs=1e-9)   # 24 steps of 4 ms
            else:
                assert moved == 0.0
            _tick(sp, h, ctrl, T0 + 0.2)
            bad = cv.joint_state_to_msg(T0 + 0.2, names, np.full(8, 0.1),
                                        [0.0] * 6 + [math.nan, 0.2])
            n = c.rejected_inputs
            h.js_pub.publish(bad)
            assert sp.until(lambda: abs(c._t_q - (T0 + 0.2)) < 1e-9, 5.0)
            np.testing.assert_array_equal(c._q, np.full(6, 0.1))
            assert c.rejected_inputs == n + use_encoders
        finally:
            sp.shutdown()
            ctrl.destroy_node()
            h.destroy_node()


def _odometry_msg(t: float, v: float) -> Odometry:
    """Wheel odometry at stamp ``t`` [s] with body speed ``v`` [m/s] (no turning)."""
    return cv.odometry_to_msg(cv.BasePose(t, 'odom', 0.0, 0.0, 0.0), 'base_link', (v, 0.0, 0.0))


def test_control_node_dead_reckons_from_odometry_until_it_stops(params_file_args):
    """With use_odometry the odometry twist moves the estimate (no plan: zero commands);
    once the odometry stops for more than encoder_timeout_s (0.05 s) the last command (zero,
    without lag here) does, so the estimate stops instead of coasting on the stale speed."""
    with ros_context(19, params_file_args) as ctx:
        ctrl, h, sp = _setup(ctx, estimate_rate_hz=250.0, use_odometry=True,
                             **{'estimator.command_lag_s': 0.0})
        try:
            pub = h.create_publisher(Odometry, '/odom', 10)
            assert sp.until(lambda: pub.get_subscription_count() > 0, 10.0)
            c = ctrl.controller
            _tick(sp, h, ctrl, T0)
            _send_state(sp, h, ctrl, T0, (0.4, -0.2, 0.0), np.zeros(6))
            for k in range(1, 26):                  # 0.1 s at 250 Hz, 0.2 m/s
                t = T0 + 0.004 * k
                _tick(sp, h, ctrl, t)               # predicts with the speed received so far
                pub.publish(_odometry_msg(t, 0.2))
                assert sp.until(lambda: c._t_wheels is not None
                                and abs(c._t_wheels - t) < 1e-9, 5.0)
            assert c.estimator.pose[0] - 0.4 == pytest.approx(0.2 * 0.096, abs=1e-9)
            x_lost = c.estimator.pose[0]
            for k in range(26, 51):                 # no odometry: 0.2 m/s held for 0.048 s
                _tick(sp, h, ctrl, T0 + 0.004 * k)
            assert c.estimator.pose[0] - x_lost == pytest.approx(0.2 * 0.048, abs=1e-9)
            assert all(np.all(v == 0.0) for v in h.tracks), 'commands without a plan'
        finally:
            sp.shutdown()
            ctrl.destroy_node()
            h.destroy_node()


def test_control_node_rejects_bad_parameter(params_file_args):
    with ros_context(13, params_file_args) as ctx:
        ctrl = ControllerNode(context=ctx)
        try:
            assert ctrl.get_parameter('control_rate_hz').value == 250.0   # from the yaml
            res = ctrl.set_parameters([Parameter('plan_timeout_s', value=-1.0)])[0]
            assert not res.successful and 'plan_timeout_s=-1.0' in res.reason
            res = ctrl.set_parameters([Parameter('track_order', value=['left'])])[0]
            assert not res.successful      # read-only (and 2 values)
            res = ctrl.set_parameters([Parameter('estimator.gate_sigma', value=4.0)])[0]
            assert res.successful
            assert ctrl.controller.settings.estimator.gate_sigma == 4.0
            assert ctrl.controller.estimator.settings.gate_sigma == 4.0
        finally:
            ctrl.destroy_node()
