"""Record topics to a rosbag2 MCAP bag: :class:`BagRecorder` and ``slq-mpc record``.

``slq-mpc record -o DIR [--topics /a /b ...] [--all] [--duration S] [--every TOPIC:N ...]``

Like ``ros2 bag record``: topic types come from the ROS graph, subscriptions are raw (the CDR
bytes go to the bag untouched), their QoS is adapted to the publishers' offers (reliable /
transient local only if every publisher offers it) and the offers are stored in the bag.
Topics that appear later are picked up by a graph poll. The subscriptions are not spun: every
``drain_period`` (10 ms) one timer callback takes every message that arrived (a Python
executor callback per message cost most of the recorder's CPU at the demo's ~800 messages/s).
``log_time`` is the node clock at reception (sim time with ``use_sim_time``): the clock when
the message is taken, less the time since the RMW received it (its receive timestamp; not
before 0, the sim time before the first /clock, nor before the topic's previous message:
sim time may run slower than the wall clock);
``publish_time`` the DDS source timestamp when the RMW reports one. Ctrl-C, SIGTERM or
``--duration`` end the recording; the bag is always closed into a valid file.
``--every /slq_mpc/plan:50:2`` keeps the first 2 of every 50 messages of a topic (the plan is
~130 kB at up to 100 Hz; the regression needs a sample of consecutive plan pairs, not all).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any, Iterable

from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from slq_mpc.bags.bagfile import BagWriter, qos_to_dict
from slq_mpc.bags.errors import BagError
from slq_mpc.bags.interfaces import message_class, normalize_type_name
from slq_mpc.ros.polled_topic import input_node

DEFAULT_DEPTH = 100  # subscription queue depth [messages]: 0.4 s of a 250 Hz topic
DRAIN_PERIOD_S = 0.01  # how often the arrived messages are taken [s]


def _hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/') if part)


class _Recorded:
    """One recorded topic: its raw subscription and the ``every`` decimation (keep the
    first K of every N messages)."""

    def __init__(self, sub: Any, cls: type, every: tuple[int, int]):
        self.sub, self.cls = sub, cls
        self.keep_n, self.keep_k = every
        self.seen = 0
        self.last_log = 0    #: log time of the last message written [ns]

    def take_all(self) -> list[tuple[bytes, dict]]:
        """The (CDR bytes, message info) of every message that arrived and is kept."""
        out = []
        with self.sub.handle:
            while True:
                got = self.sub.handle.take_message(self.cls, True)
                if got is None:
                    return out
                self.seen += 1
                if (self.seen - 1) % self.keep_n < self.keep_k:
                    out.append((got[0], got[1] if isinstance(got[1], dict) else {}))


class BagRecorder:
    """Record topics seen by an existing rclpy ``node`` into a bag.

    node: the node that owns the subscriptions (its executor delivers the messages);
    output: a bag directory path (a new :class:`BagWriter`) or an open :class:`BagWriter`;
    topics: topic names to record; all_topics: record every non-hidden topic;
    poll_period: graph poll period [s] for topics / publishers that appear later;
    drain_period: period [s] of taking the arrived messages (steady clock);
    every: {topic: N or (N, K)} keeps the first K (default 1) of every N messages of a topic.
    Call :meth:`close` to stop and finish the bag (returns the bag directory).
    """

    def __init__(self, node: Any, output: str | os.PathLike | BagWriter,
                 topics: Iterable[str] = (), all_topics: bool = False,
                 poll_period: float = 0.2, depth: int = DEFAULT_DEPTH,
                 every: dict[str, int] | None = None, drain_period: float = DRAIN_PERIOD_S):
        self.node = node
        self.every = {node.resolve_topic_name(k): (v if isinstance(v, tuple) else (int(v), 1))
                      for k, v in (every or {}).items()}
        if any(not 1 <= k <= n for n, k in self.every.values()):
            raise BagError(f'BagRecorder: decimation needs 1 <= K <= N, got {self.every}')
        self.writer = output if isinstance(output, BagWriter) else BagWriter(output)
        self._owns_writer = not isinstance(output, BagWriter)
        self.topics = [node.resolve_topic_name(t) for t in topics]
        self.all_topics = bool(all_topics)
        if not self.topics and not self.all_topics:
            raise BagError('BagRecorder: give topics or all_topics=True')
        self.depth = int(depth)
        self._subs: dict[str, _Recorded] = {}
        self._skipped: set[str] = set()
        self._closed = False
        self._inputs = input_node(node)     # never spun: its messages are taken by drain()
        self.poll_graph()
        # the graph is polled on the steady clock: with use_sim_time a recorder that starts
        # before the simulator still finds its topics (sim time stands still until then)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = node.create_timer(poll_period, self.poll_graph, clock=steady)
        self._drain_timer = node.create_timer(drain_period, self.drain, clock=steady)

    @property
    def subscribed(self) -> list[str]:
        """Topics currently recorded."""
        return sorted(self._subs)

    def poll_graph(self) -> None:
        """Subscribe to every selected topic whose type is now known from the graph."""
        if self._closed:
            return
        for name, types in self.node.get_topic_names_and_types():
            if name in self._subs or name in self._skipped:
                continue
            if self.topics and name not in self.topics:
                continue
            if not self.topics and (_hidden(name)):
                continue
            if len(types) != 1:
                self.node.get_logger().warning(f'not recording {name}: several types {types}')
                self._skipped.add(name)
                continue
            infos = self.node.get_publishers_info_by_topic(name)
            if not infos:
                continue  # known only from subscribers yet: wait for a publisher's QoS
            self._subscribe(name, normalize_type_name(types[0]), infos)

    def _subscribe(self, name: str, type_name: str, infos: list) -> None:
        try:
            cls = message_class(type_name)
        except BagError as exc:
            self.node.get_logger().warning(f'not recording {name}: {exc}')
            self._skipped.add(name)
            return
        offers = [qos_to_dict(i.qos_profile) for i in infos]
        hashes = {str(i.topic_type_hash) for i in infos
                  if str(i.topic_type_hash).startswith('RIHS01_')}
        self.writer.add_topic(name, type_name, offers,
                              topic_type_hash=hashes.pop() if len(hashes) == 1 else None)
        qos = QoSProfile(depth=self.depth)
        rel = [int(i.qos_profile.reliability) for i in infos]
        dur = [int(i.qos_profile.durability) for i in infos]
        qos.reliability = (ReliabilityPolicy.RELIABLE if rel and all(r == 1 for r in rel)
                           else ReliabilityPolicy.BEST_EFFORT)
        qos.durability = (DurabilityPolicy.TRANSIENT_LOCAL if dur and all(d == 1 for d in dur)
                          else DurabilityPolicy.VOLATILE)
        sub = self._inputs.create_subscription(cls, name, lambda _m: None, qos, raw=True)
        self._subs[name] = _Recorded(sub, cls, self.every.get(name, (1, 1)))
        self.node.get_logger().info(f'recording {name} [{type_name}]')

    def drain(self) -> None:
        """Write every message that arrived since the last call (``every`` applied)."""
        if self._closed or self.writer.closed:
            return
        now_node, now_wall = self.node.get_clock().now().nanoseconds, time.time_ns()
        for name, rec in list(self._subs.items()):
            for data, info in rec.take_all():
                received = int(info.get('received_timestamp') or 0)
                log = max(0, now_node - max(0, now_wall - received)) if received else now_node
                log = rec.last_log = max(log, rec.last_log)     # in reception order
                src = int(info.get('source_timestamp') or 0)
                self.writer.write(name, data, log, src or log)

    def close(self) -> Path:
        """Stop recording and (if it owns the writer) finish the bag; returns its directory."""
        if not self._closed:
            self.node.destroy_timer(self._timer)
            self.node.destroy_timer(self._drain_timer)
            self.drain()                    # what arrived before the stop is kept
            self._closed = True
            for rec in self._subs.values():
                self._inputs.destroy_subscription(rec.sub)
            self._subs.clear()
            self._inputs.destroy_node()
            if self._owns_writer:
                self.writer.close()
        return self.writer.path


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='slq-mpc record', description=__doc__.split('\n')[0])
    p.add_argument('-o', '--output', required=True, help='bag directory to create')
    p.add_argument('--topics', nargs='+', default=[], help='topics to record')
    p.add_argument('--all', action='store_true', help='record every (non-hidden) topic')
    p.add_argument('--duration', type=float, default=None, help='stop after S seconds')
    p.add_argument('--every', nargs='+', default=[], metavar='TOPIC:N[:K]',
                   help='keep only the first K (default 1) of every N messages of TOPIC')
    return p


def parse_every(items: list[str]) -> dict[str, tuple[int, int]]:
    """``['/t:5', '/p:50:2']`` -> ``{'/t': (5, 1), '/p': (50, 2)}``; BagError if malformed."""
    out = {}
    for it in items:
        parts = it.split(':')
        nums = parts[1:]
        if len(parts) not in (2, 3) or not parts[0] or not all(v.isdigit() for v in nums):
            raise BagError(f'--every expects TOPIC:N[:K], got {it!r}')
        n, k = int(nums[0]), int(nums[1]) if len(nums) == 2 else 1
        if not 1 <= k <= n:
            raise BagError(f'--every needs 1 <= K <= N, got {it!r}')
        out[parts[0]] = (n, k)
    return out


def main(argv: list[str]) -> int:
    """Entry point of ``slq-mpc record``; returns the exit code."""
    args, ros_args = _parser().parse_known_args(argv)
    if not args.topics and not args.all:
        print('slq-mpc record: give --topics or --all', file=sys.stderr)
        return 2
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from slq_mpc.env import apply_ros_env_defaults
    apply_ros_env_defaults()
    try:
        every = parse_every(args.every)
        writer = BagWriter(args.output)
    except BagError as exc:
        print(f'slq-mpc record: {exc}', file=sys.stderr)
        return 1
    # SIGINT / SIGTERM only set a flag: an exception raised inside a write callback could
    # leave the bag's counters one message ahead of its data
    import signal
    from rclpy.signals import SignalHandlerOptions
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    rclpy.init(args=['slq_mpc_recorder', *ros_args],
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('slq_mpc_recorder')
    recorder = BagRecorder(node, writer, args.topics, args.all, every=every)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    t_end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while not stop and rclpy.ok() and (t_end is None or time.monotonic() < t_end):
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        recorder.close()
        writer.close()
        counts = {t.name: t.message_count for t in writer.topics().values()}
        print(f'slq-mpc record: wrote {sum(counts.values())} messages to {writer.path}: '
              f'{counts}')
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
