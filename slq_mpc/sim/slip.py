"""ICR track-slip kinematics of a tracked base (ROS-free).

Instantaneous-centre-of-rotation (ICR) model of Martinez et al. (IJRR 2005). Body frame
``base_link``: x forward, y left, origin at the planner's base reference point
``(x_c, y_c)``. With track belt speeds ``V_l, V_r`` [m/s], track ICRs at lateral positions
``y_l, y_r`` [m] and the common longitudinal ICR position ``x_icr`` [m]::

    omega = (V_r - V_l) / (y_l - y_r)                 [rad/s]
    v_x   = (V_r * y_l - V_l * y_r) / (y_l - y_r)     [m/s]
    v_y   = -x_icr * omega                            [m/s]

No slip is ``y_l = -y_r = b`` and ``x_icr = -d`` (the planner's two-wheel model, d = -x_ICR).
On top of that :class:`TrackSlip` adds, each switchable (all zero = exact no-slip model):

* ICR expansion ``chi >= 1``: ``y_l = -y_r = chi * b`` (turns are slower than commanded);
* longitudinal slip ``s`` in [0, 1): each effective belt speed is ``(1 - s) * V``;
* lateral skid ``k_lat`` [s]: ``v_y += -k_lat * v_x * omega`` (outwards, proportional to the
  centripetal acceleration);
* a static CoR offset and a CoR that shifts with the centre of mass (CoM) of the robot:
  ``x_icr = -d + cor_offset + cor_gain * (x_com - x_com_ref)``, the shift clipped at
  ``cor_shift_max`` (the CoR variation with the arm pose the paper reports);
* sticking (high-friction ground, the paper's Fig. 5): each track independently enters a
  stuck state as a Poisson process of rate ``stick_rate`` [1/s], stays stuck for an
  exponential time of mean ``stick_duration`` [s] and meanwhile loses ``stick_fraction`` of
  its speed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slq_mpc.settings import setting, validate
from slq_mpc.sim.errors import SimConfigError


@dataclass(frozen=True)
class BodyTwist:
    """Planar twist of ``base_link`` in its own frame: v_x, v_y [m/s], omega [rad/s]."""

    v_x: float
    v_y: float
    omega: float


def icr_twist(v_left: float, v_right: float, y_l: float, y_r: float,
              x_icr: float) -> BodyTwist:
    """Body twist from belt speeds [m/s] and ICR positions [m] (Martinez et al. 2005)."""
    span = y_l - y_r
    if not span > 0.0:
        raise SimConfigError(f'ICR span y_l - y_r must be > 0, got {span}')
    omega = (v_right - v_left) / span
    v_x = (v_right * y_l - v_left * y_r) / span
    return BodyTwist(v_x, -x_icr * omega, omega)


def se2_step(pose: np.ndarray, tw: BodyTwist, dt: float) -> np.ndarray:
    """Exact pose after holding the body twist ``tw`` for ``dt`` [s].

    pose: (3,) [x, y, theta] of base_link in the world frame [m, m, rad]; returns a new (3,).
    """
    return np.array(_se2_advance(float(pose[0]), float(pose[1]), float(pose[2]), tw.v_x,
                                 tw.v_y, tw.omega, dt))


def se2_steps(pose: np.ndarray, twists: np.ndarray, dt: float) -> np.ndarray:
    """:func:`se2_step` repeated for each body twist row (n, 3) [m/s, m/s, rad/s] of
    ``twists`` in turn, each held for ``dt`` [s], from ``pose`` (3,) [m, m, rad]; returns a
    new (3,)."""
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    for v_x, v_y, omega in np.asarray(twists, float).tolist():
        x, y, th = _se2_advance(x, y, th, v_x, v_y, omega, dt)
    return np.array([x, y, th])


def _se2_advance(x: float, y: float, th: float, v_x: float, v_y: float, omega: float,
                 dt: float) -> tuple[float, float, float]:
    dth = omega * dt
    if abs(dth) < 1e-9:
        a, b = 1.0 - dth * dth / 6.0, dth / 2.0  # sin(dth)/dth, (1-cos(dth))/dth
    else:
        a, b = math.sin(dth) / dth, (1.0 - math.cos(dth)) / dth
    dx_b = (a * v_x - b * v_y) * dt
    dy_b = (b * v_x + a * v_y) * dt
    c, s = math.cos(th), math.sin(th)
    return x + c * dx_b - s * dy_b, y + s * dx_b + c * dy_b, th + dth


@dataclass(frozen=True)
class SlipParams:
    """Slip settings (defaults: the IF1 proposal of docs/simulator.md; :meth:`off` is the
    exact no-slip two-wheel model)."""

    chi: float = setting(1.3, 'ICR expansion factor (1.2-1.6 proposed, 1.41-1.47 measured on '
                         'a P3-AT)', '', 1.0, 10.0)
    longitudinal: float = setting(0.03, 'longitudinal slip ratio s: effective belt speed '
                                  '(1 - s) V', '', 0.0, 0.99)
    lateral_skid_s: float = setting(0.1, 'lateral skid per centripetal acceleration (m/s per '
                                    'm/s^2)', 's', 0.0, 10.0)
    cor_offset_m: float = setting(0.03, "static CoR mismatch added to the planner's x_ICR = "
                                  '-d', 'm', -1.0, 1.0)
    cor_gain: float = setting(0.5, 'CoR shift per metre of CoM shift along base x', '',
                              -10.0, 10.0)
    cor_shift_max_m: float = setting(0.1, 'clip of the CoM-driven CoR shift', 'm', 0.0, 1.0)
    stick_rate_hz: float = setting(0.0, 'rate at which each track starts sticking (e.g. 0.2 '
                                   'for the ground of Fig. 5)', '1/s', 0.0, 100.0)
    stick_duration_s: float = setting(1.0, 'mean duration of a sticking episode', 's', 0.0,
                                      100.0, lo_open=True)
    stick_fraction: float = setting(0.5, 'fraction of belt speed lost while stuck', '', 0.0,
                                    1.0)

    def __post_init__(self):
        validate(self, SimConfigError)

    @staticmethod
    def off() -> 'SlipParams':
        """No slip: the planner's exact two-wheel model."""
        return SlipParams(chi=1.0, longitudinal=0.0, lateral_skid_s=0.0, cor_offset_m=0.0,
                          cor_gain=0.0)


class TrackSlip:
    """Belt speeds -> body twist with configurable slip; holds the sticking state.

    b: half track gauge [m]; d: planner CoR offset (d = -x_ICR) [m];
    x_com_ref: CoM position along base x at which the CoR is the planner's one [m];
    rng: random generator for sticking (unused when ``stick_rate_hz`` is 0).
    """

    def __init__(self, b: float, d: float, params: SlipParams,
                 rng: np.random.Generator, x_com_ref: float = 0.0):
        if not b > 0.0:
            raise SimConfigError(f'half gauge b must be > 0, got {b}')
        self.b, self.d, self.params, self.x_com_ref = float(b), float(d), params, x_com_ref
        self._rng = rng
        self._stuck_until = [-math.inf, -math.inf]   # sim time [s] per (left, right)
        self._next_stick = [self._draw_onset(0.0), self._draw_onset(0.0)]

    def _draw_onset(self, t: float) -> float:
        rate = self.params.stick_rate_hz
        return math.inf if rate <= 0.0 else t + float(self._rng.exponential(1.0 / rate))

    def advance(self, t: float) -> None:
        """Update the sticking episodes up to sim time ``t`` [s] (call once per step)."""
        for i in range(2):
            while self._next_stick[i] <= t:
                start = max(self._next_stick[i], self._stuck_until[i])
                dur = float(self._rng.exponential(self.params.stick_duration_s))
                self._stuck_until[i] = start + dur
                self._next_stick[i] = self._draw_onset(self._stuck_until[i])

    def stuck(self, t: float) -> tuple[bool, bool]:
        """Whether the (left, right) track is stuck at sim time ``t`` [s]."""
        return (t < self._stuck_until[0], t < self._stuck_until[1])

    def x_icr(self, x_com: float) -> float:
        """Longitudinal ICR position in base_link [m] for the CoM at ``x_com`` [m, base x]."""
        p = self.params
        shift = float(np.clip(p.cor_gain * (x_com - self.x_com_ref),
                              -p.cor_shift_max_m, p.cor_shift_max_m))
        return -self.d + p.cor_offset_m + shift

    def effective_speeds(self, v_left: float, v_right: float,
                         t: float) -> tuple[float, float]:
        """Belt speeds after longitudinal slip and sticking [m/s]."""
        p = self.params
        scale = 1.0 - p.longitudinal
        sl, sr = self.stuck(t)
        vl = v_left * scale * ((1.0 - p.stick_fraction) if sl else 1.0)
        vr = v_right * scale * ((1.0 - p.stick_fraction) if sr else 1.0)
        return vl, vr

    def twist(self, v_left: float, v_right: float, t: float, x_com: float = 0.0) -> BodyTwist:
        """Body twist of base_link for commanded belt speeds [m/s] at sim time ``t`` [s]."""
        vl, vr = self.effective_speeds(v_left, v_right, t)
        yb = self.params.chi * self.b
        tw = icr_twist(vl, vr, yb, -yb, self.x_icr(x_com))
        if self.params.lateral_skid_s > 0.0:
            tw = BodyTwist(tw.v_x, tw.v_y - self.params.lateral_skid_s * tw.v_x * tw.omega,
                           tw.omega)
        return tw
