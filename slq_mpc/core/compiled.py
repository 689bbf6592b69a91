"""ctypes front end of a problem's compiled library (:func:`codegen.compile_problem`).

One call per pass: the closed-loop rollout, the LQ approximation and the cost evaluation at
every node, the constraint projection, the backward Riccati sweep and the terminal cost.
Arrays are row-major, one row (or block) per node.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

from slq_mpc.core.codegen import coef_layout, compile_problem, lq_layout
from slq_mpc.core.errors import NumericalError, ProblemDefinitionError
from slq_mpc.core.problem import OcpProblem

#: Riccati integrators of kernels.c (METHOD_*): Dormand-Prince 5(4) or Bogacki-Shampine 3(2)
BACKWARD_METHODS = {'dp5': 0, 'bs3': 1}
#: return codes of the kernels (kernels.c SLQ_E_*)
E_NONFINITE, E_MAXNODES, E_RANK, E_RNOTPD, E_STEP, E_DENSE = -1, -2, -3, -4, -5, -6

_dp = ctypes.POINTER(ctypes.c_double)
_i = ctypes.c_int
_d = ctypes.c_double


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_dp)


@dataclass
class Trajectory:
    """A rollout: node times t (N,) [s], states x (N, nx), inputs u (N, nu)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    running_cost: float = float('nan')  #: integral of L dt (adaptive, with the state)
    ise_g1: float = float('nan')        #: integral of |g1|^2 dt
    ise_g2: float = float('nan')        #: integral of |g2|^2 dt
    max_violation: float = 0.0          #: largest soft-limit violation at the nodes
    #: integral of lambda' g2 + rho/2 |g2|^2 dt (0 without multipliers)
    multiplier_term: float = 0.0


@dataclass(frozen=True)
class Projection:
    """Riccati coefficients of the projected LQ problem, ``coef`` (N, coef_size); ``code``
    0 (``node`` -1), or E_RANK / E_RNOTPD / E_NONFINITE at node ``node``."""

    coef: np.ndarray
    code: int
    node: int

    @property
    def ok(self) -> bool:
        return self.code >= 0


@dataclass(frozen=True)
class RiccatiSweep:
    """A backward sweep: S (N, nx, nx), gains L (N, nu, nx), l_ff (N, nu), l_e (N, nu);
    ``steps`` accepted integrator steps; ``code`` 0 (``node`` -1), or < 0 at ``node``."""

    S: np.ndarray
    L: np.ndarray
    l_ff: np.ndarray
    l_e: np.ndarray
    code: int
    node: int
    steps: int

    @property
    def ok(self) -> bool:
        return self.code >= 0


class CompiledProblem:
    """The compiled kernels of one problem, with node buffers for up to ``max_nodes``."""

    def __init__(self, prob: OcpProblem, max_nodes: int = 20000):
        self.prob = prob
        self.lib_path = compile_problem(prob)
        self._lib = ctypes.CDLL(str(self.lib_path))
        nx, nu = prob.nx, prob.nu
        self.dims = (prob.nx, prob.nu, prob.n1, prob.n2, prob.np_)
        self.lq_blocks, self.lq_size = lq_layout(nx, nu, prob.n1, prob.n2)
        self.coef_blocks, self.coef_size = coef_layout(nx, nu)
        self.max_nodes = int(max_nodes)
        L = self._lib
        L.slq_rollout.restype = _i
        L.slq_rollout.argtypes = [_i] * 5 + [_i, _dp, _dp, _dp, _dp, _d, _dp, _d, _dp, _d, _d,
                                             _d, _d, _d, _i, _i, _i, _dp, _dp, _dp, _dp]
        L.slq_lq_all.restype = _i
        L.slq_lq_all.argtypes = [_i] * 6 + [_dp] * 6
        L.slq_eval_all.restype = _i
        L.slq_eval_all.argtypes = [_i] * 6 + [_dp] * 5
        L.slq_project.restype = _i
        L.slq_project.argtypes = [_i] * 6 + [_dp, _d, _d, _dp, _dp]
        L.slq_riccati.restype = _i
        L.slq_riccati.argtypes = [_i, _i, _i, _dp, _dp, _dp, _dp, _d, _d, _d, _i,
                                  _dp, _dp, _dp, _dp, _dp]
        L.slq_terminal.restype = _i
        L.slq_terminal.argtypes = [_dp, _dp, _dp]
        self._tbuf = np.empty(self.max_nodes)
        self._xbuf = np.empty((self.max_nodes, nx))
        self._ubuf = np.empty((self.max_nodes, nu))
        self._info = np.zeros(8)
        self._phibuf = np.empty(1 + nx + nx * nx)

    def rollout(self, times: np.ndarray, uff: np.ndarray, K: np.ndarray, p: np.ndarray,
                t0: float, x0: np.ndarray, tf: float, rtol: float, atol: float, hmax: float,
                hmin: float, project: bool = False, max_nodes: int | None = None,
                max_interval_nodes: int = 0, multipliers: np.ndarray | None = None,
                rho: float = 0.0) -> Trajectory:
        """Closed-loop adaptive rollout under u = u_ff(t) + K(t) x (policy nodes ``times``
        (M,), ``uff`` (M, nu), ``K`` (M, nu, nx)) from ``x0`` at ``t0`` to ``tf`` [s]; with
        ``project`` the input is projected onto g1(x, u, t) = 0 at every evaluation (one
        Newton step, kernels.c ``project_input``). With ``multipliers`` (M, n2) of g2 on the
        policy nodes (linear between them) it also integrates the augmented-Lagrangian term
        int lambda' g2 + rho/2 |g2|^2 dt (``Trajectory.multiplier_term``). NumericalError
        beyond ``max_nodes`` nodes (default and upper bound: the buffer size) or, if
        ``max_interval_nodes`` > 0, beyond that many nodes inside one interval of ``times``."""
        cap = self.max_nodes if max_nodes is None else max(2, min(int(max_nodes),
                                                                  self.max_nodes))
        times = np.ascontiguousarray(times, float)
        uff = np.ascontiguousarray(uff, float)
        K = np.ascontiguousarray(K, float)
        p = np.ascontiguousarray(p, float)
        x0 = np.ascontiguousarray(x0, float)
        lam = None
        if multipliers is not None and self.prob.n2 > 0:
            lam = np.ascontiguousarray(multipliers, float)
            if lam.shape != (len(times), self.prob.n2):
                raise ProblemDefinitionError(f'multipliers have shape {lam.shape}, expected '
                                             f'({len(times)}, {self.prob.n2})')
        n = self._lib.slq_rollout(*self.dims, len(times), _ptr(times), _ptr(uff), _ptr(K),
                                  None if lam is None else _ptr(lam), rho, _ptr(p), t0,
                                  _ptr(x0), tf, rtol, atol, hmax, hmin,
                                  int(bool(project) and self.prob.n1 > 0), cap,
                                  max(0, int(max_interval_nodes)), _ptr(self._tbuf),
                                  _ptr(self._xbuf), _ptr(self._ubuf), _ptr(self._info))
        if n == E_MAXNODES:
            raise NumericalError(f'forward pass needed more than {cap} nodes; '
                                 'loosen the tolerances or raise max_nodes')
        if n == E_DENSE:
            raise NumericalError(f'forward pass needed more than {max_interval_nodes} nodes in '
                                 f'one policy interval (t = {self._info[0]:.6g} s)')
        if n < 0:
            raise NumericalError(f'NaN/Inf in the forward pass at t = {self._info[0]:.6g} s')
        i = self._info
        return Trajectory(self._tbuf[:n].copy(), self._xbuf[:n].copy(), self._ubuf[:n].copy(),
                          float(i[1]), float(i[2]), float(i[3]), float(i[4]), float(i[5]))

    def lq(self, traj: Trajectory, p: np.ndarray) -> np.ndarray:
        """LQ blocks at every node, (N, lq_size) (layout ``lq_blocks``)."""
        n = len(traj.t)
        out = np.empty((n, self.lq_size))
        rc = self._lib.slq_lq_all(*self.dims, n, _ptr(traj.t), _ptr(traj.x), _ptr(traj.u),
                                  _ptr(np.ascontiguousarray(p, float)), _ptr(out),
                                  _ptr(self._info))
        if rc < 0:
            k = int(self._info[0])
            raise NumericalError(f'NaN/Inf in the LQ approximation at node {k} '
                                 f'(t = {traj.t[k]:.6g} s)')
        return out

    def evaluate(self, traj: Trajectory, p: np.ndarray) -> np.ndarray:
        """Per node [L, |g1|^2, |g2|^2, |limit violation|^2], (N, 4)."""
        n = len(traj.t)
        out = np.empty((n, 4))
        self._lib.slq_eval_all(*self.dims, n, _ptr(traj.t), _ptr(traj.x), _ptr(traj.u),
                               _ptr(np.ascontiguousarray(p, float)), _ptr(out))
        return out

    def project(self, lq: np.ndarray, rho: float, rank_tol: float) -> Projection:
        """The Riccati coefficients (layout ``coef_blocks``) of the LQ blocks ``lq``
        (N, lq_size) projected onto the state-input constraints, with the state-only
        constraints penalised by ``rho``; ``rank_tol``: relative pivot bound of D R^-1 D'."""
        n = lq.shape[0]
        coef = np.empty((n, self.coef_size))
        rc = self._lib.slq_project(*self.dims, n, _ptr(lq), rho, rank_tol, _ptr(coef),
                                   _ptr(self._info))
        return Projection(coef, int(rc), int(self._info[0]) if rc < 0 else -1)

    def riccati(self, t: np.ndarray, coef: np.ndarray, Qf: np.ndarray, qf: np.ndarray,
                rtol: float, atol: float, hmax: float, method: str = 'dp5') -> RiccatiSweep:
        """Backward sweep of the coefficients ``coef`` over the nodes ``t`` (N,) [s] from
        S(tf) = ``Qf`` (nx, nx), s(tf) = ``qf`` (nx,), with ``method`` (BACKWARD_METHODS)."""
        nx, nu = self.prob.nx, self.prob.nu
        n = len(t)
        S = np.empty((n, nx, nx))
        L = np.empty((n, nu, nx))
        lff = np.empty((n, nu))
        le = np.empty((n, nu))
        Qf = np.ascontiguousarray(Qf, float)
        qf = np.ascontiguousarray(qf, float)
        rc = self._lib.slq_riccati(nx, nu, n, _ptr(np.ascontiguousarray(t)), _ptr(coef), _ptr(Qf),
                                   _ptr(qf), rtol, atol, hmax, BACKWARD_METHODS[method],
                                   _ptr(S), _ptr(L), _ptr(lff), _ptr(le), _ptr(self._info))
        return RiccatiSweep(S, L, lff, le, int(rc), int(self._info[0]) if rc < 0 else -1,
                            int(self._info[1]))

    def terminal(self, xf: np.ndarray, p: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """Phi, its gradient (nx,) and Hessian (nx, nx) at the final state ``xf``."""
        nx = self.prob.nx
        xf = np.ascontiguousarray(xf, float).reshape(-1)
        p = np.ascontiguousarray(p, float).reshape(-1)
        if xf.shape != (nx,) or p.shape != (self.prob.np_,):
            raise ProblemDefinitionError(f'terminal: xf {xf.shape} / p {p.shape} do not match '
                                         f'(nx, np) = ({nx}, {self.prob.np_})')
        out = self._phibuf
        self._lib.slq_terminal(_ptr(xf), _ptr(p), _ptr(out))
        return float(out[0]), out[1:1 + nx].copy(), out[1 + nx:].reshape(nx, nx).copy()
