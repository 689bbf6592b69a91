"""Rotations shared by the kinematic models (ROS-free): elementary, URDF roll-pitch-yaw and
axis-angle rotations in numpy and as CasADi SX.

Every matrix is 3x3 and maps child-frame coordinates into the parent frame.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np


def rot_np(axis: int, angle: float) -> np.ndarray:
    """Elementary rotation (3, 3) about x/y/z (axis 0/1/2) by ``angle`` [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    if axis == 0:
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    if axis == 1:
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_np(rpy: np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw (3,) [rad]: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return rot_np(2, rpy[2]) @ rot_np(1, rpy[1]) @ rot_np(0, rpy[0])


def rot_sx(axis: int, angle) -> ca.SX:
    """Elementary rotation (3, 3) SX about x/y/z (axis 0/1/2)."""
    c, s = ca.cos(angle), ca.sin(angle)
    if axis == 0:
        return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))
    if axis == 1:
        return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def _skew(k: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])


def axis_angle_np(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation (3, 3) by ``angle`` [rad] about the unit vector ``axis`` (3,) (Rodrigues)."""
    K = _skew(axis)
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def axis_angle_sx(axis: np.ndarray, angle) -> ca.SX:
    """SX twin of :func:`axis_angle_np` (``axis`` numeric, ``angle`` symbolic)."""
    K = _skew(axis)
    return ca.DM.eye(3) + ca.sin(angle) * ca.DM(K) + (1 - ca.cos(angle)) * ca.DM(K @ K)


def quaternion_np(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation matrix R (3, 3)."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2,
                      R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2,
                      R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2,
                      R[1, 0] - R[0, 1])
    return x, y, z, w


def quat_mul(a, b) -> tuple[float, float, float, float]:
    """Hamilton product a * b of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)
