"""Fiducial-style (RCARS-like) base pose-estimate noise (ROS-free).

The IF1 of the paper estimated its base pose from fiducial markers at 20 Hz, with occasional
jumps "at the order of centimeters". :class:`FiducialPoseNoise` turns the true planar pose
``[x, y, theta]`` of ``base_link`` (world frame, m, m, rad) into such an estimate, sample by
sample. Error components, each switchable (zero = off), all in the world frame:

* white noise: N(0, white_xy_std_m^2) per axis, N(0, white_yaw_std_rad^2) in yaw;
* bias: random walk of density ``bias_rw_m`` [m/sqrt(s)] (``bias_yaw_rw_rad`` in yaw),
  clipped at ``bias_clip_m`` (``bias_yaw_clip_rad``);
* jumps: a Poisson process of rate ``jump_rate_hz``; each jump adds a step of magnitude
  U(jump_min_m, jump_max_m) in a uniformly random direction (and a yaw step of random sign and
  magnitude U(jump_yaw_min_rad, jump_yaw_max_rad)) to an offset that then decays back to zero
  with time constant ``jump_decay_s`` (the estimator re-converging);
* dropouts: a Poisson process of rate ``dropout_rate_hz`` (only while updates flow) starts a
  gap of U(dropout_min_s, dropout_max_s) during which no sample is produced.

Magnitudes: the IF1 proposal of docs/simulator.md (proposed values, no published figures).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slq_mpc.settings import setting, validate
from slq_mpc.sim.errors import SimConfigError


@dataclass(frozen=True)
class PoseNoiseParams:
    """Pose-estimate error settings (defaults: the proposal of if1-model.md, all [P])."""

    white_xy_std_m: float = setting(0.0025, 'white noise std per axis and sample', 'm', 0.0,
                                    1.0)
    white_yaw_std_rad: float = setting(0.0026, 'white yaw noise std per sample (0.15 deg)',
                                       'rad', 0.0, 1.0)
    bias_rw_m: float = setting(0.001, 'position bias random walk (per axis)', 'm/sqrt(s)',
                               0.0, 1.0)
    bias_clip_m: float = setting(0.005, 'clip of the position bias', 'm', 0.0, 100.0)
    bias_yaw_rw_rad: float = setting(0.0002, 'yaw bias random walk', 'rad/sqrt(s)', 0.0, 1.0)
    bias_yaw_clip_rad: float = setting(0.001, 'clip of the yaw bias', 'rad', 0.0, 10.0)
    jump_rate_hz: float = setting(0.05, 'Poisson rate of pose jumps', '1/s', 0.0, 100.0)
    jump_min_m: float = setting(0.01, 'smallest jump', 'm', 0.0, 10.0)
    jump_max_m: float = setting(0.03, 'largest jump', 'm', 0.0, 10.0)
    jump_yaw_min_rad: float = setting(0.0035, 'smallest yaw jump (0.2 deg)', 'rad', 0.0, 3.2)
    jump_yaw_max_rad: float = setting(0.0087, 'largest yaw jump (0.5 deg)', 'rad', 0.0, 3.2)
    jump_decay_s: float = setting(1.0, 'time constant of the return after a jump (0 = a '
                                  'one-sample outlier)', 's', 0.0, 100.0)
    dropout_rate_hz: float = setting(0.05, 'Poisson rate of dropout onsets', '1/s', 0.0,
                                     100.0)
    dropout_min_s: float = setting(0.1, 'shortest dropout', 's', 0.0, 100.0)
    dropout_max_s: float = setting(0.4, 'longest dropout (+ one 50-ms period stays below the '
                                   "nodes' 0.5-s state timeouts: normal dropouts are ridden "
                                   'through)', 's', 0.0, 100.0)

    def __post_init__(self):
        validate(self, SimConfigError)
        for lo, hi in (('jump_min_m', 'jump_max_m'), ('jump_yaw_min_rad', 'jump_yaw_max_rad'),
                       ('dropout_min_s', 'dropout_max_s')):
            if getattr(self, lo) > getattr(self, hi):
                raise SimConfigError(f'noise.{lo} must be <= noise.{hi}')

    @staticmethod
    def off() -> 'PoseNoiseParams':
        """All error components switched off (the estimate equals the true pose)."""
        return PoseNoiseParams(**{k: 0.0 for k in PoseNoiseParams.__dataclass_fields__})


class FiducialPoseNoise:
    """Stateful pose-estimate error generator; call :meth:`measure` at the estimate rate.

    rng: the random generator (draws happen in a fixed order per call, so a seed fixes the
    whole error sequence).
    """

    def __init__(self, params: PoseNoiseParams, rng: np.random.Generator):
        self.params = params
        self._rng = rng
        self._t_last: float | None = None
        self.bias = np.zeros(3)          # [m, m, rad], world frame
        self.jump_offset = np.zeros(3)   # [m, m, rad], world frame
        self._dropout_until = -math.inf
        self.jump_count = 0
        self.dropout_count = 0

    def _evolve(self, dt: float) -> None:
        p, rng = self.params, self._rng
        # bias random walk (position per axis, yaw), clipped
        step = rng.standard_normal(3) * math.sqrt(dt)
        self.bias[:2] = np.clip(self.bias[:2] + p.bias_rw_m * step[:2],
                                -p.bias_clip_m, p.bias_clip_m)
        self.bias[2] = float(np.clip(self.bias[2] + p.bias_yaw_rw_rad * step[2],
                                     -p.bias_yaw_clip_rad, p.bias_yaw_clip_rad))
        # jump offset: decay, then new jumps
        if p.jump_decay_s > 0.0:
            self.jump_offset *= math.exp(-dt / p.jump_decay_s)
        else:
            self.jump_offset[:] = 0.0
        n_jumps = int(rng.poisson(p.jump_rate_hz * dt)) if p.jump_rate_hz > 0.0 else 0
        for _ in range(n_jumps):
            mag = rng.uniform(p.jump_min_m, p.jump_max_m)
            ang = rng.uniform(-math.pi, math.pi)
            yaw = rng.uniform(p.jump_yaw_min_rad, p.jump_yaw_max_rad) * rng.choice((-1.0, 1.0))
            self.jump_offset += (mag * math.cos(ang), mag * math.sin(ang), yaw)
        self.jump_count += n_jumps

    def measure(self, t: float, pose: np.ndarray) -> np.ndarray | None:
        """Estimate of ``pose`` (3,) [m, m, rad] at sim time ``t`` [s]; None during a dropout."""
        p, rng = self.params, self._rng
        dt = 0.0 if self._t_last is None else max(0.0, t - self._t_last)
        self._t_last = t
        self._evolve(dt)
        white = rng.standard_normal(3) * (p.white_xy_std_m, p.white_xy_std_m,
                                          p.white_yaw_std_rad)
        if t < self._dropout_until:
            return None
        if p.dropout_rate_hz > 0.0 and rng.random() < -math.expm1(-p.dropout_rate_hz * dt):
            self._dropout_until = t + rng.uniform(p.dropout_min_s, p.dropout_max_s)
            self.dropout_count += 1
            return None
        return np.asarray(pose, float)[:3] + self.bias + self.jump_offset + white
