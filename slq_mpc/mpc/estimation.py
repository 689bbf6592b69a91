"""Base-pose estimator of the inner loop (ROS-free, clock-free: time is passed in).

Fuses the 20 Hz noisy absolute base pose (fiducial-style, world frame) with dead reckoning
from the wheel / track encoders (or, without them, the commanded velocity): per axis x, y
and yaw a small linear Kalman filter, gated against pose jumps (docs/estimator.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slq_mpc.models.planar import wrap_angle
from slq_mpc.settings import setting, validate


@dataclass(frozen=True)
class EstimatorSettings:
    """Base-pose filter settings (per axis x, y [m] and yaw [rad]; docs/estimator.md).

    Each axis is a linear Kalman filter on ``[p, k, c, b]``: position, scale error of the
    dead-reckoned velocity [-], for x and y the lateral velocity per yaw rate c [m] (a
    centre-of-rotation offset; for yaw a yaw-rate bias, fixed at 0), and the slowly
    wandering bias b of the pose source.
    """

    pos_process_noise: float = setting(1e-8, 'position random-walk density', 'm^2/s',
                                       1e-12, 10.0)
    yaw_process_noise: float = setting(1e-8, 'yaw random-walk density', 'rad^2/s',
                                       1e-12, 10.0)
    pos_meas_noise: float = setting(6.25e-6, 'variance of one position measurement', 'm^2',
                                    1e-12, 10.0)
    yaw_meas_noise: float = setting(6.8e-6, 'variance of one yaw measurement', 'rad^2',
                                    1e-12, 10.0)
    scale_init_std: float = setting(0.3, 'prior std of the yaw-rate scale error k (slip)',
                                    '', 0.0, 10.0)
    pos_scale_init_std: float = setting(
        0.05, 'prior std of the x/y velocity scale error k (longitudinal slip)', '', 0.0, 10.0)
    scale_process_noise: float = setting(1e-7, 'random-walk density of k', '1/s', 0.0, 10.0)
    cor_init_std: float = setting(0.1, 'prior std of the CoR offset c (sideways m per rad '
                                  'turned)', 'm', 0.0, 10.0)
    cor_process_noise: float = setting(1e-5, 'random-walk density of c', 'm^2/s', 0.0, 10.0)
    command_lag_s: float = setting(0.05, 'first-order lag of the actuated velocity behind '
                                   'the command (dead reckoning without encoders)', 's',
                                   0.0, 10.0)
    gate_sigma: float = setting(3.0, 'a pose whose position (2-D) or yaw innovation exceeds '
                                'this many sigma is rejected as a jump; 0 = no gate', '',
                                0.0, 100.0)
    huber_sigma: float = setting(1.0, 'in-gate poses beyond this many sigma are '
                                 'down-weighted (variance x (d / huber_sigma)^2); 0 = off',
                                 '', 0.0, 100.0)
    max_reject_s: float = setting(3.0, 'after this long of consecutive rejections the offset '
                                  'is taken as real and absorbed', 's', 0.0, 60.0)
    slip_hold_s: float = setting(1.0, 'poses this soon after a rejected jump correct the '
                                 'position only, not slip or CoR (a jump\'s decaying tail '
                                 'is not slip)', 's', 0.0, 60.0)
    jump_release_sigma: float = setting(2.0, 'after a rejected jump, poses stay rejected '
                                        'until back below this many sigma (hysteresis; '
                                        '0 = gate_sigma)', '', 0.0, 100.0)
    pose_bias_std: float = setting(0.0029, "std of the pose source's slowly wandering x/y "
                                   'bias (0 = no bias state)', 'm', 0.0, 1.0)
    pose_bias_yaw_std: float = setting(0.0006, 'the same for yaw', 'rad', 0.0, 1.0)
    pose_bias_time_s: float = setting(20.0, 'correlation time of that bias', 's', 0.01,
                                      3600.0)
    accel_std: float = setting(0.1, 'std of the unmodelled acceleration over one '
                               'dead-reckoning step (variance accel_std^2 dt^3 / 3: grows '
                               'over a stall)', 'm/s^2', 0.0, 100.0)
    yaw_accel_std: float = setting(0.02, 'the same for yaw', 'rad/s^2', 0.0, 100.0)

    def __post_init__(self):
        validate(self)


class BaseEstimator:
    """Fuses 20 Hz noisy base poses with dead reckoning from the wheel / track encoders (or,
    without them, the commanded velocities).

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
    ``c_y`` the sideways drift of the base point while turning (CoR offset; ``c_yaw`` stays
    0), and ``b`` the slowly wandering bias of the pose source (first-order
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
        v = [w + a * (ui - w) for w, ui in zip(self.v_act.tolist(), u)]
        st, P = self._s.tolist(), self._cov.tolist()
        qp = (s.pos_process_noise, s.pos_process_noise, s.yaw_process_noise)
        qc = (s.cor_process_noise, s.cor_process_noise, 0.0)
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
                   + 2.0 * f * g * r1[2] + g * g * r2[2] + dt * qp[i] + qa[i])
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
