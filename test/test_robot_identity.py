"""Nodes of one system agree on their robot (slq_mpc.ros.robot_identity); the controller
of an omnidirectional robot commands cmd_vel. Nodes in this process, domains 94-95."""
from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from rclpy.parameter import Parameter  # noqa: E402

from ros_support import Spinner, ros_context  # noqa: E402
from slq_mpc.errors import ConfigError  # noqa: E402
from slq_mpc.models.robot import load_robot  # noqa: E402
from slq_mpc.ros.controller_node import ControllerNode  # noqa: E402
from slq_mpc.ros.planner_node import PlannerNode  # noqa: E402
from slq_mpc.ros.robot_identity import conflict_text, identity  # noqa: E402

pytestmark = pytest.mark.ros


def test_robot_identity_conflict_names_both_robots():
    a = identity('/controller', load_robot('if1'))
    b = identity('/planner', load_robot('omni_panda'))
    assert conflict_text(a, dict(a, node='/planner')) == ''
    text = conflict_text(a, b)
    assert "/controller runs 'if1'" in text and "/planner runs 'omni_panda'" in text
    assert a['fingerprint'] in text and b['fingerprint'] in text


def _with_goal(plan) -> None:
    """State and goal given to the planner core, so that only the robot check can stop a
    solve."""
    robot = plan.planner.robot
    plan.planner.set_state(plan.now_s(), robot.home_state())
    plan.planner.set_goal_pose(plan.now_s(), 0.2, 0.0, 0.0)


def _nodes(ctx, ctrl_robot: str, planner_robot: str):
    ctrl = ControllerNode(context=ctx, parameter_overrides=[
        Parameter('robot', value=ctrl_robot)])
    plan = PlannerNode(context=ctx, start_worker=False, parameter_overrides=[
        Parameter('robot', value=planner_robot)])
    return ctrl, plan


def test_robot_identity_mismatch_stops_the_controller_and_the_planner():
    with ros_context(94) as ctx:
        ctrl, plan = _nodes(ctx, 'if1', 'omni_panda')
        sp = Spinner(ctx, ctrl, plan)
        try:
            assert sp.until(lambda: ctrl.identity.conflict and plan.identity.conflict, 10.0)
            assert 'omni_panda' in ctrl.identity.conflict and 'if1' in plan.identity.conflict
            assert sp.until(lambda: ctrl.last_command is not None
                            and 'robot mismatch' in ctrl.last_command.reason, 5.0)
            assert not ctrl.last_command.ok and not any(ctrl.last_command.joints)
            _with_goal(plan)
            assert plan._solve() is None         # no plan while the robots differ
        finally:
            sp.shutdown()
            ctrl.destroy_node()
            plan.destroy_node()


def test_robot_identity_same_robot_no_conflict_and_omni_commands_cmd_vel():
    with ros_context(95) as ctx:
        ctrl, plan = _nodes(ctx, 'omni_panda', 'omni_panda')
        sp = Spinner(ctx, ctrl, plan)
        try:
            assert sp.until(lambda: ctrl.count_publishers('robot_identity') >= 2, 10.0)
            sp.for_(0.5)
            assert ctrl.identity.conflict == '' and plan.identity.conflict == ''
            assert ctrl.base_output == 'cmd_vel' and ctrl.track_pub is None
            assert ctrl.joint_names == list(load_robot('omni_panda').joint_names)
            assert plan.planner.robot.nx == 10
            _with_goal(plan)
            assert plan._solve() is not None
        finally:
            sp.shutdown()
            ctrl.destroy_node()
            plan.destroy_node()


def test_robot_identity_omni_base_refuses_track_commands():
    with ros_context(95) as ctx:
        with pytest.raises(ConfigError, match='has no tracks'):
            ControllerNode(context=ctx, start_loop=False, parameter_overrides=[
                Parameter('robot', value='omni_panda'),
                Parameter('base_output', value='track_commands')])
