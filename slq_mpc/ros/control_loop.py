"""The controller's tick schedule on the node clock, in a thread of its own.

:class:`TickClock` waits until the node clock reaches the next tick ``t_k = k * period``:
with ``use_sim_time`` it is woken by every /clock update (a jump callback registered once),
otherwise it sleeps to the tick's wall time. It reports each tick's lateness: with sim time,
the wall time from the /clock update that reached ``t_k`` to the start of the tick; with wall
time, from the tick's scheduled time. A clock that jumps past several ticks yields one tick
at the newest one (the skipped ones are counted); a clock that runs backwards restarts the
schedule.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from rclpy.clock import JumpThreshold
from rclpy.duration import Duration


@dataclass(frozen=True)
class Tick:
    """One tick: the node clock when it started [s] (at or just after a multiple of the
    period), its lateness [s, wall], the ticks skipped since the previous one, and whether
    the clock ran backwards before it."""

    t: float
    lateness_s: float
    skipped: int
    clock_reset: bool


class TickClock:
    """Waits for the ticks of ``period_s`` on ``node``'s clock (see the module docstring)."""

    def __init__(self, node, period_s: float):
        self.period_ns = int(round(period_s * 1e9))
        self._clock = node.get_clock()
        self.sim_time = bool(node.get_parameter('use_sim_time').value)
        self._cond = threading.Condition()
        self._arrival: tuple[int, float] | None = None   # (clock ns, wall s) of the newest
        self._next_ns: int | None = None
        self._handle = None
        if self.sim_time:
            self._handle = self._clock.create_jump_callback(
                JumpThreshold(min_forward=Duration(nanoseconds=1),
                              min_backward=Duration(nanoseconds=-1), on_clock_change=True),
                post_callback=self._on_jump)

    def close(self) -> None:
        if self._handle is not None:
            self._handle.unregister()
            self._handle = None
        self.wake()

    def wake(self) -> None:
        """Wake a waiting :meth:`wait` (e.g. to stop)."""
        with self._cond:
            self._cond.notify_all()

    def _on_jump(self, _jump) -> None:
        with self._cond:
            self._arrival = (self._clock.now().nanoseconds, time.monotonic())
            self._cond.notify_all()

    def wait(self, stop: threading.Event) -> Tick | None:
        """The next tick, or None once ``stop`` is set."""
        return self._wait_sim(stop) if self.sim_time else self._wait_wall(stop)

    def _schedule(self, now_ns: int) -> tuple[int, int, bool]:
        """(tick ns, skipped ticks, clock reset) for the clock at ``now_ns``."""
        p = self.period_ns
        reset = self._next_ns is not None and now_ns < self._next_ns - p
        if self._next_ns is None or reset:
            self._next_ns = (now_ns // p) * p
        tick = (now_ns // p) * p
        skipped = max(0, (tick - self._next_ns) // p)
        self._next_ns = tick + p
        return tick, int(skipped), reset

    def _wait_sim(self, stop: threading.Event) -> Tick | None:
        with self._cond:
            while not stop.is_set():
                arr = self._arrival
                if arr is not None and (self._next_ns is None or arr[0] >= self._next_ns
                                        or arr[0] < self._next_ns - self.period_ns):
                    _, skipped, reset = self._schedule(arr[0])
                    return Tick(arr[0] * 1e-9, time.monotonic() - arr[1], skipped, reset)
                self._cond.wait(0.1)
        return None

    def _wait_wall(self, stop: threading.Event) -> Tick | None:
        now = self._clock.now().nanoseconds
        if self._next_ns is None:
            self._next_ns = (now // self.period_ns + 1) * self.period_ns
        while not stop.is_set():
            now = self._clock.now().nanoseconds
            left = (self._next_ns - now) * 1e-9
            if left <= 0.0:
                due = self._next_ns
                tick, skipped, reset = self._schedule(now)
                late = (now - max(due, tick)) * 1e-9 if not reset else 0.0
                return Tick(now * 1e-9, max(0.0, late), skipped, reset)
            if left > 1.0:          # a clock stepped far ahead of the schedule: restart it
                self._next_ns = None
                return self._wait_wall(stop)
            time.sleep(min(left, 0.1))
        return None
