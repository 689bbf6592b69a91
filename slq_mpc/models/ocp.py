"""The kinematic planning problem of a mobile manipulator (Sec. IV of the paper), ROS-free.

State ``x = [x, y, theta, q_1..q_n]`` (base reference point in the world [m, m], heading
[rad], arm joints in chain order [rad or m]); input ``u = xdot`` (world-frame base velocity,
joint speeds); dynamics ``f(x, u) = u``. The problem is built for any
:class:`slq_mpc.models.robot.MobileManipulator` by :func:`build_problem`.

Parameter vector ``p`` (:class:`ParamLayout`, build it with :func:`build_parameters`):

========  =====  ===========================================================
field     size   meaning
========  =====  ===========================================================
``xr``    nx     goal state x_r of the terminal cost
``ee``    3      end-effector hold point / reference centre, world [m]
``kee``   1      end-effector feedback gain k_ee [1/s] (velocity form)
``fig``   3      figure-eight: amplitude a_x, a_y [m], period T [s]
``t0``    1      time at which the reference starts (tau = t - t0) [s]
``dock``  2      docking term of the terminal cost: weight w [1/m], scale eps [m]
========  =====  ===========================================================
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from slq_mpc.core.errors import ProblemDefinitionError
from slq_mpc.core.problem import OcpProblem, diagonal_weights

EE_MODES = ('hold', 'free', 'track')
EE_FORMS = ('velocity', 'position')
HEADING_COSTS = ('quadratic', 'cosine')
IX_X, IX_Y, IX_THETA = 0, 1, 2
BASE = slice(0, 3)


@dataclass(frozen=True)
class ParamLayout:
    """Slices of the parameter vector for a state of ``nx`` entries (module docstring)."""

    nx: int

    @property
    def xr(self) -> slice:
        return slice(0, self.nx)

    @property
    def ee(self) -> slice:
        return slice(self.nx, self.nx + 3)

    @property
    def kee(self) -> int:
        return self.nx + 3

    @property
    def fig(self) -> slice:
        return slice(self.nx + 4, self.nx + 7)

    @property
    def t0(self) -> int:
        return self.nx + 7

    @property
    def dock(self) -> slice:
        return slice(self.nx + 8, self.nx + 10)

    @property
    def n(self) -> int:
        """Length of p."""
        return self.nx + 10


def figure_eight_sx(t, p: ca.SX, lay: ParamLayout) -> ca.SX:
    """Figure-eight r_ref(t) (3, 1) [m], world frame, from the parameter vector.

    ``tau = t - t0``, ``w = 2 pi / T``:
    ``r = c + [a_x sin(w tau), a_y sin(w tau) cos(w tau), 0]`` (starts at the centre c, one
    loop per period, zero net motion).
    """
    c, ax, ay, T = p[lay.ee], p[lay.fig.start], p[lay.fig.start + 1], p[lay.fig.start + 2]
    w = 2 * np.pi / T
    tau = t - p[lay.t0]
    return c + ca.vertcat(ax * ca.sin(w * tau), ay * ca.sin(w * tau) * ca.cos(w * tau), 0)


def figure_eight_np(t: np.ndarray, p: np.ndarray, lay: ParamLayout) -> np.ndarray:
    """numpy twin of :func:`figure_eight_sx`: t (N,) [s] -> (N, 3) [m]."""
    t = np.atleast_1d(np.asarray(t, float))
    c, (ax, ay, T) = p[lay.ee], p[lay.fig]
    ph = 2 * np.pi / T * (t - p[lay.t0])
    return c + np.stack([ax * np.sin(ph), ay * np.sin(ph) * np.cos(ph), 0 * ph], axis=1)


def check_state(x, nx: int, what: str = 'state') -> np.ndarray:
    """``x`` as a float vector of ``nx`` entries; ProblemDefinitionError otherwise."""
    x = np.asarray(x, float).reshape(-1)
    if x.shape != (nx,):
        raise ProblemDefinitionError(f'{what} must have {nx} entries, got {x.shape}')
    return x


def build_parameters(robot, x_goal, ee_point=None, k_ee: float | None = None,
                     fig8: tuple[float, float, float] = (0.0, 0.0, 1.0), t0: float = 0.0,
                     docking: tuple[float, float] | None = None) -> np.ndarray:
    """The parameter vector p (nx + 10,) of :func:`build_problem` (layout in module doc).

    x_goal: (nx,) goal state; ee_point: (3,) world hold point / figure-eight centre [m]
    (zeros if None); k_ee: hold gain [1/s] (``robot.k_ee`` if None); fig8: (a_x, a_y, T);
    docking: (weight [1/m], eps [m]) of the docking term (the robot's if None; weight 0
    gives the paper's purely quadratic terminal cost).
    """
    lay = robot.p_layout
    p = np.zeros(lay.n)
    if docking is None:
        docking = (robot.docking_weight, robot.docking_eps_m)
    if not (docking[0] >= 0 and docking[1] > 0):
        raise ProblemDefinitionError(f'docking must be (weight >= 0, eps > 0), got {docking}')
    p[lay.dock] = docking
    p[lay.xr] = check_state(x_goal, robot.nx, f'{robot.name} goal state')
    if ee_point is not None:
        p[lay.ee] = np.asarray(ee_point, float).reshape(3)
    p[lay.kee] = float(robot.k_ee if k_ee is None else k_ee)
    p[lay.fig] = np.asarray(fig8, float).reshape(3)
    if not p[lay.fig.stop - 1] > 0:
        raise ProblemDefinitionError('fig8 period T must be > 0')
    p[lay.t0] = float(t0)
    return p


def _terminal_cost(x, p, Qf: np.ndarray, lay: ParamLayout, heading_cost: str) -> ca.SX:
    dx = x - p[lay.xr]
    Qd = ca.DM(Qf)
    if heading_cost == 'cosine':
        dth2 = 2 * (1 - ca.cos(dx[IX_THETA]))
        Phi = ca.dot(dx, Qd * dx) - Qf[IX_THETA] * dx[IX_THETA] ** 2 + Qf[IX_THETA] * dth2
    else:
        Phi = ca.dot(dx, Qd * dx)
    w_dock, eps = p[lay.dock.start], p[lay.dock.start + 1]
    return Phi + w_dock * (ca.sqrt(dx[IX_X] ** 2 + dx[IX_Y] ** 2 + eps ** 2) - eps)


def _ee_constraints(robot, x, u, t, p, ee_mode: str, ee_form: str) -> tuple[list, ca.SX]:
    """(extra g1 rows, g2 or None) of the end-effector mode."""
    lay = robot.p_layout
    if ee_mode == 'free':
        return [], None
    r_ee = robot.ee_position_sx(x)
    r_ref = p[lay.ee] if ee_mode == 'hold' else figure_eight_sx(t, p, lay)
    if ee_form == 'position':
        return [], r_ee - r_ref
    v_ee = ca.mtimes(ca.jacobian(r_ee, x), u)
    v_ff = ca.jacobian(r_ref, t) if ee_mode == 'track' else ca.SX.zeros(3, 1)
    v_ref = v_ff - p[lay.kee] * (r_ee - r_ref)
    return [v_ee - v_ref], None


def build_problem(robot, ee_mode: str = 'hold', ee_form: str = 'velocity',
                  weights: dict | None = None, heading_cost: str = 'quadratic',
                  name: str | None = None) -> OcpProblem:
    """The kinematic planning problem of ``robot`` (a MobileManipulator).

    * dynamics ``f = u``; g1 rows: the base's non-holonomic constraint (none for an
      omnidirectional base), then for ``ee_form='velocity'`` the end-effector velocity
      ``J_ee(x) u = dr_ref/dt - k_ee (r_ee(x) - r_ref(t))`` (3 rows); ``ee_form='position'``
      puts ``r_ee(x) - r_ref(t)`` into g2 instead; ``ee_mode``: 'hold' (r_ref = p.ee),
      'track' (figure-eight) or 'free' (no end-effector constraint);
    * cost ``u'Ru + (x(tf)-x_r)' Qf (x(tf)-x_r) + w (sqrt(|e|^2 + eps^2) - eps)`` with e the
      base position error at tf and (w, eps) = p.dock; heading_cost 'quadratic' uses the
      plain difference theta - theta_r (pass an unwrapped goal), 'cosine' ``2 (1 - cos)``;
    * soft limits: joint positions and joint / base speeds (robot.x_lb, x_ub, u_ub).

    weights: optional ``{'R_diag': (nu,), 'Qf_diag': (nx,)}`` overriding the robot's.
    """
    for what, v, ok in (('ee_mode', ee_mode, EE_MODES), ('ee_form', ee_form, EE_FORMS),
                        ('heading_cost', heading_cost, HEADING_COSTS)):
        if v not in ok:
            raise ProblemDefinitionError(f'{what} must be one of {ok}, got {v!r}')
    nx, nu, lay = robot.nx, robot.nu, robot.p_layout
    R, Qf = diagonal_weights(weights, robot.R_diag, robot.Qf_diag, nx, nu)
    x = ca.SX.sym('x', nx)
    u = ca.SX.sym('u', nu)
    t = ca.SX.sym('t')
    p = ca.SX.sym('p', lay.n)
    L = ca.dot(u, ca.DM(R) * u)
    Phi = _terminal_cost(x, p, Qf, lay, heading_cost)
    rows, g2 = _ee_constraints(robot, x, u, t, p, ee_mode, ee_form)
    g1 = ca.vertcat(robot.base.constraint_sx(x[BASE], u[BASE]), *rows)
    p_def = np.zeros(lay.n)
    p_def[lay.kee] = robot.k_ee
    p_def[lay.fig.stop - 1] = 1.0
    p_def[lay.dock] = (0.0, robot.docking_eps_m)
    ub = robot.u_ub
    return OcpProblem.from_expressions(
        name or f'{robot.name}_{ee_mode}_{ee_form}', x, u, t, p, u, L, Phi,
        g1=g1 if g1.shape[0] else None, g2=g2, p_default=p_def,
        x_bounds=(robot.x_lb, robot.x_ub), u_bounds=(-ub, ub),
        limit_weight=robot.limit_weight)
