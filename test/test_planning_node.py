"""Planner node over real rclpy/DDS: base pose + joint states + goal -> a valid plan.

Domains 16-17.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
from rclpy.parameter import Parameter
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from ros_support import Spinner, ros_context
from slq_mpc.config import config_path, load_yaml
from slq_mpc.ros import conversions as cv
from slq_mpc.ros import plan_message as pmsg
from slq_mpc.ros.planner_node import PlannerNode
from slq_mpc.ros.markers import MARKER_QOS
from slq_mpc.ros.qos import GOAL_QOS, PLAN_QOS

pytestmark = pytest.mark.ros

JOINTS = [f'joint_{i}' for i in range(1, 7)]
Q0 = np.array([0.0, 0.3, -0.3, 0.0, 0.8, 0.0])


class Harness(Node):
    def __init__(self, ctx):
        super().__init__('planner_test_harness', context=ctx)
        self.odom_pub = self.create_publisher(Odometry, '/base_estimate', 10)
        self.js_pub = self.create_publisher(JointState, '/joint_states', 10)
        self.goal_pub = self.create_publisher(PoseStamped, '/goal_pose', GOAL_QOS)
        self.path_goal_pub = self.create_publisher(Path, '/goal_path', GOAL_QOS)
        self.plans, self.paths, self.diags = [], [], []
        self.create_subscription(Float64MultiArray, '/plan',
                                 lambda m: self.plans.append(m), PLAN_QOS)
        self.create_subscription(Path, '/planned_path',
                                 lambda m: self.paths.append(m), PLAN_QOS)
        self.create_subscription(DiagnosticArray, '/diagnostics',
                                 lambda m: self.diags.append(m), 10)
        self.markers = {'plan': [], 'goal': []}
        for kind in self.markers:
            self.create_subscription(MarkerArray, f'/{kind}_markers',
                                     self.markers[kind].append, MARKER_QOS)

    def send_state(self, t, pose, q):
        self.odom_pub.publish(cv.odometry_to_msg(cv.BasePose(t, 'map', *pose)))
        self.js_pub.publish(cv.joint_state_to_msg(t, JOINTS, q))


def _nonholonomic_residual(x_nom: np.ndarray, u_nom: np.ndarray, d: float) -> np.ndarray:
    """ydot cos(theta) - xdot sin(theta) - thetadot d, per node, plain numpy."""
    th = x_nom[:, 2]
    return u_nom[:, 1] * np.cos(th) - u_nom[:, 0] * np.sin(th) - u_nom[:, 2] * d


@pytest.mark.parametrize('window_s', [0.0, 2.0])
def test_planning_node_publishes_valid_plan(window_s):
    """A plan over the whole horizon (plan_window_s 0) or its first 2 s (the default)."""
    args = ['test', '--ros-args', '--params-file', str(config_path('slq_mpc'))]
    d = float(load_yaml('if1')['base']['cor_offset_d'])
    pose0 = (0.2, -0.1, 0.3)
    with ros_context(16, args) as ctx:
        planner = PlannerNode(context=ctx, parameter_overrides=[
            Parameter('plan_window_s', value=window_s)])
        h = Harness(ctx)
        sp = Spinner(ctx, planner, h)
        try:
            assert sp.until(lambda: h.goal_pub.get_subscription_count() > 0
                            and h.odom_pub.get_subscription_count() > 0
                            and h.js_pub.get_subscription_count() > 0
                            and planner.plan_pub.get_subscription_count() > 0, 10.0)
            t = planner.now_s()
            h.send_state(t, pose0, Q0)
            # a goal in a frame it cannot relate to map (odom) is rejected: no goal, no plan
            h.goal_pub.publish(cv.goal_pose_to_msg(t, 'odom', 1.5, 0.5, 0.0))
            sp.for_(0.5)
            assert planner.planner.waypoints is None and not h.plans
            # a goal in the map frame is planned for
            h.send_state(planner.now_s(), pose0, Q0)
            h.goal_pub.publish(cv.goal_pose_to_msg(t, 'map', 1.5, 0.5, 0.0))
            # keep the state fresh (state_timeout_s = 0.5 s) until three plans are in: on a
            # loaded machine three solves can take longer than one state's lifetime
            deadline = time.monotonic() + 30.0
            while not (len(h.plans) >= 3 and h.paths) and time.monotonic() < deadline:
                sp.for_(0.1)
                h.send_state(planner.now_s(), pose0, Q0)
            assert len(h.plans) >= 3 and h.paths
            # keep the state fresh for a few replans
            for _ in range(5):
                h.send_state(planner.now_s(), pose0, Q0)
                sp.for_(0.05)
            assert sp.until(lambda: h.diags and any(
                kv.key == 'iterations' for kv in h.diags[-1].status[0].values), 5.0)
            assert sp.until(lambda: h.markers['plan'] and h.markers['goal'], 5.0)
            hold = planner.planner.ee_hold.copy()
        finally:
            sp.shutdown()
            planner.destroy_node()
            h.destroy_node()

    # goal markers: DELETEALL, then one arrow at the accepted goal (the rejected one has none)
    (goal_markers,) = h.markers['goal']
    clear, arrow = goal_markers.markers
    assert clear.action == Marker.DELETEALL and arrow.type == Marker.ARROW
    assert (arrow.pose.position.x, arrow.pose.position.y) == (1.5, 0.5)
    # plan markers: the planned end-effector path starts at the hold point it holds
    by_ns = {m.ns: m for m in h.markers['plan'][-1].markers}
    assert set(by_ns) == {'ee_path', 'footprint', 'ee_hold'}
    p0 = by_ns['ee_path'].points[0]
    np.testing.assert_allclose([p0.x, p0.y, p0.z], hold, atol=0.02)
    c = by_ns['ee_hold'].pose.position
    np.testing.assert_allclose([c.x, c.y, c.z], hold, atol=1e-9)
    pm = pmsg.plan_from_msg(h.plans[0])
    pol = pm.policy
    assert pm.seq == 1
    if window_s > 0:        # the first node past the window's end closes it
        assert window_s <= pol.t_end - pol.t_start < window_s + 0.11
        assert pol.times[-2] - pol.t_start < window_s
        return
    assert pol.t_end - pol.t_start == pytest.approx(15.0, abs=1e-6)   # fixed horizon
    np.testing.assert_allclose(pol.x_nom[0, :3], pose0, atol=1e-6)
    np.testing.assert_allclose(pol.x_nom[0, 3:], Q0, atol=1e-6)
    res = _nonholonomic_residual(pol.x_nom, pol.u_nom, d)
    assert np.max(np.abs(res)) < 1e-3, np.max(np.abs(res))
    # the base actually moves toward the goal (1.5, 0.5)
    gap0 = np.hypot(1.5 - pose0[0], 0.5 - pose0[1])
    gap_end = np.hypot(1.5 - pol.x_nom[-1, 0], 0.5 - pol.x_nom[-1, 1])
    assert gap_end < 0.5 * gap0
    # later plans are warm-started and keep the sequence
    seqs = [pmsg.plan_from_msg(m).seq for m in h.plans]
    assert seqs == sorted(seqs) and seqs[-1] >= 3
    # the planned path is the nominal base path of a published plan
    last_path = h.paths[-1]
    assert last_path.header.frame_id == 'map' and len(last_path.poses) >= 2
    # diagnostics carry the solve statistics
    kv = {k.key: k.value for k in h.diags[-1].status[0].values}
    for key in ('iterations', 'solve_time_ms', 'ise_g1', 'ise_g2', 'replan_rate_hz'):
        assert key in kv
    assert float(kv['solve_time_ms']) > 0


def test_planning_node_rejects_bad_parameters():
    args = ['test', '--ros-args', '--params-file', str(config_path('slq_mpc'))]
    from rclpy.parameter import Parameter
    with ros_context(17, args) as ctx:
        planner = PlannerNode(context=ctx, start_worker=False)
        try:
            assert planner.get_parameter('replan_rate_hz').value == 100.0
            np.testing.assert_array_equal(planner.get_parameter('R_diag').value,
                                          load_yaml('if1')['planner']['R_diag'])
            bad = [Parameter('R_diag', value=[1.0] * 8), Parameter('ee_mode', value='wild'),
                   Parameter('replan_rate_hz', value=0.0)]
            for p in bad:
                assert not planner.set_parameters([p])[0].successful, p.name
            assert planner.set_parameters([Parameter('replan_rate_hz', value=50.0)])[0]\
                .successful
            assert planner.cfg.replan_rate_hz == 50.0
        finally:
            planner.destroy_node()
