"""Two complete robots in one domain and one simulated world: one simulator hosting both
(one /clock), a controller and a planner per robot under /robot1 and /robot2. Each reaches
its own goal and neither hears the other (slow: five node processes)."""
from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from slq_mpc.experiments.launcher import NodeProcesses, node_command, system_env  # noqa: E402
from slq_mpc.experiments.monitor import SystemMonitor  # noqa: E402

DOMAIN = 53
ROBOTS = {'robot1': ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),      # start, goal (x, y, yaw)
          'robot2': ((0.0, 3.0, 0.0), (0.8, 3.3, 0.3))}
REACHED_M = 0.02


def _commands() -> dict:
    starts = [v for start, _ in ROBOTS.values() for v in start]
    out = {'simulator': node_command('simulator', {'robots': list(ROBOTS),
                                                   'robot_start_poses': starts})}
    for ns in ROBOTS:
        out[f'{ns}_controller'] = node_command('controller', namespace=f'/{ns}')
        out[f'{ns}_planner'] = node_command('planner', namespace=f'/{ns}')
    return out


def _wait(monitors, kids, cond, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        for m in monitors.values():
            m.spin(0.05)
        assert not kids.dead(), kids.log_tail(kids.dead()[0])
        if cond():
            return True
    return False


@pytest.mark.slow
@pytest.mark.ros
def test_two_robots_share_a_world_and_keep_to_themselves(tmp_path):
    with NodeProcesses(tmp_path, system_env(DOMAIN)) as kids:
        for name, args in _commands().items():
            kids.start(name, args, nice=5 if 'planner' in name else None)
        monitors = {ns: SystemMonitor(DOMAIN, f'/{ns}', ee=False, paths=False,
                                      name=f'monitor_{ns}') for ns in ROBOTS}
        try:
            node = monitors['robot1'].node

            def ready():
                return all(m.log.truth_pose and m.goal_listeners() >= 1
                           and node.count_publishers(f'/{ns}/plan') >= 1
                           and node.count_publishers(f'/{ns}/track_controller/commands') >= 1
                           and node.count_publishers(f'/{ns}/base_estimate') >= 1
                           for ns, m in monitors.items())
            assert _wait(monitors, kids, ready, 120.0), 'nodes not ready'
            _wait(monitors, kids, lambda: False, 2.0)       # the rest of the graph
            for ns in ROBOTS:       # one planner and one controller per robot, no more
                assert node.count_publishers(f'/{ns}/plan') == 1
                assert node.count_publishers(f'/{ns}/track_controller/commands') == 1
                # the robot's controller and this test's monitor of that robot
                assert node.count_subscribers(f'/{ns}/plan') == 2
            assert node.count_publishers('/plan') == 0
            assert node.count_publishers('/clock') == 1
            for ns, (start, goal) in ROBOTS.items():
                np.testing.assert_allclose(monitors[ns].log.truth_pose[-1][:2], start[:2],
                                           atol=0.01)
                monitors[ns].send_goal(np.array([goal]))

            def gap(ns):
                pose = np.array(monitors[ns].log.truth_pose[-1])
                return float(np.hypot(*(pose[:2] - np.array(ROBOTS[ns][1][:2]))))

            assert _wait(monitors, kids, lambda: all(gap(ns) < REACHED_M for ns in ROBOTS),
                         240.0), {ns: gap(ns) for ns in ROBOTS}
        finally:
            for m in monitors.values():
                m.close()
