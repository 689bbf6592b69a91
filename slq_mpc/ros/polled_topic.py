"""A topic read on demand: the newest messages are taken when the reader asks for them, with
no executor callback per message (a 250 Hz stream costs a Python callback each; a planner
that replans at up to 100 Hz needs one sample per solve).

The subscriptions live on a node of their own that is never added to an executor, in the
namespace of the node they serve (so ``-r __ns:=...`` and remappings apply to them too).
"""
from __future__ import annotations

from collections import deque

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from slq_mpc.ros.conversions import time_to_sec


class PolledTopic:
    """The recent messages of ``topic`` (up to ``depth``, in the order they arrived)."""

    def __init__(self, node: Node, msg_type, topic: str, depth: int = 1,
                 reliable: bool = False):
        qos = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE if reliable
                         else ReliabilityPolicy.BEST_EFFORT)
        self._sub = node.create_subscription(msg_type, topic, lambda _m: None, qos)
        self._type = msg_type
        self._recent: deque = deque(maxlen=max(1, depth))    # (stamp ns or None, message)
        self.taken = 0

    def _drain(self) -> None:
        with self._sub.handle:
            while True:
                got = self._sub.handle.take_message(self._type, False)
                if got is None:
                    return
                msg = got[0]
                self.taken += 1
                try:
                    key = round(time_to_sec(msg.header.stamp) * 1e9)
                except ValueError:
                    key = None                 # a bad stamp: kept for the gate to reject
                self._recent.append((key, msg))

    def newest(self):
        """The message that arrived last (None if nothing came yet)."""
        self._drain()
        return self._recent[-1][1] if self._recent else None

    def at(self, t: float, eps_s: float = 1e-6):
        """The newest message stamped ``t`` [s] (within ``eps_s``), or None."""
        self._drain()
        key = round(t * 1e9)
        for k, m in reversed(self._recent):
            if k is not None and abs(k - key) <= eps_s * 1e9:
                return m
        return None


def input_node(owner: Node) -> Node:
    """A node for :class:`PolledTopic` subscriptions beside ``owner`` (same namespace and
    context; never spun)."""
    return Node(f'{owner.get_name()}_inputs', namespace=owner.get_namespace(),
                context=owner.context, start_parameter_services=False,
                enable_rosout=False)
