"""Receding-horizon planner core (outer loop, Sec. II-C / IV-C), ROS-free, clock-free.

The caller passes time in; nothing here reads a clock or imports rclpy, so the
same object runs in the planner node and in the bag regression tool and is
deterministic for the same inputs.

Per :meth:`Planner.replan` at time ``t``:

* the problem is the robot's (:meth:`slq_mpc.models.robot.MobileManipulator.problem`) with the
  configured ``ee_mode`` (``hold``: the end effector keeps the world position it
  had when the goal arrived, as in the paper's experiments A-C; ``free``: no
  end-effector constraint) and weights (the robot's by default);
* the horizon has a fixed length ``horizon_s``: ``[t, t + horizon_s]``;
* the first solve after a new goal starts from the zero policy with up to
  ``max_iterations_initial`` iterations; later solves are warm-started from the
  previous plan (``plan.shifted(t, t + horizon_s)``) with up to
  ``max_iterations_warm``;
* goal path (e.g. experiment C's V-shaped motion): the active waypoint is the
  goal state; when the base reference point is within ``waypoint_tolerance_m``
  of an active waypoint that is not the last, the planner advances to the next
  one (position only; every waypoint's yaw is its terminal heading while active).
  The end-effector hold point is kept across waypoints;
* headings are continuous: the measured yaw is unwrapped to the branch of the
  previous state, each goal yaw to the branch nearest the heading before it.

A result is *accepted* (becomes :attr:`Planner.plan`) unless the solver reports
a rank deficiency or a numerical error; the previous plan is then kept.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slq_mpc.config import load_yaml
from slq_mpc.core.errors import PolicyError
from slq_mpc.core.policy import Policy
from slq_mpc.core.slq import SlqSettings, SlqSolver, SolveResult, Status
from slq_mpc.errors import ConfigError
from slq_mpc.models.if1 import If1Params, if1_robot
from slq_mpc.models.robot import MobileManipulator
from slq_mpc.models.planar import unwrap_heading
from slq_mpc.settings import setting, validate

EE_MODES = ('hold', 'free')
EE_FORMS = ('velocity', 'position')
ACCEPTED_STATUS = (Status.CONVERGED, Status.MAX_ITERATIONS, Status.LINE_SEARCH_FAILED)


class GoalError(ConfigError):
    """A goal (pose or path) the planner cannot accept; the message says why."""


def solver_settings(section: str) -> SlqSettings:
    """The SLQ settings of ``section`` of config/solver.yaml (ConfigError if it has none)."""
    presets = load_yaml('solver')
    if section not in presets:
        raise ConfigError(f'config/solver.yaml has no section {section!r}; sections: '
                          f'{", ".join(presets)}')
    return SlqSettings.from_dict(presets[section])


@dataclass(frozen=True)
class PlannerSettings:
    """Receding-horizon planner settings (node ``planner``)."""

    horizon_s: float = setting(15.0, 'fixed horizon length', 's', 0.5, 120.0)
    ee_mode: str = setting('hold', "end effector: 'hold' (keep its position at goal "
                           "arrival) or 'free'", choices=EE_MODES)
    ee_form: str = setting('velocity', 'end-effector constraint form: velocity (in g1, '
                           'v_ee = -k_ee (r_ee - r_hold)) or position (g2 = r_ee - r_hold, '
                           'by multipliers)', choices=EE_FORMS)
    R_diag: tuple = setting((), "input weights of eq. (5), one per input; empty: the "
                            "robot's", lo=1e-6, hi=1e6, kind='floats')
    Qf_diag: tuple = setting((), "terminal weights of eq. (5), one per state; empty: the "
                             "robot's", lo=0.0, hi=1e6, kind='floats')
    ee_hold_gain: float = setting(-1.0, "end-effector hold gain k_ee; -1: the robot's",
                                  '1/s', -1.0, 100.0)
    docking_weight: float = setting(
        -1.0, 'weight w of the terminal docking term w (sqrt(|e|^2 + eps^2) - eps) on the '
        "final base position error; 0: the paper's quadratic terminal cost; -1: the robot's",
        '1/m', -1.0, 1e4)
    docking_tolerance_m: float = setting(
        0.005, 'once the base is this close to the final waypoint (and within '
        'docking_yaw_tolerance_rad) the docking term is off until the next goal (0: never)',
        'm', 0.0, 10.0)
    docking_yaw_tolerance_rad: float = setting(0.01, 'heading tolerance of that test', 'rad',
                                               0.0, 3.2)
    max_iterations_initial: int = setting(8, 'SLQ iterations after a new goal', '', 1, 100)
    max_iterations_warm: int = setting(3, 'SLQ iterations when warm-started', '', 1, 100)
    waypoint_tolerance_m: float = setting(0.15, 'goal path: advance when the base is this '
                                          'close to the active waypoint', 'm', 0.001, 10.0)
    state_timeout_s: float = setting(0.5, 'no replanning with an older state', 's', 0.01,
                                     10.0)
    max_goal_distance_m: float = setting(20.0, 'goals farther than this from the base are '
                                         'rejected; no plan while the active waypoint is '
                                         'farther', 'm', 0.01, 1e4)
    solver_section: str = setting('receding_horizon', 'section of config/solver.yaml with '
                                  'the SLQ settings')

    def __post_init__(self):
        validate(self)

    def check_sizes(self, robot: MobileManipulator) -> None:
        """ConfigError unless the weights fit ``robot`` (nx entries each, or none)."""
        for nm in ('R_diag', 'Qf_diag'):
            v = getattr(self, nm)
            if v and len(v) != robot.nx:
                raise ConfigError(f'{nm} must have {robot.nx} entries for robot '
                                  f'{robot.name!r} (or none), got {len(v)}')


def robot_defaults(robot: If1Params | MobileManipulator) -> dict:
    """The planner parameters whose defaults come from the robot (weights, gains, horizon)."""
    return if1_robot(robot).planner_defaults()


class Planner:
    """Receding-horizon Constrained SLQ planner (not thread-safe: use from one thread).

    Inputs: :meth:`set_state`, :meth:`set_goal_pose` / :meth:`set_goal_path`;
    output: :meth:`replan` -> the solve result (None when it cannot plan, with
    :attr:`skip_reason`); :attr:`plan` is the last accepted policy.
    """

    def __init__(self, robot: MobileManipulator | If1Params,
                 settings: PlannerSettings = PlannerSettings()):
        self.robot = if1_robot(robot)
        settings.check_sizes(self.robot)
        self.settings = settings
        self._build()
        self.plan: Policy | None = None
        self.last_result: SolveResult | None = None
        self.skip_reason = 'no state'
        self.state: np.ndarray | None = None        # (nx,) continuous heading
        self.t_state: float | None = None
        self.waypoints: np.ndarray | None = None    # (M, 3) x, y, unwrapped yaw
        self.active = 0
        self.ee_hold: np.ndarray | None = None      # (3,) world [m]
        self._cold = True
        self.goal_time: float | None = None
        self.goal_reached = False   # within docking_tolerance_m of the final waypoint once
        self.n_solves = 0

    @staticmethod
    def from_config(settings: PlannerSettings | None = None) -> 'Planner':
        """IF1 model from config/if1.yaml, settings :class:`PlannerSettings` (defaults)."""
        return Planner(if1_robot(), settings or PlannerSettings())

    def _build(self) -> None:
        s = self.settings
        weights = {}
        if s.R_diag:
            weights['R_diag'] = np.asarray(s.R_diag, float)
        if s.Qf_diag:
            weights['Qf_diag'] = np.asarray(s.Qf_diag, float)
        problem = self.robot.problem(ee_mode=s.ee_mode, ee_form=s.ee_form,
                                     weights=weights or None)
        self._set_solver_settings()
        # one solver (one compiled problem); its settings are swapped per solve
        self._solver = SlqSolver(problem, self._cold_settings)
        self.problem = problem

    def _set_solver_settings(self) -> None:
        s = self.settings
        solver = solver_settings(s.solver_section)
        self._cold_settings = solver.replace(max_iterations=s.max_iterations_initial)
        self._warm_settings = solver.replace(max_iterations=s.max_iterations_warm)

    def update_settings(self, settings: PlannerSettings) -> None:
        """Apply new settings; rebuilds the problem (compiled code) only when needed."""
        old = self.settings
        settings.check_sizes(self.robot)
        self.settings = settings
        rebuild = (old.ee_mode, old.ee_form, old.R_diag, old.Qf_diag) != (
            settings.ee_mode, settings.ee_form, settings.R_diag, settings.Qf_diag)
        if rebuild:
            self._build()
            self.plan, self._cold = None, True
        else:
            self._set_solver_settings()
        if old.ee_mode != settings.ee_mode and self.state is not None:
            self.ee_hold = self.robot.ee_position(self.state)

    # ------------------------------------------------------------------ inputs
    def set_state(self, t: float, x: np.ndarray) -> None:
        """Current state (nx,) [m, m, rad, joints] at ``t`` [s]; the yaw may be wrapped."""
        x = np.asarray(x, float).reshape(-1).copy()
        nx = self.robot.nx
        if x.shape != (nx,) or not np.all(np.isfinite(x)) or not math.isfinite(t):
            raise PolicyError(f'state must be {nx} finite values at a finite time')
        if self.state is not None:
            x[2] = unwrap_heading(self.state[2], x[2])
        self.state, self.t_state = x, float(t)

    def set_goal_pose(self, t: float, x: float, y: float, yaw: float) -> None:
        """A single goal pose (world frame) [m, m, rad]."""
        self.set_goal_path(t, np.array([[x, y, yaw]], float))

    def check_goal(self, waypoints: np.ndarray, base_xy: np.ndarray | None = None) -> str:
        """'' if the goal path (M, 3) [x, y, yaw] is acceptable, else the reason.

        Needs >= 1 finite waypoint, each within ``max_goal_distance_m`` of ``base_xy`` (2,)
        [m] (default: the current state; not checked without one).
        """
        try:
            wps = np.asarray(waypoints, float).reshape(-1, 3)
        except (TypeError, ValueError):
            return 'goal waypoints must be an (M, 3) array of [x, y, yaw]'
        if wps.shape[0] == 0:
            return 'goal path has no waypoints'
        if not np.all(np.isfinite(wps)):
            k = int(np.argmax(~np.all(np.isfinite(wps), axis=1)))
            return f'goal waypoint {k} contains NaN/Inf'
        if base_xy is None and self.state is not None:
            base_xy = self.state[:2]
        if base_xy is not None:
            d = np.hypot(wps[:, 0] - base_xy[0], wps[:, 1] - base_xy[1])
            k = int(np.argmax(d))
            if d[k] > self.settings.max_goal_distance_m:
                return (f'goal waypoint {k} is {d[k]:.1f} m from the base (> '
                        f'max_goal_distance_m={self.settings.max_goal_distance_m})')
        return ''

    def set_goal_path(self, t: float, waypoints: np.ndarray) -> None:
        """A goal path (M, 3) of [x, y, yaw] (world frame); replaces any previous goal.

        :class:`GoalError` (the previous goal stays) if :meth:`check_goal` rejects it.
        """
        why = self.check_goal(waypoints)
        if why:
            raise GoalError(f'goal rejected: {why}')
        wps = np.asarray(waypoints, float).reshape(-1, 3).copy()
        ref = self.state[2] if self.state is not None else 0.0
        for k in range(len(wps)):
            wps[k, 2] = unwrap_heading(ref, wps[k, 2])
            ref = wps[k, 2]
        self.waypoints, self.active = wps, 0
        # the hold point is the end-effector position at the first solve after this goal,
        # from the state that solve starts at (milliseconds after the goal arrived); so it is
        # reproducible from the recorded plan's x_nom[0] (bag regression)
        self.ee_hold = None
        self._cold = True
        self.goal_time = float(t)
        self.goal_reached = False

    def reset_time(self) -> None:
        """Forget every time-dependent value (the clock jumped backwards): the plan, the
        state and its time; the next solve is a cold start. The goal and hold point stay."""
        self.plan, self.state, self.t_state = None, None, None
        self._cold = True
        self.skip_reason = 'no state (clock reset)'

    def clear_goal(self) -> None:
        """Stop planning (the last plan stays in :attr:`plan`)."""
        self.waypoints, self.ee_hold = None, None

    @property
    def goal(self) -> np.ndarray | None:
        """Active waypoint (3,) [x, y, yaw] or None."""
        return None if self.waypoints is None else self.waypoints[self.active]

    # ------------------------------------------------------------------ solve
    def goal_state(self) -> np.ndarray:
        """x_goal (nx,): the active waypoint, arm joints at their current values (Qf = 0)."""
        xg = self.state.copy()
        xg[:3] = self.waypoints[self.active]
        return xg

    def parameters(self) -> np.ndarray:
        """The problem's parameter vector for the current goal and hold point."""
        ee = self.ee_hold if self.settings.ee_mode == 'hold' else None
        w = self.settings.docking_weight
        w = self.robot.docking_weight if w < 0 else w
        if self.goal_reached:
            w = 0.0
        k_ee = self.settings.ee_hold_gain
        return self.robot.parameters(self.goal_state(), ee, k_ee=None if k_ee < 0 else k_ee,
                                     docking=(w, self.robot.docking_eps_m))

    def _advance_waypoint(self) -> bool:
        if self.active >= len(self.waypoints) - 1:
            return False
        d = float(np.hypot(*(self.state[:2] - self.waypoints[self.active, :2])))
        if d <= self.settings.waypoint_tolerance_m:
            self.active += 1
            return True
        return False

    def replan(self, t: float) -> SolveResult | None:
        """Solve over ``[t, t + horizon_s]`` from the latest state; None if it cannot."""
        s = self.settings
        if self.state is None:
            self.skip_reason = 'no state'
            return None
        if t - self.t_state > s.state_timeout_s:
            self.skip_reason = f'state is {t - self.t_state:.3f} s old'
            return None
        if self.waypoints is None:
            self.skip_reason = 'no goal'
            return None
        gap = float(np.hypot(*(self.state[:2] - self.waypoints[self.active, :2])))
        if gap > s.max_goal_distance_m:
            self.skip_reason = (f'active waypoint is {gap:.1f} m from the base (> '
                                f'max_goal_distance_m={s.max_goal_distance_m})')
            return None
        if self.ee_hold is None:
            self.ee_hold = self.robot.ee_position(self.state)
        while self._advance_waypoint():
            pass
        if self.active == len(self.waypoints) - 1 and not self.goal_reached:
            err = self.state[:3] - self.waypoints[-1]
            self.goal_reached = bool(np.hypot(err[0], err[1]) < s.docking_tolerance_m
                                     and abs(err[2]) < s.docking_yaw_tolerance_rad)
        init = None
        warm = not self._cold and self.plan is not None and self.plan.t_end > t
        if warm:
            init = self.plan.shifted(t, t + s.horizon_s)
        self._solver.settings = self._warm_settings if warm else self._cold_settings
        res = self._solver.solve(self.state, t, s.horizon_s, p=self.parameters(), init_policy=init)
        self.n_solves += 1
        self.last_result = res
        if res.status in ACCEPTED_STATUS:
            self.plan = res.policy
            self._cold = False
            self.skip_reason = ''
        else:
            self.skip_reason = f'solve rejected: {res.status.value}: {res.reason}'
        return res
