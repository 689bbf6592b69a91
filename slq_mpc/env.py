"""Process environment defaults: DDS stays on loopback unless the user says otherwise."""
from __future__ import annotations

import os


def apply_ros_env_defaults(env: dict | None = None) -> dict:
    """Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless already set; return the env.

    Call before ``rclpy.init()``; with ``env`` given (for child processes) that
    mapping is updated instead of ``os.environ``.
    """
    target = os.environ if env is None else env
    target.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return target
