"""Lockstep simulation: the nodes wait for each other so that a run is deterministic.

With ``sync.mode: lockstep`` (parameters shared by the three nodes):

* the simulator, after each control step's physics, publishes that step's sensor messages,
  then ``lockstep/step`` (``std_msgs/Header``: stamp = the step's sim time, frame_id = the
  sensor messages of the step as ``<topic>@<stamp ns>``), then /clock; it advances only
  when the controller has answered the step on ``lockstep/controller`` (stamp = the step,
  frame_id = ``base_estimate@<stamp ns>`` when it published an estimate) and both of its
  commands for that step have arrived;
* the controller ticks at the step once its clock, the step's manifest and every sensor
  message the manifest names are there, and, when a planner takes part, the planner's
  answer for the newest replanning instant a plan may come from: a plan starting at ``t_j``
  is used from ``t_j + plan_latency_s`` on;
* the planner replans at the multiples of ``replan_period_s`` of sim time, once the
  controller has answered that instant, from the estimate it names and the joint state of
  that instant, and answers each instant on ``lockstep/planner`` (after the plan, if any).

Like Gazebo's lockstep, the simulation then runs as fast as the slowest node allows and
gives the same result whatever the load. A node that waits longer than ``timeout_s`` (wall
time) for its peer goes on and logs an error: the run is then no longer deterministic.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from slq_mpc.ros.conversions import sec_to_time, time_to_sec
from slq_mpc.settings import setting, validate

SYNC_MODES = ('realtime', 'lockstep')
STEP_TOPIC, CONTROLLER_TOPIC, PLANNER_TOPIC = ('lockstep/step', 'lockstep/controller',
                                               'lockstep/planner')
LOCKSTEP_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
STAMP_EPS_S = 1e-6       #: stamps this close are the same instant


@dataclass(frozen=True)
class SyncSettings:
    """How the nodes keep time with each other (shared by simulator, controller, planner)."""

    mode: str = setting('realtime', 'realtime: each node on its own schedule; lockstep: the '
                        'nodes wait for each other, deterministic for a seed '
                        '(slq_mpc.ros.lockstep)', choices=SYNC_MODES, read_only=True)
    replan_period_s: float = setting(0.02, 'lockstep: the planner replans at the multiples '
                                     'of this sim time', 's', 0.001, 10.0)
    plan_latency_s: float = setting(0.02, 'lockstep: a plan starting at t is used from t + '
                                    'this on (the planning delay it models)', 's', 0.0, 10.0)
    with_planner: bool = setting(True, 'lockstep: the simulator takes its first step once a '
                                 'controller and a planner have joined (false: a '
                                 'controller only)')
    timeout_s: float = setting(10.0, 'lockstep: a node waits at most this long (wall) for a '
                               'peer, then goes on and logs an error', 's', 0.01, 3600.0)

    def __post_init__(self):
        validate(self)

    @property
    def lockstep(self) -> bool:
        return self.mode == 'lockstep'


def header(t: float, text: str = '') -> Header:
    """A lockstep message: stamp ``t`` [s], ``frame_id`` = ``text``."""
    return Header(stamp=sec_to_time(t), frame_id=text)


class Answers:
    """The newest lockstep answer received on a topic, with a wait for a stamp (thread-safe:
    written by the executor thread, waited for by another)."""

    def __init__(self):
        self._cond = threading.Condition()
        self.stamp = -1.0
        self.text = ''
        self.history: dict[int, str] = {}   # step (ns) -> text, the recent ones
        self.seen = False

    def on_message(self, msg: Header) -> None:
        t = time_to_sec(msg.stamp)
        with self._cond:
            self.seen = True
            if t > self.stamp:
                self.stamp, self.text = t, msg.frame_id
            self.history[round(t * 1e9)] = msg.frame_id
            if len(self.history) > 256:
                for k in sorted(self.history)[:128]:
                    del self.history[k]
            self._cond.notify_all()

    def text_at(self, t: float) -> str | None:
        with self._cond:
            return self.history.get(round(t * 1e9))

    def wait_for(self, t: float, timeout_s: float, stop: threading.Event | None = None
                 ) -> bool:
        """Until an answer stamped ``>= t`` arrived (True) or ``timeout_s`` passed."""
        end = time.monotonic() + timeout_s
        with self._cond:
            while self.stamp < t - STAMP_EPS_S:
                left = end - time.monotonic()
                if left <= 0.0 or (stop is not None and stop.is_set()):
                    return False
                self._cond.wait(min(left, 0.1))
        return True

    def notify(self) -> None:
        """Wake the waiters (something they may be waiting for besides an answer came)."""
        with self._cond:
            self._cond.notify_all()

    def wait_any(self, timeout_s: float) -> None:
        """Until the next answer or :meth:`notify`, at most ``timeout_s``."""
        with self._cond:
            self._cond.wait(timeout_s)


def manifest(items: list[str]) -> str:
    """The text of a lockstep message naming messages ``items``: ``'<topic>@<stamp ns>'``
    (or ``'plan@<seq>'``)."""
    return ' '.join(items)


def parse_manifest(text: str | None) -> dict[str, int]:
    """``{name: integer}`` of a lockstep message's text (see :func:`manifest`)."""
    out = {}
    for item in (text or '').split():
        name, _, value = item.partition('@')
        if value.isdigit():
            out[name] = int(value)
    return out


def latest_instant(t: float, period_s: float) -> float:
    """The newest multiple of ``period_s`` at or before ``t`` [s]."""
    return int((t + STAMP_EPS_S) // period_s) * period_s
