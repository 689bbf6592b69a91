"""Metrics of a closed-loop run from ground truth (Total-Station-like), ROS-free."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slq_mpc.errors import ConfigError
from slq_mpc.models.planar import wrap_angle


@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one closed-loop run, from ground truth (Total-Station-like)."""

    final_position_error_m: float
    final_heading_error_rad: float
    ee_minmax_mm: tuple            #: (x, y, z) max - min of the end-effector position [mm]
    ee_std_mm: tuple               #: (x, y, z) standard deviation [mm]
    ee_max_deviation_mm: float     #: largest distance from the hold point [mm]
    duration_s: float

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def summarize(goal: np.ndarray, base_t: np.ndarray, base_pose: np.ndarray, ee_t: np.ndarray,
              ee_pos: np.ndarray, ee_hold: np.ndarray) -> RunMetrics:
    """Metrics from ground-truth base poses (N, 3) and end-effector positions (M, 3)."""
    if len(base_pose) == 0 or len(ee_pos) == 0:
        raise ConfigError('no ground-truth samples to summarize')
    final = base_pose[-1]
    pos_err = float(np.hypot(final[0] - goal[0], final[1] - goal[1]))
    yaw_err = float(abs(wrap_angle(final[2] - goal[2])))
    mm = 1e3 * (ee_pos.max(0) - ee_pos.min(0))
    sd = 1e3 * ee_pos.std(0)
    dev = 1e3 * float(np.max(np.linalg.norm(ee_pos - ee_hold, axis=1)))
    dur = float(max(base_t[-1] - base_t[0], ee_t[-1] - ee_t[0]))
    return RunMetrics(pos_err, yaw_err, tuple(float(v) for v in mm),
                      tuple(float(v) for v in sd), dev, dur)


#: The base counts as settled when it stays within ``NEAR_*`` of the goal and moves less
#: than ``STILL_*`` over ``STILL_WINDOW_S``; the final errors are read ``FINAL_AFTER_S``
#: later (not at the instant it settles, which would make the error bound hold by
#: construction).
NEAR_POSITION_M = 0.05
NEAR_HEADING_RAD = 0.1
STILL_POSITION_M = 0.0005
STILL_HEADING_RAD = 0.0005
STILL_WINDOW_S = 1.0
FINAL_AFTER_S = 5.0
#: Closed-loop targets: final base error and heading, end-effector min-max per axis.
TARGET_POSITION_M = 0.005
TARGET_HEADING_RAD = 0.01
TARGET_EE_MINMAX_MM = 20.0


class SettleWatch:
    """Watches ground-truth base poses (sim time) for the first time the base settles near
    ``goal`` (x, y, yaw) and says when the run may end (:data:`FINAL_AFTER_S` later)."""

    def __init__(self, goal: np.ndarray):
        self.goal = np.asarray(goal, float)
        self.settled_at: float | None = None
        self._window: list = []          # (t, x, y, yaw) over the last STILL_WINDOW_S

    def update(self, t: float, pose: np.ndarray) -> bool:
        """Add a pose at ``t`` [s]; True once :data:`FINAL_AFTER_S` have passed since the
        base first settled."""
        if self.settled_at is None:
            self._window.append((t, *pose[:3]))
            while self._window and self._window[0][0] < t - STILL_WINDOW_S:
                self._window.pop(0)
            if self._is_settled(t, pose):
                self.settled_at = t
        return self.settled_at is not None and t - self.settled_at >= FINAL_AFTER_S

    def _is_settled(self, t: float, pose: np.ndarray) -> bool:
        g = self.goal
        near = (np.hypot(pose[0] - g[0], pose[1] - g[1]) < NEAR_POSITION_M
                and abs(wrap_angle(pose[2] - g[2])) < NEAR_HEADING_RAD)
        if not near or t - self._window[0][0] < 0.9 * STILL_WINDOW_S:
            return False
        w = np.array(self._window)
        span = np.ptp(w[:, 1:3], axis=0)
        yaw = np.unwrap(w[:, 3])
        return bool(np.hypot(*span) < STILL_POSITION_M and np.ptp(yaw) < STILL_HEADING_RAD)


def meets_targets(m: RunMetrics) -> bool:
    """Whether one run meets the closed-loop targets (final base error, heading, EE)."""
    return (m.final_position_error_m < TARGET_POSITION_M
            and m.final_heading_error_rad < TARGET_HEADING_RAD
            and max(m.ee_minmax_mm) < TARGET_EE_MINMAX_MM)
