"""``slq-mpc regress``: a recorded closed-loop run passes unchanged, fails with a changed weight.

The run is made without DDS: the ROS-free planner drives a kinematic robot (the state follows
the plan's nominal trajectory), and odometry, joint states, goals and plans are written to a
bag with :class:`BagWriter` exactly as the planner node publishes them (log times = sim time).
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip('rclpy')

from slq_mpc.bags.bagfile import BagWriter, qos_dict  # noqa: E402
from slq_mpc.bags.regress import (Tolerances, compare_policies,  # noqa: E402
                                  default_planner_factory, main, run_regression)
from slq_mpc.bags.validate import validate_bag  # noqa: E402
from slq_mpc.bags.errors import BagError  # noqa: E402
from slq_mpc.core.policy import Policy  # noqa: E402

SETTINGS = {'horizon_s': 4.0}
JOINTS = [f'joint_{i}' for i in range(1, 7)]


def record_run(path, overrides=SETTINGS, t_end=2.0, dt_state=0.1, dt_plan=0.5):
    from slq_mpc.ros.conversions import (BasePose, goal_path_to_msg, goal_pose_to_msg,
                                         joint_state_to_msg, odometry_to_msg)
    from slq_mpc.ros.plan_message import plan_to_msg
    planner = default_planner_factory(overrides)()
    x = np.array([0.0, 0.0, 0.1, 0.0, 0.3, -0.3, 0.0, 0.5, 0.0])
    ns = lambda t: int(round(t * 1e9))  # noqa: E731
    plans = 0
    with BagWriter(path) as w:
        w.add_topic('/odom', 'nav_msgs/msg/Odometry', [qos_dict(depth=10)])
        w.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [qos_dict(depth=10)])
        w.add_topic('/goal_pose', 'geometry_msgs/msg/PoseStamped', [qos_dict(depth=1)])
        w.add_topic('/goal_path', 'nav_msgs/msg/Path', [qos_dict(depth=1)])
        w.add_topic('/slq_mpc/plan', 'std_msgs/msg/Float64MultiArray',
                    [qos_dict(depth=1, durability='transient_local')])
        steps = int(round(t_end / dt_state))
        for k in range(steps + 1):
            t = k * dt_state
            w.write_message('/odom', odometry_to_msg(BasePose(t, 'odom', *x[:3])), ns(t))
            w.write_message('/joint_states', joint_state_to_msg(t, JOINTS, x[3:]), ns(t))
            planner.set_state(t, x)
            if k == 0:
                msg = goal_pose_to_msg(t, 'odom', 2.0, 1.0, 0.6)
                planner.set_goal_pose(t, 2.0, 1.0, 0.6)
                w.write_message('/goal_pose', msg, ns(t))
            if k == steps // 2:
                wps = np.array([[1.0, -1.0, -0.5], [2.0, 0.5, 0.3]])
                planner.set_goal_path(t, wps)
                w.write_message('/goal_path', goal_path_to_msg(t, 'odom', wps), ns(t))
            if k % int(round(dt_plan / dt_state)) == 0:
                res = planner.replan(t)
                assert res is not None, planner.skip_reason
                w.write_message('/slq_mpc/plan', plan_to_msg(res.policy, plans),
                                ns(t) + 5_000_000)
                plans += 1
            x = planner.plan.nominal(t + dt_state)[0]  # the robot follows the plan
    return plans


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory):
    bag = tmp_path_factory.mktemp('regress') / 'run'
    n = record_run(bag)
    assert validate_bag(bag).ok
    return bag, n


def test_bags_regress_passes_on_unchanged_planner(run_bag):
    bag, n = run_bag
    rep = run_regression(bag, default_planner_factory(SETTINGS), joint_names=JOINTS)
    assert len(rep.comparisons) == n
    assert rep.passed, str(rep)
    assert all(c.nodes >= 2 for c in rep.comparisons)


def test_bags_regress_catches_changed_weight(run_bag, capsys):
    from slq_mpc.models.if1 import If1Params
    bag, n = run_bag
    R = np.asarray(If1Params.from_config().R_diag, float)
    changed = dict(SETTINGS, R_diag=[float(v) for v in R * 4.0])
    rep = run_regression(bag, default_planner_factory(changed), joint_names=JOINTS)
    assert not rep.passed
    assert rep.n_failed >= n // 2, str(rep)
    # the command line: same verdicts as exit codes
    assert main([str(bag), '--set', 'horizon_s=4.0']) == 0
    assert main([str(bag), '--set', 'horizon_s=4.0', '--set',
                 f'R_diag={[float(v) for v in R * 4.0]}']) == 1
    assert 'FAIL' in capsys.readouterr().out


def test_bags_compare_policies_tolerances():
    t = np.linspace(0.0, 1.0, 11)
    x = np.column_stack([t, 2 * t])
    u = np.ones((11, 1))
    K = np.zeros((11, 1, 2))
    a = Policy(t, x, u, u, K)
    tol = Tolerances()
    c = compare_policies(a, a, tol)
    assert c.passed and c.nodes == 11 and c.err_x == 0.0
    # x error just inside / outside atol + rtol * max|x| (max|x| = 2)
    lim = tol.x_atol + tol.x_rtol * 2.0
    inside = Policy(t, x + 0.9 * lim, u, u, K)
    outside = Policy(t, x + 1.1 * lim, u, u, K)
    assert compare_policies(inside, a, tol).passed
    bad = compare_policies(outside, a, tol)
    assert not bad.passed and bad.max_dx == pytest.approx(1.1 * lim)
    # only the overlap is compared
    later = Policy(t + 0.5, x, u, u, K)
    assert compare_policies(later, a, tol).nodes == 6


def test_bags_regress_without_plans_is_an_error(tmp_path):
    bag = tmp_path / 'noplan'
    with BagWriter(bag) as w:
        w.add_topic('/odom', 'nav_msgs/msg/Odometry')
    with pytest.raises(BagError, match='no plan topic'):
        run_regression(bag, default_planner_factory(SETTINGS), joint_names=JOINTS)
    assert main([str(bag)]) == 2
