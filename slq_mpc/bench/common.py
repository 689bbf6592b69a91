"""Machinery shared by the benchmark commands.

* timing: solvers timed round-robin (:func:`interleaved`), median / min CPU and wall time;
* fine-grid evaluation: a solution's input signal re-simulated from x0 by RK4 on a uniform
  fine grid, cost and constraint ISE integrated there (:func:`evaluate_on_grid`), with the
  input signals of SLQ policies and transcribed solutions;
* solver runs: slq_mpc and the NLP peers built, warmed up and evaluated alike;
* provenance: every benchmark JSON gets a ``meta`` block (:func:`run_metadata`,
  :func:`write_json`).
"""
from __future__ import annotations

import argparse
import dataclasses
import enum
import json
import os
import platform
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterable, NamedTuple

import casadi as ca
import numpy as np

from slq_mpc.bench.transcription import NlpPeer, NlpSolution
from slq_mpc.core.errors import PolicyError
from slq_mpc.core.problem import OcpProblem
from slq_mpc.core.slq import SlqSettings, SlqSolver, SolveResult
from slq_mpc.models.tasks import Task

#: the form in which slq_mpc's policy is evaluated: the controller's default
#: (slq_mpc.mpc.control.ControllerSettings.policy_form)
SLQ_FORM = 'tracking'
#: largest fine-grid step of the evaluation [s]
FINE_STEP_S = 2e-3


# ----------------------------------------------------------------------------- timing
def interleaved(solves: dict[str, Callable], runs: dict[str, int]) -> dict[str, tuple]:
    """Time every solver round-robin: round r times one solve of each solver that still has
    runs left (``runs[name]``), so all of them see the same machine load.

    Returns {name: (last result, walls [s], cpus [s])}; wall = ``time.perf_counter``, cpu =
    ``time.process_time`` (this process, all threads). Warm-up solves are the callers'.
    """
    out = {name: [None, [], []] for name in solves}
    for r in range(max(runs.values(), default=0)):
        for name, solve in solves.items():
            if r >= runs[name]:
                continue
            t_s, c_s = time.perf_counter(), time.process_time()
            res = solve()
            cpu, wall = time.process_time() - c_s, time.perf_counter() - t_s
            o = out[name]
            o[0] = res
            o[1].append(wall)
            o[2].append(cpu)
    return {name: tuple(v) for name, v in out.items()}


def timing_stats(walls: list[float], cpus: list[float]) -> dict:
    """Median and minimum wall and CPU time [s] and the number of runs."""
    return dict(wall_s=statistics.median(walls), wall_min_s=min(walls),
                cpu_s=statistics.median(cpus), cpu_min_s=min(cpus), runs=len(walls))


# ----------------------------------------------------------------------------- evaluation
@dataclasses.dataclass(frozen=True)
class GridEval:
    """A solution evaluated on the fine grid: cost, ISE of g1 and g2, final state (nx,)."""

    cost: float
    ise_g1: float
    ise_g2: float
    x_final: np.ndarray = dataclasses.field(repr=False)

    @property
    def ise(self) -> float:
        """Constraint ISE int |g1|^2 + |g2|^2 dt."""
        return self.ise_g1 + self.ise_g2


_EVAL_CACHE: dict = {}   # (id(problem), m): (problem, step, integrands); keeps the id taken


def _eval_functions(prob: OcpProblem, m: int) -> tuple[ca.Function, ca.Function]:
    """RK4 step under ``u = u_ff(t) + K(t) x`` (u_ff, K given at step start, middle, end),
    mapaccum'ed over m steps (also returns u at the step midpoint), and mapped midpoint
    integrands (cost, |g1|^2, |g2|^2)."""
    key = (id(prob), m)
    if key in _EVAL_CACHE:
        return _EVAL_CACHE[key][1:]
    nx, nu = prob.nx, prob.nu
    x = ca.SX.sym('x', nx)
    h, p = ca.SX.sym('h'), ca.SX.sym('p', prob.np_)
    ff = [ca.SX.sym(f'uff{i}', nu) for i in range(3)]
    kk = [ca.SX.sym(f'K{i}', nu * nx) for i in range(3)]

    def u(i, xx):  # K is stored row-major (nu, nx) flattened
        return ff[i] + ca.mtimes(ca.reshape(kk[i], nx, nu).T, xx)

    k1 = prob.dynamics(x, u(0, x), p)
    xa = x + h / 2 * k1
    k2 = prob.dynamics(xa, u(1, xa), p)
    xb = x + h / 2 * k2
    k3 = prob.dynamics(xb, u(1, xb), p)
    xc = x + h * k3
    k4 = prob.dynamics(xc, u(2, xc), p)
    xn = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    um = u(1, 0.5 * (x + xn))
    args = [x, ff[0], kk[0], ff[1], kk[1], ff[2], kk[2], h, p]
    step = ca.Function('step', args, [xn, um]).mapaccum('steps', m, [0], [0])
    xm, um_, tm = ca.SX.sym('xm', nx), ca.SX.sym('um', nu), ca.SX.sym('tm')
    integ = ca.Function('integ', [xm, um_, tm, p], [
        prob.running_cost(xm, um_, tm, p),
        ca.sumsqr(prob.g1(xm, um_, tm, p)) if prob.n1 else ca.SX(0),
        ca.sumsqr(prob.g2(xm, tm, p)) if prob.n2 else ca.SX(0)]).map(m)
    _EVAL_CACHE[key] = (prob, step, integ)
    return step, integ


def evaluate_on_grid(prob: OcpProblem, x0: np.ndarray, t0: float, horizon_s: float,
                     p: np.ndarray | None, u_of_t: Callable, m: int,
                     gain_of_t: Callable | None = None) -> GridEval:
    """Re-simulate from ``x0`` (nx,) over ``horizon_s`` [s] on ``m`` uniform RK4 steps and
    integrate cost and ISE by the midpoint rule.

    Input ``u = u_of_t(t) + K(t) x`` with ``u_of_t(t) -> (len(t), nu)`` and optional
    ``gain_of_t(t) -> (len(t), nu, nx)`` (a feedback policy; None: open loop). Signals are
    sampled just inside each step, so a piecewise-constant signal whose switching times are
    fine-grid points is integrated exactly.
    """
    p = prob.check_p(p)
    nx, nu = prob.nx, prob.nu
    h = horizon_s / m
    tg = t0 + h * np.arange(m + 1)
    eps = 1e-9 * h
    ts = (tg[:-1] + eps, tg[:-1] + 0.5 * h, tg[1:] - eps)
    step, integ = _eval_functions(prob, m)
    P = np.tile(p.reshape(-1, 1), (1, m))
    if gain_of_t is None:
        Ks = [np.zeros((nu * nx, m))] * 3
    else:
        Ks = [gain_of_t(tt).reshape(m, nu * nx).T for tt in ts]
    uffs = [u_of_t(tt).T for tt in ts]
    x0 = np.asarray(x0, float)
    X, U = step(x0, uffs[0], Ks[0], uffs[1], Ks[1], uffs[2], Ks[2], h, P)
    Xall = np.hstack([x0.reshape(-1, 1), np.asarray(X)])
    xm = 0.5 * (Xall[:, :-1] + Xall[:, 1:])
    lc, e1, e2 = (np.asarray(v).reshape(-1) for v in integ(xm, np.asarray(U), ts[1], P))
    phi = float(prob.terminal_cost(Xall[:, -1], p))
    return GridEval(float(h * lc.sum() + phi), float(h * e1.sum()), float(h * e2.sum()),
                    Xall[:, -1].copy())


def grid_steps(n: int, horizon_s: float, h_target: float = FINE_STEP_S) -> int:
    """Fine steps: a multiple of the n intervals with spacing <= h_target [s]."""
    return n * max(1, int(np.ceil(horizon_s / n / h_target)))


# ----------------------------------------------------------------------------- signals
def linear_signal(t_nodes: np.ndarray, u_nodes: np.ndarray) -> Callable:
    """u(t) linear between the nodes t (n,), u (n, nu) (SLQ nominal, collocation, 'foh')."""
    t_nodes, u_nodes = np.asarray(t_nodes, float), np.asarray(u_nodes, float)

    def f(t):
        return np.column_stack([np.interp(t, t_nodes, u_nodes[:, i])
                                for i in range(u_nodes.shape[1])])
    return f


def zoh_signal(t_nodes: np.ndarray, u_steps: np.ndarray) -> Callable:
    """u(t) = u_k on [t_k, t_{k+1}) (multiple shooting); ``u_steps`` is (n, nu)."""
    t_nodes, u_steps = np.asarray(t_nodes, float), np.asarray(u_steps, float)

    def f(t):
        idx = np.clip(np.searchsorted(t_nodes, t, side='right') - 1, 0, len(u_steps) - 1)
        return u_steps[idx]
    return f


def policy_signals(policy, form: str = 'affine') -> tuple[Callable, Callable]:
    """(u_ff(t), K(t)) of an SLQ Policy for closed-loop evaluation, K linear between nodes;
    u_ff linear ('affine') or u_ff(t) = v(t) - K(t) x_nom(t) with v = u_ff + K x_nom linear
    and x_nom the cubic spline ('tracking', :meth:`Policy.tracking`)."""
    if form not in ('affine', 'tracking'):
        raise PolicyError(f'unknown policy form {form!r} (affine|tracking)')
    ts, K = np.asarray(policy.times, float), np.asarray(policy.K, float)
    nu, nx = K.shape[1], K.shape[2]
    Kf = K.reshape(len(ts), nu * nx)

    def gain(t):
        return np.column_stack([np.interp(t, ts, Kf[:, i]) for i in range(nu * nx)]
                               ).reshape(-1, nu, nx)
    if form == 'affine':
        return linear_signal(ts, policy.u_ff), gain
    v = linear_signal(ts, policy.u_at_nominal())

    def uff(t):
        return v(t) - np.einsum('kij,kj->ki', gain(t), policy.x_spline(np.asarray(t, float)))
    return uff, gain


# ----------------------------------------------------------------------------- solver runs
class PeerConfig(NamedTuple):
    """A peer solver: JSON name, solver ('ipopt', 'fatrop', 'crocoddyl'), transcription
    ('ms', 'foh', 'trap'), CasADi JIT, SX expansion."""

    name: str
    solver: str
    transcription: str
    jit: bool
    expand: bool


def peer_config(solver: str, transcription: str, mode: str) -> PeerConfig:
    """The NLP peer ``<solver>-<transcription>-<mode>`` of build mode 'jit' or 'sx'."""
    return PeerConfig(f'{solver}-{transcription}-{mode}', solver, transcription,
                      mode == 'jit', mode == 'sx')


def result_ise(res: SolveResult) -> float:
    """Constraint ISE of a SolveResult as its solver measured it (ISE(g2) NaN counts 0)."""
    ise2 = float(res.ise_g2) if np.isfinite(res.ise_g2) else 0.0
    return float(res.ise_g1) + ise2


def cold_build_s(problem: OcpProblem, settings: SlqSettings) -> float:
    """SlqSolver construction with an empty code cache (code generation + gcc) [s]."""
    old = os.environ.get('SLQ_MPC_CACHE')
    tmp = tempfile.mkdtemp(prefix='slq_mpc_cold_')
    os.environ['SLQ_MPC_CACHE'] = tmp
    try:
        t_b = time.perf_counter()
        SlqSolver(problem, settings)
        return time.perf_counter() - t_b
    finally:
        if old is None:
            os.environ.pop('SLQ_MPC_CACHE', None)
        else:
            os.environ['SLQ_MPC_CACHE'] = old
        shutil.rmtree(tmp, ignore_errors=True)


def build_slq(task: Task, horizon_s: float | None = None, section: str | None = None,
              cold_build: bool = False,
              settings: SlqSettings | None = None) -> tuple[dict, Callable, SolveResult]:
    """Build slq_mpc for ``task`` and solve once (warm-up); returns (row without timing,
    solve, warm-up result).

    Settings: ``settings`` if given, else config section ``section`` (default the task's).
    ``build_s`` is the construction with the compiled code cached (the normal case),
    ``build_cold_s`` with an empty cache (NaN unless ``cold_build``).
    """
    T = task.horizon_s if horizon_s is None else horizon_s
    section = section or task.solver_section
    settings = settings or SlqSettings.from_config(section=section)
    build_cold = cold_build_s(task.problem, settings) if cold_build else float('nan')
    t_b = time.perf_counter()
    solver = SlqSolver(task.problem, settings)
    build = time.perf_counter() - t_b

    def solve():
        return solver.solve(task.x0, 0.0, T, p=task.p)

    res = solve()
    name = 'slq_mpc' if section == task.solver_section else f'slq_mpc-{section}'
    return dict(solver=name, build_s=build, build_cold_s=build_cold, settings=section), solve, res


def slq_result_fields(res: SolveResult) -> dict:
    """Iterations, convergence, status, nodes and the solver's own cost and ISE."""
    return dict(iterations=int(res.n_iterations), converged=bool(res.converged),
                status=res.status.value, nodes=int(len(res.policy.times)),
                cost_native=float(res.cost), ise_native=result_ise(res))


def evaluate_slq(task: Task, horizon_s: float, res: SolveResult, m: int, row: dict) -> GridEval:
    """Fine-grid closed loop of the policy in the controller's form (``SLQ_FORM``) into
    ``row``; the linear ``u_ff + K x`` of the solver's rollouts as ``*_affine`` fields, the
    open-loop nominal u_nom(t) as ``*_open_loop``. Returns the ``SLQ_FORM`` evaluation."""
    pol = res.policy

    def run(u_of_t, gain=None):
        return evaluate_on_grid(task.problem, task.x0, 0.0, horizon_s, task.p, u_of_t, m, gain)

    ev, af = run(*policy_signals(pol, SLQ_FORM)), run(*policy_signals(pol, 'affine'))
    ol = run(linear_signal(pol.times, pol.u_nom))
    row.update(slq_result_fields(res))
    row.update(cost=ev.cost, constraint_ise=ev.ise, ise_g1=ev.ise_g1, ise_g2=ev.ise_g2,
               policy_form=SLQ_FORM, cost_affine=af.cost, constraint_ise_affine=af.ise,
               cost_open_loop=ol.cost, constraint_ise_open_loop=ol.ise)
    return ev


def build_nlp_peer(task: Task, cfg: PeerConfig, n: int, tol: float,
                   horizon_s: float | None = None) -> tuple[dict, Callable]:
    """Build an IPOPT / FATROP peer on ``n`` intervals and solve once (warm-up); returns
    (row without timing and results, solve)."""
    T = task.horizon_s if horizon_s is None else horizon_s
    peer = NlpPeer(task.problem, task.x0, 0.0, T, n, task.p, solver=cfg.solver,
                   transcription=cfg.transcription, tol=tol, jit=cfg.jit, expand=cfg.expand)
    peer.solve()
    return dict(solver=cfg.name, build_s=peer.build_s, intervals=n,
                transcription=cfg.transcription, jit=cfg.jit, tol=tol), peer.solve


def evaluate_peer(task: Task, horizon_s: float, sol: NlpSolution, transcription: str,
                  m: int) -> GridEval:
    """Fine-grid evaluation of a transcribed solution: u held per interval ('ms', also the
    Crocoddyl stages), else linear between the nodes ('foh', 'trap')."""
    sig = zoh_signal(sol.t, sol.u) if transcription.startswith('ms') else \
        linear_signal(sol.t, sol.u)
    return evaluate_on_grid(task.problem, task.x0, 0.0, horizon_s, task.p, sig, m)


# ----------------------------------------------------------------------------- provenance
def _git(*args: str) -> str | None:
    """Output of ``git args`` in the package's directory; None without git or a repository."""
    try:
        res = subprocess.run(['git', *args], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return res.stdout if res.returncode == 0 else None


def _cpu_model() -> str:
    """The CPU model of /proc/cpuinfo ('' where there is none)."""
    try:
        text = Path('/proc/cpuinfo').read_text(encoding='utf-8', errors='replace')
    except OSError:
        return platform.processor()
    for line in text.splitlines():
        key, _, value = line.partition(':')
        if key.strip() in ('model name', 'Model', 'cpu model'):
            return value.strip()
    return platform.processor()


def command_settings(args: argparse.Namespace, sections: Iterable[str] = (),
                     solvers: dict[str, SlqSettings] | None = None) -> dict:
    """A bench command's settings: its parsed options and the solver settings it used, those
    of the config sections ``sections`` plus ``solvers`` ({label: SlqSettings})."""
    solver = {s: SlqSettings.from_config(section=s) for s in dict.fromkeys(sections)}
    solver.update(solvers or {})
    return dict(options=vars(args), solver={k: dataclasses.asdict(v) for k, v in solver.items()})


def run_metadata(settings: dict) -> dict:
    """Where a benchmark result came from: git commit and whether tracked files were modified
    (None outside a repository), the command line, ``settings``, UTC date and machine."""
    commit = _git('rev-parse', 'HEAD')
    # the published results themselves do not make the source tree modified
    status = _git('status', '--porcelain', '--untracked-files=no', '--', ':/',
                  ':(exclude,top)docs/results')
    return dict(
        git=dict(commit=commit.strip() if commit else None,
                 dirty=None if status is None else bool(status.strip())),
        command=shlex.join(getattr(sys, 'orig_argv', sys.argv)),
        settings=settings,
        date_utc=datetime.now(timezone.utc).isoformat(timespec='seconds'),
        machine=dict(cpu_model=_cpu_model(), cores=os.cpu_count(),
                     python=platform.python_version(), platform=platform.platform()))


def _plain(obj):
    """JSON form of the values json does not know: paths, enums, NumPy arrays and scalars."""
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, (np.ndarray, np.generic)):
        return obj.tolist()
    raise TypeError(f'{type(obj).__name__} is not JSON serialisable')


def write_json(path: Path, payload: dict, settings: dict) -> dict:
    """Write ``payload`` plus a ``meta`` block (:func:`run_metadata` of ``settings``) to
    ``path`` (parents created); returns what was written."""
    out = dict(payload, meta=run_metadata(settings))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2, default=_plain), encoding='utf-8')
    return out
