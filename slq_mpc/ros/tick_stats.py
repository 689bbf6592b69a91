"""What the control loop measures about itself (:class:`TickStats`): lateness against its
schedule, its own duration, the plan age when a plan is used, tick counters."""
from __future__ import annotations

from slq_mpc.mpc.scheduling import LatencyHistogram


class TickStats:
    """What the control loop measured (written by the control thread only)."""

    def __init__(self):
        self.lateness = LatencyHistogram()        # [s] wall, see control_loop
        self.duration = LatencyHistogram()        # tick's own work [s] wall
        self.plan_age = LatencyHistogram(1e-4, 100.0)   # t - plan start when used [s]
        self.ticks = self.skipped = self.lockstep_timeouts = 0
        self.late_over_1ms = self.late_over_10ms = 0

    def add_tick(self, lateness_s: float, skipped: int) -> None:
        """Count one tick ``lateness_s`` [s, wall] after its schedule, ``skipped`` ticks
        after the previous one."""
        self.ticks += 1
        self.skipped += skipped
        self.lateness.add(lateness_s)
        self.late_over_1ms += lateness_s > 1e-3
        self.late_over_10ms += lateness_s > 1e-2

    def values(self) -> dict:
        out = {'ticks': self.ticks, 'ticks_skipped': self.skipped,
               'ticks_late_over_1ms': self.late_over_1ms,
               'ticks_late_over_10ms': self.late_over_10ms,
               'lockstep_timeouts': self.lockstep_timeouts}
        for name, h in (('lateness', self.lateness), ('tick_duration', self.duration),
                        ('plan_age', self.plan_age)):
            out.update({f'{name}_{k}_ms': v for k, v in h.summary().items() if k != 'count'})
        return out
