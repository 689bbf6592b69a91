"""A node in an rclpy context of its own, for the tools that watch the running system (the
demo's monitor, the live view): created on a domain, spun on the caller's thread, closed."""
from __future__ import annotations

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from slq_mpc.ros.node_main import spin_for


class GraphObserver:
    """Node ``name`` in ``namespace`` on ``domain_id`` (None: ``ROS_DOMAIN_ID``). rclpy
    installs no signal handlers, so Ctrl-C raises KeyboardInterrupt in the caller (which then
    stops what it started) instead of silently shutting the context down."""

    def __init__(self, name: str, domain_id: int | None = None, namespace: str = ''):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, namespace=namespace or '/', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)

    def ok(self) -> bool:
        return self.ctx.ok()

    def spin(self, duration_s: float) -> None:
        """Process messages for ``duration_s`` of wall time."""
        spin_for(self.executor, duration_s)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
