"""Mobile manipulators from a URDF and a short YAML (ROS-free): :func:`load_robot` and
:class:`MobileManipulator`, the one robot model the planner, controller, simulator and
benchmarks share.

State ``x`` (nx = 3 + n) and input ``u = xdot`` (nu = nx):

=========  ===========  ===========================================  ============
index      name         meaning                                      unit
=========  ===========  ===========================================  ============
0          x            base_link origin, world x                    m
1          y            base_link origin, world y                    m
2          theta        base heading about world z                   rad
3 .. 2+n   q_1 .. q_n   arm joints in chain order (``joint_names``)  rad or m
=========  ===========  ===========================================  ============

The arm is the serial chain of the URDF from ``base_link`` to ``ee_link``
(:mod:`slq_mpc.models.urdf`); the base model is ``differential`` or ``omnidirectional``
(:mod:`slq_mpc.models.base`); the problem is :func:`slq_mpc.models.ocp.build_problem`.
Robot files: ``config/robots/<name>.yaml`` (fields: docs/robots.md).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np

from slq_mpc.core.problem import OcpProblem
from slq_mpc.errors import ConfigError
from slq_mpc.models import urdf
from slq_mpc.models.base import DifferentialBase, OmniBase
from slq_mpc.models.ocp import ParamLayout, build_parameters, build_problem, check_state
from slq_mpc.models.resources import resolve_uri, robot_yaml_path
from slq_mpc.models.robot_config import (RobotSpec, parse_base, parse_home, parse_joints,
                                         parse_robot_file, read_yaml)
from slq_mpc.models.spatial import rot_np, rot_sx
from slq_mpc.settings import setting

N_BASE = 3


def _frozen(a) -> np.ndarray:
    a = np.array(a, float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class MobileManipulator:
    """A mobile manipulator: base model, arm chain, limits and planner defaults.

    q_lower, q_upper: (n,) joint limits [rad or m] (+-inf for continuous joints);
    qd_max: (n,) joint speed limits [rad/s or m/s]; q_home: (n,) start posture;
    R_diag: (nu,), Qf_diag: (nx,) weights of eq. (5); k_ee [1/s], limit_weight,
    horizon_s [s], docking_weight [1/m], docking_eps_m [m]: planner defaults;
    base_height_m: height of base_link above the ground [m]; footprint_m: (2,) support
    polygon length and width [m] (0: unknown); root_link: the URDF root; base_in_root:
    base_link in the root frame; link_masses: URDF inertial mass per link [kg];
    urdf_path: the URDF file (None if generated); source: the robot YAML (or origin);
    drive_joints: names of the (left, right) drive encoders in joint_states (differential
    bases; empty for omnidirectional ones, whose odometry is a body twist).
    """

    name: str
    base: DifferentialBase | OmniBase
    chain: urdf.Chain
    q_lower: np.ndarray
    q_upper: np.ndarray
    qd_max: np.ndarray
    q_home: np.ndarray
    R_diag: np.ndarray
    Qf_diag: np.ndarray
    k_ee: float
    limit_weight: float
    horizon_s: float
    docking_weight: float
    docking_eps_m: float
    base_height_m: float
    footprint_m: np.ndarray
    root_link: str
    base_in_root: urdf.Transform
    urdf_text: str = field(repr=False)
    urdf_path: Path | None = None
    link_masses: dict = field(default_factory=dict, repr=False)
    source: str = ''
    description: str = ''
    drive_joints: tuple = ()

    # ------------------------------------------------------------------ sizes, names
    @property
    def n_arm(self) -> int:
        return len(self.chain.joints)

    @property
    def nx(self) -> int:
        return N_BASE + self.n_arm

    @property
    def nu(self) -> int:
        return self.nx

    @property
    def joint_names(self) -> tuple[str, ...]:
        """URDF names of the arm joints, chain order (= x[3:])."""
        return self.chain.joint_names

    @property
    def base_link(self) -> str:
        return self.chain.base_link

    @property
    def ee_link(self) -> str:
        return self.chain.ee_link

    @property
    def mount(self) -> urdf.Transform:
        """base_link -> parent frame of the first arm joint (the arm mount)."""
        return self.chain.mount

    @property
    def p_layout(self) -> ParamLayout:
        return ParamLayout(self.nx)

    # ------------------------------------------------------------------ limits
    @property
    def x_lb(self) -> np.ndarray:
        """(nx,) soft state lower bounds (base unbounded)."""
        return np.concatenate([[-np.inf] * N_BASE, self.q_lower])

    @property
    def x_ub(self) -> np.ndarray:
        return np.concatenate([[np.inf] * N_BASE, self.q_upper])

    @property
    def u_ub(self) -> np.ndarray:
        """(nu,) soft input bounds |u| <= u_ub: base speed limits, then joint speeds."""
        return np.concatenate([self.base.u_ub(), self.qd_max])

    def planner_defaults(self) -> dict:
        """Planner parameters whose defaults come from the robot."""
        return {'horizon_s': float(self.horizon_s), 'R_diag': tuple(map(float, self.R_diag)),
                'Qf_diag': tuple(map(float, self.Qf_diag)), 'ee_hold_gain': float(self.k_ee),
                'docking_weight': float(self.docking_weight)}

    def home_state(self, xy=(0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
        """(nx,) state with the base at ``xy`` [m], heading ``yaw`` [rad], arm at home."""
        return np.concatenate([[float(xy[0]), float(xy[1]), float(yaw)], self.q_home])

    @cached_property
    def fingerprint(self) -> str:
        """16 hex digits of a hash of the URDF and every resolved setting: equal robots
        have equal fingerprints, whatever the comments or layout of their files."""
        data = {'name': self.name, 'base_kind': self.base.kind,
                'base': dataclasses.asdict(self.base), 'base_link': self.base_link,
                'ee_link': self.ee_link, 'joints': list(self.joint_names)}
        for k in ('q_lower', 'q_upper', 'qd_max', 'q_home', 'R_diag', 'Qf_diag',
                  'footprint_m', 'k_ee', 'limit_weight', 'horizon_s', 'docking_weight',
                  'docking_eps_m', 'base_height_m'):
            data[k] = np.asarray(getattr(self, k), float).tolist()
        blob = self.urdf_text + json.dumps(data, sort_keys=True, default=repr)
        return hashlib.sha256(blob.encode('utf-8')).hexdigest()[:16]

    def with_(self, **kw) -> 'MobileManipulator':
        """A copy with some fields replaced (its fingerprint follows)."""
        return dataclasses.replace(self, **kw)

    # ------------------------------------------------------------------ kinematics
    def ee_position_sx(self, x: ca.SX) -> ca.SX:
        """World-frame ee_link origin r_ee(x) (3, 1) [m] as CasADi SX, x (nx, 1)."""
        p_base, _ = urdf.fk_sx(self.chain, x[N_BASE:])
        Rz = rot_sx(2, x[2])
        return ca.vertcat(x[0], x[1], self.base_height_m) + ca.mtimes(Rz, p_base)

    def ee_pose(self, x) -> tuple[np.ndarray, np.ndarray]:
        """World-frame ee_link position (3,) [m] and rotation (3, 3) for state x (nx,)."""
        x = check_state(x, self.nx, f'{self.name} state')
        p_base, R_base = urdf.fk_np(self.chain, x[N_BASE:])
        Rz = rot_np(2, x[2])
        return np.array([x[0], x[1], self.base_height_m]) + Rz @ p_base, Rz @ R_base

    def ee_position(self, x) -> np.ndarray:
        """World-frame ee_link origin (3,) [m] for state x (nx,)."""
        return self.ee_pose(x)[0]

    def ee_positions(self, xs: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`ee_position`: xs (N, nx) -> (N, 3) [m], world frame."""
        xs = np.atleast_2d(np.asarray(xs, float))
        if xs.shape[1] != self.nx:
            check_state(xs[0], self.nx, f'{self.name} states')
        pb = urdf.fk_np_batch(self.chain, xs[:, N_BASE:])
        c, s = np.cos(xs[:, 2]), np.sin(xs[:, 2])
        return np.stack([xs[:, 0] + c * pb[:, 0] - s * pb[:, 1],
                         xs[:, 1] + s * pb[:, 0] + c * pb[:, 1],
                         self.base_height_m + pb[:, 2]], axis=1)

    @cached_property
    def _ee_functions(self) -> tuple[ca.Function, ca.Function]:
        x = ca.SX.sym('x', self.nx)
        r = self.ee_position_sx(x)
        return (ca.Function('r_ee', [x], [r], ['x'], ['r_ee']),
                ca.Function('J_ee', [x], [ca.jacobian(r, x)], ['x'], ['J_ee']))

    def ee_position_function(self) -> ca.Function:
        """CasADi Function ``r_ee(x) -> (3,)`` world frame [m]."""
        return self._ee_functions[0]

    def ee_jacobian(self, x) -> np.ndarray:
        """d r_ee / d x (3, nx) at state x (world frame; AD of the SX expression)."""
        return np.asarray(self._ee_functions[1](check_state(x, self.nx)))

    # ------------------------------------------------------------------ problem
    def problem(self, ee_mode: str = 'hold', ee_form: str = 'velocity',
                weights: dict | None = None, heading_cost: str = 'quadratic',
                name: str | None = None) -> OcpProblem:
        """The planning problem (:func:`slq_mpc.models.ocp.build_problem`)."""
        return build_problem(self, ee_mode, ee_form, weights, heading_cost, name)

    def parameters(self, x_goal, ee_point=None, k_ee: float | None = None,
                   fig8: tuple[float, float, float] = (0.0, 0.0, 1.0), t0: float = 0.0,
                   docking: tuple[float, float] | None = None) -> np.ndarray:
        """Its parameter vector p (:func:`slq_mpc.models.ocp.build_parameters`)."""
        return build_parameters(self, x_goal, ee_point, k_ee, fig8, t0, docking)


# ----------------------------------------------------------------------------- building
def _per_joint(values: tuple, n: int, what: str, where: str) -> np.ndarray:
    if len(values) not in (1, n):
        raise ConfigError(f'{what} needs 1 or {n} values (one per arm joint), got '
                          f'{len(values)} in {where}')
    return np.broadcast_to(np.asarray(values, float), (n,))


def _home(spec: RobotSpec, chain: urdf.Chain, lo, hi) -> np.ndarray:
    names = chain.joint_names
    unknown = sorted(set(spec.home) - set(names))
    if unknown:
        raise ConfigError(f'home: {unknown} are not arm joints (chain: {", ".join(names)}) '
                          f'in {spec.where}')
    q = np.clip(np.zeros(len(names)), lo, hi)
    for i, n in enumerate(names):
        if n in spec.home:
            v = float(spec.home[n])
            if not lo[i] <= v <= hi[i]:
                raise ConfigError(f'home.{n}={v} is outside the joint limits [{lo[i]}, '
                                  f'{hi[i]}] in {spec.where}')
            q[i] = v
    return q


def _masses(robot) -> dict:
    return {ln.name: float(ln.inertial.mass) if ln.inertial is not None and
            ln.inertial.mass is not None else 0.0 for ln in robot.links}


def build_robot(spec: RobotSpec) -> MobileManipulator:
    """The :class:`MobileManipulator` of a validated spec (URDF checked, chain extracted)."""
    where = f'{spec.urdf_path or "URDF"} (robot {spec.where})'
    tree = urdf.parse_urdf(spec.urdf_text, where)
    chain = urdf.extract_chain(tree, spec.base_link, spec.ee_link, where, spec.joints)
    root = tree.get_root()
    base_in_root = urdf.transform_between(tree, root, spec.base_link, where)
    lo = np.array([j.lower for j in chain.joints])
    hi = np.array([j.upper for j in chain.joints])
    n, pl, bf = len(chain.joints), spec.planner, spec.base_fields
    R = np.r_[pl.R_base, _per_joint(pl.R_joints, n, 'planner.R_joints', spec.where)]
    Qf = np.r_[pl.Qf_base, _per_joint(pl.Qf_joints, n, 'planner.Qf_joints', spec.where)]
    return MobileManipulator(
        name=spec.name, base=spec.base, chain=chain, q_lower=_frozen(lo), q_upper=_frozen(hi),
        qd_max=_frozen([j.velocity for j in chain.joints]),
        q_home=_frozen(_home(spec, chain, lo, hi)), R_diag=_frozen(R), Qf_diag=_frozen(Qf),
        k_ee=pl.ee_hold_gain, limit_weight=pl.limit_weight, horizon_s=pl.horizon_s,
        docking_weight=pl.docking_weight, docking_eps_m=pl.docking_eps_m,
        base_height_m=bf.height_m, footprint_m=_frozen(bf.footprint_m), root_link=root,
        base_in_root=base_in_root, urdf_text=spec.urdf_text, urdf_path=spec.urdf_path,
        link_masses=_masses(tree), source=spec.where, description=spec.description,
        drive_joints=tuple(getattr(bf, 'drive_joints', ())))


def spec_from_yaml(path: Path) -> RobotSpec:
    """Read and check a robot YAML and its URDF file (not yet the chain)."""
    where = str(path)
    top, rest = parse_robot_file(read_yaml(path), where)
    base, base_fields = parse_base(rest['base'], where)
    joints = parse_joints(rest['joints'], where)
    urdf_path = resolve_uri(top.urdf, path.parent, f'urdf in {where}')
    if not urdf_path.is_file():
        raise ConfigError(f'urdf {top.urdf!r}: no file {urdf_path} in {where}')
    return RobotSpec(name=top.name or path.stem, description=top.description,
                     urdf_text=urdf.read_urdf(urdf_path), urdf_path=urdf_path,
                     base_link=top.base_link, ee_link=top.ee_link, base=base,
                     base_fields=base_fields, planner=top.planner, joints=joints,
                     home=parse_home(rest['home'], where), where=where)


def load_robot(name_or_path: str | Path) -> MobileManipulator:
    """The robot named ``name_or_path`` in ``config/robots/`` or described by that YAML
    file; ConfigError (naming the element and the file) for any bad input."""
    return build_robot(spec_from_yaml(robot_yaml_path(name_or_path)))


def robot_setting():
    """The ``robot`` parameter of the planner, controller and simulator nodes (one
    definition): a robot name in ``config/robots/`` or the path of a robot YAML."""
    return setting('if1', 'robot: a name in config/robots/ (if1, tiago, omni_panda) or the '
                   'path of a robot YAML (docs/robots.md); the nodes of one system must '
                   'agree', read_only=True)
