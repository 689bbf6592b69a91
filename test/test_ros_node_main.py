"""The nodes' main(): the spinning thread's SCHED_FIFO priority (``executor_priority``)."""
from __future__ import annotations

import os
import threading

import pytest

pytest.importorskip('rclpy')

from slq_mpc.ros import node_main  # noqa: E402


class _Node:
    """The parts of a node that ``_executor_priority`` reads."""

    def __init__(self, priority):
        self.priority, self.logged = priority, []

    def has_parameter(self, name):
        return self.priority is not None and name == 'executor_priority'

    def get_parameter(self, name):
        return type('P', (), {'value': self.priority})()

    def get_logger(self):
        node = self
        return type('L', (), {'info': lambda _s, m: node.logged.append(('info', m)),
                              'warning': lambda _s, m: node.logged.append(('warn', m))})()


def _in_thread(priority):
    """Policy of a fresh thread after ``_executor_priority`` ran in it, and the log."""
    node, out = _Node(priority), {}

    def run():
        node_main._executor_priority(node)
        out['policy'] = os.sched_getscheduler(0)
    t = threading.Thread(target=run)
    t.start()
    t.join()
    return out['policy'], node.logged


def test_node_main_executor_priority_sets_fifo_or_warns():
    policy, logged = _in_thread(5)
    if logged and logged[0][0] == 'warn':           # no rtprio limit here: normal priority
        assert policy == os.SCHED_OTHER and 'refused' in logged[0][1]
    else:
        assert policy == os.SCHED_FIFO and 'priority 5' in logged[0][1]


@pytest.mark.parametrize('priority', [0, None])
def test_node_main_executor_priority_off_leaves_normal_scheduling(priority):
    assert _in_thread(priority) == (os.SCHED_OTHER, [])


def test_node_main_executor_priority_must_stay_below_the_real_time_thread():
    """Both nodes with a real-time thread refuse an executor at or above it (0: no order)."""
    from slq_mpc.errors import ConfigError
    from slq_mpc.ros.controller_settings import ControllerNodeSettings
    from slq_mpc.ros.simulator_node import SimulatorNodeSettings
    from slq_mpc.sim.errors import SimConfigError
    with pytest.raises(ConfigError, match='executor_priority=80 must be below'):
        ControllerNodeSettings(executor_priority=80)
    with pytest.raises(SimConfigError, match='executor_priority=70 must be below'):
        SimulatorNodeSettings(executor_priority=70)
    assert ControllerNodeSettings(realtime_priority=0, executor_priority=90)
    assert SimulatorNodeSettings(executor_priority=69).executor_priority == 69
