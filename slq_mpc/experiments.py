"""The paper's IF1 experiments A, B, C (Sec. IV-C) and their metrics, ROS-free.

* A: rotate the base about 90 deg on the spot while holding the end-effector position;
* B: reposition the base by 1.5-3.0 m (drawn from the seed) while holding it;
* C: a V-shaped base motion through two waypoints while holding it.

The end effector starts at ``EE_HEIGHT_M`` above ground at a hold point chosen so that it
stays within the arm's reach along the whole motion; the start arm pose comes from a small
inverse-kinematics solve. :func:`summarize` turns ground-truth samples into the metrics the
demo reports, and :func:`run_closed_loop` runs planner + controller + the PyBullet
simulation in simulated time in one process (deterministic; used by tests and for tuning;
the demo runs the same pieces as separate ROS 2 nodes).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from slq_mpc.models.if1 import If1Params, ee_position

EE_HEIGHT_M = 1.8
EXPERIMENTS = ('A', 'B', 'C')


@dataclass(frozen=True)
class Experiment:
    """One run's set-up: start state x0 (9,), base waypoints (K, 3) [x, y, yaw] in the world
    frame, the end-effector hold point (3,) [m], and a time limit [s] (simulated)."""

    name: str
    seed: int
    x0: np.ndarray
    waypoints: np.ndarray
    ee_hold: np.ndarray
    timeout_s: float
    description: str


def arm_ik(params: If1Params, base: np.ndarray, target: np.ndarray,
           q_guess: np.ndarray) -> np.ndarray:
    """Joint angles (6,) placing tool0 at ``target`` (world, m) for the base pose
    ``base`` = (x, y, yaw); regularised towards ``q_guess`` and away from q5 = 0."""
    lb, ub = params.x_lb[3:], params.x_ub[3:]

    def res(q):
        x = np.concatenate([base, q])
        return np.concatenate([(ee_position(params, x) - target) * 10.0,
                               0.05 * (q - q_guess)])

    sol = least_squares(res, np.clip(q_guess, lb + 1e-3, ub - 1e-3), bounds=(lb, ub),
                        xtol=1e-12, ftol=1e-12, gtol=1e-12)
    q = sol.x
    err = np.linalg.norm(ee_position(params, np.concatenate([base, q])) - target)
    if err > 1e-4:
        raise ValueError(f'end-effector target {target} unreachable from base {base} '
                         f'(residual {err:.3g} m)')
    return q


def experiment(name: str, seed: int = 0, params: If1Params | None = None) -> Experiment:
    """The set-up of experiment ``name`` (A, B or C) for run ``seed``."""
    params = params or If1Params.from_config()
    base0 = np.zeros(3)
    q_guess = np.array([0.0, 0.3, -0.3, 0.0, 0.8, 0.0])
    mount_x = float(params.mount_xyz[0])
    if name == 'A':
        ee = np.array([1.9, 0.0, EE_HEIGHT_M])
        wps = np.array([[0.0, 0.0, np.pi / 2]])
        timeout, desc = 150.0, 'rotate the base by 90 deg on the spot, end effector held'
    elif name == 'B':
        dist = float(np.random.default_rng(seed).uniform(1.5, 3.0))
        # axis 1 travels from mount_x to dist + mount_x: hold beside the middle of that path
        ee = np.array([0.5 * dist + mount_x, 1.0, EE_HEIGHT_M])
        q_guess = np.array([np.arctan2(1.0, 0.5 * dist), 0.3, -0.3, 0.0, 0.8, 0.0])
        wps = np.array([[dist, 0.0, 0.0]])
        timeout = 60.0 + 30.0 * dist
        desc = f'reposition the base by {dist:.2f} m, end effector held'
    elif name == 'C':
        ee = np.array([1.0 + mount_x, 1.5, EE_HEIGHT_M])
        q_guess = np.array([np.arctan2(1.5, 1.0), 0.3, -0.3, 0.0, 0.8, 0.0])
        wps = np.array([[1.0, 0.4, 0.0], [2.0, 0.0, 0.0]])
        timeout, desc = 150.0, 'V-shaped base motion through two waypoints, end effector held'
    else:
        raise ValueError(f'unknown experiment {name!r}; choose one of {EXPERIMENTS}')
    q0 = arm_ik(params, base0, ee, q_guess)
    return Experiment(name, seed, np.concatenate([base0, q0]), wps, ee, timeout, desc)


# ------------------------------------------------------------------------------ metrics
@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one closed-loop run, from ground truth (Total-Station-like)."""

    final_position_error_m: float
    final_heading_error_rad: float
    ee_minmax_mm: tuple            #: (x, y, z) max - min of the end-effector position [mm]
    ee_std_mm: tuple               #: (x, y, z) standard deviation [mm]
    ee_max_deviation_mm: float     #: largest distance from the hold point [mm]
    duration_s: float

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def summarize(goal: np.ndarray, base_t: np.ndarray, base_pose: np.ndarray, ee_t: np.ndarray,
              ee_pos: np.ndarray, ee_hold: np.ndarray) -> RunMetrics:
    """Metrics from ground-truth base poses (N, 3) and end-effector positions (M, 3)."""
    if len(base_pose) == 0 or len(ee_pos) == 0:
        raise ValueError('no ground-truth samples to summarize')
    final = base_pose[-1]
    pos_err = float(np.hypot(final[0] - goal[0], final[1] - goal[1]))
    yaw_err = float(abs(wrap(final[2] - goal[2])))
    mm = 1e3 * (ee_pos.max(0) - ee_pos.min(0))
    sd = 1e3 * ee_pos.std(0)
    dev = 1e3 * float(np.max(np.linalg.norm(ee_pos - ee_hold, axis=1)))
    dur = float(max(base_t[-1] - base_t[0], ee_t[-1] - ee_t[0]))
    return RunMetrics(pos_err, yaw_err, tuple(float(v) for v in mm),
                      tuple(float(v) for v in sd), dev, dur)


def settled(t: float, pose: np.ndarray, goal: np.ndarray, since: float | None,
            pos_tol: float = 0.005, yaw_tol: float = 0.01, hold_s: float = 2.0):
    """Track when the base has stayed within tolerance of the final goal; returns
    (done, since)."""
    ok = np.hypot(pose[0] - goal[0], pose[1] - goal[1]) < pos_tol and \
        abs(wrap(pose[2] - goal[2])) < yaw_tol
    if not ok:
        return False, None
    since = t if since is None else since
    return t - since >= hold_s, since


# ------------------------------------------------------------------- in-process closed loop
def run_closed_loop(exp: Experiment, sim_config=None, planner_settings=None,
                    controller_settings=None, replan_period_s: float = 0.02,
                    params: If1Params | None = None,
                    planner_uses_estimate: bool = True) -> tuple[RunMetrics, dict]:
    """Planner + controller + PyBullet simulation in simulated time (no ROS).

    The planner replans every ``replan_period_s`` from the latest pose estimate; the
    controller runs at 250 Hz on the simulated sensor streams (the planner reads the
    controller's fused estimate when ``planner_uses_estimate``). Returns the metrics and
    a log (times, truth poses, end-effector positions, replan count, iterations).
    """
    from slq_mpc.control import Controller, ControllerSettings
    from slq_mpc.planning import Planner
    from slq_mpc.sim.world import SimConfig, Simulation

    params = params or If1Params.from_config()
    cfg = sim_config or SimConfig.from_config()
    cfg = replace(cfg, initial_state=tuple(exp.x0), seed=exp.seed)
    planner = (Planner(params, planner_settings) if planner_settings is not None
               else Planner.from_config())
    ctrl = Controller(controller_settings or ControllerSettings(half_gauge_m=params.b))
    n_ctrl = cfg.decimation('joint_state_rate_hz')
    n_replan = max(1, int(round(replan_period_s * cfg.physics_rate_hz)))
    log = {'t': [], 'pose': [], 'ee': [], 'iterations': [], 'replans': 0, 'stops': 0}
    goal_sent, since, done = False, None, False
    with Simulation(params, cfg) as sim:
        while sim.t < exp.timeout_s and not done:
            ev = sim.step()
            k = sim.world.step_count
            t = sim.t
            if ev.odom:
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
                cmd = ctrl.step(t)
                log['stops'] += (not cmd.ok) and goal_sent
                sim.world.set_track_command(*cmd.tracks)
                sim.world.set_arm_command(cmd.joints)
            if ev.ground_truth:
                tr = sim.world.truth()
                log['t'].append(t)
                log['pose'].append(np.array(tr.x[:3], float))
                log['ee'].append(np.array(tr.ee, float))
                done, since = settled(t, log['pose'][-1], exp.waypoints[-1], since)
    ts = np.array(log['t'])
    metrics = summarize(exp.waypoints[-1], ts, np.array(log['pose']), ts, np.array(log['ee']),
                        exp.ee_hold)
    return metrics, log
