"""Optimal-control problem definition for Constrained SLQ (ROS-free).

A problem is a set of named CasADi functions of the state ``x`` (nx,), input
``u`` (nu,), time ``t`` (scalar, s) and a parameter vector ``p`` (np,) that
carries everything that changes between solves without rebuilding code
(goal state, end-effector hold point, weights)::

    dynamics       f(x, u, p)        -> xdot (nx,)   continuous time, returns xdot
    running_cost   L(x, u, t, p)     -> scalar
    terminal_cost  Phi(x, p)         -> scalar
    g1             g1(x, u, t, p)    -> (n1,)  state-input equality, = 0
    g2             g2(x, t, p)       -> (n2,)  state-only equality, = 0

Box limits on x and u are *soft*: they enter the running cost as a quadratic
penalty on the violation (see :func:`soft_box_penalty`) and violations are
reported by the solver.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from slq_mpc.core.errors import ProblemDefinitionError


def soft_box_penalty(z: ca.SX, lb: np.ndarray, ub: np.ndarray, weight: float) -> ca.SX:
    """Quadratic penalty ``weight * sum(max(0, z-ub)^2 + max(0, lb-z)^2)`` (C1-smooth)."""
    pen = ca.SX(0)
    for i in range(z.shape[0]):
        if np.isfinite(ub[i]):
            pen += ca.fmax(0, z[i] - ub[i]) ** 2
        if np.isfinite(lb[i]):
            pen += ca.fmax(0, lb[i] - z[i]) ** 2
    return weight * pen


def box_violation(z: ca.SX, lb: np.ndarray, ub: np.ndarray) -> ca.SX:
    """Per-element violation ``max(0, z-ub) + max(0, lb-z)`` (same units as z)."""
    lb_ = np.where(np.isfinite(lb), lb, -1e300)
    ub_ = np.where(np.isfinite(ub), ub, 1e300)
    return ca.fmax(0, z - ub_) + ca.fmax(0, lb_ - z)


@dataclass(frozen=True)
class OcpProblem:
    """A continuous-time equality-constrained optimal-control problem (eq. 2 of the paper).

    Build it with :meth:`from_expressions`. ``p_default`` is used when a solve
    passes no parameter vector. ``x_lb/x_ub/u_lb/u_ub`` are the soft box
    limits (``+-inf`` where there is none); ``limit_weight`` scales their penalty.
    """

    name: str
    nx: int
    nu: int
    np_: int
    n1: int
    n2: int
    dynamics: ca.Function
    running_cost: ca.Function
    terminal_cost: ca.Function
    g1: ca.Function
    g2: ca.Function
    limit_violation: ca.Function  # (x, u) -> (nx+nu,) violation, 0 inside the box
    p_default: np.ndarray
    x_lb: np.ndarray
    x_ub: np.ndarray
    u_lb: np.ndarray
    u_ub: np.ndarray
    limit_weight: float
    # symbolic pieces kept for code generation and reference solvers
    sym: dict = field(repr=False, compare=False, default_factory=dict)

    @staticmethod
    def from_expressions(
        name: str,
        x: ca.SX,
        u: ca.SX,
        t: ca.SX,
        p: ca.SX,
        f: ca.SX,
        L: ca.SX,
        Phi: ca.SX,
        g1: ca.SX | None = None,
        g2: ca.SX | None = None,
        p_default: np.ndarray | None = None,
        x_bounds: tuple[np.ndarray, np.ndarray] | None = None,
        u_bounds: tuple[np.ndarray, np.ndarray] | None = None,
        limit_weight: float = 100.0,
    ) -> 'OcpProblem':
        """Assemble a problem from CasADi SX expressions and check every dimension.

        ``x, u, p`` are column symbols, ``t`` a scalar symbol. ``f`` must be (nx,1),
        ``L`` and ``Phi`` scalars, ``g1`` (n1,1) in (x,u,t,p), ``g2`` (n2,1) in (x,t,p).
        The soft-limit penalty is added to ``L`` here.
        """
        f, g1, g2 = _checked_functions(x, u, t, p, f, L, Phi, g1, g2)
        nx, nu, npar = x.shape[0], u.shape[0], p.shape[0]
        x_lb, x_ub = _bounds(x_bounds, nx, 'state')
        u_lb, u_ub = _bounds(u_bounds, nu, 'input')
        pen = soft_box_penalty(x, x_lb, x_ub, limit_weight) + \
            soft_box_penalty(u, u_lb, u_ub, limit_weight)
        L_total = L + pen
        if p_default is None:
            p_default = np.zeros(npar)
        p_default = np.asarray(p_default, float).reshape(-1)
        if p_default.shape != (npar,):
            raise ProblemDefinitionError(f'p_default must have length {npar}')
        viol = ca.vertcat(box_violation(x, x_lb, x_ub), box_violation(u, u_lb, u_ub))
        return OcpProblem(
            name=name, nx=nx, nu=nu, np_=npar, n1=g1.shape[0], n2=g2.shape[0],
            dynamics=ca.Function('f', [x, u, p], [f], ['x', 'u', 'p'], ['xdot']),
            running_cost=ca.Function('L', [x, u, t, p], [L_total], ['x', 'u', 't', 'p'], ['L']),
            terminal_cost=ca.Function('Phi', [x, p], [Phi], ['x', 'p'], ['Phi']),
            g1=ca.Function('g1', [x, u, t, p], [g1], ['x', 'u', 't', 'p'], ['g1']),
            g2=ca.Function('g2', [x, t, p], [g2], ['x', 't', 'p'], ['g2']),
            limit_violation=ca.Function('viol', [x, u], [viol], ['x', 'u'], ['v']),
            p_default=p_default, x_lb=x_lb, x_ub=x_ub, u_lb=u_lb, u_ub=u_ub,
            limit_weight=float(limit_weight),
            sym=dict(x=x, u=u, t=t, p=p, f=f, L=L_total, Phi=ca.SX(Phi), g1=g1, g2=g2),
        )

    def check_p(self, p: np.ndarray | None) -> np.ndarray:
        """Return a validated float parameter vector (``p_default`` if None)."""
        if p is None:
            return self.p_default.copy()
        p = np.asarray(p, float).reshape(-1)
        if p.shape != (self.np_,):
            raise ProblemDefinitionError(
                f'parameter vector has length {p.size}, problem {self.name!r} expects {self.np_}')
        if not np.all(np.isfinite(p)):
            raise ProblemDefinitionError('parameter vector contains NaN/Inf')
        return p


def _checked_functions(x: ca.SX, u: ca.SX, t: ca.SX, p: ca.SX, f, L, Phi, g1, g2
                       ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(f, g1, g2) as SX columns (an absent constraint has no rows) after checking the
    symbols and every dimension and dependency; ProblemDefinitionError naming the bad one."""
    for nm, s in (('x', x), ('u', u), ('p', p)):
        if not (isinstance(s, ca.SX) and s.is_symbolic() and s.shape[1] == 1):
            raise ProblemDefinitionError(f'{nm} must be a column of SX symbols, '
                                         f'got shape {getattr(s, "shape", None)}')
    if not (isinstance(t, ca.SX) and t.shape == (1, 1)):
        raise ProblemDefinitionError('t must be a scalar SX symbol')
    nx, nu = x.shape[0], u.shape[0]
    f = ca.SX(f)
    if f.shape != (nx, 1):
        raise ProblemDefinitionError(f'dynamics f has shape {f.shape}, expected ({nx}, 1)')
    if ca.SX(L).shape != (1, 1):
        raise ProblemDefinitionError(f'running cost L must be scalar, got {ca.SX(L).shape}')
    if ca.SX(Phi).shape != (1, 1):
        raise ProblemDefinitionError(f'terminal cost Phi must be scalar, got {ca.SX(Phi).shape}')
    g1 = ca.SX(0, 1) if g1 is None else ca.SX(g1)
    g2 = ca.SX(0, 1) if g2 is None else ca.SX(g2)
    if g1.shape[1] != 1:
        raise ProblemDefinitionError(f'g1 must be a column, got {g1.shape}')
    if g2.shape[1] != 1:
        raise ProblemDefinitionError(f'g2 must be a column, got {g2.shape}')
    if g1.shape[0] > nu:
        raise ProblemDefinitionError(
            f'g1 has {g1.shape[0]} rows but only {nu} inputs: D(t) cannot have full row rank')
    if ca.depends_on(g2, u):
        raise ProblemDefinitionError('g2 depends on u; state-input constraints belong in g1')
    if ca.depends_on(Phi, u) or ca.depends_on(Phi, t):
        raise ProblemDefinitionError('terminal cost Phi may depend on x and p only')
    if ca.depends_on(f, t):
        raise ProblemDefinitionError('dynamics must be time-invariant f(x, u, p)')
    return f, g1, g2


def _bounds(b, n: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(lb, ub) of length ``n`` from ``b`` = (lb, ub) or None (no limits)."""
    if b is None:
        return np.full(n, -np.inf), np.full(n, np.inf)
    lb, ub = (np.asarray(v, float).reshape(-1) for v in b)
    if lb.shape != (n,) or ub.shape != (n,):
        raise ProblemDefinitionError(f'{what} bounds must have length {n}')
    if np.any(lb > ub) or np.any(np.isnan(lb)) or np.any(np.isnan(ub)):
        raise ProblemDefinitionError(f'{what} bounds are inconsistent (lb > ub or NaN)')
    return lb, ub


def diagonal_weights(weights: dict | None, R_default, Qf_default, nx: int,
                     nu: int) -> tuple[np.ndarray, np.ndarray]:
    """``(R_diag (nu,), Qf_diag (nx,))`` from an optional ``{'R_diag', 'Qf_diag'}`` override
    of the defaults; unknown keys or wrong lengths are a ProblemDefinitionError."""
    weights = dict(weights or {})
    R = np.asarray(weights.pop('R_diag', R_default), float).reshape(-1)
    Qf = np.asarray(weights.pop('Qf_diag', Qf_default), float).reshape(-1)
    if weights:
        raise ProblemDefinitionError(f'unknown weight keys {sorted(weights)}')
    if R.shape != (nu,) or Qf.shape != (nx,):
        raise ProblemDefinitionError(f'weights R_diag and Qf_diag must have {nu} and {nx} '
                                     f'entries, got {R.size} and {Qf.size}')
    return R, Qf
