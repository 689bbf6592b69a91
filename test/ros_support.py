"""Test support for the ROS tests (test_ros_*, test_control_*, test_planning_*): one isolated
rclpy context per test on its own ROS_DOMAIN_ID, bounded spinning, a /clock driver."""
from __future__ import annotations

import contextlib
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from slq_mpc.env import apply_ros_env_defaults


@contextlib.contextmanager
def ros_context(domain_id: int, args: list[str] | None = None):
    """An initialised rclpy Context on ``domain_id`` (loopback discovery); shut down after."""
    apply_ros_env_defaults()
    ctx = rclpy.Context()
    rclpy.init(args=args, context=ctx, domain_id=domain_id)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


class Spinner:
    """A SingleThreadedExecutor on ``ctx`` with bounded spin functions."""

    def __init__(self, ctx, *nodes):
        self.executor = SingleThreadedExecutor(context=ctx)
        for n in nodes:
            self.executor.add_node(n)

    def until(self, cond, timeout_s: float = 5.0, step_s: float = 0.01) -> bool:
        """Spin until ``cond()`` is true or ``timeout_s`` of wall time passed; return cond()."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if cond():
                return True
            self.executor.spin_once(timeout_sec=step_s)
        return bool(cond())

    def for_(self, duration_s: float, step_s: float = 0.01) -> None:
        """Spin for ``duration_s`` of wall time."""
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=step_s)

    def shutdown(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)


def clock_msg(t: float):
    """A rosgraph_msgs/Clock at ``t`` [s]."""
    from rosgraph_msgs.msg import Clock
    from slq_mpc.ros.conversions import sec_to_time
    return Clock(clock=sec_to_time(t))
