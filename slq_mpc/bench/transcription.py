"""Direct transcription of an :class:`OcpProblem` into an NLP (reference and peer solvers).

Trapezoidal collocation on a uniform grid of ``n`` intervals with inputs at the
nodes (piecewise linear, like the SLQ policy): second-order accurate, so a fine
grid gives an independent reference solution. Soft limits are already part of
``L``; g1 is imposed at every node, g2 at every node after the first.
Solved with CasADi + IPOPT or FATROP.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from slq_mpc.core.problem import OcpProblem


@dataclass(frozen=True)
class NlpSolution:
    """Solution on the uniform grid t (n+1,), x (n+1, nx), u (n+1, nu)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    cost: float
    iterations: int
    wall_s: float
    success: bool
    solver: str


def transcribe(prob: OcpProblem, x0, t0: float, horizon_s: float, n: int, p=None):
    """Build the NLP; returns (w, g, J, lbg, ubg, unpack) with stage-wise variable order."""
    p = prob.check_p(p)
    nx, nu = prob.nx, prob.nu
    dt = horizon_s / n
    xs = [ca.MX.sym(f'x{k}', nx) for k in range(n + 1)]
    us = [ca.MX.sym(f'u{k}', nu) for k in range(n + 1)]
    f = prob.dynamics.map(n + 1)
    L = prob.running_cost.map(n + 1)
    X = ca.horzcat(*xs)
    U = ca.horzcat(*us)
    T = ca.DM(t0 + dt * np.arange(n + 1)).T
    F = f(X, U, ca.repmat(ca.DM(p), 1, n + 1))
    Lk = L(X, U, T, ca.repmat(ca.DM(p), 1, n + 1))
    w_trap = np.full(n + 1, dt)
    w_trap[0] = w_trap[-1] = dt / 2
    J = ca.mtimes(Lk, ca.DM(w_trap)) + prob.terminal_cost(xs[-1], p)
    g, lbg, ubg = [], [], []

    def eq(expr):
        g.append(expr)
        lbg.append(np.zeros(expr.shape[0]))
        ubg.append(np.zeros(expr.shape[0]))

    eq(xs[0] - ca.DM(np.asarray(x0, float)))
    for k in range(n + 1):
        if prob.n1:
            eq(prob.g1(xs[k], us[k], T[k], p))
        if k < n:
            eq(xs[k + 1] - xs[k] - 0.5 * dt * (F[:, k] + F[:, k + 1]))
            if prob.n2:
                eq(prob.g2(xs[k + 1], T[k + 1], p))
    w = ca.vertcat(*[ca.vertcat(xs[k], us[k]) for k in range(n + 1)])

    def unpack(wv):
        wv = np.asarray(wv).reshape(n + 1, nx + nu)
        return np.asarray(T).reshape(-1), wv[:, :nx], wv[:, nx:]

    return w, ca.vertcat(*g), J, np.concatenate(lbg), np.concatenate(ubg), unpack


def solve_nlp(prob: OcpProblem, x0, t0: float, horizon_s: float, n: int = 400, p=None,
              solver: str = 'ipopt', w0: np.ndarray | None = None, tol: float = 1e-9,
              options: dict | None = None) -> NlpSolution:
    """Solve the transcription with IPOPT or FATROP; ``w0`` is the initial guess (default
    x = x0, u = 0, the same guess SLQ's zero policy gives)."""
    w, g, J, lbg, ubg, unpack = transcribe(prob, x0, t0, horizon_s, n, p)
    nlp = {'x': w, 'f': J, 'g': g}
    if solver == 'ipopt':
        opts = {'ipopt.print_level': 0, 'print_time': False, 'ipopt.tol': tol,
                'ipopt.max_iter': 500, 'ipopt.sb': 'yes'}
    elif solver == 'fatrop':
        opts = {'print_time': False, 'structure_detection': 'auto',
                'fatrop.print_level': 0, 'fatrop.tol': tol, 'equality': [True] * g.shape[0]}
    else:
        raise ValueError(f'unknown NLP solver {solver!r}')
    opts.update(options or {})
    S = ca.nlpsol('ref', solver, nlp, opts)
    if w0 is None:
        w0 = np.tile(np.concatenate([np.asarray(x0, float), np.zeros(prob.nu)]), n + 1)
    t_start = time.perf_counter()
    sol = S(x0=w0, lbg=lbg, ubg=ubg)
    wall = time.perf_counter() - t_start
    st = S.stats()
    t, x, u = unpack(sol['x'])
    return NlpSolution(t, x, u, float(sol['f']), int(st.get('iter_count', -1)), wall,
                       bool(st.get('success', False)), solver)
