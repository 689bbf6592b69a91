"""IF1 model parameters (config/if1.yaml): IRB 4600 arm, tracked base, planner weights
(ROS-free). The kinematics and the problem are the generic mobile manipulator's
(:mod:`slq_mpc.models.if1`, :mod:`slq_mpc.models.robot`)."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from slq_mpc.config import load_yaml
from slq_mpc.core.errors import ProblemDefinitionError
from slq_mpc.models.base import DifferentialBase
from slq_mpc.models.irb4600 import ArmParams

NX = 9
NU = 9


@dataclass(frozen=True)
class If1Params:
    """IF1 model parameters (config/if1.yaml; provenance [S]/[C]/[P] documented there).

    arm: IRB 4600 kinematics and limits
    b: half track gauge [m];  d: CoR -> reference point offset, + forward [m]
    mount_xyz: (3,) arm base position in the base reference frame [m]
    mount_rpy: (3,) arm base orientation in the base reference frame [rad]
    v_max: base planar speed limit [m/s];  w_max: yaw-rate limit [rad/s]
    R_diag, Qf_diag: (9,) cost weights of eq. (5)
    k_ee: end-effector hold gain [1/s];  limit_weight: soft-limit penalty weight
    docking_weight [1/m], docking_eps_m [m]: terminal docking term (see :func:`if1_problem`)
    base_geometry: dict of URDF/simulator base dimensions [m, kg]
    """

    arm: ArmParams
    b: float
    d: float
    mount_xyz: np.ndarray
    mount_rpy: np.ndarray
    v_max: float
    w_max: float
    R_diag: np.ndarray
    Qf_diag: np.ndarray
    k_ee: float
    limit_weight: float
    horizon_s: float
    base_geometry: dict
    docking_weight: float = 0.0
    docking_eps_m: float = 0.01
    max_track_speed: float = 0.5

    @staticmethod
    def from_dict(cfg: dict) -> 'If1Params':
        """Build from the parsed config/if1.yaml dict; errors name the bad field."""
        try:
            base, plan = cfg['base'], cfg['planner']
            arm = ArmParams.from_dict(cfg['arm'])
            R = np.asarray(plan['R_diag'], float)
            Qf = np.asarray(plan['Qf_diag'], float)
            out = If1Params(
                arm=arm, b=float(base['half_gauge_b']), d=float(base['cor_offset_d']),
                mount_xyz=np.asarray(base['arm_mount_xyz'], float),
                mount_rpy=np.asarray(base['arm_mount_rpy'], float),
                v_max=float(base['max_speed']), w_max=float(base['max_yaw_rate']),
                R_diag=R, Qf_diag=Qf, k_ee=float(plan['ee_hold_gain']),
                limit_weight=float(plan.get('limit_weight', 100.0)),
                horizon_s=float(plan.get('horizon_s', 15.0)),
                docking_weight=float(plan.get('docking_weight', 0.0)),
                docking_eps_m=float(plan.get('docking_eps_m', 0.01)),
                max_track_speed=float(base.get('max_track_speed', 0.5)),
                base_geometry={k: base[k] for k in (
                    'mass_kg', 'com_xyz', 'length', 'width', 'hull_height',
                    'track_length', 'track_width', 'track_height') if k in base})
        except KeyError as exc:
            raise ProblemDefinitionError(f'config if1: missing field {exc}') from exc
        if R.shape != (NU,) or np.any(R <= 0):
            raise ProblemDefinitionError('planner.R_diag must have 9 positive entries')
        if Qf.shape != (NX,) or np.any(Qf < 0):
            raise ProblemDefinitionError('planner.Qf_diag must have 9 entries >= 0')
        if out.mount_xyz.shape != (3,) or out.mount_rpy.shape != (3,):
            raise ProblemDefinitionError('base.arm_mount_xyz/rpy must have 3 entries')
        if out.b <= 0:
            raise ProblemDefinitionError('base.half_gauge_b must be > 0')
        if out.docking_weight < 0 or out.docking_eps_m <= 0:
            raise ProblemDefinitionError('planner.docking_weight must be >= 0 and '
                                         'planner.docking_eps_m > 0')
        return out

    @staticmethod
    def from_config(name: str = 'if1') -> 'If1Params':
        """Load ``config/<name>.yaml``."""
        return If1Params.from_dict(load_yaml(name))

    def with_(self, **kw) -> 'If1Params':
        """A copy with some fields replaced (e.g. ``params.with_(d=0.1)``)."""
        return replace(self, **kw)

    def base_model(self) -> DifferentialBase:
        """The tracked base: half gauge b, CoR offset d, track speed limit."""
        return DifferentialBase(self.b, self.d, self.max_track_speed)

    @property
    def x_lb(self) -> np.ndarray:
        """(9,) soft state lower bounds (base unbounded) [m, m, rad, rad x6]."""
        return np.concatenate([[-np.inf] * 3, self.arm.q_lower])

    @property
    def x_ub(self) -> np.ndarray:
        return np.concatenate([[np.inf] * 3, self.arm.q_upper])

    @property
    def u_ub(self) -> np.ndarray:
        """(9,) soft input bounds |u| <= u_ub (xdot, ydot each <= v_max)."""
        return np.concatenate([[self.v_max, self.v_max, self.w_max], self.arm.qd_max])
