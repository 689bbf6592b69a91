"""Planner + controller + the PyBullet simulation in simulated time, in one process (no ROS).

Deterministic for a seed; used by tests and for tuning. The demo runs the same pieces as
separate ROS 2 nodes.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from slq_mpc.experiments.metrics import RunMetrics, SettleWatch, summarize
from slq_mpc.experiments.scenarios import Experiment
from slq_mpc.models.if1 import If1Params, if1_robot
from slq_mpc.models.robot import MobileManipulator, load_robot
from slq_mpc.mpc.control import Controller, ControllerSettings
from slq_mpc.mpc.planning import Planner, PlannerSettings
from slq_mpc.sim.config import SimConfig
from slq_mpc.sim.simulation import Simulation


def run_closed_loop(exp: Experiment, sim_config=None, planner_settings=None,
                    controller_settings=None, replan_period_s: float = 0.02,
                    params: If1Params | MobileManipulator | None = None,
                    planner_uses_estimate: bool = True) -> tuple[RunMetrics, dict]:
    """Planner + controller + PyBullet simulation in simulated time (no ROS).

    The planner replans every ``replan_period_s`` from the latest pose estimate; the
    controller runs at 250 Hz on the simulated sensor streams (the planner reads the
    controller's fused estimate when ``planner_uses_estimate``). Returns the metrics and
    a log (times, truth poses, end-effector positions, replan count, iterations, the sim
    time the base first settled or None); the run ends 5 s after the base settles.
    ``params``: the robot (default: the experiment's).
    """
    robot = if1_robot(params) if params is not None else load_robot(exp.robot)
    cfg = sim_config or SimConfig()
    cfg = replace(cfg, initial_state=tuple(exp.x0), seed=exp.seed)
    planner = Planner(robot, planner_settings or PlannerSettings())
    ctrl = Controller(robot.base, robot.qd_max, controller_settings or ControllerSettings())
    n_ctrl = cfg.decimation('joint_state_rate_hz')
    n_replan = max(1, int(round(replan_period_s * cfg.physics_rate_hz)))
    log = {'t': [], 'pose': [], 'ee': [], 'iterations': [], 'replans': 0, 'stops': 0}
    goal_sent, done = False, False
    watch = SettleWatch(exp.waypoints[-1])
    with Simulation(robot, cfg) as sim:
        while sim.t < exp.timeout_s and not done:
            ev = sim.step()
            k = sim.world.step_count
            t = sim.t
            if ev.pose:
                ctrl.on_base_pose(t, *sim.last_estimate)
                est = ctrl.estimator.pose if planner_uses_estimate else sim.last_estimate
                planner.set_state(t, np.concatenate([est, sim.world.joint_states()[0]]))
            if ev.joint_states:
                ctrl.on_joints(t, sim.world.joint_states()[0])
            if k % n_replan == 0 and sim.last_estimate is not None:
                if not goal_sent:
                    planner.set_goal_path(t, exp.waypoints)
                    goal_sent = True
                res = planner.replan(t)
                if res is not None and planner.plan is not None:
                    ctrl.set_plan(planner.plan)
                    log['replans'] += 1
                    log['iterations'].append(res.n_iterations)
            if k % n_ctrl == 0:
                cmd = ctrl.step(t, n_ctrl * cfg.dt)
                log['stops'] += (not cmd.ok) and goal_sent
                sim.world.set_base_command(cmd.wheels)
                sim.world.set_arm_command(cmd.joints)
            if ev.ground_truth:
                tr = sim.world.truth()
                log['t'].append(t)
                log['pose'].append(np.array(tr.x[:3], float))
                log['ee'].append(np.array(tr.ee, float))
                done = watch.update(t, log['pose'][-1])
    log['settled_at'] = watch.settled_at
    ts = np.array(log['t'])
    metrics = summarize(exp.waypoints[-1], ts, np.array(log['pose']), ts, np.array(log['ee']),
                        exp.ee_hold)
    return metrics, log
