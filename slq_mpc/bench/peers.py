"""``slq-mpc bench peers``: slq_mpc against direct transcriptions solved by IPOPT and FATROP.

Every solver gets the same problem (the OcpProblem's own CasADi functions), the same initial
guess (x = x0, u = 0: what SLQ's zero policy gives) and the same number of time intervals.
Each solution's input signal (SLQ: its policy in closed loop, in the controller's form;
multiple shooting: held per interval; first-order hold and collocation: linear) is
re-simulated from x0 on a common fine grid and the cost and the constraint ISE =
int |g1|^2 + |g2|^2 dt are evaluated there with the problem's functions
(:func:`slq_mpc.bench.common.evaluate_on_grid`), so no solver is judged by its own
discretisation. Wall time is the median over ``--runs`` solves after one warm-up solve;
building (code generation / JIT compilation) is timed separately.

Peers (``solver`` names in the JSON):
  ipopt-ms / fatrop-ms      RK4 multiple shooting, piecewise-constant u, exact Hessian
  ipopt-foh / fatrop-foh    RK4 multiple shooting, piecewise-linear u (first-order hold)
  ipopt-trap                trapezoidal collocation, piecewise-linear u (IPOPT only, -sx)
each with ``-jit`` (CasADi JIT, gcc -O2) or ``-sx`` (expanded SX virtual machine) suffix;
  crocoddyl-fddp            optional (``pip install .[peers]``): FDDP on the same RK4 stages
                            with the constraints as quadratic penalties.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Callable

import casadi as ca

from slq_mpc.bench import common, peers_report, precision
from slq_mpc.bench.common import PeerConfig, peer_config
from slq_mpc.bench.results import json_path
from slq_mpc.bench.crocoddyl_peer import CrocoddylPeer, crocoddyl_available
from slq_mpc.errors import ConfigError
from slq_mpc.models.tasks import (SCALING_HORIZONS_S, Task, if1_hold_task, peer_tasks,
                                  select_tasks)

#: timed solves of the Crocoddyl peer at most (its Python callbacks make it slow)
CROCODDYL_MAX_RUNS = 3


def peer_configs(modes: tuple[str, ...]) -> list[PeerConfig]:
    """The NLP peers of the requested build modes ('jit', 'sx')."""
    out = []
    for mode in modes:
        out += [peer_config(solver, tr, mode) for tr in ('ms', 'foh')
                for solver in ('ipopt', 'fatrop')]
    if 'sx' in modes:   # JIT of the collocation NLP takes minutes (no map over stages)
        out.append(peer_config('ipopt', 'trap', 'sx'))
    return out


def build_peer(task: Task, cfg: PeerConfig, n: int, tol: float, horizon_s: float | None = None,
               croc_penalty: float = 1e3) -> tuple[dict, Callable]:
    """Build one peer on ``n`` intervals and solve once (warm-up; Crocoddyl: none, its CasADi
    callbacks are compiled at build time); returns (row without timing and results, solve)."""
    if cfg.solver != 'crocoddyl':
        return common.build_nlp_peer(task, cfg, n, tol, horizon_s)
    T = task.horizon_s if horizon_s is None else horizon_s
    peer = CrocoddylPeer(task.problem, task.x0, 0.0, T, n, task.p, penalty=croc_penalty,
                         jit=cfg.jit)
    return dict(solver='crocoddyl-fddp' + ('-jit' if cfg.jit else ''), build_s=peer.build_s,
                intervals=n, transcription='ms-penalty', jit=cfg.jit,
                penalty=croc_penalty), peer.solve


def _build_all(task: Task, T: float, modes: tuple[str, ...], tol: float, crocoddyl: bool,
               croc_penalty: float, cold_build: bool, log) -> tuple[dict, int, list]:
    """Build and warm up slq_mpc (its settings and the task's extra sections) and every peer:
    ({name: (row, solve, peer cfg or None)}, the peers' interval count, [failed rows]).

    Intervals: the task's ``n_intervals`` (at another horizon, its node spacing kept), else
    slq_mpc's node count."""
    slq_row, slq_solve, res = common.build_slq(task, T, cold_build=cold_build)
    if task.n_intervals is None:
        n = len(res.policy.times) - 1
    else:
        n = int(round(task.n_intervals * T / task.horizon_s))
    entries = {slq_row['solver']: (slq_row, slq_solve, None)}
    for sec in task.extra_sections:
        row, solve, _ = common.build_slq(task, T, sec)
        entries[row['solver']] = (row, solve, None)
    cfgs = peer_configs(modes)
    if crocoddyl and crocoddyl_available():
        cfgs.append(PeerConfig('crocoddyl-fddp', 'crocoddyl', 'ms', 'jit' in modes, False))
    failed = []
    for cfg in cfgs:
        try:
            row, solve = build_peer(task, cfg, n, tol, T, croc_penalty)
        except Exception as exc:  # a peer that cannot be built or run is reported, not fatal
            failed.append(dict(solver=cfg.name, error=f'{type(exc).__name__}: {exc}'[:500]))
            log(f'  {cfg.name}: FAILED {exc}')
            continue
        entries[row['solver']] = (row, solve, cfg)
    return entries, n, failed


def _evaluated_row(task: Task, T: float, row: dict, cfg: PeerConfig | None, timed: tuple,
                   m: int) -> dict:
    """``row`` with its timing and its fine-grid cost and ISE (m steps)."""
    out, walls, cpus = timed
    row.update(common.timing_stats(walls, cpus))
    if cfg is None:     # slq_mpc
        common.evaluate_slq(task, T, out, m, row)
    else:
        row.update(iterations=int(out.iterations), converged=out.success,
                   cost_native=out.cost)
        e = common.evaluate_peer(task, T, out, cfg.transcription, m)
        row.update(cost=e.cost, constraint_ise=e.ise, ise_g1=e.ise_g1, ise_g2=e.ise_g2)
    return row


def _add_ratios(rows: list[dict]) -> None:
    """Each row's time, cost and ISE relative to slq_mpc's (the first row)."""
    slq_row = rows[0]
    for r in rows:
        r['speedup_of_slq'] = r['wall_s'] / slq_row['wall_s']
        r['cpu_speedup_of_slq'] = r['cpu_s'] / slq_row['cpu_s']
        r['cost_ratio_to_slq'] = r['cost'] / slq_row['cost']
        r['ise_ratio_to_slq'] = (r['constraint_ise'] / slq_row['constraint_ise']
                                 if slq_row['constraint_ise'] > 0 else float('inf'))


def bench_problem(task: Task, runs: int, modes: tuple[str, ...], tol: float,
                  horizon_s: float | None = None, log=print, crocoddyl: bool = False,
                  croc_penalty: float = 1e3, cold_build: bool = False) -> dict:
    """All solvers on one task (at ``horizon_s`` [s], default the task's); rows carry
    fine-grid cost / ISE and ratios to slq_mpc.

    Everything is built (and warmed up) first; then the timed solves run round-robin
    (:func:`slq_mpc.bench.common.interleaved`), so a change of machine load hits every
    solver alike."""
    T = task.horizon_s if horizon_s is None else horizon_s
    entries, n, failed = _build_all(task, T, modes, tol, crocoddyl, croc_penalty, cold_build,
                                    log)
    m = common.grid_steps(n, T)
    runs_of = {name: min(max(1, runs), CROCODDYL_MAX_RUNS)
               if cfg and cfg.solver == 'crocoddyl' else max(1, runs)
               for name, (_, _, cfg) in entries.items()}
    timed = common.interleaved({name: solve for name, (_, solve, _) in entries.items()},
                               runs_of)
    rows = []
    for name, (row, _, cfg) in entries.items():
        rows.append(_evaluated_row(task, T, row, cfg, timed[name], m))
        log(f'  {task.name} T={T:g}s {name}: {row["cpu_s"]:.4f} s CPU (build '
            f'{row["build_s"]:.1f} s), {row["iterations"]} it, J={row["cost"]:.6g}, '
            f'ISE={row["constraint_ise"]:.3g}, ok={row["converged"]}')
    _add_ratios(rows)
    return dict(name=task.name, horizon_s=T, nx=task.problem.nx, nu=task.problem.nu,
                n1=task.problem.n1, n2=task.problem.n2, intervals=n, fine_steps=m,
                solvers=rows + failed)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='slq-mpc bench peers', description=__doc__.split('\n')[0])
    ap.add_argument('--json', type=Path, default=None,
                    help='output JSON path (default: docs/results/peers.json, with '
                    '--precision docs/results/peers_precision.json)')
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
    return ap


def _default_tasks(args: argparse.Namespace) -> list[Task]:
    """``--problems`` of the peers' tasks, else IF1-hold (``--quick``) or all of them."""
    if args.problems:
        return select_tasks(peer_tasks(), args.problems)
    return [if1_hold_task()] if args.quick else peer_tasks()


def _settings(args: argparse.Namespace, tasks: list[Task]) -> dict:
    """The ``meta`` settings: the options and the solver sections of every task."""
    sections = [s for t in tasks for s in (t.solver_section, *t.extra_sections)]
    return common.command_settings(args, sections)


def main(argv: list[str] | None = None, tasks: list[Task] | None = None,
         scale_task: Task | None = None) -> int:
    """CLI entry; ``tasks`` / ``scale_task`` replace the default tasks (tests)."""
    args = _parser().parse_args(argv)
    if args.runs < 1:
        print('--runs must be >= 1', file=sys.stderr)
        return 2
    modes = tuple(args.modes or (('sx',) if args.quick else ('jit', 'sx')))
    smodes = tuple(args.scaling_modes or (('sx',) if args.quick else ('jit',)))
    croc = not args.no_crocoddyl
    if croc and not crocoddyl_available():
        print('[peers] crocoddyl not installed (pip install .[peers]): skipping it', flush=True)
        croc = False
    try:
        tasks = tasks if tasks is not None else _default_tasks(args)
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return 2
    if args.precision:
        return _main_precision(args, tasks, modes[0])
    horizons = () if args.no_scaling else tuple(
        args.horizons or ((5.0, 15.0) if args.quick else SCALING_HORIZONS_S))
    scale_task = scale_task or (if1_hold_task() if horizons else None)
    out = dict(problems=[], scaling=[], setup=dict(
        runs=args.runs, modes=list(modes), scaling_modes=list(smodes), tol=args.tol,
        initial_guess='x = x0, u = 0',
        timing='median CPU (process_time) and wall time; all solvers built and warmed up '
               'first, then timed round-robin; one BLAS/OpenMP thread',
        evaluation='re-simulated with RK4 on a uniform fine grid (<= 2 ms), midpoint rule',
        casadi=ca.__version__, crocoddyl=croc, croc_penalty=args.croc_penalty))
    for task in tasks:
        print(f'[peers] {task.name}', flush=True)
        entry = bench_problem(task, args.runs, modes, args.tol, crocoddyl=croc,
                              croc_penalty=args.croc_penalty, cold_build=True)
        out['problems'].append(entry)
        print(peers_report.format_rows(entry), flush=True)
    for T in horizons:
        print(f'[scaling] {scale_task.name} T = {T:g} s', flush=True)
        out['scaling'].append(bench_problem(scale_task, args.runs, smodes, args.tol,
                                            horizon_s=T, crocoddyl=croc,
                                            croc_penalty=args.croc_penalty))
    scaled = [scale_task] if horizons else []
    common.write_json(json_path(args.json, 'peers'), out, _settings(args, tasks + scaled))
    if args.md:
        args.md.write_text(peers_report.markdown_tables(out), encoding='utf-8')
    if args.png and out['scaling']:
        peers_report.plot_scaling(out['scaling'], args.png)
    return 0


def _main_precision(args: argparse.Namespace, tasks: list[Task], mode: str) -> int:
    """``--precision``: work-precision runs of every task (JSON, Markdown, PNG)."""
    entries = precision.run(tasks, args.runs, args.tol, mode)
    out = dict(precision=entries, setup=dict(
        runs=args.runs, mode=mode, tol=args.tol, initial_guess='x = x0, u = 0',
        slq_factors=list(precision.SLQ_FACTORS), peer_factors=list(precision.PEER_FACTORS),
        cost_tol=precision.COST_TOL, casadi=ca.__version__))
    for e in entries:
        print(peers_report.precision_markdown([e]), flush=True)
    common.write_json(json_path(args.json, 'peers_precision'), out, _settings(args, tasks))
    if args.md:
        args.md.write_text(peers_report.precision_markdown(entries), encoding='utf-8')
    if args.png:
        peers_report.plot_precision(entries, args.png)
    return 0


if __name__ == '__main__':
    sys.exit(main())
