"""``slq-mpc bench peers``: slq_mpc against direct transcriptions solved by IPOPT and FATROP.

Every solver gets the same problem (the OcpProblem's own CasADi functions), the same initial
guess (x = x0, u = 0: what SLQ's zero policy gives) and the same number of time intervals.
Each solution's input signal (SLQ: nominal u linear between nodes; multiple shooting: held
per interval; collocation: linear) is re-simulated from x0 on a common fine grid and the
cost and the constraint ISE = int |g1|^2 + |g2|^2 dt are evaluated there with the problem's
functions (:func:`evaluate_on_grid`), so no solver is judged by its own discretisation.
Wall time is the median over ``--runs`` solves after one warm-up solve; building (code
generation / JIT compilation) is timed separately.

Peers (``solver`` names in the JSON):
  ipopt-ms / fatrop-ms      RK4 multiple shooting, piecewise-constant u, exact Hessian
  ipopt-trap                trapezoidal collocation, piecewise-linear u (IPOPT only)
each with ``-jit`` (CasADi JIT, gcc -O2) or ``-sx`` (expanded SX virtual machine) suffix;
  crocoddyl-fddp            optional (``pip install .[peers]``): FDDP on the same RK4 stages
                            with the constraints as quadratic penalties.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

from slq_mpc.bench.transcription import NlpPeer, NlpSolution, _in_private_dir, rk4_stage
from slq_mpc.core.problem import OcpProblem

SCALING_HORIZONS_S = (5.0, 10.0, 15.0, 30.0, 60.0)
SCALING_DT_S = 0.1


@dataclass(frozen=True)
class BenchProblem:
    """One benchmark case: problem, start state x0 (nx,), horizon [s], parameters p (np,),
    SLQ settings section of config/solver.yaml and the peers' interval count (None: match
    SLQ's node count, uniform)."""

    name: str
    problem: OcpProblem
    x0: np.ndarray
    horizon_s: float
    p: np.ndarray
    settings_section: str = 'default'
    n_intervals: int | None = None
    extra_sections: tuple[str, ...] = ()   #: further SLQ settings reported as extra rows


@dataclass(frozen=True)
class GridEval:
    """A solution evaluated on the fine grid: cost, ISE of g1 and g2, final state."""

    cost: float
    ise_g1: float
    ise_g2: float
    x_final: np.ndarray = field(repr=False)

    @property
    def ise(self) -> float:
        return self.ise_g1 + self.ise_g2


# ----------------------------------------------------------------------------- problems
def if1_hold_problem(horizon_s: float = 15.0) -> BenchProblem:
    """IF1 receding-horizon repositioning: base to (2.0, 0.5, 0) with the end effector held
    at its start position (velocity form, g1 only), 0.1-s node spacing."""
    from slq_mpc.models import if1
    prm = if1.If1Params.from_config()
    x0 = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, -0.5, 0.0])
    xg = x0.copy()
    xg[:3] = [2.0, 0.5, 0.0]
    p = if1.if1_parameters(xg, if1.ee_position(prm, x0), params=prm)
    prob = if1.if1_problem(prm, ee_mode='hold', ee_form='velocity', name='IF1-hold')
    return BenchProblem('IF1-hold', prob, x0, horizon_s, p, 'if1_hold',
                        int(round(horizon_s / SCALING_DT_S)), ('table1_if1', 'receding_horizon'))


def default_problems() -> list[BenchProblem]:
    """IF1-inf, IF1-hold (15 s) and IF2-A."""
    from slq_mpc.models.tasks import table1_tasks
    tasks = {t.name: t for t in table1_tasks()}
    out = []
    for name in ('IF1-inf', 'IF2-A'):
        t = tasks[name]
        out.append(BenchProblem(t.name, t.problem, t.x0, t.horizon_s, t.p,
                                t.solver_section))
    out.insert(1, if1_hold_problem(15.0))
    return out


# ----------------------------------------------------------------------------- evaluation
_EVAL_CACHE: dict = {}
#: the form in which slq_mpc's policy is evaluated: the controller's default
#: (slq_mpc.mpc.control.ControllerSettings.policy_form)
SLQ_FORM = 'tracking'


def _eval_functions(prob: OcpProblem, m: int) -> tuple[ca.Function, ca.Function]:
    """RK4 step under ``u = u_ff(t) + K(t) x`` (u_ff, K given at step start, middle, end),
    mapaccum'ed over m steps (also returns u at the step midpoint), and mapped midpoint
    integrands (cost, |g1|^2, |g2|^2)."""
    key = (id(prob), m)
    if key in _EVAL_CACHE:
        return _EVAL_CACHE[key]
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
    _EVAL_CACHE[key] = (step, integ)
    return step, integ


def evaluate_on_grid(prob: OcpProblem, x0, t0: float, horizon_s: float, p,
                     u_of_t: Callable, m: int, gain_of_t: Callable | None = None) -> GridEval:
    """Re-simulate from ``x0`` on ``m`` uniform fine RK4 steps and integrate cost and ISE by
    the midpoint rule.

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


def linear_signal(t_nodes: np.ndarray, u_nodes: np.ndarray) -> Callable:
    """u(t) linear between nodes (SLQ policy nominal, collocation)."""
    t_nodes, u_nodes = np.asarray(t_nodes, float), np.asarray(u_nodes, float)

    def f(t):
        return np.column_stack([np.interp(t, t_nodes, u_nodes[:, i])
                                for i in range(u_nodes.shape[1])])
    return f


def policy_signals(policy, form: str = 'affine') -> tuple[Callable, Callable]:
    """(u_ff(t), K(t)) of an SLQ policy for closed-loop evaluation, K linear between nodes;
    u_ff linear ('affine') or u_ff(t) = v(t) - K(t) x_nom(t) with v = u_ff + K x_nom linear
    and x_nom the cubic spline ('tracking', :meth:`Policy.tracking`)."""
    ts, K = np.asarray(policy.times, float), np.asarray(policy.K, float)
    nu, nx = K.shape[1], K.shape[2]
    Kf = K.reshape(len(ts), nu * nx)

    def gain(t):
        return np.column_stack([np.interp(t, ts, Kf[:, i]) for i in range(nu * nx)]
                               ).reshape(-1, nu, nx)
    if form == 'affine':
        return linear_signal(ts, policy.u_ff), gain
    if form != 'tracking':
        raise ValueError(f'unknown policy form {form!r}')
    v = linear_signal(ts, policy.u_at_nominal())

    def uff(t):
        return v(t) - np.einsum('kij,kj->ki', gain(t), policy.x_spline(np.asarray(t, float)))
    return uff, gain


def zoh_signal(t_nodes: np.ndarray, u_steps: np.ndarray) -> Callable:
    """u(t) = u_k on [t_k, t_{k+1}) (multiple shooting); ``u_steps`` is (n, nu)."""
    t_nodes, u_steps = np.asarray(t_nodes, float), np.asarray(u_steps, float)

    def f(t):
        idx = np.clip(np.searchsorted(t_nodes, t, side='right') - 1, 0, len(u_steps) - 1)
        return u_steps[idx]
    return f


# ----------------------------------------------------------------------------- solvers
def _interleaved(solves: dict, runs: dict) -> dict:
    """Time every solver round-robin: round r times one solve of each solver that still has
    runs left (``runs[name]``), so all of them see the same machine load; returns
    {name: (last result, walls, cpus)}. wall = ``time.perf_counter``, cpu =
    ``time.process_time`` (this process, all threads). Warm-up solves are the callers'."""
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


def _timing(walls: list, cpus: list) -> dict:
    return dict(wall_s=statistics.median(walls), wall_min_s=min(walls),
                cpu_s=statistics.median(cpus), cpu_min_s=min(cpus), runs=len(walls))


def _cold_build_s(problem: OcpProblem, settings) -> float:
    """SlqSolver construction with an empty code cache (code generation + gcc) [s]."""
    import os
    import shutil
    import tempfile
    from slq_mpc.core.slq import SlqSolver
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


def build_slq(bp: BenchProblem, horizon_s: float | None = None, section: str | None = None,
              cold_build: bool = False) -> tuple[dict, Callable, object]:
    """Build slq_mpc for ``bp`` (settings ``section``, default ``bp.settings_section``) and
    solve once (warm-up); returns (row without timing, solve, warm-up result). ``build_s``
    is the construction with the compiled code cached (the normal case), ``build_cold_s``
    with an empty cache."""
    from slq_mpc.core.slq import SlqSettings, SlqSolver
    T = bp.horizon_s if horizon_s is None else horizon_s
    section = section or bp.settings_section
    settings = SlqSettings.from_config(section=section)
    build_cold = _cold_build_s(bp.problem, settings) if cold_build else float('nan')
    t_b = time.perf_counter()
    solver = SlqSolver(bp.problem, settings)
    build = time.perf_counter() - t_b

    def solve():
        return solver.solve(bp.x0, 0.0, T, p=bp.p)

    res = solve()
    row = dict(solver='slq_mpc' if section == bp.settings_section else f'slq_mpc-{section}',
               build_s=build, build_cold_s=build_cold, settings=section)
    return row, solve, res


def _slq_result_fields(res) -> dict:
    ise2 = float(res.ise_g2) if np.isfinite(res.ise_g2) else 0.0
    return dict(iterations=int(res.n_iterations), converged=bool(res.converged),
                status=res.status.value, nodes=int(len(res.policy.times)),
                cost_native=float(res.cost), ise_native=float(res.ise_g1) + ise2)


def peer_configs(modes: tuple[str, ...]) -> list[tuple[str, str, str, bool, bool]]:
    """(name, solver, transcription, jit, expand) for the requested modes ('jit', 'sx')."""
    out = []
    for mode in modes:
        jit, expand = mode == 'jit', mode == 'sx'
        out += [(f'{solver}-{tr}-{mode}', solver, tr, jit, expand)
                for tr in ('ms', 'foh') for solver in ('ipopt', 'fatrop')]
    if 'sx' in modes:   # JIT of the collocation NLP takes minutes (no map over stages)
        out.append(('ipopt-trap-sx', 'ipopt', 'trap', False, True))
    return out


def build_peer(bp: BenchProblem, cfg, n: int, tol: float, horizon_s: float | None = None,
               croc_penalty: float = 1e3) -> tuple[dict, Callable]:
    """Build one peer and solve once (warm-up; Crocoddyl: none, its CasADi callbacks are
    compiled at build time); returns (row without timing and results, solve)."""
    name, solver, tr, jit, expand = cfg
    T = bp.horizon_s if horizon_s is None else horizon_s
    if solver == 'crocoddyl':
        peer = CrocoddylPeer(bp.problem, bp.x0, 0.0, T, n, bp.p, penalty=croc_penalty, jit=jit)
        row = dict(solver='crocoddyl-fddp' + ('-jit' if jit else ''), build_s=peer.build_s,
                   intervals=n, transcription='ms-penalty', jit=jit, penalty=croc_penalty)
        return row, peer.solve
    peer = NlpPeer(bp.problem, bp.x0, 0.0, T, n, bp.p, solver=solver, transcription=tr,
                   tol=tol, jit=jit, expand=expand)
    peer.solve()
    return dict(solver=name, build_s=peer.build_s, intervals=n, transcription=tr, jit=jit,
                tol=tol), peer.solve


def _grid_steps(n: int, horizon_s: float, h_target: float = 2e-3) -> int:
    """Fine steps: a multiple of n with spacing <= h_target [s]."""
    return n * max(1, int(np.ceil(horizon_s / n / h_target)))


def _eval_slq(bp: BenchProblem, T: float, res, m: int, row: dict) -> GridEval:
    """Closed loop of the policy in the controller's form (``SLQ_FORM``: u_nom + K (x -
    x_nom), x_nom a cubic spline) into ``row``; the linear ``u_ff + K x`` of the solver's
    rollouts as ``*_affine`` fields, the open-loop nominal u_nom(t) as ``*_open_loop``."""
    pol = res.policy

    def closed(form):
        uff, gain = policy_signals(pol, form)
        return evaluate_on_grid(bp.problem, bp.x0, 0.0, T, bp.p, uff, m, gain)

    ev, af = closed(SLQ_FORM), closed('affine')
    ol = evaluate_on_grid(bp.problem, bp.x0, 0.0, T, bp.p, linear_signal(pol.times, pol.u_nom),
                          m)
    row.update(cost=ev.cost, constraint_ise=ev.ise, ise_g1=ev.ise_g1, ise_g2=ev.ise_g2,
               policy_form=SLQ_FORM, cost_affine=af.cost, constraint_ise_affine=af.ise,
               cost_open_loop=ol.cost, constraint_ise_open_loop=ol.ise)
    return ev


def bench_problem(bp: BenchProblem, runs: int, modes: tuple[str, ...], tol: float,
                  horizon_s: float | None = None, log=print, crocoddyl: bool = False,
                  croc_penalty: float = 1e3, cold_build: bool = False) -> dict:
    """All solvers on one problem; rows carry fine-grid cost/ISE and ratios to slq_mpc.

    Everything is built (and warmed up) first; then the timed solves run round-robin
    (:func:`_interleaved`), so a change of machine load hits every solver alike."""
    T = bp.horizon_s if horizon_s is None else horizon_s
    slq_row, slq_solve, res = build_slq(bp, T, cold_build=cold_build)
    n = bp.n_intervals if bp.n_intervals is not None else len(res.policy.times) - 1
    if horizon_s is not None and bp.n_intervals is not None:
        n = int(round(T / SCALING_DT_S))
    m = _grid_steps(n, T)
    entries = {slq_row['solver']: (slq_row, slq_solve, None)}   # name: (row, solve, peer cfg)
    for sec in bp.extra_sections:
        row, solve, _ = build_slq(bp, T, sec)
        entries[row['solver']] = (row, solve, None)
    cfgs = peer_configs(modes)
    if crocoddyl and crocoddyl_available():
        cfgs.append(('crocoddyl-fddp', 'crocoddyl', 'ms', 'jit' in modes, False))
    failed = []
    for cfg in cfgs:
        try:
            row, solve = build_peer(bp, cfg, n, tol, T, croc_penalty)
        except Exception as exc:  # a peer that cannot be built or run is reported, not fatal
            failed.append(dict(solver=cfg[0], error=f'{type(exc).__name__}: {exc}'[:500]))
            log(f'  {cfg[0]}: FAILED {exc}')
            continue
        entries[row['solver']] = (row, solve, cfg)
    runs_of = {name: min(max(1, runs), 3) if cfg and cfg[1] == 'crocoddyl' else max(1, runs)
               for name, (_, _, cfg) in entries.items()}
    timed = _interleaved({name: solve for name, (_, solve, _) in entries.items()}, runs_of)
    rows = []
    for name, (row, _, cfg) in entries.items():
        out, walls, cpus = timed[name]
        row.update(_timing(walls, cpus))
        if cfg is None:     # slq_mpc
            row.update(_slq_result_fields(out))
            _eval_slq(bp, T, out, m, row)
        else:
            row.update(iterations=int(out.iterations), converged=out.success,
                       cost_native=out.cost)
            sig = zoh_signal(out.t, out.u) if cfg[2] == 'ms' else linear_signal(out.t, out.u)
            # 'foh' and 'trap' have u at the nodes, linear between them
            e = evaluate_on_grid(bp.problem, bp.x0, 0.0, T, bp.p, sig, m)
            row.update(cost=e.cost, constraint_ise=e.ise, ise_g1=e.ise_g1, ise_g2=e.ise_g2)
        rows.append(row)
        log(f'  {bp.name} T={T:g}s {name}: {row["cpu_s"]:.4f} s CPU (build '
            f'{row["build_s"]:.1f} s), {row["iterations"]} it, J={row["cost"]:.6g}, '
            f'ISE={row["constraint_ise"]:.3g}, ok={row["converged"]}')
    slq_row = rows[0]
    for r in rows:
        r['speedup_of_slq'] = r['wall_s'] / slq_row['wall_s']
        r['cpu_speedup_of_slq'] = r['cpu_s'] / slq_row['cpu_s']
        r['cost_ratio_to_slq'] = r['cost'] / slq_row['cost']
        r['ise_ratio_to_slq'] = (r['constraint_ise'] / slq_row['constraint_ise']
                                 if slq_row['constraint_ise'] > 0 else float('inf'))
    return dict(name=bp.name, horizon_s=T, nx=bp.problem.nx, nu=bp.problem.nu,
                n1=bp.problem.n1, n2=bp.problem.n2, intervals=n, fine_steps=m,
                solvers=rows + failed)


# ----------------------------------------------------------------------------- crocoddyl
def crocoddyl_available() -> bool:
    """True if the optional peer (``pip install slq_mpc[peers]``) can be imported."""
    try:
        import crocoddyl  # noqa: F401
    except ImportError:
        return False
    return True


class CrocoddylPeer:
    """The OCP as a Crocoddyl shooting problem solved by FDDP (constraints as penalties).

    Stage k: the same RK4 step with held u as the multiple-shooting transcription (x_{k+1},
    q_k = int L dt), plus ``w/2 dt (|g1(x_k, u_k, t_k)|^2 + |g2(x_k, t_k)|^2)``; terminal
    ``Phi + w/2 |g2(x_N, t_N)|^2``. Derivatives come from CasADi (exact Hessian of q_k,
    Gauss-Newton for the penalties), JIT-compiled with gcc -O2 when ``jit``. The action models
    are Python classes (Crocoddyl has no built-in model for these constraints), so each node
    costs a Python callback per pass.
    """

    def __init__(self, prob: OcpProblem, x0, t0: float, horizon_s: float, n: int, p=None,
                 penalty: float = 1e4, jit: bool = True, max_iter: int = 500,
                 th_stop: float = 1e-9):
        import crocoddyl
        t_b = time.perf_counter()
        p = prob.check_p(p)
        nx, nu = prob.nx, prob.nu
        dt = horizon_s / n
        x, u, t = ca.SX.sym('x', nx), ca.SX.sym('u', nu), ca.SX.sym('t')
        ps = ca.DM(p)
        xn, q = rk4_stage(prob, dt)(x, u, t, ps)
        r = ca.vertcat(prob.g1(x, u, t, ps) if prob.n1 else ca.SX(0, 1),
                       prob.g2(x, t, ps) if prob.n2 else ca.SX(0, 1))
        wr = penalty * dt
        ell = q + 0.5 * wr * ca.sumsqr(r)
        z = ca.vertcat(x, u)
        Hq = ca.hessian(q, z)[0]
        Jr = ca.jacobian(r, z)
        H = Hq + wr * ca.mtimes(Jr.T, Jr)
        opts = ({'jit': True, 'compiler': 'shell', 'jit_name': 'croc',
                 'jit_options': {'flags': ['-O2'], 'verbose': False}} if jit else {})
        with _in_private_dir(jit):
            self._calc = ca.Function('calc', [x, u, t], [xn, ell], opts)
            self._diff = ca.Function('diff', [x, u, t], [
                ca.jacobian(xn, x), ca.jacobian(xn, u), ca.gradient(ell, x),
                ca.gradient(ell, u), H[:nx, :nx], H[nx:, nx:], H[:nx, nx:]], opts)
            rt = prob.g2(x, t, ps) if prob.n2 else ca.SX(0, 1)
            phi = prob.terminal_cost(x, ps) + 0.5 * penalty * ca.sumsqr(rt)
            Jt = ca.jacobian(rt, x)
            self._term = ca.Function('term', [x, t], [
                phi, ca.gradient(phi, x),
                ca.hessian(prob.terminal_cost(x, ps), x)[0] + penalty * ca.mtimes(Jt.T, Jt)],
                opts)
        calc_f, diff_f, term_f = self._calc, self._diff, self._term

        class Stage(crocoddyl.ActionModelAbstract):
            def __init__(self, tk: float, terminal: bool = False):
                crocoddyl.ActionModelAbstract.__init__(self, crocoddyl.StateVector(nx), nu, 0)
                self.tk, self.terminal = tk, terminal

            def calc(self, data, xv, uv=None):
                if self.terminal or uv is None:
                    data.cost = float(term_f(xv, self.tk)[0])
                    data.xnext[:] = xv
                    return
                a, b = calc_f(xv, uv, self.tk)
                data.xnext[:] = np.asarray(a).reshape(-1)
                data.cost = float(b)

            def calcDiff(self, data, xv, uv=None):
                if self.terminal or uv is None:
                    _, g, hh = term_f(xv, self.tk)
                    data.Lx[:] = np.asarray(g).reshape(-1)
                    data.Lxx[:, :] = np.asarray(hh)
                    return
                fx, fu, lx, lu, lxx, luu, lxu = diff_f(xv, uv, self.tk)
                data.Fx[:, :] = np.asarray(fx)
                data.Fu[:, :] = np.asarray(fu)
                data.Lx[:] = np.asarray(lx).reshape(-1)
                data.Lu[:] = np.asarray(lu).reshape(-1)
                data.Lxx[:, :] = np.asarray(lxx)
                data.Luu[:, :] = np.asarray(luu)
                data.Lxu[:, :] = np.asarray(lxu)

        tn = t0 + dt * np.arange(n + 1)
        self._models = [Stage(float(tk)) for tk in tn[:-1]]
        self._terminal = Stage(float(tn[-1]), terminal=True)
        self._x0 = np.asarray(x0, float).copy()
        self._tn, self._nu, self._n = tn, nu, n
        self.max_iter, self.th_stop = max_iter, th_stop
        self.build_s = time.perf_counter() - t_b

    def solve(self) -> NlpSolution:
        """FDDP from x = x0, u = 0 (a fresh problem each call); returns an NlpSolution."""
        import crocoddyl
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


# ----------------------------------------------------------------------------- plot
def plot_scaling(scaling: list[dict], path: Path) -> None:
    """Log-log plot of median solve CPU time against horizon, one line per solver."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    series: dict[str, tuple[list, list]] = {}
    for entry in scaling:
        for r in entry['solvers']:
            if 'cpu_s' in r:
                s = series.setdefault(r['solver'], ([], []))
                s[0].append(entry['horizon_s'])
                s[1].append(r['cpu_s'])
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for name, (hs, ws) in series.items():
        ax.loglog(hs, ws, 'o-' if name == 'slq_mpc' else 's--', label=name,
                  lw=2.5 if name == 'slq_mpc' else 1.2)
    hs = np.array(sorted({e['horizon_s'] for e in scaling}))
    if len(hs) > 1 and 'slq_mpc' in series:
        w0 = series['slq_mpc'][1][0]
        ax.loglog(hs, w0 * hs / hs[0], 'k:', lw=0.8, label='O(N) reference')
    ax.set_xlabel('horizon [s] (0.1-s node spacing)')
    ax.set_ylabel('median solve CPU time [s] (process_time)')
    ax.set_title(f'{scaling[0]["name"]}: solve time vs horizon')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def format_rows(entry: dict) -> str:
    """Text table of one problem's rows."""
    lines = [f'{entry["name"]} (T = {entry["horizon_s"]:g} s, {entry["intervals"]} intervals, '
             f'fine grid {entry["fine_steps"]} steps)',
             f'  {"solver":<26} {"cpu [s]":>9} {"wall [s]":>9} {"build [s]":>9} {"iter":>5} '
             f'{"cost":>12} {"ISE":>9} {"c/c_slq":>8} {"J/J_slq":>9}']
    for r in entry['solvers']:
        if 'error' in r:
            lines.append(f'  {r["solver"]:<26} ERROR {r["error"][:70]}')
            continue
        lines.append(f'  {r["solver"]:<26} {r["cpu_s"]:>9.4f} {r["wall_s"]:>9.4f} '
                     f'{r["build_s"]:>9.2f} {r["iterations"]:>5d} {r["cost"]:>12.6g} '
                     f'{r["constraint_ise"]:>9.2e} {r["cpu_speedup_of_slq"]:>8.2f} '
                     f'{r["cost_ratio_to_slq"]:>9.5f}')
    return '\n'.join(lines)


def markdown_tables(out: dict) -> str:
    """Markdown tables of a bench result (problem table and horizon scaling)."""
    lines = []
    for e in out['problems']:
        lines += [f'**{e["name"]}** (T = {e["horizon_s"]:g} s, nx = {e["nx"]}, nu = {e["nu"]}, '
                  f'n1 = {e["n1"]}, n2 = {e["n2"]}; peers: {e["intervals"]} intervals; '
                  f'fine grid {e["fine_steps"]} steps)', '',
                  '| solver | CPU [s] | wall [s] | build [s] | iter | cost | constraint ISE '
                  '| CPU / CPU_slq | wall / wall_slq | J / J_slq | ISE / ISE_slq | converged |',
                  '|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|']
        for r in e['solvers']:
            if 'error' in r:
                lines.append(f'| {r["solver"]} | error: {r["error"][:80]} |||||||||||')
                continue
            lines.append(
                f'| {r["solver"]} | {r["cpu_s"]:.4f} | {r["wall_s"]:.4f} | {r["build_s"]:.1f} '
                f'| {r["iterations"]} | {r["cost"]:.6f} | {r["constraint_ise"]:.2e} '
                f'| {r["cpu_speedup_of_slq"]:.2f} | {r["speedup_of_slq"]:.2f} '
                f'| {r["cost_ratio_to_slq"]:.5f} | {r["ise_ratio_to_slq"]:.3g} '
                f'| {r["converged"]} |')
        lines.append('')
    if out.get('scaling'):
        names = []
        for e in out['scaling']:
            for r in e['solvers']:
                if r['solver'] not in names:
                    names.append(r['solver'])
        lines += [f'**Scaling: {out["scaling"][0]["name"]}**, median solve CPU time [s] '
                  '(iterations)', '',
                  '| horizon [s] | intervals | ' + ' | '.join(names) + ' |',
                  '|---:|---:|' + '---:|' * len(names)]
        for e in out['scaling']:
            rows = {r['solver']: r for r in e['solvers']}
            cells = [f'{rows[n]["cpu_s"]:.4f} ({rows[n]["iterations"]})'
                     if n in rows and 'wall_s' in rows[n] else '-' for n in names]
            lines.append(f'| {e["horizon_s"]:g} | {e["intervals"]} | ' + ' | '.join(cells) + ' |')
        lines.append('')
    return '\n'.join(lines)


def main(argv: list[str] | None = None, problems: list[BenchProblem] | None = None,
         scale_problem: BenchProblem | None = None) -> int:
    """CLI entry; ``problems`` / ``scale_problem`` replace the default cases (tests)."""
    ap = argparse.ArgumentParser(prog='slq-mpc bench peers', description=__doc__.split('\n')[0])
    ap.add_argument('--json', type=Path, required=True, help='output JSON path')
    ap.add_argument('--runs', type=int, default=5, help='timed solves per solver (median)')
    ap.add_argument('--png', type=Path, default=None, help='log-log scaling plot (PNG)')
    ap.add_argument('--quick', action='store_true',
                    help='development run: IF1-hold only, SX peers, horizons 5 and 15 s')
    ap.add_argument('--modes', nargs='+', default=None, choices=('jit', 'sx'),
                    help="peer build modes for the problem table (default: jit sx)")
    ap.add_argument('--scaling-modes', nargs='+', default=None, choices=('jit', 'sx'),
                    help='peer build modes for the horizon scaling (default: jit)')
    ap.add_argument('--tol', type=float, default=1e-6, help='IPOPT/FATROP tolerance')
    ap.add_argument('--problems', nargs='*', default=None, help='subset of problem names')
    ap.add_argument('--md', type=Path, default=None, help='also write Markdown tables here')
    ap.add_argument('--no-scaling', action='store_true', help='skip the horizon scaling')
    ap.add_argument('--horizons', nargs='+', type=float, default=None,
                    help='scaling horizons [s] (default 5 10 15 30 60; --quick: 5 15)')
    ap.add_argument('--no-crocoddyl', action='store_true', help='skip the Crocoddyl peer')
    ap.add_argument('--croc-penalty', type=float, default=1e3,
                    help='Crocoddyl constraint penalty weight w (cost w/2 int |g|^2 dt)')
    ap.add_argument('--precision', action='store_true',
                    help='instead: work-precision runs and the speed-up at matched quality '
                         '(slq_mpc.bench.precision; --png is then its CPU-vs-ISE plot)')
    args = ap.parse_args(argv)
    if args.runs < 1:
        print('--runs must be >= 1', file=sys.stderr)
        return 2
    modes = tuple(args.modes or (('sx',) if args.quick else ('jit', 'sx')))
    smodes = tuple(args.scaling_modes or (('sx',) if args.quick else ('jit',)))
    croc = not args.no_crocoddyl
    if croc and not crocoddyl_available():
        print('[peers] crocoddyl not installed (pip install .[peers]): skipping it', flush=True)
        croc = False
    if problems is None:
        problems = [if1_hold_problem()] if args.quick else default_problems()
        if args.problems:
            problems = [bp for bp in default_problems() if bp.name in args.problems]
    if args.precision:
        return _main_precision(args, problems, modes[0])
    horizons = tuple(args.horizons or ((5.0, 15.0) if args.quick else SCALING_HORIZONS_S))
    if args.no_scaling:
        horizons = ()
    out = dict(problems=[], scaling=[], setup=dict(
        runs=args.runs, modes=list(modes), scaling_modes=list(smodes), tol=args.tol,
        initial_guess='x = x0, u = 0',
        timing='median CPU (process_time) and wall time; all solvers built and warmed up '
               'first, then timed round-robin; one BLAS/OpenMP thread',
        evaluation='re-simulated with RK4 on a uniform fine grid (<= 2 ms), midpoint rule',
        casadi=ca.__version__, crocoddyl=croc, croc_penalty=args.croc_penalty))
    for bp in problems:
        print(f'[peers] {bp.name}', flush=True)
        entry = bench_problem(bp, args.runs, modes, args.tol, crocoddyl=croc,
                              croc_penalty=args.croc_penalty, cold_build=True)
        out['problems'].append(entry)
        print(format_rows(entry), flush=True)
    scale_bp = scale_problem or (if1_hold_problem() if horizons else None)
    for T in horizons:
        print(f'[scaling] {scale_bp.name} T = {T:g} s', flush=True)
        entry = bench_problem(scale_bp, args.runs, smodes, args.tol, horizon_s=T,
                              crocoddyl=croc, croc_penalty=args.croc_penalty)
        out['scaling'].append(entry)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=2), encoding='utf-8')
    if args.md:
        args.md.write_text(markdown_tables(out), encoding='utf-8')
    if args.png and out['scaling']:
        args.png.parent.mkdir(parents=True, exist_ok=True)
        plot_scaling(out['scaling'], args.png)
    return 0


def _main_precision(args, problems: list[BenchProblem], mode: str) -> int:
    """``--precision``: work-precision runs of every problem (JSON, Markdown, PNG)."""
    from slq_mpc.bench import precision
    entries = precision.run(problems, args.runs, args.tol, mode)
    out = dict(precision=entries, setup=dict(
        runs=args.runs, mode=mode, tol=args.tol, initial_guess='x = x0, u = 0',
        slq_factors=list(precision.SLQ_FACTORS), peer_factors=list(precision.PEER_FACTORS),
        cost_tol=precision.COST_TOL, casadi=ca.__version__))
    for e in entries:
        print(precision.markdown([e]), flush=True)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=2), encoding='utf-8')
    if args.md:
        args.md.write_text(precision.markdown(entries), encoding='utf-8')
    if args.png:
        args.png.parent.mkdir(parents=True, exist_ok=True)
        precision.plot(entries, args.png)
    return 0


if __name__ == '__main__':
    sys.exit(main())
