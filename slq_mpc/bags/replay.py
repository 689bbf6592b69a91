"""Replay a bag with its original timing: :class:`BagPlayer` and ``slq-mpc replay``.

``slq-mpc replay BAG [--rate R] [--topics ...] [--clock [HZ]] [--delay S] [--loop]``

Messages are published as recorded (raw CDR bytes) at wall time
``t0 + (log_time - first_log_time) / rate``; publishers use the recorded offered QoS (as
``ros2 bag play``: the common profile of the recorded publishers with keep-last history, the
ROS default if they differ or none was recorded). With ``--clock`` a ``rosgraph_msgs/Clock``
on ``/clock`` carries the bag's log time, before each message and at HZ [Hz] in between.
The whole selection is read and checked before anything is published.
"""
from __future__ import annotations

import argparse
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

from slq_mpc.bags.bagfile import BagMessage, BagReader, qos_from_dict
from slq_mpc.bags.interfaces import message_class
from slq_mpc.bags.errors import BagError

_COMPAT_KEYS = ('reliability', 'durability', 'deadline', 'liveliness',
                'liveliness_lease_duration')


def replay_qos(offers: Iterable[dict]) -> Any:
    """The QoS ``ros2 bag play`` would offer for a topic recorded with ``offers``."""
    from rclpy.qos import QoSProfile
    offers = list(offers)
    if not offers:
        return QoSProfile(depth=10)
    ref = offers[0]
    if any(any(o.get(k) != ref.get(k) for k in _COMPAT_KEYS) for o in offers[1:]):
        return QoSProfile(depth=10)
    return qos_from_dict(ref)


@dataclass(frozen=True)
class ReplayStats:
    """Result of a replay: messages published, per topic counts, bag span and wall time [s]."""

    published: int
    topic_counts: dict
    bag_duration_s: float
    wall_time_s: float
    max_lateness_s: float


class BagPlayer:
    """Publish a bag's messages from ``node`` with the recorded timing.

    rate: playback speed factor (2.0 = twice as fast); topics: subset (each must exist);
    clock: publish /clock from the log times; clock_hz: /clock rate between messages [Hz].
    :meth:`play` blocks (run the node's executor in another thread); :meth:`stop` ends it.
    """

    def __init__(self, node: Any, bag: str | Path, rate: float = 1.0,
                 topics: Iterable[str] | None = None, clock: bool = False,
                 clock_hz: float = 100.0):
        if not rate > 0:
            raise BagError(f'replay rate must be > 0, got {rate}')
        self.node, self.rate, self.clock, self.clock_hz = node, float(rate), clock, clock_hz
        with BagReader(bag) as reader:
            self.messages: list[BagMessage] = reader.read_all(topics)
            self.topic_info = {n: t for n, t in reader.topics.items()
                               if topics is None or n in set(topics)}
        self._pubs = {}
        for name, info in self.topic_info.items():
            try:
                cls = message_class(info.type)
            except BagError as exc:
                raise BagError(f'bag {bag}: topic {name}: {exc}') from None
            self._pubs[name] = node.create_publisher(cls, name, replay_qos(info.qos_profiles))
        self._clock_pub = None
        if clock:
            from rclpy.qos import QoSProfile
            from rosgraph_msgs.msg import Clock
            self._clock_pub = node.create_publisher(Clock, '/clock', QoSProfile(depth=10))
        self._stop = threading.Event()

    def wait_for_subscribers(self, timeout_s: float = 2.0) -> bool:
        """Wait until every publisher has a matched subscription (or ``timeout_s`` [s])."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if all(p.get_subscription_count() > 0 for p in self._pubs.values()):
                return True
            time.sleep(0.01)
        return False

    def stop(self) -> None:
        self._stop.set()

    def _publish_clock(self, t_ns: int) -> None:
        from rosgraph_msgs.msg import Clock
        m = Clock()
        m.clock.sec, m.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
        self._clock_pub.publish(m)

    def play(self, sleep: Callable[[float], None] = time.sleep) -> ReplayStats:
        """Publish every message at its scaled time; returns :class:`ReplayStats`."""
        msgs = self.messages
        counts: dict[str, int] = {}
        if not msgs:
            return ReplayStats(0, counts, 0.0, 0.0, 0.0)
        b0 = msgs[0].log_time
        w0 = time.monotonic()
        late = 0.0
        clock_dt_ns = int(1e9 / self.clock_hz) if self.clock and self.clock_hz > 0 else 0
        next_clock = b0
        for m in msgs:
            if self._stop.is_set():
                break
            # /clock ticks between the previous and this message
            while clock_dt_ns and next_clock < m.log_time and not self._stop.is_set():
                self._sleep_until(w0 + (next_clock - b0) * 1e-9 / self.rate, sleep)
                self._publish_clock(next_clock)
                next_clock += clock_dt_ns
            target = w0 + (m.log_time - b0) * 1e-9 / self.rate
            self._sleep_until(target, sleep)
            if self._clock_pub is not None:
                self._publish_clock(m.log_time)
                next_clock = m.log_time + clock_dt_ns
            self._pubs[m.topic].publish(m.data)
            late = max(late, time.monotonic() - target)
            counts[m.topic] = counts.get(m.topic, 0) + 1
        return ReplayStats(sum(counts.values()), counts, (msgs[-1].log_time - b0) * 1e-9,
                           time.monotonic() - w0, late)

    @staticmethod
    def _sleep_until(t: float, sleep: Callable[[float], None]) -> None:
        dt = t - time.monotonic()
        if dt > 0.002:
            sleep(dt - 0.001)
        while time.monotonic() < t:  # short spin for sub-ms accuracy
            pass

    def close(self) -> None:
        for p in self._pubs.values():
            self.node.destroy_publisher(p)
        if self._clock_pub is not None:
            self.node.destroy_publisher(self._clock_pub)
        self._pubs = {}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='slq-mpc replay', description=__doc__.split('\n')[0])
    p.add_argument('bag', help='bag directory')
    p.add_argument('--rate', type=float, default=1.0, help='playback speed factor')
    p.add_argument('--topics', nargs='+', default=None, help='only these topics')
    p.add_argument('--clock', nargs='?', type=float, const=100.0, default=None,
                   metavar='HZ', help='publish /clock from the bag time (default 100 Hz)')
    p.add_argument('--delay', type=float, default=0.5,
                   help='wait S seconds for subscribers to match before playing')
    p.add_argument('--loop', action='store_true', help='play again and again until Ctrl-C')
    return p


def main(argv: list[str]) -> int:
    """Entry point of ``slq-mpc replay``; returns the exit code."""
    args, ros_args = _parser().parse_known_args(argv)
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from slq_mpc.env import apply_ros_env_defaults
    apply_ros_env_defaults()
    rclpy.init(args=['slq_mpc_player', *ros_args])
    node = rclpy.create_node('slq_mpc_player')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    rc = 0
    player = None
    try:
        player = BagPlayer(node, args.bag, rate=args.rate, topics=args.topics,
                           clock=args.clock is not None, clock_hz=args.clock or 100.0)
        spinner.start()
        player.wait_for_subscribers(args.delay)
        while True:
            stats = player.play()
            print(f'slq-mpc replay: published {stats.published} messages '
                  f'({stats.bag_duration_s:.3f} s of bag in {stats.wall_time_s:.3f} s, '
                  f'max lateness {stats.max_lateness_s * 1e3:.1f} ms): {stats.topic_counts}')
            if not args.loop or not rclpy.ok():
                break
    except BagError as exc:
        print(f'slq-mpc replay: {exc}', file=sys.stderr)
        rc = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        if player is not None:
            player.stop()
    finally:
        if player is not None:
            player.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
