"""ABB IRB 4600-40/2.55 forward kinematics (ROS-free).

The chain is the one of the ROS-Industrial support package (see ``config/if1.yaml`` and
docs/models.md): joint ``i`` sits at ``origin_xyz[i]`` in the frame of link ``i-1`` (zero rpy)
and rotates about its ``axis`` (x, y or z of that frame). ``link_6`` is the flange;
``tool0`` is the flange rotated by ``tool0_rpy`` (+90 deg about y), same origin.

All positions are in the **arm base frame** (``base_link`` of the arm), metres; rotations are
3x3 matrices mapping tool/flange coordinates into the arm base frame.

Two evaluators of the same chain are provided:

* :func:`fk_sx` builds CasADi SX expressions (for the optimal-control problem),
* :func:`fk_np` / :func:`fk_np_batch` evaluate in numpy (simulator, plots, tests).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from slq_mpc.config import load_yaml
from slq_mpc.core.errors import ProblemDefinitionError
from slq_mpc.models.spatial import rot_np, rot_sx, rpy_np

N_JOINTS = 6
__all__ = ['ArmParams', 'fk_np', 'fk_np_batch', 'fk_sx', 'rot_np', 'rot_sx', 'rpy_np',
           'wrist_singularity_distance']
_AXES = {'x': 0, 'y': 1, 'z': 2}


@dataclass(frozen=True)
class ArmParams:
    """Kinematic data of a serial 6R arm with zero-rpy joint frames.

    origins: (6, 3) joint origins in the previous link frame [m]
    axes: (6,) axis index per joint (0=x, 1=y, 2=z) in the joint frame
    q_lower, q_upper: (6,) joint limits [rad];  qd_max: (6,) joint speed limits [rad/s]
    tool0_rpy: (3,) fixed roll-pitch-yaw of tool0 w.r.t. the flange [rad]
    names: joint names (URDF)
    """

    origins: np.ndarray
    axes: tuple
    q_lower: np.ndarray
    q_upper: np.ndarray
    qd_max: np.ndarray
    tool0_rpy: np.ndarray
    names: tuple

    @staticmethod
    def from_dict(arm: dict) -> 'ArmParams':
        """Build from the ``arm:`` section of config/if1.yaml (degrees converted to rad)."""
        joints = arm.get('joints')
        if not isinstance(joints, list) or len(joints) != N_JOINTS:
            raise ProblemDefinitionError('arm.joints must list exactly 6 joints')
        try:
            origins = np.array([j['origin_xyz'] for j in joints], float)
            axes = tuple(_AXES[j['axis']] for j in joints)
            lo = np.deg2rad([float(j['lower_deg']) for j in joints])
            hi = np.deg2rad([float(j['upper_deg']) for j in joints])
            qd = np.deg2rad([float(j['speed_deg_s']) for j in joints])
            names = tuple(str(j['name']) for j in joints)
        except KeyError as exc:
            raise ProblemDefinitionError(f'arm.joints entry is missing field {exc}') from exc
        if origins.shape != (N_JOINTS, 3):
            raise ProblemDefinitionError('arm.joints[*].origin_xyz must have 3 entries')
        if np.any(lo >= hi):
            raise ProblemDefinitionError('arm.joints: lower_deg must be < upper_deg')
        rpy = np.asarray(arm.get('tool0_rpy', [0.0, np.pi / 2, 0.0]), float)
        for a in (origins, lo, hi, qd, rpy):
            a.setflags(write=False)
        return ArmParams(origins, axes, lo, hi, qd, rpy, names)

    @staticmethod
    def from_config(name: str = 'if1') -> 'ArmParams':
        """Load the ``arm:`` section of ``config/<name>.yaml``."""
        return ArmParams.from_dict(load_yaml(name)['arm'])


# ----------------------------------------------------------------------------- numpy
def fk_np(arm: ArmParams, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
    """Forward kinematics in numpy.

    q: (6,) joint angles [rad]. Returns ``(p_flange (3,), R_tool0 (3, 3), frames)`` in the
    arm base frame, where ``frames`` is the list of the six link frames ``(p (3,), R (3, 3))``
    (link_1 .. link_6 = flange). tool0 has the flange origin.
    """
    q = np.asarray(q, float).reshape(-1)
    if q.shape != (N_JOINTS,):
        raise ProblemDefinitionError(f'q must have 6 entries, got {q.shape}')
    p = np.zeros(3)
    R = np.eye(3)
    frames = []
    for i in range(N_JOINTS):
        p = p + R @ arm.origins[i]
        R = R @ rot_np(arm.axes[i], q[i])
        frames.append((p.copy(), R.copy()))
    return p, R @ rpy_np(arm.tool0_rpy), frames


def fk_np_batch(arm: ArmParams, q: np.ndarray) -> np.ndarray:
    """Flange positions for many configurations: q (N, 6) [rad] -> (N, 3) [m], arm base frame."""
    q = np.atleast_2d(np.asarray(q, float))
    n = q.shape[0]
    p = np.zeros((n, 3))
    R = np.tile(np.eye(3), (n, 1, 1))
    for i in range(N_JOINTS):
        p = p + R @ arm.origins[i]
        c, s = np.cos(q[:, i]), np.sin(q[:, i])
        E = np.zeros((n, 3, 3))
        a = arm.axes[i]
        j, k = [(1, 2), (2, 0), (0, 1)][a]
        E[:, a, a] = 1.0
        E[:, j, j] = c
        E[:, k, k] = c
        E[:, j, k] = -s
        E[:, k, j] = s
        R = R @ E
    return p


# ----------------------------------------------------------------------------- CasADi
def fk_sx(arm: ArmParams, q: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Forward kinematics as CasADi SX: q (6, 1) -> (p_flange (3, 1), R_tool0 (3, 3)).

    Arm base frame, metres. Same chain as :func:`fk_np`.
    """
    if q.shape[0] != N_JOINTS:
        raise ProblemDefinitionError(f'q must have 6 rows, got {q.shape}')
    p = ca.SX.zeros(3, 1)
    R = ca.SX.eye(3)
    for i in range(N_JOINTS):
        p = p + ca.mtimes(R, ca.DM(arm.origins[i]))
        R = ca.mtimes(R, rot_sx(arm.axes[i], q[i]))
    return p, ca.mtimes(R, ca.DM(rpy_np(arm.tool0_rpy)))


def wrist_singularity_distance(q: np.ndarray) -> np.ndarray:
    """Fig. 4 distance delta = q5^2 [rad^2] to the wrist singularity q5 = 0 (axes 4, 6 aligned).

    q: (..., 6) joint angles [rad]; returns (...,).
    """
    return np.asarray(q, float)[..., 4] ** 2
