"""ROS-free receding-horizon planner core (slq_mpc.mpc.planning)."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from slq_mpc.config import load_yaml
from slq_mpc.models.if1 import If1Params
from slq_mpc.mpc.planning import Planner, PlannerSettings

X0 = np.array([0.0, 0.0, 0.0, 0.0, 0.3, -0.3, 0.0, 0.8, 0.0])


def _rot(axis: str, a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    if axis == 'x':
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == 'y':
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _ee_world(x: np.ndarray) -> np.ndarray:
    """Independent FK from the joint table of config/if1.yaml: flange origin, world [m]."""
    cfg = load_yaml('if1')
    p, R = np.zeros(3), np.eye(3)
    for j, q in zip(cfg['arm']['joints'], x[3:9]):
        p = p + R @ np.asarray(j['origin_xyz'], float)
        R = R @ _rot(j['axis'], q)
    assert cfg['base']['arm_mount_rpy'] == [0.0, 0.0, 0.0]
    p_base = np.asarray(cfg['base']['arm_mount_xyz'], float) + p
    return np.array([x[0], x[1], 0.0]) + _rot('z', x[2]) @ p_base


def _nh(pol, d):
    th = pol.x_nom[:, 2]
    return pol.u_nom[:, 1] * np.cos(th) - pol.u_nom[:, 0] * np.sin(th) - pol.u_nom[:, 2] * d


@pytest.fixture(scope='module')
def params():
    return If1Params.from_config()


def test_planning_goal_pose_plan_holds_ee_and_respects_nonholonomy(params):
    d = 0.1                               # a CoR offset, so the d term is exercised
    pl = Planner(params.with_(d=d), PlannerSettings())
    pl.set_state(2.0, X0)
    pl.set_goal_pose(2.0, 1.5, 0.3, 0.2)
    res = pl.replan(2.0)
    assert res is not None and pl.plan is res.policy
    pol = res.policy
    assert (pol.t_start, pol.t_end) == (2.0, 17.0)
    assert np.max(np.abs(_nh(pol, d))) < 1e-3
    hold = _ee_world(X0)
    np.testing.assert_allclose(pl.ee_hold, hold, atol=1e-12)  # independent FK: achieved 0
    drift = max(np.linalg.norm(_ee_world(x) - hold) for x in pol.x_nom)
    assert drift < 0.02, drift
    assert np.hypot(pol.x_nom[-1, 0] - 1.5, pol.x_nom[-1, 1] - 0.3) < 0.3


def test_planning_warm_start_is_deterministic_and_cheaper(params):
    runs = []
    for _ in range(2):
        pl = Planner(params, PlannerSettings())
        pl.set_state(0.0, X0)
        pl.set_goal_pose(0.0, 1.0, 0.0, 0.0)
        out = [pl.replan(0.0)]
        for k in range(1, 4):
            t = 0.05 * k
            pl.set_state(t, pl.plan.nominal(t)[0])
            out.append(pl.replan(t))
        runs.append(out)
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a.policy.times, b.policy.times)
        np.testing.assert_array_equal(a.policy.K, b.policy.K)
        np.testing.assert_array_equal(a.policy.u_ff, b.policy.u_ff)
    cold, warm = runs[0][0], runs[0][1:]
    assert cold.n_iterations <= 8
    assert all(w.n_iterations <= 3 for w in warm)
    assert warm[-1].policy.t_start == pytest.approx(0.15)
    for k, w in enumerate(warm, start=1):       # each solve starts at the state it was given
        np.testing.assert_allclose(w.policy.x_nom[0], runs[1][k - 1].policy.nominal(0.05 * k)[0],
                                   atol=1e-12)
    # cheaper in work, not timed (a pass/fail test does not time): fewer LQ iterations
    assert max(w.lq_iterations for w in warm) < cold.lq_iterations


def test_planning_goal_path_advances_by_the_documented_rule(params):
    tol = 0.3
    pl = Planner(params, PlannerSettings(ee_mode='free', waypoint_tolerance_m=tol))
    wps = np.array([[0.8, 0.4, 0.0], [1.6, 0.0, 0.0]])
    pl.set_state(0.0, X0)
    pl.set_goal_path(0.0, wps)
    t, dt = 0.0, 0.5
    advanced_at = None
    for k in range(160):
        dist0 = np.hypot(*(pl.state[:2] - wps[0, :2]))
        active_before = pl.active
        res = pl.replan(t)
        assert res is not None
        if active_before == 0:
            # oracle: the planner advances exactly when the state is inside the tolerance
            assert pl.active == (1 if dist0 <= tol else 0), (k, dist0)
            if pl.active == 1:
                advanced_at = k
        t += dt
        pl.set_state(t, pl.plan.nominal(t)[0])       # perfect tracking of the nominal
        if advanced_at is not None and np.hypot(*(pl.state[:2] - wps[1, :2])) < 0.1:
            break
    assert advanced_at is not None
    assert np.hypot(*(pl.state[:2] - wps[1, :2])) < 0.1
    assert pl.active == 1                            # never beyond the last waypoint


def test_planning_skips_and_heading_unwrap(params):
    pl = Planner(params, PlannerSettings(state_timeout_s=0.5))
    assert pl.replan(0.0) is None and pl.skip_reason == 'no state'
    x = X0.copy()
    x[2] = 3.1
    pl.set_state(0.0, x)
    assert pl.replan(0.0) is None and pl.skip_reason == 'no goal'
    x[2] = -3.1                                      # crossed +-pi: continuous heading
    pl.set_state(0.1, x)
    assert pl.state[2] == pytest.approx(2 * np.pi - 3.1)
    pl.set_goal_pose(0.1, 0.0, 0.0, -2.9)            # nearest branch: 2 pi - 2.9
    assert pl.goal[2] == pytest.approx(2 * np.pi - 2.9)
    assert pl.replan(0.7) is None and 'old' in pl.skip_reason
    with pytest.raises(ValueError):
        pl.set_state(0.8, np.full(9, np.nan))


def test_planning_and_control_cores_do_not_import_rclpy():
    code = ('import sys, slq_mpc.mpc.planning, slq_mpc.mpc.control, slq_mpc.mpc.gates, '
            'slq_mpc.mpc.estimation, slq_mpc.core.slq, slq_mpc.models.if1, '
            'slq_mpc.sim.simulation, slq_mpc.experiments.closed_loop, slq_mpc.settings; '
            'sys.exit(1 if "rclpy" in sys.modules else 0)')
    assert subprocess.run([sys.executable, '-c', code], timeout=120).returncode == 0


def test_planning_live_settings_rebuild_only_when_needed(params):
    pl = Planner(params, PlannerSettings())
    assert pl.problem.n1 == 4                       # non-holonomic + 3 end-effector rows
    pl.set_state(0.0, X0)
    pl.set_goal_pose(0.0, 1.0, 0.0, 0.0)
    pl.replan(0.0)
    problem = pl.problem
    pl.update_settings(PlannerSettings(max_iterations_warm=2))     # no rebuild, plan kept
    assert pl.problem is problem and pl.plan is not None
    pl.set_state(0.05, pl.plan.nominal(0.05)[0])
    assert pl.replan(0.05).n_iterations <= 2
    pl.update_settings(PlannerSettings(ee_mode='free', docking_weight=0.0,
                                       Qf_diag=(30.0,) * 3 + (0.0,) * 6))
    assert pl.problem is not problem and pl.problem.n1 == 1 and pl.plan is None
    res = pl.replan(0.1)
    # stiffer terminal weight: the plan ends closer to the goal than with the paper's Qf = 3
    assert abs(res.policy.x_nom[-1, 0] - 1.0) < abs(problem_end(params) - 1.0)


def problem_end(params) -> float:
    pl = Planner(params, PlannerSettings(ee_mode='free', docking_weight=0.0))
    pl.set_state(0.1, X0)
    pl.set_goal_pose(0.1, 1.0, 0.0, 0.0)
    return float(pl.replan(0.1).policy.x_nom[-1, 0])


def test_planning_docking_term_off_once_the_goal_is_reached(params):
    """The docking term (p[P_DOCK]) is on while approaching; once the base has been within
    docking_tolerance_m (and docking_yaw_tolerance_rad) of the final waypoint it is off
    (plain quadratic terminal cost: a few mm of estimate noise no longer start parking
    manoeuvres); a new goal re-arms it."""
    from slq_mpc.models.if1 import P_DOCK
    pl = Planner(params, PlannerSettings(docking_weight=3.0, docking_tolerance_m=0.005,
                                         max_iterations_warm=30, ee_mode='free'))
    pl.set_state(0.0, X0)
    pl.set_goal_pose(0.0, 1.0, 0.0, 0.0)
    assert pl.replan(0.0) is not None
    assert not pl.goal_reached and pl.parameters()[P_DOCK][0] == 3.0
    x = X0.copy()
    x[:2] = (1.0, 0.003)                      # 3 mm beside the goal
    pl.set_state(0.1, x)
    assert pl.replan(0.1) is not None
    assert pl.goal_reached and pl.parameters()[P_DOCK][0] == 0.0
    pl.set_goal_pose(0.3, 2.0, 0.0, 0.0)
    assert not pl.goal_reached and pl.parameters()[P_DOCK][0] == 3.0
    # experiment A: the goal is the start position turned by 90 deg -> not reached yet
    pl.set_state(0.4, X0)
    pl.set_goal_pose(0.4, 0.0, 0.0, np.pi / 2)
    assert pl.replan(0.4) is not None
    assert not pl.goal_reached and pl.parameters()[P_DOCK][0] == 3.0
