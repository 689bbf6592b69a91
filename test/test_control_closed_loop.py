"""Planner + controller cores in closed loop with a kinematic tracked plant (ROS-free).

The plant integrates the *track* commands (eq. 10 inverted, with 5 % track-speed loss) and the
joint speed commands; the controller sees 20 Hz noisy poses; the planner replans at 5 Hz
from the noisy pose. Simulated time, seeded noise.
"""
from __future__ import annotations

import numpy as np
import pytest

from robot_support import make_controller

from slq_mpc.experiments.closed_loop import run_closed_loop
from slq_mpc.experiments.scenarios import experiment
from slq_mpc.models.if1 import If1Params, ee_position
from slq_mpc.mpc.planning import Planner, PlannerSettings

X0 = np.array([0.0, 0.0, 0.0, 0.0, 0.3, -0.3, 0.0, 0.8, 0.0])


def test_control_closed_loop_reaches_goal_holding_ee():
    params = If1Params.from_config()
    assert params.d == 0.0
    b = params.b
    rng = np.random.default_rng(3)
    planner = Planner(params, PlannerSettings())
    ctrl = make_controller()
    truth = X0.copy()
    goal = (1.0, 0.0, 0.0)
    dt, t = 1.0 / 250.0, 0.0
    ee0 = ee_position(params, truth)
    ee_dev, stops = 0.0, 0
    pose_meas = None
    for k in range(250 * 70):
        t = k * dt
        if k % 12 == 0:                                   # ~20 Hz pose, 2.5 mm / 0.15 deg
            pose_meas = truth[:3] + rng.normal(0, [0.0025, 0.0025, 0.0026])
            ctrl.on_base_pose(t, *pose_meas)
        ctrl.on_joints(t, truth[3:])
        if k % 50 == 0:                                   # 5 Hz replanning
            planner.set_state(t, np.concatenate([pose_meas, truth[3:]]))
            if k == 0:
                planner.set_goal_pose(t, *goal)
            assert planner.replan(t) is not None
            ctrl.set_plan(planner.plan)
        cmd = ctrl.step(t)
        stops += not cmd.ok
        vl, vr = 0.95 * cmd.wheels                        # 5 % track-speed loss (slip)
        v, w = 0.5 * (vl + vr), (vr - vl) / (2 * b)
        th = truth[2]
        truth[:3] += dt * np.array([v * np.cos(th), v * np.sin(th), w])
        truth[3:] += dt * cmd.joints
        ee_dev = max(ee_dev, float(np.linalg.norm(ee_position(params, truth) - ee0)))
    assert stops == 0
    err = np.hypot(truth[0] - goal[0], truth[1] - goal[1])
    assert err < 0.02, err                               # paper: final accuracy < 2 cm
    assert ee_dev < 0.05, ee_dev


@pytest.mark.slow
def test_control_closed_loop_docking_term_removes_the_sideways_floor():
    """Experiment A (turn 90 deg on the spot, EE held) in the PyBullet simulation with slip
    and fiducial noise: with the paper's quadratic terminal cost alone the base ends ~2 cm
    off sideways; the docking term of config/if1.yaml brings it below 1 cm."""
    params = If1Params.from_config()
    assert params.docking_weight > 0
    settings = PlannerSettings()
    errs = {}
    for w in (0.0, params.docking_weight):
        prm = params.with_(docking_weight=w)
        m, _ = run_closed_loop(experiment('A', 0, prm), params=prm,
                               planner_settings=settings)
        errs[w] = m.final_position_error_m
    assert errs[params.docking_weight] < 0.01, errs
    assert errs[0.0] > 0.01, errs
