"""Inner-loop controller core for IF1 (ROS-free, clock-free: time is passed in).

State and input layout (IF1, Sec. IV-A of the paper), world frame::

    x = [x_c, y_c, theta, q1..q6]        [m, m, rad, rad x6]
    u = [xdot_c, ydot_c, thetadot, qdot1..6]   [m/s, m/s, rad/s, rad/s x6]

Each control step (250 Hz):

1. The base estimate is predicted with the last *sent* command (dead
   reckoning, world-frame velocities integrated over the step) and corrected by
   every new base pose measurement (20 Hz, noisy) with a per-axis scalar Kalman
   filter (:class:`BaseEstimator`). Arm joints are taken from the encoders.
2. ``u = u_ff(t) + K(t) x`` with linear interpolation between plan nodes
   (:meth:`Policy.__call__`); the estimated heading is unwrapped to the branch
   of the plan's nominal heading at ``t`` first.
3. The whole ``u`` is scaled by one common factor ``s <= 1`` so that both track
   speeds and all joint speeds are within their limits (a common scale keeps
   ``u`` compliant with the linear-in-``u`` non-holonomic and end-effector
   velocity constraints).
4. Track speeds by eq. (10): ``v_r,l = xdot cos(theta) + ydot sin(theta) +/- b thetadot``.

Safety: no plan, a plan past its horizon, a plan older than ``plan_timeout_s``
(measured from its start time), no base pose or joint state within
``state_timeout_s``, or any non-finite value -> all-zero commands with a
reason string. Non-finite measurements are rejected at the input and never
reach the estimate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from slq_mpc.core.policy import Policy

N_BASE = 3
N_ARM = 6


def wrap_angle(a: float) -> float:
    """Wrap an angle [rad] to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def track_speeds(theta: float, u_base: np.ndarray, half_gauge: float) -> tuple[float, float]:
    """Eq. (10): world-frame base velocity ``[xdot, ydot, thetadot]`` -> ``(v_left, v_right)``.

    ``theta`` [rad] is the heading, ``half_gauge`` b [m]; speeds in m/s.
    """
    xd, yd, td = (float(v) for v in u_base[:3])
    v_fwd = xd * math.cos(theta) + yd * math.sin(theta)
    return v_fwd - half_gauge * td, v_fwd + half_gauge * td


@dataclass(frozen=True)
class EstimatorSettings:
    """Per-axis scalar Kalman filter of the base pose.

    pos_process_noise: growth of the position variance per second of dead reckoning [m^2/s]
    yaw_process_noise: same for yaw [rad^2/s]
    pos_meas_noise:    variance of one position measurement [m^2]
    yaw_meas_noise:    variance of one yaw measurement [rad^2]
    gate_sigma:        robust-update threshold [sigma]; <= 0 disables it
    """

    pos_process_noise: float = 1e-4
    yaw_process_noise: float = 3e-5
    pos_meas_noise: float = 9e-6
    yaw_meas_noise: float = 9e-6
    gate_sigma: float = 3.0     #: innovations beyond this many sigma are down-weighted
    #: (measurement variance scaled by (d / gate)^2): robust to cm-level pose jumps


class BaseEstimator:
    """Fuses 20 Hz noisy base poses with dead reckoning from commanded velocities.

    Independent scalar Kalman filters on x, y and yaw (random-walk process model
    driven by the commanded world-frame velocity): ``predict(dt, u_base)`` adds
    ``u_base * dt`` and grows the variance by ``q * dt``; ``correct(z)`` blends
    with gain ``P / (P + r)``, where ``r`` is inflated by ``(d / gate_sigma)^2`` for an
    innovation of ``d`` sigma beyond the gate (a Huber-like robust update: centimetre
    jumps of the fiducial estimate are mostly ignored, a real offset is still absorbed).
    The first measurement initialises the estimate.
    The yaw estimate is kept continuous (not wrapped). Deterministic, no clock.
    """

    def __init__(self, settings: EstimatorSettings = EstimatorSettings()):
        self.settings = settings
        self.pose: np.ndarray | None = None        # (3,) x, y [m], yaw [rad] (continuous)
        self.var = np.zeros(3)                     # variances [m^2, m^2, rad^2]
        self.t_meas: float | None = None           # time of the last accepted measurement [s]

    def predict(self, dt: float, u_base: np.ndarray) -> None:
        """Dead-reckon ``dt`` [s] with world-frame velocities ``u_base`` (3,)."""
        if self.pose is None or dt <= 0.0:
            return
        u = np.asarray(u_base, float)[:3]
        if not np.all(np.isfinite(u)):
            return
        s = self.settings
        self.pose = self.pose + u * dt
        self.var = self.var + dt * np.array(
            [s.pos_process_noise, s.pos_process_noise, s.yaw_process_noise])

    def correct(self, t: float, x: float, y: float, yaw: float) -> bool:
        """Fuse a pose measurement taken at ``t`` [s]; False (ignored) if non-finite."""
        z = np.array([x, y, yaw], float)
        if not (np.all(np.isfinite(z)) and math.isfinite(t)):
            return False
        s = self.settings
        r = np.array([s.pos_meas_noise, s.pos_meas_noise, s.yaw_meas_noise])
        if self.pose is None:
            self.pose, self.var = z, r.copy()
        else:
            z[2] = self.pose[2] + wrap_angle(z[2] - self.pose[2])
            if s.gate_sigma > 0:
                d = np.abs(z - self.pose) / np.sqrt(self.var + r)
                r = r * np.maximum(1.0, (d / s.gate_sigma) ** 2)
            gain = self.var / (self.var + r)
            self.pose = self.pose + gain * (z - self.pose)
            self.var = (1.0 - gain) * self.var
        self.t_meas = float(t)
        return True


@dataclass(frozen=True)
class ControllerSettings:
    """Inner-loop settings.

    half_gauge_m:        b of eq. (10) [m]
    max_track_speed:     limit on |v_left|, |v_right| [m/s]
    max_joint_speeds:    limits on |qdot_i|, joints 1-6 [rad/s]
    plan_timeout_s:      a plan whose start time is older than this is stale [s]
    state_timeout_s:     base pose / joint state older than this -> no estimate [s]
    future_tolerance_s:  a plan starting more than this after ``t`` is rejected [s]
    estimator:           base-pose filter settings
    """

    half_gauge_m: float = 0.475
    max_track_speed: float = 0.5
    max_joint_speeds: tuple[float, ...] = tuple(
        math.radians(v) for v in (175.0, 175.0, 175.0, 250.0, 250.0, 360.0))
    plan_timeout_s: float = 1.0
    state_timeout_s: float = 0.5
    future_tolerance_s: float = 0.5
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)

    def __post_init__(self):
        if not (self.half_gauge_m > 0 and math.isfinite(self.half_gauge_m)):
            raise ValueError(f'half_gauge_m must be > 0, got {self.half_gauge_m}')
        if not self.max_track_speed > 0:
            raise ValueError(f'max_track_speed must be > 0, got {self.max_track_speed}')
        if len(self.max_joint_speeds) != N_ARM or min(self.max_joint_speeds) <= 0:
            raise ValueError(f'max_joint_speeds must be {N_ARM} positive values, '
                             f'got {self.max_joint_speeds}')
        for nm in ('plan_timeout_s', 'state_timeout_s', 'future_tolerance_s'):
            if not getattr(self, nm) > 0:
                raise ValueError(f'{nm} must be > 0, got {getattr(self, nm)}')


@dataclass(frozen=True)
class Command:
    """One control step's output.

    tracks: (2,) [v_left, v_right] [m/s];  joints: (6,) qdot [rad/s]
    u: (9,) the (limited) model input, zeros when stopped
    x: (9,) the state estimate used, or None;  ok: False when stopped
    reason: why the command is zero ('' when ok);  scale: limit scale factor applied (<= 1)
    """

    tracks: np.ndarray
    joints: np.ndarray
    u: np.ndarray
    x: np.ndarray | None
    ok: bool
    reason: str
    scale: float = 1.0


class Controller:
    """The 250 Hz inner loop: estimator + plan evaluation + eq. (10) + limits + safety.

    Feed it with :meth:`set_plan`, :meth:`on_base_pose`, :meth:`on_joints`, then
    call :meth:`step` with the current time; it never reads a clock. A plan is
    replaced as a whole (one reference assignment), never mutated.
    """

    def __init__(self, settings: ControllerSettings = ControllerSettings()):
        self.settings = settings
        self.estimator = BaseEstimator(settings.estimator)
        self._plan: Policy | None = None
        self._q: np.ndarray | None = None
        self._t_q: float | None = None
        self._t_last: float | None = None
        self._u_last = np.zeros(N_BASE + N_ARM)
        self.rejected_inputs = 0

    # ----------------------------------------------------------------- inputs
    def update_settings(self, settings: ControllerSettings) -> None:
        """Swap in new settings (live reconfiguration); the estimate is kept."""
        self.settings = settings
        self.estimator.settings = settings.estimator

    def set_plan(self, policy: Policy) -> None:
        """Swap in a new plan (must be IF1-shaped: nx == nu == 9)."""
        if policy.nx != N_BASE + N_ARM or policy.nu != N_BASE + N_ARM:
            raise ValueError(f'plan has nx={policy.nx}, nu={policy.nu}; the IF1 controller '
                             f'needs {N_BASE + N_ARM} each')
        self._plan = policy

    @property
    def plan(self) -> Policy | None:
        return self._plan

    def on_base_pose(self, t: float, x: float, y: float, yaw: float) -> bool:
        """A base pose measurement (world frame); False if rejected (non-finite)."""
        ok = self.estimator.correct(t, x, y, yaw)
        self.rejected_inputs += not ok
        return ok

    def on_joints(self, t: float, q: np.ndarray) -> bool:
        """Arm encoder positions q1..q6 [rad] at ``t``; False if rejected."""
        q = np.asarray(q, float).reshape(-1)
        if q.shape != (N_ARM,) or not np.all(np.isfinite(q)) or not math.isfinite(t):
            self.rejected_inputs += 1
            return False
        self._q, self._t_q = q.copy(), float(t)
        return True

    # ----------------------------------------------------------------- output
    def _zero(self, reason: str, x: np.ndarray | None = None) -> Command:
        self._u_last = np.zeros(N_BASE + N_ARM)
        return Command(np.zeros(2), np.zeros(N_ARM), np.zeros(N_BASE + N_ARM), x, False, reason,
                       0.0)

    def step(self, t: float) -> Command:
        """Advance the estimator to ``t`` [s] and compute the command."""
        s = self.settings
        if not math.isfinite(t):
            return self._zero('non-finite controller time')
        if self._t_last is not None:
            self.estimator.predict(t - self._t_last, self._u_last[:N_BASE])
        self._t_last = t
        est = self.estimator
        if est.pose is None:
            return self._zero('no base pose received')
        if t - est.t_meas > s.state_timeout_s:
            return self._zero(f'base pose is {t - est.t_meas:.3f} s old '
                              f'(> state_timeout_s={s.state_timeout_s})')
        if self._q is None:
            return self._zero('no joint state received')
        if t - self._t_q > s.state_timeout_s:
            return self._zero(f'joint state is {t - self._t_q:.3f} s old '
                              f'(> state_timeout_s={s.state_timeout_s})')
        plan = self._plan
        if plan is None:
            return self._zero('no plan received')
        if t > plan.t_end:
            return self._zero(f'plan horizon ended at t={plan.t_end:.3f} (now {t:.3f})')
        if t - plan.t_start > s.plan_timeout_s:
            return self._zero(f'plan is {t - plan.t_start:.3f} s old '
                              f'(> plan_timeout_s={s.plan_timeout_s})')
        if plan.t_start - t > s.future_tolerance_s:
            return self._zero(f'plan starts {plan.t_start - t:.3f} s in the future')
        x_nom, _ = plan.nominal(t)
        theta = float(x_nom[2]) + wrap_angle(float(est.pose[2]) - float(x_nom[2]))
        x = np.concatenate([[est.pose[0], est.pose[1], theta], self._q])
        u = plan(t, x)
        if not np.all(np.isfinite(u)):
            return self._zero('non-finite policy output', x)
        b = s.half_gauge_m
        vl, vr = track_speeds(theta, u, b)
        ratios = [max(abs(vl), abs(vr)) / s.max_track_speed]
        ratios += [abs(u[N_BASE + i]) / s.max_joint_speeds[i] for i in range(N_ARM)]
        scale = 1.0 / max(1.0, max(ratios))
        u = u * scale
        tracks = np.array([vl, vr]) * scale
        joints = u[N_BASE:].copy()
        if not (np.all(np.isfinite(tracks)) and np.all(np.isfinite(joints))):
            return self._zero('non-finite command', x)
        self._u_last = u
        return Command(tracks, joints, u, x, True, '', scale)
