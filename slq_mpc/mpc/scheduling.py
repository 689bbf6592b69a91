"""Real-time scheduling of a thread and latency statistics (ROS-free, Linux).

:func:`make_realtime` puts the calling thread on ``SCHED_FIFO`` at a priority and, if asked,
on a set of CPUs, as ros2_control's control node does for its update loop; where the OS
does not permit it, it says why and how to allow it, and the thread keeps running at normal
priority. :class:`LatencyHistogram` keeps exact counts of a latency in fixed bins, so
percentiles aggregate over a whole run (not only over a recent window).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import math
import os
from dataclasses import dataclass

import numpy as np

#: how to allow real-time priority for a user (the ros2_control documentation's advice)
RTPRIO_HINT = ("allow it with an rtprio limit, e.g. a line '<user> - rtprio 98' in "
               '/etc/security/limits.conf (log in again), or run with CAP_SYS_NICE')
_MCL_CURRENT, _MCL_FUTURE = 1, 2


@dataclass(frozen=True)
class RealtimeStatus:
    """What :func:`make_realtime` achieved: FIFO priority (0: none), CPUs (empty: all),
    memory locked, and a message ('' when everything asked for was granted)."""

    priority: int
    cpus: tuple[int, ...]
    memory_locked: bool
    message: str

    @property
    def ok(self) -> bool:
        return not self.message


def make_realtime(priority: int, cpus: tuple[int, ...] = (), lock_memory: bool = False
                  ) -> RealtimeStatus:
    """SCHED_FIFO at ``priority`` (1-99; 0 leaves the thread at normal priority) for the
    calling thread, CPU affinity ``cpus`` (empty: unchanged) and, with ``lock_memory``,
    ``mlockall`` (no page faults in the loop). Never raises: what was refused is in the
    returned message."""
    notes = []
    got_prio = 0
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
            got_prio = int(priority)
        except (PermissionError, OSError) as exc:
            notes.append(f'SCHED_FIFO priority {priority} refused ({exc.strerror or exc}); '
                         f'running at normal priority; {RTPRIO_HINT}')
    got_cpus: tuple[int, ...] = ()
    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
            got_cpus = tuple(sorted(cpus))
        except (OSError, ValueError) as exc:
            notes.append(f'CPU affinity {sorted(cpus)} refused ({exc}); using all CPUs')
    locked = False
    if lock_memory:
        locked = _mlockall()
        if not locked:
            notes.append('mlockall refused (memlock limit); memory stays pageable')
    return RealtimeStatus(got_prio, got_cpus, locked, '; '.join(notes))


def _mlockall() -> bool:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
        return libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0
    except OSError:
        return False


class LatencyHistogram:
    """Counts of a latency [s] in log-spaced bins from ``lo`` to ``hi`` (values outside go
    into the end bins) plus the exact maximum; :meth:`percentile` interpolates within a bin
    (its resolution: ``bins_per_decade``). Not thread-safe: one writer."""

    def __init__(self, lo: float = 1e-5, hi: float = 10.0, bins_per_decade: int = 40):
        n = int(math.ceil(math.log10(hi / lo) * bins_per_decade))
        self.edges = lo * 10.0 ** (np.arange(n + 1) / bins_per_decade)
        self.counts = np.zeros(n + 2, dtype=np.int64)      # [below lo, bins..., above hi]
        self.count = 0
        self.max = 0.0
        self.total = 0.0

    def add(self, value: float) -> None:
        v = max(0.0, float(value))
        self.counts[int(np.searchsorted(self.edges, v, side='right'))] += 1
        self.count += 1
        self.total += v
        self.max = max(self.max, v)

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile [s] (NaN when empty)."""
        if self.count == 0:
            return math.nan
        rank = q / 100.0 * self.count
        cum = np.cumsum(self.counts)
        i = int(np.searchsorted(cum, rank, side='left'))
        if i == 0:
            return float(self.edges[0])
        if i >= len(self.counts) - 1:
            return self.max
        lo, hi = self.edges[i - 1], self.edges[i]
        before = cum[i - 1]
        frac = (rank - before) / max(1, self.counts[i])
        return float(min(self.max, lo + (hi - lo) * min(1.0, max(0.0, frac))))

    def summary(self, scale: float = 1e3) -> dict:
        """p50, p99, max and mean, scaled (default: ms), and the count."""
        if self.count == 0:
            return {'count': 0}
        return {'p50': self.percentile(50) * scale, 'p99': self.percentile(99) * scale,
                'max': self.max * scale, 'mean': self.total / self.count * scale,
                'count': self.count}
