"""Kinematic base drives of the simulator (ROS-free): drive command -> body twist of
base_link, with the drive lag and clip of ``track.*`` and the slip of ``slip.*``
(:mod:`slq_mpc.sim.world` describes both kinds).

Each drive has ``n_command`` command values, ``need_com`` (whether its slip needs the centre
of mass), ``speed`` / ``travel`` (what its encoders measure), ``effective`` (speeds after
slip), :meth:`step` and :meth:`x_icr`.
"""
from __future__ import annotations

import math

import numpy as np

from slq_mpc.models.robot import MobileManipulator
from slq_mpc.sim.config import SimConfig
from slq_mpc.sim.slip import BodyTwist, TrackSlip


def _lag(value: np.ndarray, target: np.ndarray, dt: float, tau: float) -> np.ndarray:
    return target if tau <= 0.0 else value + (target - value) * (-math.expm1(-dt / tau))


class BeltDrive:
    """Differential drive: belt (wheel) speeds -> slipping body twist (TrackSlip)."""

    n_command = 2

    def __init__(self, robot: MobileManipulator, config: SimConfig, rng: np.random.Generator):
        self.config = config
        self.slip = TrackSlip(robot.base.half_gauge_m, robot.base.cor_offset_m, config.slip,
                              rng, x_com_ref=0.0)
        self.need_com = config.slip.cor_gain != 0.0
        self.speed = np.zeros(2)           # belt speeds after lag and clip [m/s]
        self.travel = np.zeros(2)          # integrated belt speeds (track encoders) [m]
        self.effective: tuple = (0.0, 0.0)

    def step(self, cmd: np.ndarray, t: float, dt: float, x_com: float) -> BodyTwist:
        cfg = self.config
        target = np.clip(cmd, -cfg.track.max_speed_m_s, cfg.track.max_speed_m_s)
        self.speed = _lag(self.speed, target, dt, cfg.track.time_constant_s)
        self.travel = self.travel + self.speed * dt
        self.slip.advance(t)
        self.effective = self.slip.effective_speeds(self.speed[0], self.speed[1], t)
        return self.slip.twist(self.speed[0], self.speed[1], t, x_com)

    def x_icr(self, x_com: float) -> float:
        return self.slip.x_icr(x_com)


class OmniDrive:
    """Omnidirectional drive: commanded body twist -> lagged, clipped, slightly slipping."""

    n_command = 3
    need_com = False

    def __init__(self, robot: MobileManipulator, config: SimConfig, rng: np.random.Generator):
        self.config = config
        self.speed = np.zeros(3)           # body twist after lag and clip
        self.travel = np.zeros(3)          # its integral [m, m, rad]
        self.effective: tuple = (0.0, 0.0, 0.0)

    def step(self, cmd: np.ndarray, t: float, dt: float, x_com: float) -> BodyTwist:
        cfg = self.config
        target = np.array(cmd, float)
        vmax = cfg.track.max_speed_m_s
        planar = math.hypot(target[0], target[1])
        if planar > vmax:
            target[:2] *= vmax / planar
        self.speed = _lag(self.speed, target, dt, cfg.track.time_constant_s)
        self.travel = self.travel + self.speed * dt
        vx, vy, w = self.speed * (1.0 - cfg.slip.longitudinal)
        vy -= cfg.slip.lateral_skid_s * vx * w
        self.effective = (vx, vy, w)
        return BodyTwist(vx, vy, w)

    def x_icr(self, x_com: float) -> float:
        return math.nan
