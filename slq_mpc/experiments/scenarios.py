"""The paper's IF1 experiments A, B, C (Sec. IV-C) as set-ups, ROS-free.

* A: rotate the base about 90 deg on the spot while holding the end-effector position;
* B: reposition the base by 1.5-3.0 m (drawn from the seed) while holding it;
* C: a V-shaped base motion through two waypoints while holding it;
* R: an evaluation set no tuning has seen (seeds >= 1000): a random reachable goal 1-2.5 m
  ahead with a lateral offset up to 1 m and a heading change up to 60 deg, end effector held.

For another robot of ``config/robots`` (:func:`robot_experiment`), A, B and C are scaled by
its *reach* ``r``, the horizontal distance from the arm mount to the end effector at the
home posture; it starts at home at the origin with its end effector held where it starts:
A rotates the base by 90 deg, B drives it forward by ``(0.5 .. 1.0) r`` (from the seed), C
goes through ``(0.5 r, 0.2 r)`` to ``(r, 0)``. The hold point is checked to be reachable
(inverse kinematics within the joint limits) from base poses along the motion.

The end effector starts at ``EE_HEIGHT_M`` above ground at a hold point chosen so that it
stays within the arm's reach along the whole motion; the start arm pose comes from a small
inverse-kinematics solve.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from slq_mpc.errors import ConfigError
from slq_mpc.models.if1 import If1Params, ee_position
from slq_mpc.models.robot import MobileManipulator, load_robot

EE_HEIGHT_M = 1.8
EXPERIMENTS = ('A', 'B', 'C', 'R')
R_FIRST_SEED = 1000      #: experiment R draws its goals from seeds >= this
R_MAX_DRAWS = 50         #: goals drawn per seed until one is reachable
R_MAX_LATERAL_M = 1.0
R_MAX_HEADING_RAD = np.pi / 3
R_DISTANCE_M = (1.0, 2.5)
HOLD_SIDE_M = 1.0        #: the hold point lies this far left of the mount's straight path
IK_TOLERANCE_M = 1e-4
PATH_CHECKS = 5          #: base poses checked along each leg of a scaled motion


@dataclass(frozen=True)
class Experiment:
    """One run's set-up: start state x0 (nx,), base waypoints (K, 3) [x, y, yaw] in the world
    frame, the end-effector hold point (3,) [m], and a time limit [s] (simulated)."""

    name: str
    seed: int
    x0: np.ndarray
    waypoints: np.ndarray
    ee_hold: np.ndarray
    timeout_s: float
    description: str
    robot: str = 'if1'      #: robot name in config/robots (or robot YAML path)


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
    if err > IK_TOLERANCE_M:
        raise ConfigError(f'end-effector target {target} unreachable from base {base} '
                          f'(residual {err:.3g} m)')
    return q


def experiment(name: str, seed: int = 0, params: If1Params | None = None,
               robot: str = 'if1') -> Experiment:
    """The set-up of experiment ``name`` (A, B, C or R) for run ``seed``: the paper's for the
    IF1, :func:`robot_experiment` for another ``robot``."""
    if robot != 'if1':
        return replace(robot_experiment(load_robot(robot), name, seed), robot=robot)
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
    elif name == 'R':
        return random_goal(params, seed)
    else:
        raise ConfigError(f'unknown experiment {name!r}; choose one of {EXPERIMENTS}')
    q0 = arm_ik(params, base0, ee, q_guess)
    return Experiment(name, seed, np.concatenate([base0, q0]), wps, ee, timeout, desc)


def mount_point(params: If1Params, base: np.ndarray) -> np.ndarray:
    """The arm mount's planar position (2,) [m, world] for the base pose (x, y, yaw)."""
    c, s = np.cos(base[2]), np.sin(base[2])
    mx, my = float(params.mount_xyz[0]), float(params.mount_xyz[1])
    return np.array([base[0] + c * mx - s * my, base[1] + s * mx + c * my])


def random_goal(params: If1Params, seed: int) -> Experiment:
    """Experiment R for ``seed`` (>= :data:`R_FIRST_SEED`): goals drawn until the hold point
    is reachable from the start, the goal and the pose half-way between them."""
    if seed < R_FIRST_SEED:
        raise ConfigError(f'experiment R takes seeds >= {R_FIRST_SEED} (seeds below are the '
                          f'tuning set), got {seed}')
    rng = np.random.default_rng(seed)
    base0 = np.zeros(3)
    for _ in range(R_MAX_DRAWS):
        goal = np.array([rng.uniform(*R_DISTANCE_M),
                         rng.uniform(-R_MAX_LATERAL_M, R_MAX_LATERAL_M),
                         rng.uniform(-R_MAX_HEADING_RAD, R_MAX_HEADING_RAD)])
        m0, m1 = mount_point(params, base0), mount_point(params, goal)
        along = (m1 - m0) / max(1e-9, float(np.linalg.norm(m1 - m0)))
        hold = np.array([*(0.5 * (m0 + m1) + HOLD_SIDE_M * np.array([-along[1], along[0]])),
                         EE_HEIGHT_M])
        q0 = _reachable(params, (base0, 0.5 * (base0 + goal), goal), hold)
        if q0 is not None:
            desc = (f'goal ({goal[0]:.2f} m, {goal[1]:+.2f} m, {np.degrees(goal[2]):+.0f} deg), '
                    'end effector held')
            return Experiment('R', seed, np.concatenate([base0, q0]), goal[None, :], hold,
                              60.0 + 30.0 * float(np.hypot(goal[0], goal[1])), desc)
    raise ConfigError(f'experiment R, seed {seed}: no reachable goal in {R_MAX_DRAWS} draws')


def _reachable(params: If1Params, bases, hold: np.ndarray) -> np.ndarray | None:
    """Joint angles at the first of ``bases`` placing tool0 at ``hold``, or None when any of
    ``bases`` cannot reach it."""
    qs = []
    for base in bases:
        rel = hold[:2] - mount_point(params, base)
        guess = np.array([np.arctan2(rel[1], rel[0]) - base[2], 0.3, -0.3, 0.0, 0.8, 0.0])
        try:
            qs.append(arm_ik(params, base, hold, guess))
        except ConfigError:
            return None
    return qs[0]


# ------------------------------------------------------------------ other robots
def reach_m(robot: MobileManipulator) -> float:
    """Horizontal mount -> end-effector distance at the home posture [m]."""
    x = robot.home_state()
    mount = robot.mount.xyz[:2]     # base_link frame = world at the origin, yaw 0
    return float(np.hypot(*(robot.ee_position(x)[:2] - mount)))


def robot_ik(robot: MobileManipulator, base: np.ndarray, target: np.ndarray,
             q_guess: np.ndarray) -> np.ndarray | None:
    """Joint positions (n,) placing ee_link at ``target`` (world, m) from the base pose
    (x, y, yaw), regularised towards ``q_guess``; None if out of reach."""
    lb, ub = robot.q_lower, robot.q_upper
    lo = np.where(np.isfinite(lb), lb + 1e-6, -10.0)
    hi = np.where(np.isfinite(ub), ub - 1e-6, 10.0)

    def res(q):
        x = np.concatenate([base, q])
        return np.concatenate([(robot.ee_position(x) - target) * 10.0, 0.01 * (q - q_guess)])

    q = least_squares(res, np.clip(q_guess, lo, hi), bounds=(lo, hi), xtol=1e-12,
                      ftol=1e-12, gtol=1e-12).x
    err = np.linalg.norm(robot.ee_position(np.concatenate([base, q])) - target)
    return q if err <= IK_TOLERANCE_M else None


def check_reachable(robot: MobileManipulator, x0: np.ndarray, waypoints: np.ndarray,
                    hold: np.ndarray, name: str) -> None:
    """ConfigError unless ``hold`` is reachable along the straight legs from x0's base
    through ``waypoints`` (each leg checked at PATH_CHECKS poses, IK continued)."""
    q, start = x0[3:].copy(), x0[:3].copy()
    for wp in waypoints:
        for s in np.linspace(0.0, 1.0, PATH_CHECKS + 1)[1:]:
            base = start + s * (wp - start)
            q = robot_ik(robot, base, hold, q)
            if q is None:
                raise ConfigError(f'experiment {name} for robot {robot.name!r}: the held end '
                                  f'effector {np.round(hold, 3).tolist()} is out of reach '
                                  f'from base pose {np.round(base, 3).tolist()}')
        start = wp


def robot_experiment(robot: MobileManipulator, name: str, seed: int = 0):
    """The set-up of experiment ``name`` (A, B or C) for ``robot`` and run ``seed``."""
    r = reach_m(robot)
    x0 = robot.home_state()
    hold = robot.ee_position(x0)
    if name == 'A':
        wps = np.array([[0.0, 0.0, np.pi / 2]])
        desc = 'rotate the base by 90 deg on the spot, end effector held'
    elif name == 'B':
        dist = float(np.random.default_rng(seed).uniform(0.5, 1.0)) * r
        wps = np.array([[dist, 0.0, 0.0]])
        desc = f'reposition the base by {dist:.2f} m, end effector held'
    elif name == 'C':
        wps = np.array([[0.5 * r, 0.2 * r, 0.0], [r, 0.0, 0.0]])
        desc = 'V-shaped base motion through two waypoints, end effector held'
    else:
        raise ConfigError(f'experiment {name!r} is defined for the IF1 only; robot '
                          f'{robot.name!r} has A, B and C')
    check_reachable(robot, x0, wps, hold, name)
    timeout = 60.0 + 30.0 * float(np.hypot(*wps[-1, :2])) + (60.0 if name == 'A' else 0.0)
    return Experiment(name, seed, x0, wps, hold, timeout, desc, robot=robot.name)
