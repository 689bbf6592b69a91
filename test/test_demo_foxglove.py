"""``slq-mpc demo --foxglove``: the real nodes with the live view beside them, read by a
Foxglove protocol client while the base moves (experiment B, 5 s of sim time; slow: ~1 min).
Domain 63."""
import os
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from websockets.exceptions import WebSocketException

pytest.importorskip('rclpy')
pytest.importorskip('foxglove')
pytest.importorskip('websockets')
pytest.importorskip('google.protobuf')

from foxglove_client import FoxgloveClient  # noqa: E402
from slq_mpc.experiments import demo  # noqa: E402

WANT = ('/plan_markers', '/plots/tracking', '/plots/ee_deviation', '/plots/replanning',
        '/tf', '/planned_path', '/goal_markers')


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def watch(port: int, got: dict, stop: threading.Event) -> None:
    """Connect when the live view is up; keep the last message of each topic of WANT."""
    while not stop.is_set():
        try:
            with FoxgloveClient(port) as client:
                if not client.wait_for_topics(WANT, 30.0):
                    continue
                client.subscribe(WANT)
                while not stop.is_set():
                    for r in client.poll(0.1):
                        got.setdefault(r.topic, []).append(r.msg)
        except (OSError, TimeoutError, WebSocketException) as exc:   # not up yet, or ended
            got.setdefault('errors', []).append(repr(exc))
            time.sleep(0.5)


def test_demo_parser_foxglove_port():
    assert demo._parser().parse_args(['--json', 'x', '--foxglove']).foxglove == 8765
    assert demo._parser().parse_args(['--json', 'x', '--foxglove', '9000']).foxglove == 9000
    assert demo._parser().parse_args(['--json', 'x']).foxglove is None


@pytest.mark.slow
def test_demo_with_foxglove_serves_the_running_nodes(tmp_path):
    port, got, stop = free_port(), {}, threading.Event()
    th = threading.Thread(target=watch, args=(port, got, stop), daemon=True)
    th.start()
    env = dict(os.environ, ROS_DOMAIN_ID='63', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    try:
        res = subprocess.run([sys.executable, '-m', 'slq_mpc.cli', 'demo', '--experiment', 'B',
                              '--max-duration', '5', '--foxglove', str(port), '--json',
                              str(tmp_path / 'demo.json')], env=env, capture_output=True,
                             text=True, timeout=600)
    finally:
        stop.set()
        th.join(10.0)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert f'ws://127.0.0.1:{port}' in res.stdout
    assert set(WANT) <= set(got), (sorted(got), got.get('errors'))
    plan = {e.id: e for e in got['/plan_markers'][-1].entities}
    assert len(plan['ee_path/0'].lines[0].points) >= 2
    hold = plan['ee_hold/0'].spheres[0].pose.position
    assert hold.z == pytest.approx(1.8, abs=0.05)         # experiment B holds at 1.8 m
    dist = [m['base_to_goal_m'] for m in got['/plots/tracking'] if m['base_to_goal_m']]
    assert dist[0] > 2.0 and dist[-1] < dist[0] - 0.1      # the base approached the goal
    assert max(m['deviation_mm'] for m in got['/plots/ee_deviation']) < 100.0
    rates = [m['planner_rate_hz'] for m in got['/plots/replanning'] if m['planner_rate_hz']]
    assert rates and np.median(rates) > 1.0
    assert got['/plots/replanning'][-1]['paths'] > 10
