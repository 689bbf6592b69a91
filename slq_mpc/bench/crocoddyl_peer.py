"""The optional Crocoddyl peer of ``bench peers`` (``pip install slq_mpc[peers]``): the OCP as
a Crocoddyl shooting problem solved by FDDP, with the constraints as quadratic penalties.

Stage k: the same RK4 step with held u as the multiple-shooting transcription (x_{k+1},
q_k = int L dt), plus ``w/2 dt (|g1(x_k, u_k, t_k)|^2 + |g2(x_k, t_k)|^2)``; terminal
``Phi + w/2 |g2(x_N, t_N)|^2``. Derivatives come from CasADi (exact Hessian of q_k,
Gauss-Newton for the penalties), JIT-compiled with gcc -O2 when ``jit``. The action models are
Python classes (Crocoddyl has no built-in model for these constraints), so each node costs a
Python callback per pass.
"""
from __future__ import annotations

import functools
import time

import casadi as ca
import numpy as np

from slq_mpc.bench.transcription import NlpSolution, private_build_dir, rk4_stage
from slq_mpc.core.problem import OcpProblem

try:    # optional dependency
    import crocoddyl
except ImportError:
    crocoddyl = None


def crocoddyl_available() -> bool:
    """True if the optional peer (``pip install slq_mpc[peers]``) can be imported."""
    return crocoddyl is not None


def _stage_functions(prob: OcpProblem, dt: float, p: np.ndarray, penalty: float,
                     jit: bool) -> tuple[ca.Function, ca.Function, ca.Function]:
    """CasADi functions of a stage over ``dt`` [s] with penalty weight ``penalty``:
    calc(x, u, t) -> (x_next, cost), diff(x, u, t) -> (Fx, Fu, Lx, Lu, Lxx, Luu, Lxu) and
    term(x, t) -> (cost, Lx, Lxx)."""
    nx, nu = prob.nx, prob.nu
    x, u, t = ca.SX.sym('x', nx), ca.SX.sym('u', nu), ca.SX.sym('t')
    ps = ca.DM(p)
    xn, q = rk4_stage(prob, dt)(x, u, t, ps)
    r = ca.vertcat(prob.g1(x, u, t, ps) if prob.n1 else ca.SX(0, 1),
                   prob.g2(x, t, ps) if prob.n2 else ca.SX(0, 1))
    wr = penalty * dt
    ell = q + 0.5 * wr * ca.sumsqr(r)
    z = ca.vertcat(x, u)
    Jr = ca.jacobian(r, z)
    H = ca.hessian(q, z)[0] + wr * ca.mtimes(Jr.T, Jr)
    rt = prob.g2(x, t, ps) if prob.n2 else ca.SX(0, 1)
    phi = prob.terminal_cost(x, ps) + 0.5 * penalty * ca.sumsqr(rt)
    Jt = ca.jacobian(rt, x)
    Ht = ca.hessian(prob.terminal_cost(x, ps), x)[0] + penalty * ca.mtimes(Jt.T, Jt)
    opts = ({'jit': True, 'compiler': 'shell', 'jit_name': 'croc',
             'jit_options': {'flags': ['-O2'], 'verbose': False}} if jit else {})
    with private_build_dir(jit):
        calc = ca.Function('calc', [x, u, t], [xn, ell], opts)
        diff = ca.Function('diff', [x, u, t], [
            ca.jacobian(xn, x), ca.jacobian(xn, u), ca.gradient(ell, x),
            ca.gradient(ell, u), H[:nx, :nx], H[nx:, nx:], H[:nx, nx:]], opts)
        term = ca.Function('term', [x, t], [phi, ca.gradient(phi, x), Ht], opts)
    return calc, diff, term


@functools.lru_cache(maxsize=1)
def _stage_class() -> type:
    """The Crocoddyl action model of one stage (defined once Crocoddyl is imported)."""

    class Stage(crocoddyl.ActionModelAbstract):
        """Stage at time tk [s] evaluated by the functions of :func:`_stage_functions`."""

        def __init__(self, functions: tuple, nx: int, nu: int, tk: float,
                     terminal: bool = False):
            crocoddyl.ActionModelAbstract.__init__(self, crocoddyl.StateVector(nx), nu, 0)
            self.calc_f, self.diff_f, self.term_f = functions
            self.tk, self.terminal = tk, terminal

        def calc(self, data, xv, uv=None):
            if self.terminal or uv is None:
                data.cost = float(self.term_f(xv, self.tk)[0])
                data.xnext[:] = xv
                return
            a, b = self.calc_f(xv, uv, self.tk)
            data.xnext[:] = np.asarray(a).reshape(-1)
            data.cost = float(b)

        def calcDiff(self, data, xv, uv=None):
            if self.terminal or uv is None:
                _, g, hh = self.term_f(xv, self.tk)
                data.Lx[:] = np.asarray(g).reshape(-1)
                data.Lxx[:, :] = np.asarray(hh)
                return
            fx, fu, lx, lu, lxx, luu, lxu = self.diff_f(xv, uv, self.tk)
            data.Fx[:, :] = np.asarray(fx)
            data.Fu[:, :] = np.asarray(fu)
            data.Lx[:] = np.asarray(lx).reshape(-1)
            data.Lu[:] = np.asarray(lu).reshape(-1)
            data.Lxx[:, :] = np.asarray(lxx)
            data.Luu[:, :] = np.asarray(luu)
            data.Lxu[:, :] = np.asarray(lxu)

    return Stage


class CrocoddylPeer:
    """The OCP on ``n`` uniform intervals over ``horizon_s`` [s] from x0 (nx,) as a Crocoddyl
    shooting problem solved by FDDP, constraints as penalties of weight ``penalty``; built
    once (``build_s`` [s]), solved from x = x0, u = 0 at every :meth:`solve`."""

    def __init__(self, prob: OcpProblem, x0: np.ndarray, t0: float, horizon_s: float, n: int,
                 p: np.ndarray | None = None, penalty: float = 1e4, jit: bool = True,
                 max_iter: int = 500, th_stop: float = 1e-9):
        t_b = time.perf_counter()
        dt = horizon_s / n
        functions = _stage_functions(prob, dt, prob.check_p(p), penalty, jit)
        stage = _stage_class()
        tn = t0 + dt * np.arange(n + 1)
        self._models = [stage(functions, prob.nx, prob.nu, float(tk)) for tk in tn[:-1]]
        self._terminal = stage(functions, prob.nx, prob.nu, float(tn[-1]), terminal=True)
        self._x0 = np.asarray(x0, float).copy()
        self._tn, self._nu, self._n = tn, prob.nu, n
        self.max_iter, self.th_stop = max_iter, th_stop
        self.build_s = time.perf_counter() - t_b

    def solve(self) -> NlpSolution:
        """FDDP from x = x0, u = 0 (a fresh problem each call)."""
        t_s = time.perf_counter()
        problem = crocoddyl.ShootingProblem(self._x0, self._models, self._terminal)
        solver = crocoddyl.SolverFDDP(problem)
        solver.th_stop = self.th_stop
        xs = [self._x0.copy() for _ in range(self._n + 1)]
        us = [np.zeros(self._nu) for _ in range(self._n)]
        ok = solver.solve(xs, us, self.max_iter, False)
        wall = time.perf_counter() - t_s
        return NlpSolution(self._tn.copy(), np.array(solver.xs), np.array(solver.us),
                           float(solver.cost), int(solver.iter), wall, bool(ok), 'crocoddyl')
