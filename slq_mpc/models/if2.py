"""IF2 legged/wheeled base: 26-DoF kinematic model with 12 wheel constraints (Sec. III), ROS-free.

State ``x`` (26,):

=======  ===================================================  =====
index    meaning                                              unit
=======  ===================================================  =====
0, 1, 2  trunk roll phi, pitch theta, yaw psi (ZYX Euler:     rad
         R_WB = Rz(psi) Ry(theta) Rx(phi))
3, 4, 5  trunk position r_B, world frame                      m
6 + 5i   leg i hip yaw (about trunk z)                        rad
7 + 5i   leg i hip pitch (about the yawed y axis)             rad
8 + 5i   leg i prismatic extension (+ = longer, downwards)    m
9 + 5i   leg i wheel steer (about the leg axis)               rad
10 + 5i  leg i wheel spin (about the wheel axle)              rad
=======  ===================================================  =====

Legs i = 0..3 are LF, RF, LH, RH: 16 rotational + 4 translational joints. Chain of leg i
(trunk frame B): hip yaw at ``hips_xyz[i]``; a horizontal link ``hip_offset`` along +-x (away
from the trunk centre); hip pitch; the prismatic leg along -z of the pitched frame (length
``leg_length + s``); steer about that axis; the wheel centre ``steer_offset`` further down;
wheel spin about the steered y axis (the axle; the paper's "z of the last joint frame").

Input ``u`` (26,): trunk angular velocity omega_B (0..2, rad/s) and translational velocity
v_B (3..5, m/s), both in the trunk frame, then the 20 joint velocities (same order as x).
Dynamics ``f(x, u)`` (returns xdot): Euler-angle rates from omega_B, world velocity
``R_WB v_B``, joint rates = joint velocities.

Wheel constraints (eqs. 6-9), ideal thin discs on flat ground z = 0: the velocity of the wheel
material point at the contact point P is zero in the world frame (3 per wheel, 12 in g1)::

    v_P^W = R_WB (v_B + omega_B x r_BP + v_C^B + omega_wheel^B x r_CP)

with ``omega_wheel^B`` the angular velocity of the wheel w.r.t. the trunk from *all* its
rotational joints (eq. 7 as printed keeps only the spin term; the two agree whenever the
other joint axes pass through P) and P the lowest point of the disc.

Parameter vector ``p`` (26,): the goal state x_r of the terminal cost.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from slq_mpc.config import load_yaml
from slq_mpc.core.errors import ProblemDefinitionError
from slq_mpc.core.problem import OcpProblem, diagonal_weights
from slq_mpc.models.irb4600 import rot_sx

N_LEGS = 4
LEG_NAMES = ('LF', 'RF', 'LH', 'RH')
NJ_LEG = 5
NX = 6 + N_LEGS * NJ_LEG
NU = NX
IX_RPY = slice(0, 3)
IX_POS = slice(3, 6)
J_HIP_YAW, J_HIP_PITCH, J_PRISM, J_STEER, J_SPIN = range(NJ_LEG)
IU_OMEGA = slice(0, 3)
IU_VEL = slice(3, 6)


def leg_index(leg: int, joint: int) -> int:
    """State/input index of ``joint`` (J_* constant) of leg ``leg`` (0..3)."""
    return 6 + NJ_LEG * leg + joint


SPIN_IDX = tuple(leg_index(i, J_SPIN) for i in range(N_LEGS))


@dataclass(frozen=True)
class If2Params:
    """IF2 geometry, soft limits and cost weights (config/if2.yaml; all geometry [P]).

    hips: (4, 3) hip-yaw axis points in the trunk frame [m];  hip_offset, leg_length,
    steer_offset, wheel_radius [m];  x_lb/x_ub, u_ub: (26,) soft limits;
    R_diag, Qf_diag: (26,) weights of eq. (5);  start_joints: (5,) per-leg start joints.
    """

    hips: np.ndarray
    hip_offset: float
    leg_length: float
    steer_offset: float
    wheel_radius: float
    x_lb: np.ndarray
    x_ub: np.ndarray
    u_ub: np.ndarray
    limit_weight: float
    R_diag: np.ndarray
    Qf_diag: np.ndarray
    start_joints: np.ndarray

    @staticmethod
    def from_dict(cfg: dict) -> 'If2Params':
        """Build from the parsed config/if2.yaml; errors name the missing field."""
        try:
            g, lim, pl, st = cfg['geometry'], cfg['limits'], cfg['planner'], cfg['start']
            hips = np.asarray(g['hips_xyz'], float)
            leg_lo = [np.deg2rad(lim['hip_yaw_deg'][0]), np.deg2rad(lim['hip_pitch_deg'][0]),
                      lim['prismatic'][0], np.deg2rad(lim['steer_deg'][0]), -np.inf]
            leg_hi = [np.deg2rad(lim['hip_yaw_deg'][1]), np.deg2rad(lim['hip_pitch_deg'][1]),
                      lim['prismatic'][1], np.deg2rad(lim['steer_deg'][1]), np.inf]
            wj = np.deg2rad(float(lim['joint_speed_deg_s']))
            leg_u = [wj, wj, float(lim['prismatic_speed']), wj, np.inf]
            u_ub = np.r_[[float(lim['base_rate'])] * 3, [float(lim['base_speed'])] * 3,
                         leg_u * N_LEGS]
            R = np.full(NU, float(pl['R_default']))
            R[IU_VEL] = float(pl['R_base_translation'])
            Qf = np.full(NX, float(pl['Qf_default']))
            Qf[IX_POS] = float(pl['Qf_base_position'])
            Qf[list(SPIN_IDX)] = float(pl['Qf_wheel_spin'])
            start = np.array([st['hip_yaw'], st['hip_pitch'], st['prismatic'], st['steer'],
                              0.0], float)
            out = If2Params(
                hips=hips, hip_offset=float(g['hip_offset']), leg_length=float(g['leg_length']),
                steer_offset=float(g['steer_offset']), wheel_radius=float(g['wheel_radius']),
                x_lb=np.r_[[-np.inf] * 6, leg_lo * N_LEGS],
                x_ub=np.r_[[np.inf] * 6, leg_hi * N_LEGS], u_ub=u_ub,
                limit_weight=float(lim.get('limit_weight', 100.0)), R_diag=R, Qf_diag=Qf,
                start_joints=start)
        except KeyError as exc:
            raise ProblemDefinitionError(f'config if2: missing field {exc}') from exc
        if hips.shape != (N_LEGS, 3):
            raise ProblemDefinitionError('geometry.hips_xyz must be 4 points of 3 coordinates')
        if out.wheel_radius <= 0:
            raise ProblemDefinitionError('geometry.wheel_radius must be > 0')
        return out

    @staticmethod
    def from_config(name: str = 'if2') -> 'If2Params':
        return If2Params.from_dict(load_yaml(name))

    def nominal_height(self, prismatic: float = 0.0) -> float:
        """Trunk height [m] above ground with vertical legs and extension ``prismatic``."""
        return self.leg_length + prismatic + self.steer_offset + self.wheel_radius


def start_state(params: If2Params, xy=(0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
    """A plausible start configuration (26,): trunk level at the nominal height, config joints
    (default: legs vertical, wheels straight ahead), wheels touching the ground."""
    x = np.zeros(NX)
    x[2] = yaw
    x[3:5] = xy
    j = params.start_joints
    for i in range(N_LEGS):
        x[leg_index(i, 0):leg_index(i, 0) + NJ_LEG] = j
    x[5] = -float(wheel_points(params, x)[1][:, 2].min())  # lowest contact point on z = 0
    return x


# ------------------------------------------------------------------------- kinematics
def rot_wb_sx(rpy) -> ca.SX:
    """R_WB = Rz(psi) Ry(theta) Rx(phi) (3, 3) from x[0:3] = (phi, theta, psi)."""
    return ca.mtimes(rot_sx(2, rpy[2]), ca.mtimes(rot_sx(1, rpy[1]), rot_sx(0, rpy[0])))


def euler_rates_sx(rpy, omega_b) -> ca.SX:
    """(phi, theta, psi)-dot (3, 1) from the trunk-frame angular velocity omega_B [rad/s]."""
    ph, th = rpy[0], rpy[1]
    wx, wy, wz = omega_b[0], omega_b[1], omega_b[2]
    return ca.vertcat(
        wx + ca.sin(ph) * ca.tan(th) * wy + ca.cos(ph) * ca.tan(th) * wz,
        ca.cos(ph) * wy - ca.sin(ph) * wz,
        (ca.sin(ph) * wy + ca.cos(ph) * wz) / ca.cos(th))


def _leg_chain(params: If2Params, i: int, q):
    """Trunk-frame wheel centre C (3,1), frames and joint axes of leg i for joints q (5,)."""
    sx = 1.0 if params.hips[i, 0] >= 0 else -1.0
    R1 = rot_sx(2, q[J_HIP_YAW])
    pitch_pt = ca.DM(params.hips[i]) + ca.mtimes(R1, ca.DM([sx * params.hip_offset, 0, 0]))
    R2 = ca.mtimes(R1, rot_sx(1, q[J_HIP_PITCH]))
    steer_pt = pitch_pt + ca.mtimes(R2, ca.vertcat(0, 0, -(params.leg_length + q[J_PRISM])))
    R3 = ca.mtimes(R2, rot_sx(2, q[J_STEER]))
    C = steer_pt + ca.mtimes(R3, ca.DM([0, 0, -params.steer_offset]))
    axes = [ca.DM([0, 0, 1]), R1[:, 1], R2[:, 2], R3[:, 1]]  # hip yaw, pitch, steer, spin
    return C, R3, axes


def leg_kinematics_sx(params: If2Params, x) -> list[dict]:
    """Per-leg symbolic quantities in the trunk frame: C, P (contact), axle, R_J."""
    R_wb = rot_wb_sx(x[IX_RPY])
    z_b = R_wb[2, :].T  # world up expressed in B
    out = []
    for i in range(N_LEGS):
        q = x[leg_index(i, 0):leg_index(i, 0) + NJ_LEG]
        C, R3, axes = _leg_chain(params, i, q)
        a = R3[:, 1]
        down = -(z_b - ca.dot(z_b, a) * a)
        P = C + params.wheel_radius * down / ca.norm_2(down)
        out.append(dict(C=C, P=P, axle=a, R_J=R3, axes=axes, q=q))
    return out


def contact_velocities_sx(params: If2Params, x, u) -> ca.SX:
    """World-frame velocities v_P^W of the four wheel material points at their contact points,
    stacked (12, 1) [m/s] (eqs. 6-9; = 0 for rolling without slip or lift-off)."""
    R_wb = rot_wb_sx(x[IX_RPY])
    w_b, v_b = u[IU_OMEGA], u[IU_VEL]
    rows = []
    for i, leg in enumerate(leg_kinematics_sx(params, x)):
        qd = u[leg_index(i, 0):leg_index(i, 0) + NJ_LEG]
        v_c = ca.mtimes(ca.jacobian(leg['C'], leg['q']), qd)          # eq. (6)
        ax = leg['axes']
        w_wheel = (ax[0] * qd[J_HIP_YAW] + ax[1] * qd[J_HIP_PITCH] + ax[2] * qd[J_STEER]
                   + ax[3] * qd[J_SPIN])
        v_p_b = v_c + ca.cross(w_wheel, leg['P'] - leg['C'])             # eq. (7)
        rows.append(ca.mtimes(R_wb, v_b + ca.cross(w_b, leg['P']) + v_p_b))   # eq. (8)
    return ca.vertcat(*rows)


def if2_dynamics_sx(x, u) -> ca.SX:
    """xdot (26, 1): Euler rates from omega_B, world velocity R_WB v_B, joint velocities."""
    return ca.vertcat(euler_rates_sx(x[IX_RPY], u[IU_OMEGA]),
                      ca.mtimes(rot_wb_sx(x[IX_RPY]), u[IU_VEL]), u[6:])


def wheel_points(params: If2Params, x) -> tuple[np.ndarray, np.ndarray]:
    """World-frame wheel centres (4, 3) and contact points (4, 3) [m] for state x (26,)."""
    c, p, _ = wheel_frames(params, x)
    return c, p


def wheel_frames(params: If2Params, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World-frame wheel centres, contact points and unit axle directions, each (4, 3)."""
    fn = _points_function(params)
    c, p, a = fn(np.asarray(x, float).reshape(-1))
    return tuple(np.asarray(v).reshape(N_LEGS, 3) for v in (c, p, a))


_POINTS_CACHE: dict = {}


def _points_function(params: If2Params) -> ca.Function:
    key = id(params)
    if key not in _POINTS_CACHE or _POINTS_CACHE[key][0] is not params:
        x = ca.SX.sym('x', NX)
        R_wb, r_b = rot_wb_sx(x[IX_RPY]), x[IX_POS]
        legs = leg_kinematics_sx(params, x)
        C = ca.horzcat(*[r_b + ca.mtimes(R_wb, leg['C']) for leg in legs]).T
        P = ca.horzcat(*[r_b + ca.mtimes(R_wb, leg['P']) for leg in legs]).T
        A = ca.horzcat(*[ca.mtimes(R_wb, leg['axle']) for leg in legs]).T
        _POINTS_CACHE[key] = (params, ca.Function('wheel_points', [x], [C, P, A]))
    return _POINTS_CACHE[key][1]


# ------------------------------------------------------------------------- problem
def if2_parameters(x_goal) -> np.ndarray:
    """Parameter vector p (26,) = goal state x_r."""
    p = np.asarray(x_goal, float).reshape(-1)
    if p.shape != (NX,):
        raise ProblemDefinitionError(f'IF2 goal state must have {NX} entries, got {p.shape}')
    return p.copy()


def if2_problem(params: If2Params, weights: dict | None = None,
                name: str = 'if2') -> OcpProblem:
    """The IF2 kinematic planning problem: dynamics :func:`if2_dynamics_sx`, g1 = the 12 wheel
    constraints, cost ``u'Ru + (x(tf)-x_r)'Qf(x(tf)-x_r)`` (x_r = p; yaw difference is
    quadratic, so the goal yaw chooses the turning direction), soft joint/speed limits.

    weights: optional ``{'R_diag': (26,), 'Qf_diag': (26,)}`` overriding the config.
    """
    R, Qf = diagonal_weights(weights, params.R_diag, params.Qf_diag, NX, NU)
    x = ca.SX.sym('x', NX)
    u = ca.SX.sym('u', NU)
    t = ca.SX.sym('t')
    p = ca.SX.sym('p', NX)
    dx = x - p
    L = ca.dot(u, ca.DM(R) * u)
    Phi = ca.dot(dx, ca.DM(Qf) * dx)
    g1 = contact_velocities_sx(params, x, u)
    x0 = start_state(params)
    return OcpProblem.from_expressions(
        name, x, u, t, p, if2_dynamics_sx(x, u), L, Phi, g1=g1, p_default=x0,
        x_bounds=(params.x_lb, params.x_ub), u_bounds=(-params.u_ub, params.u_ub),
        limit_weight=params.limit_weight)
