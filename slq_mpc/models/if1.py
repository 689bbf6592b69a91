"""IF1 kinematic model: tracked base (two-wheel model) + ABB IRB 4600 (Sec. IV-A), ROS-free.

A thin layer over the generic :class:`slq_mpc.models.robot.MobileManipulator`: every
function takes the :class:`If1Params` of config/if1.yaml (or an already built
MobileManipulator), builds the IF1 from the URDF of :func:`slq_mpc.models.if1_urdf.urdf_string`
(the file shipped as config/robots/if1.urdf) and delegates to it.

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

from collections import OrderedDict
from functools import lru_cache

import casadi as ca
import numpy as np

from slq_mpc.core.problem import OcpProblem
from slq_mpc.models import ocp
from slq_mpc.models.base import DifferentialBase
from slq_mpc.models.if1_params import NU, NX, If1Params
from slq_mpc.models.if1_urdf import urdf_string
from slq_mpc.models.robot import MobileManipulator, build_robot
from slq_mpc.models.robot_config import DifferentialFields, PlannerDefaults, RobotSpec

__all__ = ['NX', 'NU', 'If1Params', 'TRACK_JOINTS', 'if1_robot', 'ee_position_sx', 'ee_pose',
           'ee_position', 'ee_positions', 'figure_eight_sx', 'figure_eight_np',
           'if1_parameters', 'if1_problem', 'ee_position_function']

#: joint-state names of the track encoders (left, right): belt travel [m], belt speed [m/s]
TRACK_JOINTS = ('track_left', 'track_right')
IX_X, IX_Y, IX_THETA = 0, 1, 2
IX_Q = slice(3, 9)
BASE = slice(0, 3)

LAYOUT = ocp.ParamLayout(NX)
P_XR = LAYOUT.xr
P_EE = LAYOUT.ee
P_KEE = LAYOUT.kee
P_FIG = LAYOUT.fig
P_T0 = LAYOUT.t0
P_DOCK = LAYOUT.dock
NP = LAYOUT.n

EE_MODES = ocp.EE_MODES
EE_FORMS = ocp.EE_FORMS
#: URDF links of the IF1: the planar base frame and the end effector
BASE_LINK, EE_LINK = 'base_link', 'tool0'
#: start posture (config/robots/if1.yaml ``home``) [rad]
HOME = {'joint_2': 0.3, 'joint_3': -0.3, 'joint_5': 0.8}
_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 16


def _spec(params: If1Params) -> RobotSpec:
    g = params.base_geometry
    footprint = (float(g.get('track_length', 1.35)),
                 2 * params.b + float(g.get('track_width', 0.25)))
    fields = DifferentialFields(
        half_gauge_m=params.b, cor_offset_m=params.d, max_wheel_speed_mps=params.max_track_speed,
        max_speed_mps=params.v_max, max_yaw_rate_rad_s=params.w_max, footprint_m=footprint,
        drive_joints=TRACK_JOINTS)
    base = DifferentialBase(params.b, params.d, params.max_track_speed, params.v_max,
                            params.w_max)
    R, Qf = np.asarray(params.R_diag, float), np.asarray(params.Qf_diag, float)
    planner = PlannerDefaults(
        R_base=tuple(R[:3]), R_joints=tuple(R[3:]), Qf_base=tuple(Qf[:3]),
        Qf_joints=tuple(Qf[3:]), ee_hold_gain=params.k_ee, limit_weight=params.limit_weight,
        horizon_s=params.horizon_s, docking_weight=params.docking_weight,
        docking_eps_m=params.docking_eps_m)
    return RobotSpec('if1', 'IF1: tracked base + ABB IRB 4600-40/2.55', urdf_string(params),
                     None, BASE_LINK, EE_LINK, base, fields, planner, home=dict(HOME),
                     where='config/if1.yaml')


@lru_cache(maxsize=1)
def _default_params() -> If1Params:
    return If1Params.from_config()


def if1_robot(params: If1Params | MobileManipulator | None = None) -> MobileManipulator:
    """The IF1 as a :class:`MobileManipulator` built from ``params`` (config/if1.yaml if
    None; a MobileManipulator is returned as it is). Cached per params object."""
    if isinstance(params, MobileManipulator):
        return params
    params = params or _default_params()
    hit = _CACHE.get(id(params))
    if hit is not None and hit[0] is params:
        _CACHE.move_to_end(id(params))
        return hit[1]
    robot = build_robot(_spec(params))
    _CACHE[id(params)] = (params, robot)
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return robot


# ------------------------------------------------------------------------- kinematics
def ee_position_sx(params: If1Params, x: ca.SX) -> ca.SX:
    """World-frame tool0 (= flange) origin r_ee(x) (3, 1) [m] as CasADi SX."""
    return if1_robot(params).ee_position_sx(x)


def ee_pose(params: If1Params, x) -> tuple[np.ndarray, np.ndarray]:
    """World-frame tool0 position (3,) [m] and rotation (3, 3) for state x (9,)."""
    return if1_robot(params).ee_pose(x)


def ee_position(params: If1Params, x) -> np.ndarray:
    """World-frame end-effector (tool0) position (3,) [m] for state x (9,)."""
    return if1_robot(params).ee_position(x)


def ee_positions(params: If1Params, xs: np.ndarray) -> np.ndarray:
    """Vectorised :func:`ee_position`: xs (N, 9) -> (N, 3) [m], world frame."""
    return if1_robot(params).ee_positions(xs)


def ee_position_function(params: If1Params) -> ca.Function:
    """CasADi Function ``r_ee(x) -> (3,)`` world frame [m] (for plots / controllers)."""
    return if1_robot(params).ee_position_function()


# ------------------------------------------------------------------------- reference
def figure_eight_sx(t, p: ca.SX) -> ca.SX:
    """Figure-eight r_ref(t) (3, 1) [m] of the IF1 parameter vector
    (:func:`slq_mpc.models.ocp.figure_eight_sx`)."""
    return ocp.figure_eight_sx(t, p, LAYOUT)


def figure_eight_np(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """numpy twin of :func:`figure_eight_sx`: t (N,) [s] -> (N, 3) [m]."""
    return ocp.figure_eight_np(t, p, LAYOUT)


# ------------------------------------------------------------------------- problem
def if1_parameters(x_goal, ee_point=None, k_ee: float | None = None,
                   fig8: tuple[float, float, float] = (0.0, 0.0, 1.0), t0: float = 0.0,
                   params: If1Params | MobileManipulator | None = None,
                   docking: tuple[float, float] | None = None) -> np.ndarray:
    """The parameter vector p (19,) of :func:`if1_problem` (layout in module doc); the
    arguments are those of :meth:`MobileManipulator.parameters` (``params``' k_ee and
    docking term where None)."""
    return if1_robot(params).parameters(x_goal, ee_point, k_ee, fig8, t0, docking)


def if1_problem(params: If1Params | MobileManipulator, ee_mode: str = 'hold',
                ee_form: str = 'velocity', weights: dict | None = None,
                heading_cost: str = 'quadratic', name: str | None = None) -> OcpProblem:
    """The IF1 kinematic planning problem (:func:`slq_mpc.models.ocp.build_problem`):
    g1[0] the non-holonomic constraint, the end-effector constraint of ``ee_mode`` /
    ``ee_form``, cost eq. (5) plus the docking term, soft limits.

    weights: optional ``{'R_diag': (9,), 'Qf_diag': (9,)}`` overriding the config.
    """
    return if1_robot(params).problem(ee_mode, ee_form, weights, heading_cost, name)
