"""Generate and compile the C code of a problem's hot path.

CasADi generates C for the problem functions (dynamics, LQ approximation, cost and
constraint evaluation, terminal cost); they are compiled together with the kernels
(``kernels.c``: adaptive Dormand-Prince rollout, constraint projection, Riccati sweep) into
one shared library per problem, cached under ``$SLQ_MPC_CACHE`` (default
``~/.cache/slq_mpc``) by a hash of every source and flag. :mod:`slq_mpc.core.compiled`
loads it and calls it through ctypes: one call per pass, never one Python call per node.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from slq_mpc.core.errors import SlqError
from slq_mpc.core.problem import OcpProblem

#: the kernels' translation unit; it includes the other kernel sources
KERNELS = Path(__file__).with_name('kernels.c')
#: every kernel source (all of them enter the cache key of a library)
KERNEL_SOURCES = (KERNELS,) + tuple(KERNELS.with_name(f'kernels_{part}.c') for part in (
    'linalg', 'integrators', 'rollout', 'projection', 'riccati'))
CFLAGS = ['-O3', '-march=native', '-ffp-contract=fast', '-fPIC', '-shared', '-fno-math-errno']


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


def g2_expressions(prob: OcpProblem) -> ca.SX:
    """g2(x, t) (n2) for the multiplier term of the forward pass (one zero when n2 = 0)."""
    g2 = prob.sym['g2']
    return ca.densify(g2) if prob.n2 else ca.SX.zeros(1, 1)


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
        ca.Function('slq_g2', [x, t, p], [g2_expressions(prob)]),
    ]


def compile_problem(prob: OcpProblem) -> Path:
    """The path of the shared library of ``prob``: its generated functions compiled with the
    kernels and the problem's sizes (compiled on first use, then taken from the cache)."""
    cc = os.environ.get('CC') or shutil.which('gcc') or shutil.which('cc')
    if cc is None:
        raise SlqError('no C compiler found (set CC or install gcc): slq_mpc compiles each '
                       'problem\'s derivative code for speed')
    with tempfile.TemporaryDirectory() as tmp:
        gen = Path(tmp) / 'slq_problem.c'
        cg = ca.CodeGenerator(gen.name, {'with_header': False, 'casadi_real': 'double',
                                         'casadi_int': 'long long int'})
        for fn in problem_functions(prob):
            cg.add(fn)
        cg.generate(str(gen.parent) + os.sep)
        flags = CFLAGS + [f'-DSLQ_NX={prob.nx}', f'-DSLQ_NU={prob.nu}', f'-DSLQ_N1={prob.n1}']
        src = gen.read_bytes() + b''.join(f.read_bytes() for f in KERNEL_SOURCES)
        key = hashlib.sha256(src + ' '.join(flags).encode()).hexdigest()[:20]
        lib = _cache_dir() / f'{prob.name}_problem_{key}.so'
        if lib.exists():
            return lib
        tmp_lib = Path(tmp) / lib.name
        cmd = [cc, *flags, str(gen), str(KERNELS), '-o', str(tmp_lib), '-lm']
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise SlqError(f'compiling problem {prob.name!r} failed:\n{res.stderr[-2000:]}')
        shutil.move(str(tmp_lib), str(lib))  # atomic enough for a cache
        return lib
