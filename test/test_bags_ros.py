"""Record and replay over DDS between in-process nodes (own ROS_DOMAIN_IDs 60-79)."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from slq_mpc.bags import interfaces  # noqa: E402
from slq_mpc.bags.bagfile import BagReader, BagWriter, qos_dict  # noqa: E402
from slq_mpc.bags.record import BagRecorder  # noqa: E402
from slq_mpc.bags.replay import BagPlayer  # noqa: E402
from slq_mpc.bags.validate import validate_bag  # noqa: E402
from slq_mpc.env import apply_ros_env_defaults  # noqa: E402

pytestmark = pytest.mark.ros

# irregular publish schedule [s]
SCHEDULE = [0.0, 0.05, 0.07, 0.15, 0.16, 0.30, 0.33, 0.45, 0.46, 0.60]
TIMING_TOL_S = 0.1       # player-side schedule error [s] (loaded 2-core CI machine: one
#                          0.08-s startup hiccup seen in 6 full runs at 0.05)
MEDIAN_TOL_S = 0.01      # median delivery-interval error [s] (2-core machine under test load)
SPIKE_TOL_S = 0.100      # worst single DDS delivery delay on a loaded 2-core machine [s]


def assert_intervals(measured, expected):
    err = np.abs(np.asarray(measured) - np.asarray(expected))
    assert np.median(err) < MEDIAN_TOL_S and np.max(err) < SPIKE_TOL_S, err


class Ros:
    """An rclpy context on its own domain with a background executor."""

    def __init__(self, domain: int):
        apply_ros_env_defaults()
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.nodes = []
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self._stop = False

    def node(self, name):
        n = rclpy.create_node(name, context=self.ctx)
        self.nodes.append(n)
        self.executor.add_node(n)
        return n

    def _spin(self):
        while not self._stop and self.ctx.ok():
            self.executor.spin_once(timeout_sec=0.01)

    def start(self):
        self.thread.start()
        return self

    def close(self):
        self._stop = True
        if self.thread.is_alive():
            self.thread.join(2.0)
        self.executor.shutdown()
        for n in self.nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def wait_for(cond, timeout=5.0):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.01)
    return False


def odom(i):
    m = Odometry()
    m.header.frame_id = 'odom'
    m.pose.pose.position.x = float(i)
    m.twist.twist.linear.x = 0.1 * i
    return m


@pytest.fixture
def ros(request):
    r = Ros(request.param)
    yield r
    r.close()


@pytest.mark.parametrize('ros', [61], indirect=True)
def test_bags_record_preserves_timing_qos_and_hash(ros, tmp_path):
    src = ros.node('bag_src')
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub_odom = src.create_publisher(Odometry, '/odom', 10)
    pub_goal = src.create_publisher(PoseStamped, '/goal_pose', latched)
    rec_node = ros.node('bag_rec')
    ros.start()
    goal = PoseStamped()
    goal.pose.position.x = 4.0
    pub_goal.publish(goal)  # before the recorder subscribes: latched delivery
    rec = BagRecorder(rec_node, tmp_path / 'rec', topics=['/odom', '/goal_pose'])
    assert wait_for(lambda: rec.subscribed == ['/goal_pose', '/odom'])
    assert wait_for(lambda: pub_odom.get_subscription_count() == 1)
    graph_hash = str(src.get_publishers_info_by_topic('/odom')[0].topic_type_hash)
    t0 = time.monotonic()
    sent_ns = []
    for i, ts in enumerate(SCHEDULE):
        while time.monotonic() < t0 + ts:
            time.sleep(0.0005)
        sent_ns.append(time.time_ns())
        pub_odom.publish(odom(i))
    assert wait_for(lambda: rec.writer.topics()['/odom'].message_count == len(SCHEDULE))
    bag = rec.close()

    report = validate_bag(bag)
    assert report.ok, str(report)
    assert report.topic_counts == {'/odom': len(SCHEDULE), '/goal_pose': 1}
    with BagReader(bag) as r:
        got = r.read_all(['/odom'])
        topics = r.topics
    assert [deserialize_message(m.data, Odometry) for m in got] == \
        [odom(i) for i in range(len(SCHEDULE))]
    rec_dt = np.diff([m.log_time for m in got]) * 1e-9
    sent_dt = np.diff(sent_ns) * 1e-9
    assert_intervals(rec_dt, sent_dt)
    # publish_time is the DDS source timestamp: at or before reception, close to send
    # (100 ms / 2 ms of slack: on a loaded 2-core CI machine the publish call can come tens
    # of ms after the test took its send time; the stamp is never after the receipt)
    assert all(abs(m.publish_time - s) < 100e6 and m.publish_time <= m.log_time + 2e6
               for m, s in zip(got, sent_ns))
    pub_dt = np.diff([m.publish_time for m in got]) * 1e-9
    # source-stamp intervals follow the send intervals (median; a single publish call may
    # run late on the loaded machine: 15 ms seen once)
    assert np.median(np.abs(pub_dt - sent_dt)) < 0.002
    assert np.max(np.abs(pub_dt - sent_dt)) < SPIKE_TOL_S
    # QoS offers and type hash as the graph reports them
    assert topics['/odom'].qos_profiles[0]['reliability'] == 'reliable'
    assert topics['/odom'].qos_profiles[0]['durability'] == 'volatile'
    assert topics['/goal_pose'].qos_profiles[0]['durability'] == 'transient_local'
    assert topics['/odom'].type_hash == graph_hash == interfaces.type_hash(
        'nav_msgs/msg/Odometry')


def _bag_for_replay(path, log_times_s):
    with BagWriter(path) as w:
        w.add_topic('/odom', 'nav_msgs/msg/Odometry', [qos_dict(depth=10)])
        w.add_topic('/goal_pose', 'geometry_msgs/msg/PoseStamped',
                    [qos_dict(depth=1, durability='transient_local')])
        base = 1_000_000_000_000
        goal = PoseStamped()
        goal.pose.position.y = 2.0
        w.write_message('/goal_pose', goal, base)
        for i, t in enumerate(log_times_s):
            w.write_message('/odom', odom(i), base + int(round(t * 1e9)))
    return path


@pytest.mark.parametrize('ros, rate', [(62, 1.0), (63, 2.5)], indirect=['ros'])
def test_bags_replay_keeps_timing_and_qos(ros, tmp_path, rate):
    bag = _bag_for_replay(tmp_path / 'play', SCHEDULE)
    sink = ros.node('bag_sink')
    got, got_t, clocks, goals = [], [], [], []
    sink.create_subscription(Odometry, '/odom',
                             lambda m: (got.append(m), got_t.append(time.monotonic())), 10)
    sink.create_subscription(Clock, '/clock',
                             lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec),
                             QoSProfile(depth=100))
    player_node = ros.node('bag_player')
    player = BagPlayer(player_node, bag, rate=rate, clock=True, clock_hz=50.0)
    ros.start()
    assert wait_for(lambda: sink.count_publishers('/odom') == 1)
    assert player.wait_for_subscribers(0.3) is False  # nobody listens to /goal_pose yet
    stats = player.play()
    assert wait_for(lambda: len(got) == len(SCHEDULE), 3.0)
    assert got == [odom(i) for i in range(len(SCHEDULE))]
    assert stats.published == len(SCHEDULE) + 1
    assert stats.wall_time_s == pytest.approx(SCHEDULE[-1] / rate, abs=TIMING_TOL_S)
    assert stats.max_lateness_s < TIMING_TOL_S  # the player's own schedule
    assert_intervals(np.diff(got_t), np.diff(SCHEDULE) / rate)
    # the latched goal reaches a subscriber that comes after playback (recorded QoS used)
    late = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    sink.create_subscription(PoseStamped, '/goal_pose', goals.append, late)
    assert wait_for(lambda: len(goals) == 1, 3.0)
    assert goals[0].pose.position.y == 2.0
    # /clock: bag time, non-decreasing, ending at the last message's log time
    base = 1_000_000_000_000
    assert clocks and all(b >= a for a, b in zip(clocks, clocks[1:]))
    assert clocks[-1] == base + int(round(SCHEDULE[-1] * 1e9))
    assert clocks[0] == base
    expected_ticks = SCHEDULE[-1] * 50.0  # ~50 Hz of bag time between messages
    assert len(clocks) >= expected_ticks
    player.close()


@pytest.mark.parametrize('ros', [64], indirect=True)
def test_bags_replay_topic_subset_and_missing_topic(ros, tmp_path):
    from slq_mpc.bags.errors import BagError
    bag = _bag_for_replay(tmp_path / 'sub', SCHEDULE[:3])
    node = ros.node('bag_player2')
    p = BagPlayer(node, bag, rate=10.0, topics=['/goal_pose'])
    assert [m.topic for m in p.messages] == ['/goal_pose']
    assert node.count_publishers('/odom') == 0
    p.close()
    with pytest.raises(BagError, match='/cmd_vel'):
        BagPlayer(node, bag, topics=['/cmd_vel'])


@pytest.mark.parametrize('ros, stop', [(65, 'duration'), (66, 'sigint')], indirect=['ros'])
def test_bags_record_cli_always_writes_a_valid_bag(ros, tmp_path, stop):
    """``slq-mpc record`` in its own process, ended by --duration or Ctrl-C (SIGINT)."""
    import os
    import signal
    import subprocess
    import sys
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros.ctx.get_domain_id()))
    apply_ros_env_defaults(env)
    out = tmp_path / 'cli'
    cmd = [sys.executable, '-m', 'slq_mpc.cli', 'record', '-o', str(out), '--topics', '/odom']
    if stop == 'duration':
        cmd += ['--duration', '4']
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    src = ros.node('bag_cli_src')
    pub = src.create_publisher(Odometry, '/odom', 10)
    ros.start()
    try:
        assert wait_for(lambda: pub.get_subscription_count() == 1, 10.0)
        for i in range(5):
            pub.publish(odom(i))
            time.sleep(0.02)
        time.sleep(0.3)
        if stop == 'sigint':
            proc.send_signal(signal.SIGINT)
        output, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output
    report = validate_bag(out)
    assert report.ok, str(report) + output
    assert report.topic_counts == {'/odom': 5}
