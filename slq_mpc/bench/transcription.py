"""Direct transcription of an :class:`OcpProblem` into an NLP (reference and peer solvers).

Two transcriptions on a uniform grid of ``n`` intervals:

* :func:`transcribe` / :func:`solve_nlp`: trapezoidal collocation with inputs at the
  nodes (piecewise linear, like the SLQ policy): second-order accurate, so a fine grid
  gives an independent reference solution. g1 is imposed at every node, g2 at every node
  after the first. Solved with CasADi + IPOPT (FATROP rejects its structure: the
  collocation defect couples u_{k+1} into stage k).
* :func:`transcribe_ms` / :class:`NlpPeer`: RK4 multiple shooting with piecewise-constant
  inputs, ``x_{k+1} = F(x_k, u_k)`` with the running cost integrated by the same RK4
  step; g1 imposed at the start of every interval, g2 at every node after the first.
  Variables and constraints are ordered stage-wise ``[x0 u0 x1 u1 ... xN]`` /
  ``[gap0 path0 gap1 path1 ... pathN]``, which FATROP's structure detection accepts.
* :func:`transcribe_foh`: RK4 multiple shooting with piecewise-linear inputs (first-order
  hold, like the SLQ policy and the collocation): the stage state is ``(x_k, u_k)``, the
  stage control the input slope ``v_k`` [1/s], and g1 holds at every node including the
  last, so the constraint error between nodes is second order in the spacing instead of
  first. Same stage-wise order, so FATROP accepts it too.

Soft limits are already part of ``L``.
"""
from __future__ import annotations

import contextlib
import glob
import os
import tempfile
import time
from dataclasses import dataclass
from typing import Iterator

import casadi as ca
import numpy as np

from slq_mpc.core.errors import ProblemDefinitionError
from slq_mpc.core.problem import OcpProblem
from slq_mpc.errors import ConfigError

SOLVERS = ('ipopt', 'fatrop')
TRANSCRIPTIONS = ('ms', 'foh', 'trap')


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


def transcribe(prob: OcpProblem, x0: np.ndarray, t0: float, horizon_s: float, n: int,
               p: np.ndarray | None = None) -> tuple:
    """Trapezoidal collocation on n intervals; returns (w, g, J, lbg, ubg, unpack) with
    stage-wise variable order; ``unpack(w)`` gives t (n+1,), x (n+1, nx), u (n+1, nu)."""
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


def solve_nlp(prob: OcpProblem, x0: np.ndarray, t0: float, horizon_s: float, n: int = 400,
              p: np.ndarray | None = None, solver: str = 'ipopt',
              w0: np.ndarray | None = None, tol: float = 1e-9,
              options: dict | None = None) -> NlpSolution:
    """Solve the trapezoidal collocation on n intervals with ``solver`` (IPOPT; FATROP rejects
    its structure), at most 500 iterations; ``w0`` is the initial guess (default x = x0,
    u = 0, the guess SLQ's zero policy gives)."""
    peer = NlpPeer(prob, x0, t0, horizon_s, n, p, solver=solver, transcription='trap',
                   tol=tol, options=options, max_iter=500)
    return peer.solve(w0)


# ----------------------------------------------------------------------------- multiple shooting
def rk4_stage(prob: OcpProblem, dt: float, substeps: int = 1) -> ca.Function:
    """Discrete stage ``F(x, u, t, p) -> (x_next (nx,), q (1,))``: RK4 over ``dt`` [s] in
    ``substeps`` steps with u held constant; q = integral of L over the interval."""
    x, u, t, p = (ca.SX.sym('x', prob.nx), ca.SX.sym('u', prob.nu), ca.SX.sym('t'),
                  ca.SX.sym('p', prob.np_))
    h = dt / substeps

    def rhs(xx, tt):
        return prob.dynamics(xx, u, p), prob.running_cost(xx, u, tt, p)

    xk, q, tk = x, ca.SX(0), t
    for _ in range(substeps):
        k1, l1 = rhs(xk, tk)
        k2, l2 = rhs(xk + h / 2 * k1, tk + h / 2)
        k3, l3 = rhs(xk + h / 2 * k2, tk + h / 2)
        k4, l4 = rhs(xk + h * k3, tk + h)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        q = q + h / 6 * (l1 + 2 * l2 + 2 * l3 + l4)
        tk = tk + h
    return ca.Function('F', [x, u, t, p], [xk, q], ['x', 'u', 't', 'p'], ['xf', 'q'])


def _stage_symbols(n: int, nz: int, n_last: int, t0: float, dt: float, p: ca.DM):
    """One NLP symbol ``w`` of n stages of nz variables and a last stage of n_last:
    (w, stages (nz, n), last stage (n_last,), node times (n+1,), p repeated (np, n))."""
    w = ca.MX.sym('w', n * nz + n_last)
    return (w, ca.reshape(w[:n * nz], nz, n), w[n * nz:], t0 + dt * np.arange(n + 1),
            ca.repmat(p, 1, n))


def _check_intervals(n: int) -> None:
    if n < 2:
        raise ProblemDefinitionError(f'multiple shooting needs n >= 2 intervals, got {n}')


def transcribe_ms(prob: OcpProblem, x0: np.ndarray, t0: float, horizon_s: float, n: int,
                  p: np.ndarray | None = None, substeps: int = 1) -> tuple:
    """RK4 multiple shooting; returns (w, g, J, lbg, ubg, unpack), all stage-wise ordered.

    One symbol ``w = [x0 u0 x1 u1 ... xN]`` is sliced by reshapes and the stage functions
    are mapped over the grid, so the expression graph (and JIT code) does not grow with
    ``n``. Constraints: ``[gap0, x0 - x_init, g1_0, (gap_k, g1_k, g2_k) k=1..n-1, g2_n]``.
    ``unpack(w)`` gives t (n+1,), x (n+1, nx), u (n, nu) with u[k] held on [t_k, t_{k+1}).
    """
    _check_intervals(n)
    p = ca.DM(prob.check_p(p))
    nx, nu = prob.nx, prob.nu
    nz = nx + nu
    dt = horizon_s / n
    w, Z, x_last, tn, P = _stage_symbols(n, nz, nx, t0, dt, p)
    X, U = Z[:nx, :], Z[nx:, :]
    Xnext = ca.horzcat(X[:, 1:], x_last)
    Xn, Q = rk4_stage(prob, dt, substeps).map(n)(X, U, ca.DM(tn[:-1]).T, P)
    gap = Xnext - Xn
    G1 = prob.g1.map(n)(X, U, ca.DM(tn[:-1]).T, P) if prob.n1 else ca.MX(0, n)
    G2 = prob.g2.map(n)(Xnext, ca.DM(tn[1:]).T, P) if prob.n2 else ca.MX(0, n)
    J = ca.sum2(Q) + prob.terminal_cost(x_last, p)
    # stage k >= 1: [gap_k; g1_k; g2(x_k)] where g2(x_k) = G2[:, k-1]
    rest = ca.vertcat(gap[:, 1:], G1[:, 1:], G2[:, :-1])
    g = ca.vertcat(gap[:, 0], X[:, 0] - ca.DM(np.asarray(x0, float)), G1[:, 0],
                   ca.vec(rest), G2[:, -1])

    def unpack(wv):
        wv = np.asarray(wv).reshape(-1)
        xu = wv[:n * nz].reshape(n, nz)
        x = np.vstack([xu[:, :nx], wv[n * nz:].reshape(1, nx)])
        return tn.copy(), x, xu[:, nx:]

    zeros = np.zeros(g.shape[0])
    return w, g, J, zeros, zeros.copy(), unpack


def rk4_stage_foh(prob: OcpProblem, dt: float) -> ca.Function:
    """Discrete stage of the first-order hold ``F(x, u, v, t, p) -> (x_next, u_next, q)``:
    one RK4 step over ``dt`` [s] with the input ``u + v (tau - t)`` (v [input units / s])
    and q = the integral of L over the interval."""
    x, u, v, t, p = (ca.SX.sym('x', prob.nx), ca.SX.sym('u', prob.nu),
                     ca.SX.sym('v', prob.nu), ca.SX.sym('t'), ca.SX.sym('p', prob.np_))
    um, ue = u + v * (dt / 2), u + v * dt
    k1, l1 = prob.dynamics(x, u, p), prob.running_cost(x, u, t, p)
    xa = x + dt / 2 * k1
    k2, l2 = prob.dynamics(xa, um, p), prob.running_cost(xa, um, t + dt / 2, p)
    xb = x + dt / 2 * k2
    k3, l3 = prob.dynamics(xb, um, p), prob.running_cost(xb, um, t + dt / 2, p)
    xc = x + dt * k3
    k4, l4 = prob.dynamics(xc, ue, p), prob.running_cost(xc, ue, t + dt, p)
    xn = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    q = dt / 6 * (l1 + 2 * l2 + 2 * l3 + l4)
    return ca.Function('Ffoh', [x, u, v, t, p], [xn, ue, q], ['x', 'u', 'v', 't', 'p'],
                       ['xf', 'uf', 'q'])


def transcribe_foh(prob: OcpProblem, x0: np.ndarray, t0: float, horizon_s: float, n: int,
                   p: np.ndarray | None = None) -> tuple:
    """RK4 multiple shooting with piecewise-linear inputs; returns (w, g, J, lbg, ubg,
    unpack) like :func:`transcribe_ms`.

    ``w = [x0 u0 v0 x1 u1 v1 ... xN uN]``; constraints ``[gap0, x0 - x_init, g1_0,
    (gap_k, g1_k, g2_k) k=1..n-1, (g1_n, g2_n)]`` with gap_k = (x, u)_{k+1} - F(...).
    ``unpack(w)`` gives t (n+1,), x (n+1, nx), u (n+1, nu), u linear between nodes.
    """
    _check_intervals(n)
    p = ca.DM(prob.check_p(p))
    nx, nu = prob.nx, prob.nu
    ns = nx + nu                    # stage state (x, u)
    nz = ns + nu                    # ... and slope v
    dt = horizon_s / n
    w, Z, s_last, tn, P = _stage_symbols(n, nz, ns, t0, dt, p)
    S, V = Z[:ns, :], Z[ns:, :]
    Snext = ca.horzcat(S[:, 1:], s_last)
    Xn, Un, Q = rk4_stage_foh(prob, dt).map(n)(S[:nx, :], S[nx:, :], V, ca.DM(tn[:-1]).T, P)
    gap = Snext - ca.vertcat(Xn, Un)
    Sall = ca.horzcat(S, s_last)
    Pn = ca.repmat(p, 1, n + 1)
    G1 = (prob.g1.map(n + 1)(Sall[:nx, :], Sall[nx:, :], ca.DM(tn).T, Pn) if prob.n1
          else ca.MX(0, n + 1))
    G2 = prob.g2.map(n)(Snext[:nx, :], ca.DM(tn[1:]).T, P) if prob.n2 else ca.MX(0, n)
    J = ca.sum2(Q) + prob.terminal_cost(s_last[:nx], p)
    rest = ca.vertcat(gap[:, 1:], G1[:, 1:n], G2[:, :-1])
    g = ca.vertcat(gap[:, 0], S[:nx, 0] - ca.DM(np.asarray(x0, float)), G1[:, 0],
                   ca.vec(rest), G1[:, n], G2[:, -1])

    def unpack(wv):
        wv = np.asarray(wv).reshape(-1)
        su = np.vstack([wv[:n * nz].reshape(n, nz)[:, :ns], wv[n * nz:].reshape(1, ns)])
        return tn.copy(), su[:, :nx].copy(), su[:, nx:].copy()

    zeros = np.zeros(g.shape[0])
    return w, g, J, zeros, zeros.copy(), unpack


def _solver_options(solver: str, n_g: int, tol: float, jit: bool, expand: bool,
                    max_iter: int) -> dict:
    """nlpsol options of IPOPT or FATROP (quiet, all n_g constraints equalities)."""
    if solver == 'ipopt':
        opts = {'ipopt.print_level': 0, 'print_time': False, 'ipopt.tol': tol,
                'ipopt.max_iter': max_iter, 'ipopt.sb': 'yes'}
    elif solver == 'fatrop':
        opts = {'print_time': False, 'structure_detection': 'auto', 'fatrop.print_level': 0,
                'fatrop.tol': tol, 'fatrop.max_iter': max_iter, 'equality': [True] * n_g}
    else:
        raise ConfigError(f'unknown NLP solver {solver!r}; known: {SOLVERS}')
    if expand:
        opts['expand'] = True
    if jit:
        opts.update({'jit': True, 'compiler': 'shell', 'jit_name': 'nlp',
                     'jit_options': {'flags': ['-O2'], 'verbose': False}})
    return opts


@contextlib.contextmanager
def private_build_dir(enabled: bool) -> Iterator[str | None]:
    """CasADi's shell JIT writes its C source into the current directory: build inside a
    private temp directory so nothing lands in the working tree."""
    if not enabled:
        yield None
        return
    old = os.getcwd()
    tmp = tempfile.mkdtemp(prefix='slq_mpc_jit_')
    os.chdir(tmp)
    try:
        yield tmp
    finally:
        os.chdir(old)


class NlpPeer:
    """A transcribed OCP with its NLP solver built once (build time measured separately).

    transcription: 'ms' (RK4 multiple shooting, held inputs), 'foh' (RK4 multiple
    shooting, piecewise-linear inputs; both IPOPT or FATROP) or 'trap' (trapezoidal
    collocation, IPOPT only). ``jit`` compiles the NLP functions with the system compiler
    (``build_s`` includes it); ``expand`` turns the MX graph into SX first.
    """

    def __init__(self, prob: OcpProblem, x0: np.ndarray, t0: float, horizon_s: float, n: int,
                 p: np.ndarray | None = None, solver: str = 'ipopt', transcription: str = 'ms',
                 tol: float = 1e-6, jit: bool = False, expand: bool = False, substeps: int = 1,
                 options: dict | None = None, max_iter: int = 1000):
        t_build = time.perf_counter()
        x0 = np.asarray(x0, float)
        if transcription == 'ms':
            w, g, J, lbg, ubg, unpack = transcribe_ms(prob, x0, t0, horizon_s, n, p, substeps)
            w_init = np.concatenate([np.tile(np.concatenate([x0, np.zeros(prob.nu)]), n),
                                     x0])
        elif transcription == 'foh':
            w, g, J, lbg, ubg, unpack = transcribe_foh(prob, x0, t0, horizon_s, n, p)
            w_init = np.concatenate([np.tile(np.concatenate([x0, np.zeros(2 * prob.nu)]), n),
                                     x0, np.zeros(prob.nu)])
        elif transcription == 'trap':
            w, g, J, lbg, ubg, unpack = transcribe(prob, x0, t0, horizon_s, n, p)
            w_init = np.tile(np.concatenate([x0, np.zeros(prob.nu)]), n + 1)
        else:
            raise ConfigError(f'unknown transcription {transcription!r}; known: '
                              f'{TRANSCRIPTIONS}')
        opts = _solver_options(solver, g.shape[0], tol, jit, expand, max_iter)
        opts.update(options or {})
        with private_build_dir(jit) as tmp:
            self.solver_fn = ca.nlpsol(f'{solver}_{transcription}', solver,
                                       {'x': w, 'f': J, 'g': g}, opts)
        if tmp is not None:   # the C source is compiled; CasADi removes .o/.so on unload
            for src in glob.glob(os.path.join(tmp, '*.c')):
                os.remove(src)
        self.build_s = time.perf_counter() - t_build
        self.prob, self.n, self.solver, self.transcription = prob, n, solver, transcription
        self._lbg, self._ubg, self._unpack = lbg, ubg, unpack
        self.w0 = w_init      # x = x0, u = 0 (v = 0): the zero policy's trajectory

    def solve(self, w0: np.ndarray | None = None) -> NlpSolution:
        """Solve from ``w0`` (default x = x0, u = 0); wall time excludes the build."""
        t_start = time.perf_counter()
        sol = self.solver_fn(x0=self.w0 if w0 is None else w0, lbg=self._lbg, ubg=self._ubg)
        wall = time.perf_counter() - t_start
        st = self.solver_fn.stats()
        t, x, u = self._unpack(sol['x'])
        return NlpSolution(t, x, u, float(sol['f']), int(st.get('iter_count', -1)), wall,
                           bool(st.get('success', False)), self.solver)
