"""Planar (SE(2)) functions shared by the models, the runtime and the tools: angles and frames.

Headings are about the world z axis [rad]; a body frame has x forward, y left.
"""
from __future__ import annotations

import math

import numpy as np


def wrap_angle(a):
    """An angle (or array of angles) [rad] wrapped to [-pi, pi)."""
    if isinstance(a, float) or isinstance(a, int):
        return (a + math.pi) % (2.0 * math.pi) - math.pi
    return (np.asarray(a, float) + np.pi) % (2.0 * np.pi) - np.pi


def unwrap_heading(theta_now: float, theta_goal: float) -> float:
    """``theta_goal + 2 pi k`` closest to ``theta_now`` (in (now - pi, now + pi]) [rad]."""
    return float(theta_now + (math.pi - (math.pi - (theta_goal - theta_now)) % (2 * math.pi)))


def body_to_world(theta: float, v_body) -> np.ndarray:
    """Body-frame planar velocity ``(v_x, v_y, omega)`` -> world ``(xdot, ydot, thetadot)``."""
    vx, vy, w = (float(v) for v in v_body[:3])
    c, s = math.cos(theta), math.sin(theta)
    return np.array([c * vx - s * vy, s * vx + c * vy, w])


def world_to_body(theta: float, v_world) -> np.ndarray:
    """World ``(xdot, ydot, thetadot)`` -> body-frame ``(v_x, v_y, omega)``."""
    xd, yd, w = (float(v) for v in v_world[:3])
    c, s = math.cos(theta), math.sin(theta)
    return np.array([c * xd + s * yd, -s * xd + c * yd, w])
