"""ROS-free safety pieces: input gates, clock watch, controller resets, planner goal checks,
solver divergence in the planner core. No DDS, fast."""
from __future__ import annotations

import math

import numpy as np
import pytest

from robot_support import make_controller

from slq_mpc.core.policy import Policy
from slq_mpc.core.slq import Status
from slq_mpc.mpc.control import ControllerSettings
from slq_mpc.mpc.gates import ClockWatch, GateSettings, InputGate
from slq_mpc.mpc.planning import Planner

X0 = np.array([0.0, 0.0, 0.0, 0.0, 0.3, -0.3, 0.0, 0.8, 0.0])


def _const_plan(t0: float, t1: float, u: np.ndarray, x_nom=None) -> Policy:
    times = np.array([t0, t1])
    xn = np.zeros((2, 9)) if x_nom is None else np.tile(x_nom, (2, 1))
    return Policy(times, xn, np.tile(u, (2, 1)), np.tile(u, (2, 1)), np.zeros((2, 9, 9)))


def test_reliability_gate_rejects_out_of_order_stale_future():
    g = InputGate(GateSettings(stamp_timeout_s=0.5, future_tolerance_s=0.2))
    assert g.check(10.0, 10.0) == ''
    assert 'out of order' in g.check(10.05, 9.99)          # older than the last accepted
    assert 'out of order' in g.check(10.05, 10.0)          # duplicate stamp
    assert 'old' in g.check(11.0, 10.4)                    # 0.6 s > 0.5 s
    assert 'future' in g.check(10.1, 10.35)                # 0.25 s > 0.2 s ahead
    assert 'non-finite' in g.check(10.1, math.nan)
    assert g.rejected == 5 and g.last_stamp == 10.0        # rejections change nothing
    assert g.check(10.1, 10.05) == ''
    g.reset()                                              # clock reset: history forgotten
    assert g.check(1.0, 1.0) == ''


def test_reliability_gate_plausibility_uses_implied_speed():
    s = GateSettings(max_speed_mps=2.0, jump_slack_m=0.1, max_yaw_rate_rps=3.0,
                     jump_slack_rad=0.1, reinit_after_s=2.0)
    g = InputGate(s)
    assert g.check(0.0, 0.0, (0.0, 0.0, 0.0)) == ''
    # 0.05 s later: allowed 2.0 * 0.05 + 0.1 = 0.2 m; 0.19 m passes, a 50 m jump does not
    assert g.check(0.05, 0.05, (0.19, 0.0, 0.0)) == ''
    why = g.check(0.10, 0.10, (50.19, 0.0, 0.0))
    assert 'implausible pose jump of 50.000 m' in why and 'max_speed_mps' in why
    # heading: allowed 3.0 * 0.05 + 0.1 = 0.25 rad from the last accepted (0.0 at t=0.05)
    assert 'heading' in g.check(0.10, 0.10, (0.19, 0.0, 0.3))
    assert g.check(0.10, 0.10, (0.19, 0.0, -0.2)) == ''
    # an offset that persists is taken as a relocalisation once 2 s passed without a
    # plausible pose (with a note), not before
    assert 'implausible' in g.check(2.05, 2.05, (50.0, 0.0, 0.0))
    assert g.check(2.11, 2.11, (50.0, 0.0, 0.0)) == '' and 're-initialised' in g.note
    assert g.reinitialised == 1


def test_reliability_clock_watch_and_controller_reset():
    w = ClockWatch()
    assert w.update(5.0) == 0.0 and w.update(5.1) == 0.0
    assert w.update(2.0) == pytest.approx(3.1) and w.jumps == 1
    assert w.update(2.1) == 0.0

    ctrl = make_controller()
    ctrl.on_base_pose(10.0, 0.0, 0.0, 0.0)
    ctrl.on_joints(10.0, np.zeros(6))
    ctrl.set_plan(_const_plan(10.0, 12.0, np.full(9, 0.01)))
    assert ctrl.step(10.1).ok
    # the clock jumps back to 5 s: everything time-dependent is dropped, commands are zero
    c = ctrl.step(5.0)
    assert not c.ok and 'clock jumped backwards by 5.100 s' in c.reason
    assert ctrl.plan is None and ctrl.estimator.pose is None and ctrl.clock_resets == 1
    np.testing.assert_array_equal(c.wheels, 0.0)
    # a plan from the "future" (the old one) is never used again; fresh inputs -> commands
    ctrl.on_base_pose(5.01, 0.0, 0.0, 0.0)
    ctrl.on_joints(5.01, np.zeros(6))
    assert 'no plan' in ctrl.step(5.02).reason
    ctrl.set_plan(_const_plan(5.0, 7.0, np.full(9, 0.01)))
    assert ctrl.step(5.03).ok


def test_reliability_controller_rejects_out_of_order_plan_and_far_estimate():
    ctrl = make_controller(ControllerSettings(max_tracking_error_m=1.0))
    ctrl.on_base_pose(10.0, 0.0, 0.0, 0.0)
    ctrl.on_joints(10.0, np.zeros(6))
    newer = _const_plan(10.0, 12.0, np.full(9, 0.01))
    ctrl.set_plan(newer)
    assert ctrl.step(10.05).ok
    with pytest.raises(ValueError, match='out of order'):
        ctrl.set_plan(_const_plan(9.5, 11.5, np.full(9, 0.02)))
    assert ctrl.plan is newer
    # a plan whose nominal base position is 1.5 m from the estimate is not followed
    far = np.zeros(9)
    far[0] = 1.5
    ctrl.set_plan(_const_plan(10.06, 12.0, np.full(9, 0.01), x_nom=far))
    c = ctrl.step(10.1)
    assert not c.ok and 'max_tracking_error_m' in c.reason
    np.testing.assert_array_equal(c.wheels, 0.0)


def test_reliability_planner_goal_checks():
    p = Planner.from_config()
    p.set_state(0.0, X0)
    p.set_goal_pose(0.0, 1.0, 0.3, 0.0)
    before = p.waypoints.copy()
    assert 'goal waypoint 0 is 1000.0 m' in p.check_goal(np.array([[1000.0, 0.0, 0.0]]))
    far_second = [[0.5, 0.0, 0.0], [30.0, 0.0, 0.0]]
    for bad in ([[1000.0, 0.0, 0.0]], [[math.nan, 0.0, 0.0]], far_second):
        with pytest.raises(ValueError, match='goal rejected'):
            p.set_goal_path(1.0, np.array(bad))
        np.testing.assert_array_equal(p.waypoints, before)   # the previous goal stays
    # the base "jumps" 50 m (a persistent, accepted relocalisation): no 50 m dash is planned
    assert p.replan(0.0) is not None
    x = X0.copy()
    x[0] = -50.0
    p.set_state(0.1, x)
    assert p.replan(0.1) is None and 'max_goal_distance_m' in p.skip_reason


def test_reliability_planner_keeps_last_good_plan_on_divergence():
    p = Planner.from_config()
    p.set_state(0.0, X0)
    p.set_goal_pose(0.0, 1.0, 0.3, 0.0)
    good = p.replan(0.0)
    assert good.status in (Status.CONVERGED, Status.MAX_ITERATIONS)
    plan = p.plan
    # a warm start with exploding gains makes the real solver's rollout overflow
    real = p._solver.solve

    def diverging(x0, t0, horizon_s, p=None, init_policy=None):
        pol = init_policy or plan.shifted(t0, t0 + horizon_s)
        bad = Policy(pol.times, pol.x_nom, pol.u_nom, pol.u_ff + 1e200, pol.K + 1e300)
        return real(x0, t0, horizon_s, p=p, init_policy=bad)

    p._solver.solve = diverging
    res = p.replan(0.02)
    assert res.status in (Status.NUMERICAL_ERROR, Status.RANK_DEFICIENT), res.status
    assert p.plan is plan and 'solve rejected' in p.skip_reason
    p._solver.solve = real
    assert p.replan(0.04) is not None and p.plan is not plan


def test_reliability_planner_reset_time():
    p = Planner.from_config()
    p.set_state(100.0, X0)
    p.set_goal_pose(100.0, 1.0, 0.3, 0.0)
    assert p.replan(100.0) is not None
    p.reset_time()
    assert p.plan is None and p.state is None and p.goal is not None
    assert p.replan(50.0) is None and 'no state' in p.skip_reason
    p.set_state(50.0, X0)
    res = p.replan(50.0)
    assert res is not None and p.plan.t_start == pytest.approx(50.0)
