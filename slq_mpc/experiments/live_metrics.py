"""The live view's time series, ROS-free: tracking errors, end-effector deviation and
replanning rate from what the running system publishes (docs/visualisation.md)."""
from __future__ import annotations

import collections
import math

import numpy as np

from slq_mpc.models.planar import wrap_angle


class RateMeter:
    """Arrival rate over the last ``window_s`` seconds [Hz]: (arrivals - 1) / their span,
    as the planner measures its replanning rate; 0 with fewer than two arrivals."""

    def __init__(self, window_s: float = 1.0, maxlen: int = 2000):
        self.window_s = float(window_s)
        self._times: collections.deque = collections.deque(maxlen=maxlen)
        self.total = 0          #: arrivals since the start

    def add(self, t: float) -> None:
        self._times.append(float(t))
        self.total += 1

    def rate(self, now: float) -> float:
        while self._times and now - self._times[0] > self.window_s:
            self._times.popleft()
        if len(self._times) < 2:
            return 0.0
        span = self._times[-1] - self._times[0]
        return (len(self._times) - 1) / span if span > 0 else 0.0


class Throttle:
    """True at most ``rate_hz`` times a second (of the times given to :meth:`ready`)."""

    def __init__(self, rate_hz: float):
        self.period = 1.0 / float(rate_hz) if rate_hz > 0 else 0.0
        self._last = -math.inf

    def ready(self, now: float) -> bool:
        if now - self._last < self.period:
            return False
        self._last = now
        return True


def planned_position(t: float, path_t: np.ndarray, path_xy: np.ndarray) -> np.ndarray | None:
    """The planned base position (2,) at ``t`` [s], linear between the path's stamped poses;
    None outside the path's time span (or for an empty path)."""
    if len(path_t) == 0 or not path_t[0] <= t <= path_t[-1]:
        return None
    return np.array([np.interp(t, path_t, path_xy[:, 0]), np.interp(t, path_t, path_xy[:, 1])])


def tracking_errors(t: float, pose, goal=None, path_t=None, path_xy=None,
                    estimate=None) -> dict:
    """Tracking errors of the base pose (x, y, yaw) at ``t`` [s]: ``base_to_goal_m`` and
    ``heading_to_goal_rad`` to the goal waypoint (x, y, yaw), ``base_to_plan_m`` to the
    planned path at ``t``, ``estimate_error_m`` of the estimate (x, y, ...); each None
    when its reference is missing."""
    x, y, yaw = (float(v) for v in pose[:3])
    out = {'t': float(t), 'base_to_goal_m': None, 'heading_to_goal_rad': None,
           'base_to_plan_m': None, 'estimate_error_m': None}
    if goal is not None:
        out['base_to_goal_m'] = float(math.hypot(x - goal[0], y - goal[1]))
        out['heading_to_goal_rad'] = float(abs(wrap_angle(yaw - float(goal[2]))))
    if path_t is not None:
        p = planned_position(t, np.asarray(path_t), np.asarray(path_xy))
        if p is not None:
            out['base_to_plan_m'] = float(math.hypot(x - p[0], y - p[1]))
    if estimate is not None:
        out['estimate_error_m'] = float(math.hypot(x - estimate[0], y - estimate[1]))
    return out


def ee_deviation(t: float, point, hold) -> dict:
    """End-effector deviation of ``point`` (3,) from the hold point (3,) [m]:
    ``deviation_mm`` (distance) and ``dx_mm``, ``dy_mm``, ``dz_mm``."""
    d = 1e3 * (np.asarray(point, float).reshape(3) - np.asarray(hold, float).reshape(3))
    return {'t': float(t), 'deviation_mm': float(np.linalg.norm(d)),
            'dx_mm': float(d[0]), 'dy_mm': float(d[1]), 'dz_mm': float(d[2])}


def number(text: str) -> float | None:
    """A diagnostics value as a float, None if it is not a finite number."""
    try:
        v = float(text)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None
