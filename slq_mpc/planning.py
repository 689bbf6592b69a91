"""Receding-horizon planner core for IF1 (outer loop, Sec. II-C / IV-C), ROS-free, clock-free.

The caller passes time in; nothing here reads a clock or imports rclpy, so the
same object runs in the planner node and in the bag regression tool and is
deterministic for the same inputs.

Per :meth:`Planner.replan` at time ``t``:

* the problem is the IF1 factory's (``slq_mpc.models.if1.if1_problem``) with the
  configured ``ee_mode`` (``hold``: the end effector keeps the world position it
  had when the goal arrived, as in the paper's experiments A-C; ``free``: no
  end-effector constraint) and weights (paper Sec. IV-C by default, from
  ``config/if1.yaml``);
* the horizon has a fixed length ``horizon_s`` (15 s): ``[t, t + horizon_s]``;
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
from dataclasses import dataclass, field

import numpy as np

from slq_mpc.core.policy import Policy
from slq_mpc.core.slq import SlqSettings, SlqSolver, SolveResult, Status
from slq_mpc.models.if1 import (NX, If1Params, ee_position, if1_parameters, if1_problem,
                                unwrap_heading)

EE_MODES = ('hold', 'free')
ACCEPTED_STATUS = (Status.CONVERGED, Status.MAX_ITERATIONS, Status.LINE_SEARCH_FAILED)


@dataclass(frozen=True)
class PlannerSettings:
    """Planner settings (``config/planner.yaml``, node ``planner``).

    horizon_s: fixed horizon length [s];  ee_mode: 'hold' | 'free';  ee_form: 'velocity' |
    'position' (end-effector constraint form, see if1_problem)
    R_diag, Qf_diag: (9,) weights of eq. (5), None -> config/if1.yaml (paper Sec. IV-C)
    k_ee: end-effector hold gain [1/s], None -> config/if1.yaml
    docking_weight: weight of the terminal docking term [1/m] (0: the paper's cost),
        None -> config/if1.yaml
    docking_tolerance_m, docking_yaw_tolerance_rad: once the base is this close to the final
        waypoint in position [m] and heading [rad], the goal counts as reached and the
        docking term is switched off until the next goal, so estimate noise of a few mm does
        not start new parking manoeuvres (0: never)
    max_iterations_initial / max_iterations_warm: SLQ iteration caps (cold / warm start)
    waypoint_tolerance_m: goal-path advance radius [m]
    state_timeout_s: no replanning with a state older than this [s]
    max_goal_distance_m: goals (every waypoint) farther than this from the base are rejected,
        and no plan is made while the active waypoint is farther (e.g. after a pose jump) [m]
    solver: other SLQ settings (max_iterations is overridden per solve)
    """

    horizon_s: float = 15.0
    ee_mode: str = 'hold'
    ee_form: str = 'velocity'
    R_diag: tuple[float, ...] | None = None
    Qf_diag: tuple[float, ...] | None = None
    k_ee: float | None = None
    docking_weight: float | None = None
    docking_tolerance_m: float = 0.005
    docking_yaw_tolerance_rad: float = 0.01
    max_iterations_initial: int = 8
    max_iterations_warm: int = 3
    waypoint_tolerance_m: float = 0.15
    state_timeout_s: float = 0.5
    max_goal_distance_m: float = 20.0
    solver: SlqSettings = field(default_factory=SlqSettings)

    def __post_init__(self):
        if not (self.horizon_s > 0 and math.isfinite(self.horizon_s)):
            raise ValueError(f'horizon_s must be > 0, got {self.horizon_s}')
        if self.ee_mode not in EE_MODES:
            raise ValueError(f'ee_mode must be one of {EE_MODES}, got {self.ee_mode!r}')
        if self.max_iterations_initial < 1 or self.max_iterations_warm < 1:
            raise ValueError('max_iterations_initial and max_iterations_warm must be >= 1')
        for nm in ('R_diag', 'Qf_diag'):
            v = getattr(self, nm)
            if v is not None and len(v) != NX:
                raise ValueError(f'{nm} must have {NX} entries, got {len(v)}')
        if self.docking_weight is not None and not (
                self.docking_weight >= 0 and math.isfinite(self.docking_weight)):
            raise ValueError(f'docking_weight must be >= 0, got {self.docking_weight}')
        if not (self.docking_tolerance_m >= 0 and math.isfinite(self.docking_tolerance_m)):
            raise ValueError(f'docking_tolerance_m must be >= 0, got '
                             f'{self.docking_tolerance_m}')
        if not self.waypoint_tolerance_m > 0:
            raise ValueError('waypoint_tolerance_m must be > 0')
        if not (self.max_goal_distance_m > 0 and math.isfinite(self.max_goal_distance_m)):
            raise ValueError(f'max_goal_distance_m must be finite and > 0, '
                             f'got {self.max_goal_distance_m}')

    @staticmethod
    def from_params(v: dict) -> 'PlannerSettings':
        """From a flat dict of planner node parameters (config/planner.yaml names).

        The SLQ settings are the ``solver_section`` (default ``receding_horizon``) of
        config/solver.yaml; ``SlqSettings()`` defaults if that file or section is missing.
        """
        section = str(v.get('solver_section', 'receding_horizon'))
        try:
            solver = SlqSettings.from_config('solver', section=section)
        except FileNotFoundError:
            solver = SlqSettings()
        except KeyError as exc:
            raise ValueError(f'config/solver.yaml has no section {section!r}') from exc
        R, Qf = v.get('R_diag'), v.get('Qf_diag')
        k_ee = v.get('ee_hold_gain')
        dock = v.get('docking_weight')
        return PlannerSettings(
            horizon_s=float(v.get('horizon_s', 15.0)),
            ee_mode=str(v.get('ee_mode', 'hold')),
            ee_form=str(v.get('ee_form', 'velocity')),
            R_diag=None if R is None or len(R) == 0 else tuple(float(a) for a in R),
            Qf_diag=None if Qf is None or len(Qf) == 0 else tuple(float(a) for a in Qf),
            k_ee=None if k_ee is None or k_ee < 0 else float(k_ee),
            docking_weight=None if dock is None or dock < 0 else float(dock),
            docking_tolerance_m=float(v.get('docking_tolerance_m', 0.005)),
            docking_yaw_tolerance_rad=float(v.get('docking_yaw_tolerance_rad', 0.01)),
            max_iterations_initial=int(v.get('max_iterations_initial', 8)),
            max_iterations_warm=int(v.get('max_iterations_warm', 3)),
            waypoint_tolerance_m=float(v.get('waypoint_tolerance_m', 0.15)),
            state_timeout_s=float(v.get('state_timeout_s', 0.5)),
            max_goal_distance_m=float(v.get('max_goal_distance_m', 20.0)),
            solver=solver)


class Planner:
    """Receding-horizon Constrained SLQ planner (not thread-safe: use from one thread).

    Inputs: :meth:`set_state`, :meth:`set_goal_pose` / :meth:`set_goal_path`;
    output: :meth:`replan` -> the solve result (None when it cannot plan, with
    :attr:`skip_reason`); :attr:`plan` is the last accepted policy.
    """

    def __init__(self, params: If1Params, settings: PlannerSettings = PlannerSettings()):
        self.params = params
        self.settings = settings
        self._build()
        self.plan: Policy | None = None
        self.last_result: SolveResult | None = None
        self.skip_reason = 'no state'
        self.state: np.ndarray | None = None        # (9,) continuous heading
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
        """IF1 model from config/if1.yaml, settings from config/planner.yaml."""
        from slq_mpc.config import node_params
        if settings is None:
            settings = PlannerSettings.from_params(node_params('planner', 'planner'))
        return Planner(If1Params.from_config(), settings)

    def _build(self) -> None:
        s = self.settings
        weights = {}
        if s.R_diag is not None:
            weights['R_diag'] = np.asarray(s.R_diag, float)
        if s.Qf_diag is not None:
            weights['Qf_diag'] = np.asarray(s.Qf_diag, float)
        problem = if1_problem(self.params, ee_mode=s.ee_mode, ee_form=s.ee_form,
                              weights=weights or None)
        self._cold_settings = s.solver.replace(max_iterations=s.max_iterations_initial)
        self._warm_settings = s.solver.replace(max_iterations=s.max_iterations_warm)
        # one solver (one compiled problem); its settings are swapped per solve
        self._solver = SlqSolver(problem, self._cold_settings)
        self.problem = problem

    def update_settings(self, settings: PlannerSettings) -> None:
        """Apply new settings; rebuilds the problem (compiled code) only when needed."""
        old = self.settings
        self.settings = settings
        rebuild = (old.ee_mode, old.ee_form, old.R_diag, old.Qf_diag) != (
            settings.ee_mode, settings.ee_form, settings.R_diag, settings.Qf_diag)
        if rebuild:
            self._build()
            self.plan, self._cold = None, True
        else:
            self._cold_settings = settings.solver.replace(
                max_iterations=settings.max_iterations_initial)
            self._warm_settings = settings.solver.replace(
                max_iterations=settings.max_iterations_warm)
        if old.ee_mode != settings.ee_mode and self.state is not None:
            self.ee_hold = ee_position(self.params, self.state)

    # ------------------------------------------------------------------ inputs
    def set_state(self, t: float, x: np.ndarray) -> None:
        """Current state (9,) [m, m, rad, rad x6] at ``t`` [s]; the yaw may be wrapped."""
        x = np.asarray(x, float).reshape(-1).copy()
        if x.shape != (NX,) or not np.all(np.isfinite(x)) or not math.isfinite(t):
            raise ValueError(f'state must be {NX} finite values at a finite time')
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

        ``ValueError`` (the previous goal stays) if :meth:`check_goal` rejects it.
        """
        why = self.check_goal(waypoints)
        if why:
            raise ValueError(f'goal rejected: {why}')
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
        """x_goal (9,): the active waypoint, arm joints at their current values (Qf = 0)."""
        xg = self.state.copy()
        xg[:3] = self.waypoints[self.active]
        return xg

    def parameters(self) -> np.ndarray:
        """The problem's parameter vector for the current goal and hold point."""
        ee = self.ee_hold if self.settings.ee_mode == 'hold' else None
        w = self.settings.docking_weight
        w = self.params.docking_weight if w is None else w
        if self.goal_reached:
            w = 0.0
        return if1_parameters(self.goal_state(), ee, k_ee=self.settings.k_ee,
                              params=self.params, docking=(w, self.params.docking_eps_m))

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
            self.ee_hold = ee_position(self.params, self.state)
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
