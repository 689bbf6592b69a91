"""Inner-loop controller core (ROS-free, clock-free: time is passed in).

State and input layout (the planner's), world frame::

    x = [x_c, y_c, theta, q_1..q_n]            [m, m, rad, rad | m per joint]
    u = [xdot_c, ydot_c, thetadot, qdot_1..n]  [m/s, m/s, rad/s, rad/s | m/s]

Each control step:

1. The base estimate (:class:`slq_mpc.mpc.estimation.BaseEstimator`) is predicted with
   the measured wheel / track speeds (or the last sent command) and has been corrected by
   every base pose that arrived; the arm joints come from the encoders.
2. ``u`` from the plan (:meth:`slq_mpc.core.policy.Policy.evaluate`, ``policy_form``), with
   the estimated heading unwrapped to the branch of the plan's nominal heading at ``t``.
3. The whole ``u`` is scaled by one common factor ``s <= 1`` so that the wheel speeds and
   all joint speeds are within their limits (a common scale keeps ``u`` compliant with the
   linear-in-``u`` non-holonomic and end-effector velocity constraints).
4. Wheel speeds by eq. (10) (:class:`slq_mpc.models.base.DifferentialBase`; the body twist
   for :class:`slq_mpc.models.base.OmniBase`) and the
   body-frame base twist (for ``cmd_vel``).

Safety: no plan, a plan past its horizon, a plan older than ``plan_timeout_s`` (measured
from its start time) by the end of this step, no base pose or joint state within
``state_timeout_s``, or any non-finite value -> all-zero commands with a reason string.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slq_mpc.core.errors import PolicyError
from slq_mpc.core.policy import POLICY_FORMS, Policy
from slq_mpc.models.base import DifferentialBase, OmniBase
from slq_mpc.models.planar import wrap_angle
from slq_mpc.mpc.estimation import BaseEstimator, EstimatorSettings
from slq_mpc.settings import section, setting, validate

N_BASE = 3


@dataclass(frozen=True)
class ControllerSettings:
    """Inner-loop settings (the robot's limits come from its model, not from here)."""

    plan_timeout_s: float = setting(
        1.0, 'a plan whose start time is older than this is stale: zero commands', 's',
        0.0, 60.0, lo_open=True)
    state_timeout_s: float = setting(
        0.5, 'base pose or joint state older than this: zero commands', 's', 0.0, 10.0,
        lo_open=True)
    future_tolerance_s: float = setting(
        0.5, 'a plan starting more than this after now is not used', 's', 0.0, 60.0,
        lo_open=True)
    encoder_timeout_s: float = setting(
        0.05, 'wheel / track encoder speeds older than this are not used; dead reckoning then '
        'falls back to the last command', 's', 0.0, 10.0, lo_open=True)
    max_tracking_error_m: float = setting(
        1.0, "base estimate farther than this from the plan's nominal position: zero "
        'commands', 'm', 0.0, 100.0, lo_open=True)
    policy_form: str = setting(
        'tracking', "control law between the plan's nodes (equal at them): tracking = u_nom "
        '+ K (x - x_nom) with x_nom a cubic spline, affine = u_ff + K x', choices=POLICY_FORMS)
    estimator: EstimatorSettings = section(EstimatorSettings, 'base-pose estimator')

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class Command:
    """One control step's output.

    wheels: the drive command: (2,) [v_left, v_right] [m/s] of a differential base, the
    body twist (3,) of an omnidirectional one;  twist: (3,) body-frame base twist (v_x, v_y,
    omega) [m/s, m/s, rad/s];  joints: (n,) joint speeds [rad/s or m/s]
    u: (3 + n,) the (limited) model input, zeros when stopped
    x: (3 + n,) the state estimate used, or None;  ok: False when stopped
    reason: why the command is zero ('' when ok);  scale: limit scale factor applied (<= 1)
    """

    wheels: np.ndarray
    twist: np.ndarray
    joints: np.ndarray
    u: np.ndarray
    x: np.ndarray | None
    ok: bool
    reason: str
    scale: float = 1.0


class Controller:
    """The inner loop: estimator + plan evaluation + eq. (10) + limits + safety.

    ``base``: the base model (wheel speeds, limit); ``joint_speed_limits`` (n,) [rad/s or
    m/s]. Feed it with :meth:`set_plan`, :meth:`on_base_pose`, :meth:`on_joints` (and
    :meth:`on_drive_speeds` if the robot has wheel / track encoders), then call :meth:`step` with
    the current time; it never reads a clock. A plan is replaced as a whole (one reference
    assignment), never mutated.
    """

    def __init__(self, base: DifferentialBase | OmniBase, joint_speed_limits,
                 settings: ControllerSettings = ControllerSettings()):
        self.base = base
        self.joint_speed_limits = np.asarray(joint_speed_limits, float).reshape(-1)
        if not np.all(self.joint_speed_limits > 0):
            raise PolicyError('joint_speed_limits must all be > 0')
        self.n_arm = self.joint_speed_limits.size
        self.nx = N_BASE + self.n_arm
        self.settings = settings
        self.rejected_inputs = 0
        self.clock_resets = 0       #: backwards clock jumps seen by :meth:`step`
        self.encoder_steps = 0      #: steps dead-reckoned from the wheel encoders
        self.command_steps = 0      #: ... and from the last command (no fresh encoders)
        self.reset()

    def reset(self) -> None:
        """Forget every time-dependent input: plan, base estimate, joint state, last time.

        Used when the clock jumps backwards: the stored stamps and the plan are then in the
        "future" and must not be used; commands stay zero until new inputs arrive.
        """
        self.estimator = BaseEstimator(self.settings.estimator)
        self._plan: Policy | None = None
        self._q: np.ndarray | None = None
        self._t_q: float | None = None
        self._wheels: tuple[float, float] | None = None   # encoder speeds [m/s]
        self._t_wheels: float | None = None
        self._t_last: float | None = None
        self._u_last = np.zeros(self.nx)

    # ----------------------------------------------------------------- inputs
    def update_settings(self, settings: ControllerSettings) -> None:
        """Swap in new settings (live reconfiguration); the estimate is kept."""
        self.settings = settings
        self.estimator.settings = settings.estimator

    def set_plan(self, policy: Policy) -> None:
        """Swap in a new plan (nx == nu == this robot's 3 + n).

        PolicyError (the current plan is kept) for a wrong shape or a plan that starts
        before the current one (out of order), unless the current one is itself unusable
        because it starts more than ``future_tolerance_s`` after the last step.
        """
        if policy.nx != self.nx or policy.nu != self.nx:
            raise PolicyError(f'plan has nx={policy.nx}, nu={policy.nu}; this robot needs '
                              f'{self.nx} each')
        cur = self._plan
        cur_usable = cur is not None and (
            self._t_last is None
            or cur.t_start - self._t_last <= self.settings.future_tolerance_s)
        if cur_usable and policy.t_start < cur.t_start:
            raise PolicyError(f'plan_start {policy.t_start:.3f} s is before the current '
                              f"plan's {cur.t_start:.3f} s (out of order)")
        self._plan = policy

    @property
    def plan(self) -> Policy | None:
        return self._plan

    def on_base_pose(self, t: float, x: float, y: float, yaw: float,
                     stamp: float | None = None) -> bool:
        """A base pose measurement (world frame) received at ``t`` and measured at ``stamp``
        (its header stamp; default ``t``) [s]; False if rejected (non-finite).

        The pose is fused at the estimate's time (the last :meth:`step`): moved along the
        estimate's velocity by the difference to its stamp, so poses queued behind a stall
        of this process, or delivered late, count where they were measured and do not drag
        the estimate back. The estimate itself advances only in :meth:`step`, so a stall is
        one long dead-reckoning step (whose variance grows with ``accel_std``).
        """
        ts = t if stamp is None else float(stamp)
        if not (math.isfinite(t) and math.isfinite(ts)):
            self.rejected_inputs += 1
            return False
        est = self.estimator
        if est.pose is not None and self._t_last is not None:
            lag = self._t_last - ts
            if lag != 0.0:
                rate = est.rate
                x, y, yaw = x + rate[0] * lag, y + rate[1] * lag, yaw + rate[2] * lag
        ok = est.correct(ts, x, y, yaw)
        self.rejected_inputs += not ok
        return ok

    def on_joints(self, t: float, q: np.ndarray) -> bool:
        """Arm encoder positions (n,) at ``t`` [s]; False if rejected."""
        q = np.asarray(q, float).reshape(-1)
        if q.shape != (self.n_arm,) or not np.all(np.isfinite(q)) or not math.isfinite(t):
            self.rejected_inputs += 1
            return False
        self._q, self._t_q = q.copy(), float(t)
        return True

    def on_drive_speeds(self, t: float, speeds) -> bool:
        """Drive encoder speeds at ``t``: ``(v_left, v_right)`` [m/s] of a differential base,
        the body twist ``(v_x, v_y, omega)`` of an omnidirectional one (as
        ``base.command_names``); False if rejected (wrong size or non-finite).

        While fresh (``encoder_timeout_s``) they, not the commands, drive the estimator's
        dead reckoning: a command that takes effect late (or not at all) then does not move
        the estimate.
        """
        v = tuple(float(a) for a in speeds)
        if (len(v) != len(self.base.command_names) or not all(map(math.isfinite, v))
                or not math.isfinite(t)):
            self.rejected_inputs += 1
            return False
        self._wheels, self._t_wheels = v, float(t)
        return True

    def _dead_reckoning_input(self, t: float) -> tuple[np.ndarray, bool]:
        """World-frame base velocity (3,) for the estimator's predict and whether it is
        measured (encoders) or the last command."""
        est = self.estimator
        if (self._wheels is not None and est.pose is not None
                and t - self._t_wheels <= self.settings.encoder_timeout_s):
            return self.base.base_velocity(float(est.pose[2]), *self._wheels), True
        return self._u_last[:N_BASE], False

    # ----------------------------------------------------------------- output
    def _zero(self, reason: str, x: np.ndarray | None = None) -> Command:
        self._u_last = np.zeros(self.nx)
        return Command(np.zeros(len(self.base.command_names)), np.zeros(3),
                       np.zeros(self.n_arm), np.zeros(self.nx), x,
                       False, reason, 0.0)

    def _advance(self, t: float) -> str:
        """Move the estimate to ``t``; '' or the reason why no command can be made."""
        if not math.isfinite(t):
            return 'non-finite controller time'
        if self._t_last is not None and t < self._t_last:
            jump = self._t_last - t
            self.reset()
            self.clock_resets += 1
            self._t_last = t
            return (f'clock jumped backwards by {jump:.3f} s: plan, base estimate and joint '
                    'state discarded')
        if self._t_last is not None:
            u, measured = self._dead_reckoning_input(t)
            self.estimator.predict(t - self._t_last, u, measured)
            self.encoder_steps += measured
            self.command_steps += not measured
        self._t_last = t
        return ''

    def _inputs_reason(self, t: float, horizon_s: float) -> str:
        """'' if estimate, joints and plan are usable until ``t + horizon_s``, else why not."""
        s, est, plan = self.settings, self.estimator, self._plan
        if est.pose is None:
            return 'no base pose received'
        if t - est.t_meas > s.state_timeout_s:
            return (f'base pose is {t - est.t_meas:.3f} s old (> state_timeout_s='
                    f'{s.state_timeout_s})')
        if self._q is None:
            return 'no joint state received'
        if t - self._t_q > s.state_timeout_s:
            return (f'joint state is {t - self._t_q:.3f} s old (> state_timeout_s='
                    f'{s.state_timeout_s})')
        if plan is None:
            return 'no plan received'
        if t > plan.t_end:
            return f'plan horizon ended at t={plan.t_end:.3f} (now {t:.3f})'
        age = t + horizon_s - plan.t_start
        if age > s.plan_timeout_s:
            return (f'plan is {age:.3f} s old by the end of this step (> plan_timeout_s='
                    f'{s.plan_timeout_s})')
        if plan.t_start - t > s.future_tolerance_s:
            return f'plan starts {plan.t_start - t:.3f} s in the future'
        return ''

    def hold(self, t: float, reason: str) -> Command:
        """Advance the estimator to ``t`` [s] and return a zero command saying ``reason`` (a
        controller that is switched off keeps its estimate)."""
        return self._zero(self._advance(t) or reason)

    def step(self, t: float, period_s: float = 0.0) -> Command:
        """Advance the estimator to ``t`` [s] and compute the command that holds until
        ``t + period_s`` (the next step): a plan that is stale by then is not used."""
        why = self._advance(t) or self._inputs_reason(t, max(0.0, period_s))
        if why:
            return self._zero(why)
        est, plan, s = self.estimator, self._plan, self.settings
        x_nom, _ = plan.nominal(t)
        err = math.hypot(float(est.pose[0] - x_nom[0]), float(est.pose[1] - x_nom[1]))
        if not err <= s.max_tracking_error_m:
            return self._zero(f'base estimate is {err:.3f} m from the plan '
                              f'(> max_tracking_error_m={s.max_tracking_error_m})')
        theta = float(x_nom[2]) + wrap_angle(float(est.pose[2]) - float(x_nom[2]))
        x = np.concatenate([[est.pose[0], est.pose[1], theta], self._q])
        u = plan.evaluate(t, x, s.policy_form)
        if not np.all(np.isfinite(u)):
            return self._zero('non-finite policy output', x)
        return self._limited(theta, x, u)

    def _limited(self, theta: float, x: np.ndarray, u: np.ndarray) -> Command:
        """Scale ``u`` into the wheel and joint speed limits (one common factor)."""
        wheels, ratio = self.base.speed_ratio(theta, u)
        joint_ratio = float(np.max(np.abs(u[N_BASE:]) / self.joint_speed_limits))
        scale = 1.0 / max(1.0, ratio, joint_ratio)
        u = u * scale
        wheels = wheels * scale
        joints = u[N_BASE:].copy()
        twist = self.base.body_twist(theta, u)
        if not (np.all(np.isfinite(wheels)) and np.all(np.isfinite(joints))):
            return self._zero('non-finite command', x)
        self._u_last = u
        return Command(wheels, twist, joints, u, x, True, '', scale)
