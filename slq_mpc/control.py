"""Inner-loop controller core for IF1 (ROS-free, clock-free: time is passed in).

State and input layout (IF1, Sec. IV-A of the paper), world frame::

    x = [x_c, y_c, theta, q1..q6]        [m, m, rad, rad x6]
    u = [xdot_c, ydot_c, thetadot, qdot1..6]   [m/s, m/s, rad/s, rad/s x6]

Each control step (250 Hz):

1. The base estimate is predicted with the last *sent* command (dead
   reckoning, world-frame velocities integrated over the step, with learned slip)
   and corrected by every new base pose measurement (20 Hz, noisy, gated against
   jumps) with a small Kalman filter per axis (:class:`BaseEstimator`,
   docs/estimator.md). Arm joints are taken from the encoders.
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

from slq_mpc.core.policy import POLICY_FORMS, Policy
from slq_mpc.models.if1 import base_velocity_from_track_speeds, tracks_from_base_velocity

N_BASE = 3
N_ARM = 6


def wrap_angle(a: float) -> float:
    """Wrap an angle [rad] to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def track_speeds(theta: float, u_base: np.ndarray, half_gauge: float) -> tuple[float, float]:
    """Eq. (10) (one implementation, in the IF1 model): ``(v_left, v_right)`` [m/s]."""
    return tracks_from_base_velocity(theta, u_base, half_gauge)


@dataclass(frozen=True)
class EstimatorSettings:
    """Base-pose filter settings (per axis x, y [m] and yaw [rad]; docs/estimator.md).

    Each axis is a 3-state linear Kalman filter ``[p, k, c]``: position, scale error of the
    commanded velocity [-] and, for x and y, the lateral velocity per yaw rate c [m] (a
    centre-of-rotation offset), for yaw an additive yaw-rate bias [rad/s].

    pos_process_noise:      position random-walk density [m^2/s]
    yaw_process_noise:      yaw random-walk density [rad^2/s]
    pos_meas_noise:         variance of one position measurement [m^2]
    yaw_meas_noise:         variance of one yaw measurement [rad^2]
    scale_init_std:         prior std of the velocity scale error k (slip) of yaw [-]
    pos_scale_init_std:     the same for x and y (longitudinal slip: a few %) [-]
    scale_process_noise:    random-walk density of k [1/s]
    cor_init_std:           prior std of the CoR offset c [m]
    cor_process_noise:      random-walk density of c [m^2/s]
    yaw_bias_process_noise: random-walk density of the yaw-rate bias [rad^2/s^3]
    command_lag_s:          first-order lag of the actuated velocity behind the command [s]
    command_lag_delay_s:    W: a command may take effect up to this much later than modelled
                            (transport and scheduling delays) [s]: the position variance grows
                            at 2 W (u - u_W)^2 with u_W the command lagged by W (a step du adds
                            (du W)^2 within ~W), so the offset a late start (or stop) leaves is
                            corrected as position and kept inside the gate, not learnt as
                            slip or locked out; 0 = off (the default: on the recorded B runs
                            the wider gate at motion start lets jump tails in, docs/estimator.md)
    gate_sigma:             a pose whose position (2-D) or yaw innovation exceeds this many
                            sigma is rejected as a jump; <= 0 disables gating [sigma]
    huber_sigma:            poses within the gate but beyond this many sigma are
                            down-weighted (measurement variance x (d / huber_sigma)^2, per
                            axis); <= 0 disables it [sigma]
    max_reject_s:           after this long of consecutive rejections the offset is taken as
                            real: the variances are inflated and it is absorbed [s]
    jump_release_sigma:     after a rejected jump, poses stay rejected until their innovation
                            is back below this many sigma (hysteresis for the jump's decaying
                            tail; bounded by max_reject_s); 0 = gate_sigma (off) [sigma]
    pose_bias_std:          std of the pose source's slowly wandering position bias (x, y;
                            first-order Gauss-Markov state b per axis; 0 = no bias state) [m]
    pose_bias_yaw_std:      the same for yaw [rad]
    pose_bias_time_s:       correlation time of that bias [s]
    accel_std:              std of the unmodelled base acceleration while dead-reckoning one
                            step [m/s^2]: the velocity used is held over the step, so the
                            position variance grows by accel_std^2 dt^3 / 3 (nothing at the
                            4-ms tick, ~(10 mm)^2 over a 0.5-s stall of the controller)
    yaw_accel_std:          the same for yaw [rad/s^2]
    slip_hold_s:            poses fused within this long after the last pose of a rejected jump
                            (a rejection run that began with an innovation step beyond
                            gate_sigma sigma of the difference of two measurements) correct the
                            position only, not the slip and CoR states: a jump's decaying tail
                            is not slip (the pose source re-converges in ~1 s); drift out of
                            the gate still teaches slip [s]
    """

    pos_process_noise: float = 1e-8
    yaw_process_noise: float = 1e-8
    pos_meas_noise: float = 6.25e-6
    yaw_meas_noise: float = 6.8e-6
    scale_init_std: float = 0.3
    pos_scale_init_std: float = 0.05
    scale_process_noise: float = 1e-7
    cor_init_std: float = 0.1
    cor_process_noise: float = 1e-5
    yaw_bias_process_noise: float = 0.0
    command_lag_s: float = 0.05
    command_lag_delay_s: float = 0.0
    gate_sigma: float = 3.0
    huber_sigma: float = 1.0
    max_reject_s: float = 3.0
    slip_hold_s: float = 1.0
    jump_release_sigma: float = 2.0
    pose_bias_std: float = 0.0029
    pose_bias_yaw_std: float = 0.0006
    pose_bias_time_s: float = 20.0
    accel_std: float = 0.1
    yaw_accel_std: float = 0.02

    def __post_init__(self):
        for nm in self.__dataclass_fields__:
            v = getattr(self, nm)
            if not math.isfinite(v) or (v < 0 and nm not in ('gate_sigma', 'huber_sigma')):
                raise ValueError(f'estimator.{nm} must be finite and >= 0, got {v!r}')
        if not (self.pos_meas_noise > 0 and self.yaw_meas_noise > 0):
            raise ValueError('estimator measurement variances must be > 0')
        if not self.pose_bias_time_s > 0:
            raise ValueError('estimator.pose_bias_time_s must be > 0')


class BaseEstimator:
    """Fuses 20 Hz noisy base poses with dead reckoning from the track encoders (or, without
    them, the commanded velocities).

    Per axis ``i`` (x, y, yaw; world frame, independent linear filters) the state is
    ``s_i = [p_i, k_i, c_i, b_i]`` with covariance ``P_i`` (4x4). ``predict(dt, u)`` takes
    the measured velocity ``v = u`` or lags the command, ``v += (u - v) (1 - exp(-dt /
    command_lag_s))``, then::

        p_i += ((1 + k_i) v_i + h_i c_i) dt,   b_i *= phi = exp(-dt / pose_bias_time_s)
        F_i = [[1, v_i dt, h_i dt, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, phi]]
        P_i = F_i P_i F_i^T + diag(q_p dt + a_i dt^3 / 3, q_k dt, q_c dt,
                                   sigma_b^2 (1 - phi^2)),   a_i = accel_std^2 (yaw: yaw_)

    with ``h = (-sin(yaw) w, cos(yaw) w, 1)`` and ``w = (1 + k_yaw) v_yaw`` the estimated yaw
    rate: ``k`` learns a systematic speed loss (track slip, ICR expansion in yaw), ``c_x``,
    ``c_y`` the sideways drift of the base point while turning (CoR offset), ``c_yaw`` a
    yaw-rate bias, and ``b`` the slowly wandering bias of the pose source (first-order
    Gauss-Markov, std ``sigma_b`` = ``pose_bias_std`` / ``pose_bias_yaw_std``), so the
    position random walk ``q_p`` can be small. ``correct(t, x, y, yaw)`` is a scalar update
    per axis (``z = p + b + noise``, ``H = [1, 0, 0, 1]``) after a gate on the whole pose:
    if the 2-D position or the yaw Mahalanobis distance of the innovation exceeds
    ``gate_sigma``, the pose is rejected (a fiducial jump corrupts all three). After
    ``max_reject_s`` of consecutive rejections the offset is taken as real: each axis'
    position variance grows by its squared innovation and the pose is fused. Inside the
    gate, an axis whose innovation exceeds ``huber_sigma`` sigma has its measurement
    variance scaled by ``(d / huber_sigma)^2`` (bounded pull). The first pose
    initialises the estimate. Yaw is kept continuous (not wrapped). Deterministic, no clock.

    Attributes: ``pose`` (3,) or None (``p``, without the pose-source bias); ``var`` (3,)
    position variances; ``cov`` (3, 4, 4) covariances of ``[p, k, c, b]`` per axis;
    ``scale`` (3,) k [-]; ``aux`` (3,) c [m, m, rad/s]; ``bias`` (3,) b [m, m, rad];
    ``rate`` (3,) the pose rate of the last predict, ``(1 + k) v + h c`` [m/s, m/s, rad/s];
    ``t_meas`` time of the last finite pose received (fused or gated) [s]; ``t_fused`` of
    the last fused one; ``n_gated``, ``n_forced`` counters of rejected poses and of offsets
    absorbed after ``max_reject_s``.
    """

    _P, _K, _C, _B = range(4)       # state indices
    _H = np.array([1.0, 0.0, 0.0, 1.0])     # z = p + b

    def __init__(self, settings: EstimatorSettings = EstimatorSettings()):
        self.settings = settings
        self.pose: np.ndarray | None = None        # (3,) x, y [m], yaw [rad] (continuous)
        self._s = np.zeros((3, 4))                 # [p, k, c, b] per axis
        self._cov = np.zeros((3, 4, 4))
        self.v_act = np.zeros(3)                   # (3,) velocity used [m/s, m/s, rad/s]
        self.rate = [0.0, 0.0, 0.0]                 # pose rate of the last predict [m/s, rad/s]
        self._u_cmd = [0.0, 0.0, 0.0]               # command lagged by command_lag_delay_s
        self.t_meas: float | None = None
        self.t_fused: float | None = None
        self._t_reject: float | None = None        # start of the current rejection run [s]
        self._t_jump = -math.inf                    # time of the last rejected jump [s]
        self._nu_prev = np.zeros(3)                 # innovation of the previous pose
        self._jump_run = False                      # the current rejection run began a jump
        self.n_gated = 0
        self.n_forced = 0

    @property
    def var(self) -> np.ndarray:
        """(3,) position / yaw variances [m^2, m^2, rad^2]."""
        return self._cov[:, 0, 0].copy()

    @property
    def cov(self) -> np.ndarray:
        """(3, 4, 4) covariance of ``[p, k, c, b]`` per axis (x, y, yaw)."""
        return self._cov.copy()

    @property
    def scale(self) -> np.ndarray:
        """(3,) velocity scale errors k [-]."""
        return self._s[:, self._K].copy()

    @property
    def aux(self) -> np.ndarray:
        """(3,) c: CoR offsets [m] (x, y) and yaw-rate bias [rad/s]."""
        return self._s[:, self._C].copy()

    @property
    def bias(self) -> np.ndarray:
        """(3,) estimated pose-source bias b [m, m, rad]."""
        return self._s[:, self._B].copy()

    def _bias_var(self) -> np.ndarray:
        s = self.settings
        return np.array([s.pose_bias_std, s.pose_bias_std, s.pose_bias_yaw_std]) ** 2

    @staticmethod
    def _sigmas(nu: np.ndarray, var: np.ndarray) -> float:
        """Larger of the 2-D position and the yaw Mahalanobis distance of ``nu`` (3,)."""
        return max(math.sqrt(nu[0] ** 2 / var[0] + nu[1] ** 2 / var[1]),
                   abs(nu[2]) / math.sqrt(var[2]))

    def predict(self, dt: float, u_base: np.ndarray, measured: bool = False) -> None:
        """Dead-reckon ``dt`` [s] with the world-frame base velocities ``u_base`` (3,):
        commanded (lagged by ``command_lag_s``) or, if ``measured``, from the track encoders
        (taken as they are: they already show the drives' lag and any late start)."""
        if self.pose is None or not dt > 0.0:
            return
        u = [float(w) for w in u_base[:3]]
        if not all(math.isfinite(w) for w in u):
            return
        s = self.settings
        a = 1.0 if s.command_lag_s <= 0.0 or measured else -math.expm1(-dt / s.command_lag_s)
        jitter = self._delay_variance(dt, u)
        v = [w + a * (ui - w) for w, ui in zip(self.v_act.tolist(), u)]
        st, P = self._s.tolist(), self._cov.tolist()
        qp = (s.pos_process_noise, s.pos_process_noise, s.yaw_process_noise)
        qc = (s.cor_process_noise, s.cor_process_noise, s.yaw_bias_process_noise)
        qk = s.scale_process_noise
        qb = (s.pose_bias_std ** 2, s.pose_bias_std ** 2, s.pose_bias_yaw_std ** 2)
        d3 = dt * dt * dt / 3.0
        qa = (s.accel_std ** 2 * d3, s.accel_std ** 2 * d3, s.yaw_accel_std ** 2 * d3)
        phi = math.exp(-dt / s.pose_bias_time_s)
        w = (1.0 + st[2][1]) * v[2]                          # estimated yaw rate [rad/s]
        yaw = st[2][0]
        h = (-math.sin(yaw) * w, math.cos(yaw) * w, 1.0)
        for i in range(3):        # scalar loop: several times faster than numpy on 4x4
            x, c = st[i], P[i]
            x[0] += ((1.0 + x[1]) * v[i] + h[i] * x[2]) * dt
            x[3] *= phi
            # P <- F P F^T + Q, F = I + f e0 e1^T + g e0 e2^T + (phi - 1) e3 e3^T
            f, g = v[i] * dt, h[i] * dt
            r1, r2 = c[1], c[2]
            p00 = (c[0][0] + 2.0 * (f * r1[0] + g * r2[0]) + f * f * r1[1]
                   + 2.0 * f * g * r1[2] + g * g * r2[2] + dt * qp[i] + qa[i] + jitter[i])
            p01 = c[0][1] + f * r1[1] + g * r1[2]
            p02 = c[0][2] + f * r1[2] + g * r2[2]
            p03 = phi * (c[0][3] + f * r1[3] + g * r2[3])
            p13, p23, p33 = phi * r1[3], phi * r2[3], phi * phi * c[3][3] + qb[i] * (
                1.0 - phi * phi)
            p11, p22 = r1[1] + dt * qk, r2[2] + dt * qc[i]
            P[i] = [[p00, p01, p02, p03], [p01, p11, r1[2], p13],
                    [p02, r1[2], p22, p23], [p03, p13, p23, p33]]
        self._s, self._cov, self.v_act = np.array(st), np.array(P), np.array(v)
        self.pose = self._s[:, 0].copy()
        self.rate = [(1.0 + st[i][1]) * v[i] + h[i] * st[i][2] for i in range(3)]

    def _delay_variance(self, dt: float, u: list) -> list:
        """Position variance added over ``dt`` for an unknown delivery delay of up to
        W = ``command_lag_delay_s`` (see EstimatorSettings): with u_W the command lagged by
        W, the rate is 2 W (u - u_W)^2, which after a step du adds (du W)^2 (1 - e^(-2 age/W))
        and for a command that only jitters about its mean next to nothing."""
        window = self.settings.command_lag_delay_s
        if window <= 0.0:
            return [0.0, 0.0, 0.0]
        a = -math.expm1(-dt / window)
        out = [2.0 * window * dt * (ui - wi) ** 2 for ui, wi in zip(u, self._u_cmd)]
        self._u_cmd = [wi + a * (ui - wi) for ui, wi in zip(u, self._u_cmd)]
        return out

    def _scale_prior(self) -> np.ndarray:
        s = self.settings
        return np.array([s.pos_scale_init_std, s.pos_scale_init_std, s.scale_init_std]) ** 2

    def _initialise(self, t: float, z: np.ndarray, r: np.ndarray) -> None:
        """First pose: p = z with variance r + sigma_b^2 (z = p + b + noise, b unknown)."""
        s, b2 = self.settings, self._bias_var()
        self._s = np.zeros((3, 4))
        self._s[:, 0] = z
        P = np.zeros((3, 4, 4))
        P[:, 0, 0], P[:, 0, 3], P[:, 3, 0], P[:, 3, 3] = r + b2, -b2, -b2, b2
        P[:, 1, 1] = self._scale_prior()
        P[:, 2, 2] = (s.cor_init_std ** 2, s.cor_init_std ** 2, 0.0)
        self._cov, self.v_act, self.pose, self.t_fused = P, np.zeros(3), z.copy(), float(t)
        self.rate = [0.0, 0.0, 0.0]

    def _gated(self, t: float, nu: np.ndarray, S: np.ndarray, r: np.ndarray) -> bool:
        """Jump gate: True if the pose is rejected; after ``max_reject_s`` of rejections the
        offset is taken as real (position variance inflated, learnt slip forgotten)."""
        s = self.settings
        gate = s.gate_sigma
        if self._jump_run and 0.0 < s.jump_release_sigma < gate:
            gate = s.jump_release_sigma     # hysteresis: a jump's tail stays rejected
        if s.gate_sigma <= 0.0 or self._sigmas(nu, S) <= gate:
            self._t_reject = None
            self._jump_run = False
            return False
        if self._t_reject is None:
            self._t_reject = float(t)
        if t - self._t_reject < s.max_reject_s:
            self.n_gated += 1
            # a step of the innovation beyond the gate for the difference of two white-noise
            # samples is a jump of the pose source (not drift)
            if math.hypot(*(nu[:2] - self._nu_prev[:2])) > s.gate_sigma * math.sqrt(2.0 * r[0]):
                self._jump_run = True
            if self._jump_run:         # the hold runs from the run's last pose
                self._t_jump = float(t)
            self._nu_prev = nu
            return True
        P = self._cov
        P[:, 0, 0] += nu ** 2          # persistent: take the offset as real, absorb it
        # ... and forget the learnt slip: a wrong scale (e.g. from the track lag at a start)
        # is what lets dead reckoning drift out of the gate
        kk = np.maximum(P[:, 1, 1], self._scale_prior())
        P[:, 1, :] = P[:, :, 1] = 0.0
        P[:, 1, 1] = kk
        self.n_forced += 1
        self._t_reject = None
        return False

    def correct(self, t: float, x: float, y: float, yaw: float) -> bool:
        """Fuse (or gate) a pose measured at ``t`` [s]; False (ignored) if non-finite."""
        z = np.array([x, y, yaw], float)
        if not (np.all(np.isfinite(z)) and math.isfinite(t)):
            return False
        s = self.settings
        r = np.array([s.pos_meas_noise, s.pos_meas_noise, s.yaw_meas_noise])
        self.t_meas = float(t)
        if self.pose is None:
            self._initialise(t, z, r)
            return True
        st = self._s
        zhat = st[:, 0] + st[:, self._B]
        z[2] = zhat[2] + wrap_angle(z[2] - zhat[2])
        nu = z - zhat
        if self._gated(t, nu, self._innovation_var() + r, r):
            return True
        hp = self._cov[:, 0, :] + self._cov[:, 3, :]        # (3 axes, 4) rows of H P
        S0 = hp[:, 0] + hp[:, 3]
        if s.huber_sigma > 0.0:
            d = np.abs(nu) / np.sqrt(S0 + r)
            r = r * np.maximum(1.0, (d / s.huber_sigma) ** 2)
        g = hp / (S0 + r)[:, None]                          # (3 axes, 4 states) gains
        self._nu_prev = nu
        if t - self._t_jump < s.slip_hold_s:
            # soon after a rejected jump, a pose may be the jump's decaying tail: it
            # corrects the position (and bias) but does not teach slip (k) or CoR offset (c)
            g[:, 1:3] = 0.0
        st += g * nu[:, None]
        # Joseph form P <- A P A^T + r g g^T, A = I - g H: valid (and PSD) for the held
        # (suboptimal) gains too
        A = np.eye(4) - g[:, :, None] * self._H
        self._cov = A @ self._cov @ A.transpose(0, 2, 1) + r[:, None, None] * (
            g[:, :, None] * g[:, None, :])
        self.pose, self.t_fused = st[:, 0].copy(), float(t)
        return True

    def _innovation_var(self) -> np.ndarray:
        """(3,) prior variance of ``z - (p + b)`` without the measurement noise."""
        P = self._cov
        return P[:, 0, 0] + 2.0 * P[:, 0, 3] + P[:, 3, 3]


@dataclass(frozen=True)
class ControllerSettings:
    """Inner-loop settings.

    half_gauge_m:        b of eq. (10) [m]
    cor_offset_m:        d of the two-wheel model (CoR -> reference point) [m]
    track_state_timeout_s: track encoder speeds older than this are not used; dead reckoning
                         then falls back to the commanded velocity [s]
    max_track_speed:     limit on |v_left|, |v_right| [m/s]
    max_joint_speeds:    limits on |qdot_i|, joints 1-6 [rad/s]
    plan_timeout_s:      a plan whose start time is older than this is stale [s]
    state_timeout_s:     base pose / joint state older than this -> no estimate [s]
    future_tolerance_s:  a plan starting more than this after ``t`` is rejected [s]
    estimator:           base-pose filter settings
    max_tracking_error_m: base estimate this far from the plan's nominal position -> zero [m]
    policy_form:         'tracking' (u_nom + K (x - x_nom), x_nom a cubic spline through the
                         plan's nodes) or 'affine' (u_ff + K x, both linear): the same at the
                         nodes (slq_mpc.core.policy)
    """

    half_gauge_m: float = 0.475
    cor_offset_m: float = 0.0
    track_state_timeout_s: float = 0.05
    max_track_speed: float = 0.5
    max_joint_speeds: tuple[float, ...] = tuple(
        math.radians(v) for v in (175.0, 175.0, 175.0, 250.0, 250.0, 360.0))
    plan_timeout_s: float = 1.0
    state_timeout_s: float = 0.5
    future_tolerance_s: float = 0.5
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    #: base estimate farther than this from the plan's nominal position -> zero [m]
    max_tracking_error_m: float = 1.0
    policy_form: str = 'tracking'

    def __post_init__(self):
        if self.policy_form not in POLICY_FORMS:
            raise ValueError(f'policy_form must be one of {POLICY_FORMS}, '
                             f'got {self.policy_form!r}')
        if not (self.half_gauge_m > 0 and math.isfinite(self.half_gauge_m)):
            raise ValueError(f'half_gauge_m must be > 0, got {self.half_gauge_m}')
        if not self.max_track_speed > 0:
            raise ValueError(f'max_track_speed must be > 0, got {self.max_track_speed}')
        if len(self.max_joint_speeds) != N_ARM or min(self.max_joint_speeds) <= 0:
            raise ValueError(f'max_joint_speeds must be {N_ARM} positive values, '
                             f'got {self.max_joint_speeds}')
        if not math.isfinite(self.cor_offset_m):
            raise ValueError(f'cor_offset_m must be finite, got {self.cor_offset_m}')
        for nm in ('plan_timeout_s', 'state_timeout_s', 'future_tolerance_s',
                   'max_tracking_error_m', 'track_state_timeout_s'):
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

    Feed it with :meth:`set_plan`, :meth:`on_base_pose`, :meth:`on_joints` (and
    :meth:`on_tracks` if the robot has track encoders), then
    call :meth:`step` with the current time; it never reads a clock. A plan is
    replaced as a whole (one reference assignment), never mutated.
    """

    def __init__(self, settings: ControllerSettings = ControllerSettings()):
        self.settings = settings
        self.estimator = BaseEstimator(settings.estimator)
        self._plan: Policy | None = None
        self._q: np.ndarray | None = None
        self._t_q: float | None = None
        self._tracks: tuple[float, float] | None = None   # encoder belt speeds [m/s]
        self._t_tracks: float | None = None
        self._t_last: float | None = None
        self._u_last = np.zeros(N_BASE + N_ARM)
        self.rejected_inputs = 0
        self.clock_resets = 0       #: backwards clock jumps seen by :meth:`step`
        self.encoder_steps = 0      #: steps dead-reckoned from the track encoders
        self.command_steps = 0      #: ... and from the last command (no fresh encoders)

    def reset(self) -> None:
        """Forget every time-dependent input: plan, base estimate, joint state, last time.

        Used when the clock jumps backwards: the stored stamps and the plan are then in the
        "future" and must not be used; commands stay zero until new inputs arrive.
        """
        self.estimator = BaseEstimator(self.settings.estimator)
        self._plan = None
        self._q, self._t_q, self._t_last = None, None, None
        self._tracks, self._t_tracks = None, None
        self._u_last = np.zeros(N_BASE + N_ARM)

    # ----------------------------------------------------------------- inputs
    def update_settings(self, settings: ControllerSettings) -> None:
        """Swap in new settings (live reconfiguration); the estimate is kept."""
        self.settings = settings
        self.estimator.settings = settings.estimator

    def set_plan(self, policy: Policy) -> None:
        """Swap in a new plan (must be IF1-shaped: nx == nu == 9).

        ``ValueError`` (the current plan is kept) for a wrong shape or a plan that starts
        before the current one (out of order), unless the current one is itself unusable
        because it starts more than ``future_tolerance_s`` after the last step.
        """
        if policy.nx != N_BASE + N_ARM or policy.nu != N_BASE + N_ARM:
            raise ValueError(f'plan has nx={policy.nx}, nu={policy.nu}; the IF1 controller '
                             f'needs {N_BASE + N_ARM} each')
        cur = self._plan
        cur_usable = cur is not None and (
            self._t_last is None
            or cur.t_start - self._t_last <= self.settings.future_tolerance_s)
        if cur_usable and policy.t_start < cur.t_start:
            raise ValueError(f'plan_start {policy.t_start:.3f} s is before the current plan\'s '
                             f'{cur.t_start:.3f} s (out of order)')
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
        """Arm encoder positions q1..q6 [rad] at ``t``; False if rejected."""
        q = np.asarray(q, float).reshape(-1)
        if q.shape != (N_ARM,) or not np.all(np.isfinite(q)) or not math.isfinite(t):
            self.rejected_inputs += 1
            return False
        self._q, self._t_q = q.copy(), float(t)
        return True

    def on_tracks(self, t: float, v_left: float, v_right: float) -> bool:
        """Track encoder belt speeds [m/s] at ``t``; False if rejected (non-finite).

        While fresh (``track_state_timeout_s``) they, not the commands, drive the
        estimator's dead reckoning: a command that takes effect late (or not at all) then
        does not move the estimate.
        """
        v = (float(v_left), float(v_right))
        if not (math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(t)):
            self.rejected_inputs += 1
            return False
        self._tracks, self._t_tracks = v, float(t)
        return True

    def _dead_reckoning_input(self, t: float) -> tuple[np.ndarray, bool]:
        """World-frame base velocity (3,) for the estimator's predict and whether it is
        measured (track encoders) or the last command."""
        s, est = self.settings, self.estimator
        if (self._tracks is not None and est.pose is not None
                and t - self._t_tracks <= s.track_state_timeout_s):
            return base_velocity_from_track_speeds(float(est.pose[2]), *self._tracks,
                                                   s.half_gauge_m, s.cor_offset_m), True
        return self._u_last[:N_BASE], False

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
        if self._t_last is not None and t < self._t_last:
            jump = self._t_last - t
            self.reset()
            self.clock_resets += 1
            self._t_last = t
            return self._zero(f'clock jumped backwards by {jump:.3f} s: plan, base estimate '
                              'and joint state discarded')
        if self._t_last is not None:
            u, measured = self._dead_reckoning_input(t)
            self.estimator.predict(t - self._t_last, u, measured)
            self.encoder_steps += measured
            self.command_steps += not measured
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
        err = math.hypot(float(est.pose[0] - x_nom[0]), float(est.pose[1] - x_nom[1]))
        if not err <= s.max_tracking_error_m:
            return self._zero(f'base estimate is {err:.3f} m from the plan '
                              f'(> max_tracking_error_m={s.max_tracking_error_m})')
        theta = float(x_nom[2]) + wrap_angle(float(est.pose[2]) - float(x_nom[2]))
        x = np.concatenate([[est.pose[0], est.pose[1], theta], self._q])
        u = plan.evaluate(t, x, s.policy_form)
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


# --------------------------------------------------------------------------- input gates
@dataclass(frozen=True)
class GateSettings:
    """Checks on one measurement stream (odometry or joint states) before it is used.

    stamp_timeout_s:    a header stamp older than ``now - stamp_timeout_s`` is stale [s]
    future_tolerance_s: a header stamp newer than ``now + future_tolerance_s`` is rejected [s]
    max_speed_mps:      largest base speed implied by two consecutive accepted poses [m/s]
    max_yaw_rate_rps:   largest yaw rate implied by two consecutive accepted poses [rad/s]
    jump_slack_m:       allowance on top of ``max_speed_mps * dt`` (noise, fiducial jumps) [m]
    jump_slack_rad:     same for the heading [rad]
    reinit_after_s:     once the last accepted pose is this old (header stamps), the next pose
                        is accepted as a re-initialisation (relocalisation) [s]; <= 0: never
    """

    stamp_timeout_s: float = 0.5
    future_tolerance_s: float = 1.0
    max_speed_mps: float = 2.0
    max_yaw_rate_rps: float = 3.0
    jump_slack_m: float = 0.1
    jump_slack_rad: float = 0.1
    reinit_after_s: float = 2.0

    def __post_init__(self):
        for nm in ('stamp_timeout_s', 'future_tolerance_s', 'max_speed_mps',
                   'max_yaw_rate_rps'):
            v = getattr(self, nm)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f'{nm} must be finite and > 0, got {v}')
        for nm in ('jump_slack_m', 'jump_slack_rad'):
            if not getattr(self, nm) >= 0:
                raise ValueError(f'{nm} must be >= 0, got {getattr(self, nm)}')


class InputGate:
    """Stamp-order, staleness and plausibility gate of one measurement stream (no clock).

    :meth:`check` takes the receiver's time ``now`` [s] and the message's header stamp [s]
    (same clock: sim time with ``use_sim_time``) and, for poses, ``(x, y, yaw)``. A message
    is rejected when its stamp is not newer than the last accepted one (out of order or
    duplicate), older than ``stamp_timeout_s``, more than ``future_tolerance_s`` ahead, or
    (poses) when the motion from the last accepted pose implies more than ``max_speed_mps``
    / ``max_yaw_rate_rps`` (plus the slack). Rejections change nothing; :meth:`reset` (clock
    jumped backwards) forgets the history.
    """

    def __init__(self, settings: GateSettings = GateSettings()):
        self.settings = settings
        self.rejected = 0
        self.reinitialised = 0
        self.note = ''              #: set on an accepted re-initialisation, else ''
        self.reset()

    def reset(self) -> None:
        """Forget the last accepted stamp and pose."""
        self.last_stamp: float | None = None
        self.last_pose: tuple[float, float, float] | None = None

    def check(self, now: float, stamp: float,
              pose: tuple[float, float, float] | None = None) -> str:
        """'' if accepted (then remembered), else the reason for the rejection."""
        why = self._why(now, stamp, pose)
        if why:
            self.rejected += 1
            return why
        self.last_stamp = float(stamp)
        if pose is not None:
            self.last_pose = tuple(float(v) for v in pose)
        return ''

    def _why(self, now: float, stamp: float, pose) -> str:
        s = self.settings
        self.note = ''
        if not (math.isfinite(now) and math.isfinite(stamp)):
            return f'non-finite header stamp {stamp} (now {now})'
        age = now - stamp
        if age > s.stamp_timeout_s:
            return f'header stamp is {age:.3f} s old (> stamp_timeout_s={s.stamp_timeout_s})'
        if -age > s.future_tolerance_s:
            return (f'header stamp is {-age:.3f} s in the future '
                    f'(> future_tolerance_s={s.future_tolerance_s})')
        last = self.last_stamp
        if last is not None and stamp <= last:
            return (f'header stamp {stamp:.3f} s is not newer than the last accepted '
                    f'{last:.3f} s (out of order or duplicate)')
        if pose is None or self.last_pose is None:
            return ''
        if not all(math.isfinite(v) for v in pose):
            return 'pose contains NaN/Inf'
        dt = stamp - last
        if s.reinit_after_s > 0 and dt >= s.reinit_after_s:
            self.reinitialised += 1
            self.note = (f'pose re-initialised: no plausible pose for {dt:.3f} s '
                         f'(>= reinit_after_s={s.reinit_after_s})')
            return ''
        lx, ly, lyaw = self.last_pose
        d = math.hypot(pose[0] - lx, pose[1] - ly)
        if d > s.max_speed_mps * dt + s.jump_slack_m:
            return (f'implausible pose jump of {d:.3f} m in {dt:.3f} s (limit max_speed_mps='
                    f'{s.max_speed_mps} m/s * dt + jump_slack_m={s.jump_slack_m} m)')
        dyaw = abs(wrap_angle(pose[2] - lyaw))
        if dyaw > s.max_yaw_rate_rps * dt + s.jump_slack_rad:
            return (f'implausible heading jump of {dyaw:.3f} rad in {dt:.3f} s (limit '
                    f'max_yaw_rate_rps={s.max_yaw_rate_rps} rad/s * dt + jump_slack_rad='
                    f'{s.jump_slack_rad} rad)')
        return ''


class ClockWatch:
    """Detects a clock that runs backwards (e.g. a restarted simulator's /clock)."""

    def __init__(self):
        self.last: float | None = None
        self.jumps = 0

    def update(self, t: float) -> float:
        """Record ``t`` [s]; return the size of a backwards jump [s], or 0.0."""
        last, self.last = self.last, float(t)
        if last is not None and t < last:
            self.jumps += 1
            return last - t
        return 0.0
