"""``slq-mpc live-view`` over real DDS and a real WebSocket client: the test publishes a ground
truth, an estimate, the end-effector point, a goal, a plan, its planned path and the
planner's diagnostics; a Foxglove protocol client subscribes to every channel and checks the
decoded values against what was published. Domains 61-62."""
from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip('foxglove')
pytest.importorskip('websockets')
pytest.importorskip('google.protobuf')

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from geometry_msgs.msg import PointStamped, PoseStamped  # noqa: E402
from nav_msgs.msg import Odometry, Path  # noqa: E402
from rclpy.node import Node  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from foxglove_client import SUBPROTOCOLS, FoxgloveClient  # noqa: E402
from ros_support import Spinner, ros_context  # noqa: E402
from slq_mpc.errors import ConfigError  # noqa: E402
from slq_mpc.experiments.live_view import CHANNELS, LiveView  # noqa: E402
from slq_mpc.models.robot import load_robot  # noqa: E402
from slq_mpc.ros import conversions as cv  # noqa: E402
from slq_mpc.ros.plan_message import plan_to_msg  # noqa: E402
from slq_mpc.ros.qos import GOAL_QOS, PLAN_QOS  # noqa: E402
from test_viz_markers import make_policy  # noqa: E402

pytestmark = pytest.mark.ros

NS = '/robot1'
GOAL = (2.0, 1.0, 0.5)
T_GOAL, T_PLAN = 1.0, 1.5
TRUTH = (0.8, 0.25, 0.3)          # at t = 2.0 + 0.05 k
ESTIMATE = (0.81, 0.27, 0.31)
EE_DELTA = np.array([0.003, -0.004, 0.012])   # ground-truth EE point - hold point [m]
PLANNER_RATE = '87.5'


class Publisher(Node):
    """The system as the live view sees it, in namespace ``NS``."""

    def __init__(self, ctx):
        super().__init__('fake_system', namespace=NS, context=ctx)
        self.truth = self.create_publisher(Odometry, 'ground_truth/odom', 10)
        self.estimate = self.create_publisher(Odometry, 'base_estimate', 10)
        self.ee = self.create_publisher(PointStamped, 'ground_truth/ee_point', 10)
        self.goal = self.create_publisher(PoseStamped, 'goal_pose', GOAL_QOS)
        self.plan = self.create_publisher(Float64MultiArray, 'plan', PLAN_QOS)
        self.path = self.create_publisher(Path, 'planned_path', PLAN_QOS)
        self.diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)

    def matched(self) -> bool:
        return all(p.get_subscription_count() >= 1 for p in (
            self.truth, self.estimate, self.ee, self.goal, self.plan, self.path, self.diag))


def diagnostics(name: str, rate: str) -> DiagnosticArray:
    st = DiagnosticStatus(name=name, message='converged: ok', values=[
        KeyValue(key='replan_rate_hz', value=rate), KeyValue(key='solve_time_ms', value='4.5'),
        KeyValue(key='lq_iterations', value='3'), KeyValue(key='seq', value='12')])
    return DiagnosticArray(status=[st])


def publish_stream(pub: Publisher, spin: Spinner, policy, hold, k: int) -> float:
    """One round of the streams at sim time 2.0 + 0.05 k; returns that time."""
    t = 2.0 + 0.05 * k
    pub.truth.publish(cv.odometry_to_msg(cv.BasePose(t, 'world', *TRUTH)))
    pub.estimate.publish(cv.odometry_to_msg(cv.BasePose(t, 'world', *ESTIMATE)))
    ee = PointStamped()
    ee.header.stamp, ee.header.frame_id = cv.sec_to_time(t), 'world'
    ee.point.x, ee.point.y, ee.point.z = (float(v) for v in hold + EE_DELTA)
    pub.ee.publish(ee)
    pub.path.publish(cv.planned_path_to_msg(policy, 'world'))
    pub.diag.publish(diagnostics(f'{NS}/planner', PLANNER_RATE))
    pub.diag.publish(diagnostics('/other/planner', '1.0'))     # another robot's planner
    spin.for_(0.05)
    return t


def collect(client: FoxgloveClient, pub, spin, policy, hold, want, timeout_s=20.0) -> dict:
    """Publish rounds until every topic in ``want`` has delivered (>= 3 rounds)."""
    got: dict = {}
    end, k = time.monotonic() + timeout_s, 0
    while time.monotonic() < end:
        publish_stream(pub, spin, policy, hold, k)
        k += 1
        for r in client.poll(0.02):
            got.setdefault(r.topic, []).append(r)
        if k >= 20 and set(want) <= set(got):
            break
    return got


@pytest.fixture()
def running_view():
    """A LiveView of ``NS`` on domain 61 spinning in a thread, and a publisher node."""
    robot = load_robot('if1')
    view = LiveView(NS, port=0, robot=robot, domain_id=61, rate_hz=50.0, plan_rate_hz=20.0)
    stop = threading.Event()
    th = threading.Thread(target=view.spin, kwargs={'stop': stop}, daemon=True)
    th.start()
    try:
        with ros_context(61) as ctx:
            pub = Publisher(ctx)
            spin = Spinner(ctx, pub)
            assert spin.until(pub.matched, 15.0), 'live view did not subscribe'
            yield view, pub, spin, robot
            spin.shutdown()
            pub.destroy_node()
    finally:
        stop.set()
        th.join(5.0)
        view.close()


def last(got, topic):
    return got[f'{NS}/{topic}'][-1]


def test_live_view_serves_the_published_system(running_view):
    view, pub, spin, robot = running_view
    policy = make_policy(robot, t0=T_PLAN)
    hold = robot.ee_positions(policy.x_nom[:1])[0]
    with FoxgloveClient(view.port) as client:
        assert client.subprotocol == SUBPROTOCOLS[0]
        topics = [f'{NS}/{name}' for name in CHANNELS]
        assert client.wait_for_topics(topics), sorted(client.topics())
        assert client.server_info['op'] == 'serverInfo'
        client.subscribe(topics)
        client.poll(0.3)
        pub.goal.publish(cv.goal_pose_to_msg(T_GOAL, 'world', *GOAL))
        spin.for_(0.2)
        pub.plan.publish(plan_to_msg(policy, seq=12))
        got = collect(client, pub, spin, policy, hold, topics)
    assert set(topics) <= set(got), sorted(set(topics) - set(got))
    check_poses(got, policy)
    check_scenes(got, robot, policy, hold)
    check_plots(got, policy, hold)
    assert client.times and max(client.times) >= int(2.0e9)      # server time = sim time


def check_poses(got, policy) -> None:
    truth = last(got, 'ground_truth/pose')
    p = truth.msg.pose.position
    assert (p.x, p.y) == TRUTH[:2] and truth.msg.frame_id == 'world'
    assert truth.log_time == truth.msg.timestamp.seconds * 10**9 + truth.msg.timestamp.nanos
    q = truth.msg.pose.orientation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(TRUTH[2])
    est = last(got, 'base_estimate/pose').msg.pose.position
    assert (est.x, est.y) == ESTIMATE[:2]
    frames = {(tf.parent_frame_id, tf.child_frame_id): tf for r in got[f'{NS}/tf']
              for tf in r.msg.transforms}
    assert frames[('world', 'base_link')].translation.x == TRUTH[0]
    assert frames[('world', 'base_estimate')].translation.y == ESTIMATE[1]
    path = last(got, 'planned_path').msg
    assert len(path.poses) == len(policy.times)
    assert [ps.position.x for ps in path.poses] == pytest.approx(policy.x_nom[:, 0])
    goal = last(got, 'goal').msg
    assert (goal.poses[0].position.x, goal.poses[0].position.y) == GOAL[:2]


def check_scenes(got, robot, policy, hold) -> None:
    goal_scene = last(got, 'goal_markers').msg
    assert [d.type for d in goal_scene.deletions] == [1]
    (arrow,) = goal_scene.entities
    assert arrow.id == 'goal/0' and arrow.arrows[0].pose.position.x == GOAL[0]
    plan = {e.id: e for e in last(got, 'plan_markers').msg.entities}
    assert set(plan) == {'ee_path/0', 'footprint/0', 'ee_hold/0'}
    np.testing.assert_allclose([(p.x, p.y, p.z) for p in plan['ee_path/0'].lines[0].points],
                               robot.ee_positions(policy.x_nom), atol=1e-9)
    s = plan['ee_hold/0'].spheres[0].pose.position
    np.testing.assert_allclose((s.x, s.y, s.z), hold, atol=1e-12)
    ee = last(got, 'planned_ee_path').msg
    np.testing.assert_allclose([(p.position.x, p.position.y, p.position.z) for p in ee.poses],
                               robot.ee_positions(policy.x_nom), atol=1e-9)
    ids = {e.id for r in got[f'{NS}/robot'] for e in r.msg.entities}
    assert ids == {'truth_footprint/0', 'ee_point/0'}


def check_plots(got, policy, hold) -> None:
    track = last(got, 'plots/tracking').msg
    assert track['base_to_goal_m'] == pytest.approx(math.hypot(TRUTH[0] - GOAL[0],
                                                               TRUTH[1] - GOAL[1]))
    assert track['heading_to_goal_rad'] == pytest.approx(abs(TRUTH[2] - GOAL[2]))
    assert track['estimate_error_m'] == pytest.approx(math.hypot(0.01, 0.02))
    t = track['t']
    planned = (np.interp(t, policy.times, policy.x_nom[:, 0]),
               np.interp(t, policy.times, policy.x_nom[:, 1]))
    assert track['base_to_plan_m'] == pytest.approx(
        math.hypot(TRUTH[0] - planned[0], TRUTH[1] - planned[1]), abs=1e-9)
    ee = last(got, 'plots/ee_deviation').msg
    assert ee['deviation_mm'] == pytest.approx(1e3 * np.linalg.norm(EE_DELTA))
    assert ee['dz_mm'] == pytest.approx(12.0)
    rep = last(got, 'plots/replanning').msg
    assert rep['planner_rate_hz'] == float(PLANNER_RATE)         # not the other robot's
    assert (rep['solve_time_ms'], rep['lq_iterations'], rep['seq']) == (4.5, 3.0, 12.0)
    assert 5.0 < rep['path_rate_hz'] < 40.0                      # ~14 paths/s were sent
    assert rep['paths'] >= 10


def test_live_view_rejects_non_positive_rates():
    with pytest.raises(ConfigError, match='rates must be > 0'):
        LiveView(port=0, rate_hz=0.0)


def layout_topics(node) -> set:
    """The topics a Foxglove layout refers to (3D panel topics, plot series)."""
    out = set()
    if isinstance(node, dict):
        out |= set(node.get('topics', {}))
        if isinstance(node.get('value'), str):
            out.add(node['value'].split('.')[0])
        for v in node.values():
            out |= layout_topics(v)
    elif isinstance(node, list):
        for v in node:
            out |= layout_topics(v)
    return out


def test_live_view_command_serves_the_namespaced_channels(tmp_path):
    layout = tmp_path / 'layout.json'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'slq_mpc.cli', 'live-view', '--namespace', 'robot2',
         '--port', '0', '--duration', '20', '--domain-id', '62', '--layout', str(layout)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = proc.stdout.readline()
        assert 'ws://127.0.0.1:' in line, line + proc.stdout.read()
        port = int(line.split('ws://127.0.0.1:')[1].split()[0])
        assert 'Foxglove layout' in proc.stdout.readline()
        with FoxgloveClient(port) as client:
            assert client.wait_for_topics(['/robot2/tf', '/robot2/plots/tracking'])
            schemas = {t: c['schemaName'] for t, c in client.topics().items()}
            assert schemas['/robot2/plan_markers'] == 'foxglove.SceneUpdate'
            assert client.topics()['/robot2/plots/replanning']['encoding'] == 'json'
            used = layout_topics(json.loads(layout.read_text()))
            assert len(used) >= 10 and used <= set(schemas), used - set(schemas)
        busy = subprocess.run(
            [sys.executable, '-m', 'slq_mpc.cli', 'live-view', '--port', str(port),
             '--duration', '1', '--domain-id', '62'], capture_output=True, text=True,
            timeout=60)
        assert busy.returncode == 2 and f'cannot serve on 127.0.0.1:{port}' in busy.stderr
    finally:
        proc.terminate()
        proc.wait(10)
