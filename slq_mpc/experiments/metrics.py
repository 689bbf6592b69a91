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


def settled(t: float, pose: np.ndarray, goal: np.ndarray, since: float | None,
            pos_tol: float = 0.005, yaw_tol: float = 0.01, hold_s: float = 2.0):
    """Track when the base has stayed within tolerance of the final goal; returns
    (done, since)."""
    ok = np.hypot(pose[0] - goal[0], pose[1] - goal[1]) < pos_tol and \
        abs(wrap_angle(pose[2] - goal[2])) < yaw_tol
    if not ok:
        return False, None
    since = t if since is None else since
    return t - since >= hold_s, since
