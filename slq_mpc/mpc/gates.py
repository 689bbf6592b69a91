"""Checks on measurement streams before they are used (ROS-free, clock-free).

:class:`InputGate` rejects messages whose header stamps are stale, in the future or out of
order, and poses that imply an implausible motion; :class:`ClockWatch` notices a clock that
runs backwards (a restarted simulator's /clock). Both the planner and the controller use them
with the same :class:`GateSettings` (parameters ``gates.*``, docs/safety.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from slq_mpc.models.planar import wrap_angle
from slq_mpc.settings import setting, validate


@dataclass(frozen=True)
class GateSettings:
    """Checks on one measurement stream (base poses, odometry or joint states)."""

    stamp_timeout_s: float = setting(
        0.5, 'a header stamp older than now - this is stale and rejected', 's', 0.0, 60.0,
        lo_open=True)
    future_tolerance_s: float = setting(
        1.0, 'a header stamp newer than now + this is rejected', 's', 0.0, 60.0, lo_open=True)
    max_speed_mps: float = setting(
        2.0, 'largest base speed implied by two consecutive accepted poses', 'm/s', 0.0,
        100.0, lo_open=True)
    max_yaw_rate_rps: float = setting(
        3.0, 'largest yaw rate implied by two consecutive accepted poses', 'rad/s', 0.0,
        100.0, lo_open=True)
    jump_slack_m: float = setting(
        0.1, 'allowance on top of max_speed_mps * dt (noise, fiducial jumps)', 'm', 0.0, 100.0)
    jump_slack_rad: float = setting(0.1, 'the same for the heading', 'rad', 0.0, 10.0)
    reinit_after_s: float = setting(
        2.0, 'once no plausible pose came for this long, the next pose is accepted as a '
        're-initialisation (relocalisation); 0 = never', 's', 0.0, 3600.0)

    def __post_init__(self):
        validate(self)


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
        self.note = ''
        why = self._stamp_reason(now, stamp) or self._pose_reason(stamp, pose)
        if why:
            self.rejected += 1
            return why
        self.last_stamp = float(stamp)
        if pose is not None:
            self.last_pose = tuple(float(v) for v in pose)
        return ''

    def _stamp_reason(self, now: float, stamp: float) -> str:
        s = self.settings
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
        return ''

    def _pose_reason(self, stamp: float, pose) -> str:
        if pose is not None and not all(math.isfinite(v) for v in pose):
            return 'pose contains NaN/Inf'
        if pose is None or self.last_pose is None:
            return ''
        s = self.settings
        dt = stamp - self.last_stamp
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
