"""Process environment defaults: DDS stays on loopback unless the user says otherwise; the
scheduling niceness of the node processes that slq_mpc starts itself (demo, soak)."""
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


# Scheduling: the recorder and the planner yield the CPU to the 250 Hz controller and the
# simulator when the 2 cores are contended (a 178-ms controller stall at a run's start, during
# the planner's cold solve, once made one end-effector transient of 35 mm; in the soak at 5x
# the planner otherwise takes the simulator's share). Raising niceness needs no privileges.
NICENESS = {'recorder': 10, 'planner': 5}


def nice_preexec(name: str):
    """``preexec_fn`` for ``subprocess.Popen`` that applies :data:`NICENESS` to ``name``."""
    inc = NICENESS.get(name, 0)
    return (lambda: os.nice(inc)) if inc else None
