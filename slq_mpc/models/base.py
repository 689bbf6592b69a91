"""Mobile bases: the planar part of a mobile manipulator's kinematic model (ROS-free).

The base state is ``(x, y, theta)`` of the base reference point in the world frame
[m, m, rad]; its input is the world-frame velocity ``(xdot, ydot, thetadot)``
[m/s, m/s, rad/s] (the planner's input layout).

:class:`DifferentialBase`: tracked or wheeled (Sec. IV-A of the paper). The reference point
sits ``d`` ahead of the centre of rotation (CoR); rolling without side slip is the
non-holonomic constraint ``g1 = ydot cos(theta) - xdot sin(theta) - d thetadot = 0``, and the
left/right wheel (track) speeds follow from eq. (10).

:class:`OmniBase`: omnidirectional (mecanum or omni wheels): no non-holonomic constraint; it
is commanded by its body-frame twist ``(v_x, v_y, omega)``.

Both share the method names the planner, controller and simulator use: ``kind``,
``n_constraints``, ``constraint_sx``, ``constraint_residual``, ``body_twist``, ``command``
(the drive command: wheel speeds or body twist, named by ``command_names``),
``base_velocity`` (its inverse), ``speed_ratio`` and the planner's soft speed limits
``max_speed_mps`` / ``max_yaw_rate_rad_s`` (:meth:`u_ub`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from slq_mpc.errors import ConfigError
from slq_mpc.models.planar import body_to_world, world_to_body


@dataclass(frozen=True)
class DifferentialBase:
    """Differential drive: half gauge ``half_gauge_m`` (b) [m], CoR -> reference point
    offset ``cor_offset_m`` (d, + forward) [m], wheel (track) speed limit
    ``max_wheel_speed_mps`` [m/s]; planner soft limits on the world-frame base velocity:
    ``max_speed_mps`` on |xdot| and |ydot| [m/s], ``max_yaw_rate_rad_s`` [rad/s]."""

    half_gauge_m: float
    cor_offset_m: float = 0.0
    max_wheel_speed_mps: float = math.inf
    max_speed_mps: float = math.inf
    max_yaw_rate_rad_s: float = math.inf

    kind = 'differential'
    n_constraints = 1
    wheel_names = ('left', 'right')
    command_names = wheel_names

    def __post_init__(self):
        if not (self.half_gauge_m > 0 and math.isfinite(self.half_gauge_m)):
            raise ConfigError(f'base half_gauge_m must be finite and > 0, got '
                              f'{self.half_gauge_m!r}')
        if not math.isfinite(self.cor_offset_m):
            raise ConfigError(f'base cor_offset_m must be finite, got {self.cor_offset_m!r}')
        if not self.max_wheel_speed_mps > 0:
            raise ConfigError(f'base max_wheel_speed_mps must be > 0, got '
                              f'{self.max_wheel_speed_mps!r}')
        _check_speed_limits(self)

    def wheel_speeds(self, theta: float, u_base) -> np.ndarray:
        """Eq. (10): ``(v_left, v_right)`` [m/s] for the world-frame base velocity ``u_base``
        (3,) at heading ``theta`` [rad]: ``v = xdot cos + ydot sin -/+ b thetadot`` (any d)."""
        v, _, w = world_to_body(theta, u_base)
        b = self.half_gauge_m
        return np.array([v - b * w, v + b * w])

    def base_velocity(self, theta: float, v_left: float, v_right: float) -> np.ndarray:
        """Inverse of eq. (10) without side slip: world-frame ``(xdot, ydot, thetadot)``.

        Forward speed ``(v_r + v_l) / 2``, yaw rate ``(v_r - v_l) / (2 b)``, lateral speed of
        the reference point ``d thetadot`` (body frame).
        """
        w = (v_right - v_left) / (2.0 * self.half_gauge_m)
        return body_to_world(theta, (0.5 * (v_right + v_left), self.cor_offset_m * w, w))

    def body_twist(self, theta: float, u_base) -> np.ndarray:
        """Body-frame twist ``(v_x, v_y, omega)`` of the reference point (v_y = d omega when
        the constraint holds)."""
        return world_to_body(theta, u_base)

    def drive_from_body_twist(self, v_x: float, v_y: float, omega: float) -> tuple:
        """Wheel speeds ``(v_left, v_right)`` [m/s] of a measured body twist (wheel odometry;
        v_y is not a wheel motion and is left out)."""
        b = self.half_gauge_m
        return (v_x - b * omega, v_x + b * omega)

    def command(self, theta: float, u_base) -> np.ndarray:
        """The drive command for ``u_base``: the wheel speeds (2,) of eq. (10) [m/s]."""
        return self.wheel_speeds(theta, u_base)

    def u_ub(self) -> np.ndarray:
        """(3,) soft bounds on |xdot|, |ydot| [m/s], |thetadot| [rad/s] (world frame)."""
        return _u_ub(self)

    def constraint_sx(self, x_base: ca.SX, u_base: ca.SX) -> ca.SX:
        """The non-holonomic constraint g1 (1, 1) [m/s] as CasADi SX."""
        th = x_base[2]
        return u_base[1] * ca.cos(th) - u_base[0] * ca.sin(th) - u_base[2] * self.cor_offset_m

    def constraint_residual(self, theta: float, u_base) -> float:
        """Numeric twin of :meth:`constraint_sx` [m/s]."""
        return float(u_base[1] * math.cos(theta) - u_base[0] * math.sin(theta)
                     - u_base[2] * self.cor_offset_m)

    def speed_ratio(self, theta: float, u_base) -> tuple[np.ndarray, float]:
        """Wheel speeds (2,) [m/s] and their largest ratio to ``max_wheel_speed_mps``."""
        v = self.wheel_speeds(theta, u_base)
        return v, float(np.max(np.abs(v))) / self.max_wheel_speed_mps


@dataclass(frozen=True)
class OmniBase:
    """Omnidirectional base: planar x, y, yaw without a non-holonomic constraint, commanded
    by its body-frame twist ``(v_x, v_y, omega)`` [m/s, m/s, rad/s].

    max_speed_mps: planar speed limit [m/s]: the planner's soft bound on |xdot| and |ydot|
    and the limit of the body speed |(v_x, v_y)| in :meth:`speed_ratio`;
    max_yaw_rate_rad_s: yaw-rate limit [rad/s].
    """

    max_speed_mps: float = math.inf
    max_yaw_rate_rad_s: float = math.inf

    kind = 'omnidirectional'
    n_constraints = 0
    command_names = ('v_x', 'v_y', 'omega')

    def __post_init__(self):
        _check_speed_limits(self)

    def constraint_sx(self, x_base: ca.SX, u_base: ca.SX) -> ca.SX:
        """No constraint: an empty (0, 1) SX."""
        return ca.SX(0, 1)

    def constraint_residual(self, theta: float, u_base) -> float:
        """Always 0 [m/s] (no non-holonomic constraint)."""
        return 0.0

    def body_twist(self, theta: float, u_base) -> np.ndarray:
        """Body-frame twist ``(v_x, v_y, omega)`` (3,) of the world velocity ``u_base``."""
        return world_to_body(theta, u_base)

    def command(self, theta: float, u_base) -> np.ndarray:
        """The drive command for ``u_base``: the body twist (3,)."""
        return world_to_body(theta, u_base)

    def base_velocity(self, theta: float, v_x: float, v_y: float, omega: float) -> np.ndarray:
        """Inverse of :meth:`command`: world-frame ``(xdot, ydot, thetadot)`` (3,)."""
        return body_to_world(theta, (v_x, v_y, omega))

    def drive_from_body_twist(self, v_x: float, v_y: float, omega: float) -> tuple:
        """The drive speeds of a measured body twist: the twist itself."""
        return (v_x, v_y, omega)

    def speed_ratio(self, theta: float, u_base) -> tuple[np.ndarray, float]:
        """Body twist (3,) and its largest ratio to the limits (planar speed, yaw rate)."""
        tw = world_to_body(theta, u_base)
        return tw, max(math.hypot(tw[0], tw[1]) / self.max_speed_mps,
                       abs(tw[2]) / self.max_yaw_rate_rad_s)

    def u_ub(self) -> np.ndarray:
        """(3,) soft bounds on |xdot|, |ydot| [m/s], |thetadot| [rad/s] (world frame)."""
        return _u_ub(self)


BASE_KINDS = {DifferentialBase.kind: DifferentialBase, OmniBase.kind: OmniBase}


def _check_speed_limits(base) -> None:
    for name in ('max_speed_mps', 'max_yaw_rate_rad_s'):
        if not getattr(base, name) > 0:
            raise ConfigError(f'base {name} must be > 0, got {getattr(base, name)!r}')


def _u_ub(base) -> np.ndarray:
    return np.array([base.max_speed_mps, base.max_speed_mps, base.max_yaw_rate_rad_s])
