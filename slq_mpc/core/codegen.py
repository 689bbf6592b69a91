"""Generate, compile and load the C code of a problem's hot path.

CasADi generates C for the problem functions (dynamics, LQ approximation,
cost/constraint evaluation); they are compiled together with ``kernels.c``
(adaptive Dormand-Prince rollout, constraint projection, Riccati sweep) into
one shared library, cached under ``$SLQ_MPC_CACHE`` (default
``~/.cache/slq_mpc``) by a hash of the sources, and called through ctypes:
one call per pass, never one Python call per node.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from slq_mpc.core.errors import NumericalError, SlqError
from slq_mpc.core.problem import OcpProblem

KERNELS = Path(__file__).with_name('kernels.c')
CFLAGS = ['-O3', '-march=native', '-ffp-contract=fast', '-fPIC', '-shared', '-fno-math-errno']

BACKWARD_METHODS = {'dp5': 0, 'bs3': 1}  #: Dormand-Prince 5(4) or Bogacki-Shampine 3(2)
E_NONFINITE, E_MAXNODES, E_RANK, E_RNOTPD, E_STEP, E_DENSE = -1, -2, -3, -4, -5, -6

_dp = ctypes.POINTER(ctypes.c_double)
_i = ctypes.c_int
_d = ctypes.c_double


def _rowmajor(m: ca.SX) -> ca.SX:
    """Flatten a matrix row by row (C order)."""
    m = ca.densify(ca.SX(m))
    return ca.reshape(m.T, -1, 1)


def _layout(blocks) -> tuple[dict[str, tuple[slice, tuple]], int]:
    """{name: (column slice, per-node shape)} of consecutive row-major blocks, and the size."""
    out, o = {}, 0
    for name, shape in blocks:
        size = int(np.prod(shape))
        out[name] = (slice(o, o + size), shape)
        o += size
    return out, o


def lq_layout(nx: int, nu: int, n1: int, n2: int):
    """Layout of one node's row of ``slq_lq`` (the block order of :func:`lq_expressions`)."""
    return _layout((('A', (nx, nx)), ('B', (nx, nu)), ('q', (nx,)), ('r', (nu,)),
                    ('Q', (nx, nx)), ('R', (nu, nu)), ('P', (nx, nu)), ('C', (n1, nx)),
                    ('D', (n1, nu)), ('e', (n1,)), ('F', (n2, nx)), ('h', (n2,)),
                    ('L', (1,))))


def coef_layout(nx: int, nu: int):
    """Layout of one node's Riccati coefficients (kernels.c ``CO_*`` offsets)."""
    return _layout((('At', (nx, nx)), ('Qt', (nx, nx)), ('Pt', (nu, nx)), ('Bt', (nu, nx)),
                    ('Ct', (nu, nx)), ('W', (nu, nu)), ('qv', (nx,)), ('ce', (nx,)),
                    ('r', (nu,)), ('et', (nu,))))


def block(rows: np.ndarray, layout: dict, name: str) -> np.ndarray:
    """Block ``name`` of every node of ``rows`` (N, size) as (N, *shape)."""
    sl, shape = layout[name]
    return rows[:, sl].reshape(rows.shape[0], *shape)


def set_block(rows: np.ndarray, layout: dict, name: str, value: np.ndarray) -> None:
    """Write block ``name`` of every node of ``rows`` from (N, *shape) ``value``."""
    rows[:, layout[name][0]] = np.asarray(value).reshape(rows.shape[0], -1)


def lq_expressions(prob: OcpProblem) -> ca.SX:
    """The per-node LQ approximation (eqs. 3-4) as one row-major vector.

    Blocks: A, B, q, r, Q, R, P, C, D, e, F, h, L (see kernels.c ``slq_project``).
    """
    s = prob.sym
    x, u = s['x'], s['u']
    f, L, g1, g2 = s['f'], s['L'], s['g1'], s['g2']
    A, B = ca.jacobian(f, x), ca.jacobian(f, u)
    z = ca.vertcat(x, u)
    H, grad = ca.hessian(L, z)
    nx = prob.nx
    Q, R, P = H[:nx, :nx], H[nx:, nx:], H[:nx, nx:]
    q, r = grad[:nx], grad[nx:]
    C, D = ca.jacobian(g1, x), ca.jacobian(g1, u)
    F = ca.jacobian(g2, x)
    blocks = [A, B, q, r, Q, R, P, C, D, g1, F, g2, L]
    return ca.vertcat(*[_rowmajor(b) for b in blocks])


def eval_expressions(prob: OcpProblem) -> ca.SX:
    """Per-node [L, |g1|^2, |g2|^2, |limit violation|^2]."""
    s = prob.sym
    viol = prob.limit_violation(s['x'], s['u'])
    return ca.vertcat(s['L'], ca.sumsqr(s['g1']), ca.sumsqr(s['g2']), ca.sumsqr(viol))


def g1_expressions(prob: OcpProblem) -> ca.SX:
    """Per-point [g1 (n1), D = dg1/du row-major (n1 x nu), diag(d2L/du2) (nu)] for the
    constraint projection of the forward pass (at least one entry when n1 = 0)."""
    s = prob.sym
    u, g1 = s['u'], s['g1']
    if prob.n1 == 0:
        return ca.SX.zeros(1, 1)
    D = ca.jacobian(g1, u)
    Ruu = ca.diag(ca.hessian(s['L'], u)[0])
    return ca.vertcat(_rowmajor(g1), _rowmajor(D), Ruu)


def terminal_expressions(prob: OcpProblem) -> ca.SX:
    """[Phi, dPhi/dx (nx), d2Phi/dx2 (nx x nx, row-major)] at the final state."""
    s = prob.sym
    H, g = ca.hessian(s['Phi'], s['x'])
    return ca.densify(ca.vertcat(s['Phi'], g, _rowmajor(H)))


def _cache_dir() -> Path:
    d = Path(os.environ.get('SLQ_MPC_CACHE', Path.home() / '.cache' / 'slq_mpc'))
    d.mkdir(parents=True, exist_ok=True)
    return d


def problem_functions(prob: OcpProblem) -> list[ca.Function]:
    """The CasADi functions compiled into the problem library (called by kernels.c)."""
    s = prob.sym
    x, u, t, p = s['x'], s['u'], s['t'], s['p']
    return [
        ca.Function('slq_f', [x, u, p], [ca.densify(s['f'])]),
        ca.Function('slq_lq', [x, u, t, p], [lq_expressions(prob)]),
        ca.Function('slq_ev', [x, u, t, p], [eval_expressions(prob)]),
        ca.Function('slq_g1', [x, u, t, p], [ca.densify(g1_expressions(prob))]),
        ca.Function('slq_phi', [x, p], [terminal_expressions(prob)]),
    ]


def _compile(prob: OcpProblem, tag: str, funcs: list, kernels: Path) -> Path:
    """Generate ``funcs``, compile them with ``kernels`` and return the cached library."""
    cc = os.environ.get('CC') or shutil.which('gcc') or shutil.which('cc')
    if cc is None:
        raise SlqError('no C compiler found (set CC or install gcc): slq_mpc compiles each '
                       'problem\'s derivative code for speed')
    with tempfile.TemporaryDirectory() as tmp:
        gen = Path(tmp) / f'slq_{tag}.c'
        cg = ca.CodeGenerator(gen.name, {'with_header': False, 'casadi_real': 'double',
                                         'casadi_int': 'long long int'})
        for fn in funcs:
            cg.add(fn)
        cg.generate(str(gen.parent) + os.sep)
        flags = CFLAGS + [f'-DSLQ_NX={prob.nx}', f'-DSLQ_NU={prob.nu}', f'-DSLQ_N1={prob.n1}']
        src = gen.read_bytes() + kernels.read_bytes() + ' '.join(flags).encode()
        key = hashlib.sha256(src).hexdigest()[:20]
        lib = _cache_dir() / f'{prob.name}_{tag}_{key}.so'
        if lib.exists():
            return lib
        tmp_lib = Path(tmp) / lib.name
        cmd = [cc, *flags, str(gen), str(kernels), '-o', str(tmp_lib), '-lm']
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise SlqError(f'compiling problem {prob.name!r} ({tag}) failed:\n'
                           f'{res.stderr[-2000:]}')
        shutil.move(str(tmp_lib), str(lib))  # atomic enough for a cache
        return lib


def compile_problem(prob: OcpProblem) -> Path:
    """Return the path of the compiled shared library for ``prob`` (compiling if needed)."""
    return _compile(prob, 'problem', problem_functions(prob), KERNELS)


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_dp)


@dataclass
class Trajectory:
    """A rollout: node times t (N,), states x (N, nx), inputs u (N, nu)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    running_cost: float = float('nan')  #: integral of L dt (adaptive, with the state)
    ise_g1: float = float('nan')        #: integral of |g1|^2 dt
    ise_g2: float = float('nan')        #: integral of |g2|^2 dt
    max_violation: float = 0.0          #: largest soft-limit violation at the nodes


class CompiledProblem:
    """ctypes front end of the compiled kernels for one problem."""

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
        L.slq_rollout.argtypes = [_i] * 5 + [_i, _dp, _dp, _dp, _dp, _d, _dp, _d, _d, _d, _d, _d,
                                             _i, _i, _i, _dp, _dp, _dp, _dp]
        L.slq_lq_all.restype = _i
        L.slq_lq_all.argtypes = [_i] * 6 + [_dp] * 6
        L.slq_eval_all.restype = _i
        L.slq_eval_all.argtypes = [_i] * 6 + [_dp] * 5
        L.slq_project.restype = _i
        L.slq_project.argtypes = [_i] * 6 + [_dp, _d, _d, _dp, _dp]
        L.slq_riccati.restype = _i
        L.slq_riccati.argtypes = [_i, _i, _i, _dp, _dp, _dp, _dp, _d, _d, _d, _i,
                                  _dp, _dp, _dp, _dp, _dp]
        self._tbuf = np.empty(self.max_nodes)
        self._xbuf = np.empty((self.max_nodes, nx))
        self._ubuf = np.empty((self.max_nodes, nu))
        self._info = np.zeros(8)
        L.slq_terminal.restype = _i
        L.slq_terminal.argtypes = [_dp, _dp, _dp]
        self._phibuf = np.empty(1 + nx + nx * nx)

    def rollout(self, times, uff, K, p, t0, x0, tf, rtol, atol, hmax, hmin,
                project: bool = False, max_nodes: int | None = None,
                max_interval_nodes: int = 0) -> Trajectory:
        """Closed-loop adaptive rollout under u = u_ff(t) + K(t) x; with ``project`` the input
        is projected onto g1(x, u, t) = 0 at every evaluation (one Newton step, see
        kernels.c ``project_input``). Raises NumericalError beyond ``max_nodes`` nodes
        (default and upper bound: the buffer size) or, if ``max_interval_nodes`` > 0, beyond
        that many nodes inside one interval of the policy grid ``times``."""
        cap = self.max_nodes if max_nodes is None else max(2, min(int(max_nodes),
                                                                  self.max_nodes))
        times = np.ascontiguousarray(times, float)
        uff = np.ascontiguousarray(uff, float)
        K = np.ascontiguousarray(K, float)
        p = np.ascontiguousarray(p, float)
        x0 = np.ascontiguousarray(x0, float)
        n = self._lib.slq_rollout(*self.dims, len(times), _ptr(times), _ptr(uff), _ptr(K),
                                  _ptr(p), t0, _ptr(x0), tf, rtol, atol, hmax, hmin,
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
                          float(i[1]), float(i[2]), float(i[3]), float(i[4]))

    def lq(self, traj: Trajectory, p) -> np.ndarray:
        """LQ blocks at every node, (N, lq_size)."""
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

    def evaluate(self, traj: Trajectory, p) -> np.ndarray:
        """Per node [L, |g1|^2, |g2|^2, |limit violation|^2], (N, 4)."""
        n = len(traj.t)
        out = np.empty((n, 4))
        self._lib.slq_eval_all(*self.dims, n, _ptr(traj.t), _ptr(traj.x), _ptr(traj.u),
                               _ptr(np.ascontiguousarray(p, float)), _ptr(out))
        return out

    def project(self, lq: np.ndarray, rho: float, rank_tol: float) -> tuple[np.ndarray, int, int]:
        """Riccati coefficients (N, coef_size); returns (coef, rc, failing node)."""
        n = lq.shape[0]
        coef = np.empty((n, self.coef_size))
        rc = self._lib.slq_project(*self.dims, n, _ptr(lq), rho, rank_tol, _ptr(coef),
                                   _ptr(self._info))
        return coef, rc, int(self._info[0])

    def riccati(self, t, coef, Qf, qf, rtol, atol, hmax, method: str = 'dp5'):
        """Backward sweep of the coefficients ``coef``.

        Returns (S (N,nx,nx), L (N,nu,nx), l (N,nu), le (N,nu), rc, failing node, steps).
        """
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
        return S, L, lff, le, rc, int(self._info[0]), int(self._info[1])

    def terminal(self, xf, p) -> tuple[float, np.ndarray, np.ndarray]:
        """Phi, its gradient (nx,) and Hessian (nx, nx) at xf."""
        nx = self.prob.nx
        xf = np.ascontiguousarray(xf, float).reshape(-1)
        p = np.ascontiguousarray(p, float).reshape(-1)
        if xf.shape != (nx,) or p.shape != (self.prob.np_,):
            raise ValueError(f'terminal: xf {xf.shape} / p {p.shape} do not match '
                             f'(nx, np) = ({nx}, {self.prob.np_})')
        out = self._phibuf
        self._lib.slq_terminal(_ptr(xf), _ptr(p), _ptr(out))
        return float(out[0]), out[1:1 + nx].copy(), out[1 + nx:].reshape(nx, nx).copy()
