"""Record topics to a rosbag2 MCAP bag: :class:`BagRecorder` and ``slq-mpc record``.

``slq-mpc record -o DIR [--topics /a /b ...] [--all] [--duration S] [--every TOPIC:N ...]``

Like ``ros2 bag record``: topic types come from the ROS graph, subscriptions are raw (the CDR
bytes go to the bag untouched), their QoS is adapted to the publishers' offers (reliable /
transient local only if every publisher offers it) and the offers are stored in the bag.
Topics that appear later are picked up by a graph poll. ``log_time`` is the node clock at
reception (sim time with ``use_sim_time``), ``publish_time`` the DDS source timestamp when the
RMW reports one. Ctrl-C, SIGTERM or ``--duration`` end the recording; the bag is always
closed into a valid file. ``--every /slq_mpc/plan:50:2`` keeps the first 2 of every 50
messages of a topic (the plan is ~130 kB at up to 100 Hz; the regression needs a sample of
consecutive plan pairs, not all).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any, Iterable

from slq_mpc.bags.bagfile import BagWriter, qos_to_dict
from slq_mpc.bags.interfaces import message_class, normalize_type_name
from slq_mpc.bags.errors import BagError

DEFAULT_DEPTH = 100  # subscription queue depth [messages]


def _hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/') if part)


class BagRecorder:
    """Record topics seen by an existing rclpy ``node`` into a bag.

    node: the node that owns the subscriptions (its executor delivers the messages);
    output: a bag directory path (a new :class:`BagWriter`) or an open :class:`BagWriter`;
    topics: topic names to record; all_topics: record every non-hidden topic;
    poll_period: graph poll period [s] for topics / publishers that appear later;
    every: {topic: N or (N, K)} keeps the first K (default 1) of every N messages of a topic.
    Call :meth:`close` to stop and finish the bag (returns the bag directory).
    """

    def __init__(self, node: Any, output: str | os.PathLike | BagWriter,
                 topics: Iterable[str] = (), all_topics: bool = False,
                 poll_period: float = 0.2, depth: int = DEFAULT_DEPTH,
                 every: dict[str, int] | None = None):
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
        self._subs: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._closed = False
        self.poll_graph()
        # the graph is polled on the steady clock: with use_sim_time a recorder that starts
        # before the simulator still finds its topics (sim time stands still until then)
        from rclpy.clock import Clock, ClockType
        self._timer = node.create_timer(poll_period, self.poll_graph,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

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
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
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
        writer, clock = self.writer, self.node.get_clock()
        (keep_n, keep_k), seen = self.every.get(name, (1, 1)), [0]

        def on_message(data: bytes, info: Any) -> None:
            if writer.closed:
                return
            seen[0] += 1
            if (seen[0] - 1) % keep_n >= keep_k:
                return
            src = info.get('source_timestamp') if isinstance(info, dict) else None
            now = clock.now().nanoseconds
            try:
                writer.write(name, data, now, int(src) if src else now)
            except BagError:
                if not writer.closed:  # closed concurrently: drop; anything else is real
                    raise

        self._subs[name] = self.node.create_subscription(cls, name, on_message, qos, raw=True)
        self.node.get_logger().info(f'recording {name} [{type_name}]')

    def close(self) -> Path:
        """Stop recording and (if it owns the writer) finish the bag; returns its directory."""
        if not self._closed:
            self._closed = True
            self.node.destroy_timer(self._timer)
            for sub in self._subs.values():
                self.node.destroy_subscription(sub)
            self._subs.clear()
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
