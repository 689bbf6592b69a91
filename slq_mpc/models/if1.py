"""IF1 kinematic model: tracked base (two-wheel model) + ABB IRB 4600 (Sec. IV-A), ROS-free.

State and input (kinematic model, ``xdot = f(x, u) = u``):

=====  ==========  ===========================================  ========
index  name        meaning                                      unit
=====  ==========  ===========================================  ========
0      x_c         base reference point, world x                m
1      y_c         base reference point, world y                m
2      theta       base heading about world z                   rad
3..8   q1..q6      arm joint angles                             rad
=====  ==========  ===========================================  ========

``u`` has the same layout with time derivatives (m/s, rad/s). The base reference point is the
ground point under the geometric centre of the tracks (the URDF ``base_link`` frame).

Parameter vector ``p`` of :func:`if1_problem` (build it with :func:`if1_parameters`):

==========  =====  ===========================================================
slice       size   meaning
==========  =====  ===========================================================
P_XR        9      goal state x_r of the terminal cost [m, m, rad, rad x6]
P_EE        3      end-effector hold point / reference centre, world [m]
P_KEE       1      end-effector feedback gain k_ee [1/s] (velocity form)
P_FIG       3      figure-eight: amplitude a_x, a_y [m], period T [s]
P_T0        1      time at which the reference starts (tau = t - t0) [s]
P_DOCK      2      docking term of the terminal cost: weight w [1/m], scale eps [m]
==========  =====  ===========================================================
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from slq_mpc.config import load_yaml
from slq_mpc.core.errors import ProblemDefinitionError
from slq_mpc.core.problem import OcpProblem, diagonal_weights
from slq_mpc.models import irb4600
from slq_mpc.models.base import DifferentialBase
from slq_mpc.models.irb4600 import ArmParams

NX = 9
#: joint-state names of the track encoders (left, right): belt travel [m], belt speed [m/s]
TRACK_JOINTS = ('track_left', 'track_right')
NU = 9
IX_X, IX_Y, IX_THETA = 0, 1, 2
IX_Q = slice(3, 9)
BASE = slice(0, 3)

P_XR = slice(0, 9)
P_EE = slice(9, 12)
P_KEE = 12
P_FIG = slice(13, 16)
P_T0 = 16
P_DOCK = slice(17, 19)
NP = 19

EE_MODES = ('hold', 'free', 'track')
EE_FORMS = ('velocity', 'position')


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


# ------------------------------------------------------------------------- kinematics
def _check_x(x) -> np.ndarray:
    x = np.asarray(x, float).reshape(-1)
    if x.shape != (NX,):
        raise ValueError(f'IF1 state must have 9 entries, got {x.shape}')
    return x


def ee_position_sx(params: If1Params, x: ca.SX) -> ca.SX:
    """World-frame tool0 (= flange) origin r_ee(x) (3, 1) [m] as CasADi SX."""
    p_arm, _ = irb4600.fk_sx(params.arm, x[3:9])
    Rm = ca.DM(irb4600.rpy_np(params.mount_rpy))
    p_base = ca.DM(params.mount_xyz) + ca.mtimes(Rm, p_arm)
    Rz = irb4600.rot_sx(2, x[IX_THETA])
    return ca.vertcat(x[IX_X], x[IX_Y], 0) + ca.mtimes(Rz, p_base)


def ee_pose(params: If1Params, x) -> tuple[np.ndarray, np.ndarray]:
    """World-frame tool0 position (3,) [m] and rotation (3, 3) for state x (9,)."""
    x = _check_x(x)
    p_arm, R_arm, _ = irb4600.fk_np(params.arm, x[IX_Q])
    Rm = irb4600.rpy_np(params.mount_rpy)
    Rz = irb4600.rot_np(2, x[IX_THETA])
    p = np.array([x[0], x[1], 0.0]) + Rz @ (params.mount_xyz + Rm @ p_arm)
    return p, Rz @ Rm @ R_arm


def ee_position(params: If1Params, x) -> np.ndarray:
    """World-frame end-effector (tool0) position (3,) [m] for state x (9,)."""
    return ee_pose(params, x)[0]


def ee_positions(params: If1Params, xs: np.ndarray) -> np.ndarray:
    """Vectorised :func:`ee_position`: xs (N, 9) -> (N, 3) [m], world frame."""
    xs = np.atleast_2d(np.asarray(xs, float))
    p_arm = irb4600.fk_np_batch(params.arm, xs[:, IX_Q])
    pb = params.mount_xyz + p_arm @ irb4600.rpy_np(params.mount_rpy).T
    c, s = np.cos(xs[:, 2]), np.sin(xs[:, 2])
    return np.stack([xs[:, 0] + c * pb[:, 0] - s * pb[:, 1],
                     xs[:, 1] + s * pb[:, 0] + c * pb[:, 1], pb[:, 2]], axis=1)


# ------------------------------------------------------------------------- reference
def figure_eight_sx(t, p: ca.SX) -> ca.SX:
    """Figure-eight r_ref(t) (3, 1) [m], world frame, from the parameter vector.

    ``tau = t - t0``, ``w = 2 pi / T``:
    ``r = c + [a_x sin(w tau), a_y sin(w tau) cos(w tau), 0]`` (starts at the centre c, one
    loop per period, zero net motion).
    """
    c, ax, ay, T = p[P_EE], p[P_FIG.start], p[P_FIG.start + 1], p[P_FIG.start + 2]
    w = 2 * np.pi / T
    tau = t - p[P_T0]
    return c + ca.vertcat(ax * ca.sin(w * tau), ay * ca.sin(w * tau) * ca.cos(w * tau), 0)


def figure_eight_np(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """numpy twin of :func:`figure_eight_sx`: t (N,) [s] -> (N, 3) [m]."""
    t = np.atleast_1d(np.asarray(t, float))
    c, (ax, ay, T) = p[P_EE], p[P_FIG]
    ph = 2 * np.pi / T * (t - p[P_T0])
    return c + np.stack([ax * np.sin(ph), ay * np.sin(ph) * np.cos(ph), 0 * ph], axis=1)


def if1_parameters(x_goal, ee_point=None, k_ee: float | None = None,
                   fig8: tuple[float, float, float] = (0.0, 0.0, 1.0), t0: float = 0.0,
                   params: If1Params | None = None,
                   docking: tuple[float, float] | None = None) -> np.ndarray:
    """Assemble the parameter vector p (19,) of :func:`if1_problem` (layout in module doc).

    x_goal: (9,) goal state; ee_point: (3,) world hold point / figure-eight centre [m]
    (zeros if None); k_ee: hold gain [1/s] (``params.k_ee`` if None); fig8: (a_x, a_y, T);
    docking: (weight [1/m], eps [m]) of the docking term (``params``' if None; weight 0
    gives the paper's purely quadratic terminal cost).
    """
    p = np.zeros(NP)
    if k_ee is None or docking is None:
        params = params or If1Params.from_config()
    if docking is None:
        docking = (params.docking_weight, params.docking_eps_m)
    if not (docking[0] >= 0 and docking[1] > 0):
        raise ProblemDefinitionError(f'docking must be (weight >= 0, eps > 0), got {docking}')
    p[P_DOCK] = docking
    p[P_XR] = _check_x(x_goal)
    if ee_point is not None:
        p[P_EE] = np.asarray(ee_point, float).reshape(3)
    if k_ee is None:
        k_ee = params.k_ee
    p[P_KEE] = float(k_ee)
    p[P_FIG] = np.asarray(fig8, float).reshape(3)
    if not p[P_FIG.stop - 1] > 0:
        raise ProblemDefinitionError('fig8 period T must be > 0')
    p[P_T0] = float(t0)
    return p


# ------------------------------------------------------------------------- problem
def if1_problem(params: If1Params, ee_mode: str = 'hold', ee_form: str = 'velocity',
                weights: dict | None = None, heading_cost: str = 'quadratic',
                name: str | None = None) -> OcpProblem:
    """The IF1 kinematic planning problem (eqs. 2, 5, 11).

    * dynamics ``f(x, u, p) = u`` (returns xdot);
    * g1[0]: non-holonomic constraint ``ydot cos(theta) - xdot sin(theta) - thetadot d``;
    * ee_mode 'hold': end effector at the hold point p[P_EE]; 'track': follows the
      figure-eight :func:`figure_eight_sx`; 'free': no end-effector constraint;
    * ee_form 'velocity': g1[1:4] = v_ee(x, u) - v_ref with
      ``v_ref = dr_ref/dt - k_ee (r_ee(x) - r_ref(t))`` (dr_ref/dt = 0 for 'hold'), so a
      position error decays instead of drifting; 'position': g2 = r_ee(x) - r_ref(t);
    * cost ``u'Ru + (x(tf)-x_r)' Qf (x(tf)-x_r) + w (sqrt(|e|^2 + eps^2) - eps)`` with
      e = base position error at tf and (w, eps) = p[P_DOCK]: the paper's quadratic
      terminal cost plus a docking term. With the quadratic term alone a sideways error e
      of the non-holonomic base is left in place while the manoeuvre that removes it (cost
      ~ e R / T) is dearer than Qf e^2, i.e. below e ~ 2 R / (Qf T) (~4 cm with the paper's
      weights); the docking term's slope w keeps paying for it down to ~eps;
      heading_cost 'quadratic' uses the plain
      difference theta - theta_r (pass an unwrapped goal, see
      :func:`slq_mpc.models.planar.unwrap_heading`,
      which :func:`if1_parameters` callers should use), 'cosine' uses ``2 (1 - cos)``
      (wrap-free, but flat at 180 deg);
    * soft limits: joint positions and joint / base speeds (params.x_lb/x_ub/u_ub).

    weights: optional ``{'R_diag': (9,), 'Qf_diag': (9,)}`` overriding the config.
    """
    if ee_mode not in EE_MODES:
        raise ProblemDefinitionError(f'ee_mode must be one of {EE_MODES}, got {ee_mode!r}')
    if ee_form not in EE_FORMS:
        raise ProblemDefinitionError(f'ee_form must be one of {EE_FORMS}, got {ee_form!r}')
    if heading_cost not in ('quadratic', 'cosine'):
        raise ProblemDefinitionError(f'heading_cost must be quadratic|cosine, got {heading_cost}')
    R, Qf = diagonal_weights(weights, params.R_diag, params.Qf_diag, NX, NU)

    x = ca.SX.sym('x', NX)
    u = ca.SX.sym('u', NU)
    t = ca.SX.sym('t')
    p = ca.SX.sym('p', NP)

    f = u
    L = ca.dot(u, ca.DM(R) * u)
    dx = x - p[P_XR]
    Qd = ca.DM(Qf)
    if heading_cost == 'cosine':
        dth2 = 2 * (1 - ca.cos(dx[IX_THETA]))
        Phi = ca.dot(dx, Qd * dx) - Qf[IX_THETA] * dx[IX_THETA] ** 2 + Qf[IX_THETA] * dth2
    else:
        Phi = ca.dot(dx, Qd * dx)
    w_dock, eps = p[P_DOCK.start], p[P_DOCK.start + 1]
    Phi = Phi + w_dock * (ca.sqrt(dx[IX_X] ** 2 + dx[IX_Y] ** 2 + eps ** 2) - eps)

    g1_rows = [params.base_model().constraint_sx(x[BASE], u[BASE])]
    g2 = None
    r_ee = ee_position_sx(params, x)
    if ee_mode != 'free':
        r_ref = p[P_EE] if ee_mode == 'hold' else figure_eight_sx(t, p)
        if ee_form == 'velocity':
            v_ee = ca.mtimes(ca.jacobian(r_ee, x), u)
            v_ff = ca.jacobian(r_ref, t) if ee_mode == 'track' else ca.SX.zeros(3, 1)
            v_ref = v_ff - p[P_KEE] * (r_ee - r_ref)
            g1_rows.append(v_ee - v_ref)
        else:
            g2 = r_ee - r_ref
    g1 = ca.vertcat(*g1_rows)

    p_def = np.zeros(NP)
    p_def[P_KEE] = params.k_ee
    p_def[P_FIG.stop - 1] = 1.0
    p_def[P_DOCK] = (0.0, params.docking_eps_m)
    ub = params.u_ub
    return OcpProblem.from_expressions(
        name or f'if1_{ee_mode}_{ee_form}', x, u, t, p, f, L, Phi, g1=g1, g2=g2,
        p_default=p_def, x_bounds=(params.x_lb, params.x_ub), u_bounds=(-ub, ub),
        limit_weight=params.limit_weight)


def ee_position_function(params: If1Params) -> ca.Function:
    """CasADi Function ``r_ee(x) -> (3,)`` world frame [m] (for plots / controllers)."""
    x = ca.SX.sym('x', NX)
    return ca.Function('r_ee', [x], [ee_position_sx(params, x)], ['x'], ['r_ee'])
