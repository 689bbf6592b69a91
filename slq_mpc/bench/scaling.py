"""``slq-mpc bench scaling``: time per SLQ iteration and nodes against the horizon length.

Problem: the IF1 repositioning with non-holonomic and end-effector-hold constraints
(velocity form), receding-horizon solver settings. Each horizon is solved cold several
times; the time per iteration is the median over all iterations of all runs. The log-log
slope of time per iteration against the horizon shows the complexity (1 = linear).
``--robot``: another robot's experiment B (run 0) as the hold task.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from slq_mpc.bench.common import command_settings, write_json
from slq_mpc.bench.replan import DEFAULT_ROBOT, ROBOT_HELP, robot_hold_case, robot_json_name
from slq_mpc.bench.results import json_help, json_path
from slq_mpc.core.slq import SlqSettings, SlqSolver
from slq_mpc.models.tasks import SCALING_HORIZONS_S

#: solver settings section of the scaling runs (at least 30 iterations allowed)
SECTION = 'receding_horizon'


def scaling_settings(settings: SlqSettings | None = None) -> SlqSettings:
    """``settings`` (default: section :data:`SECTION`) with at least 30 iterations."""
    settings = settings or SlqSettings.from_config(section=SECTION)
    return settings.replace(max_iterations=max(settings.max_iterations, 30))


def run(horizons: tuple[float, ...] = SCALING_HORIZONS_S, runs: int = 3,
        settings: SlqSettings | None = None, robot: str = DEFAULT_ROBOT) -> dict:
    """Measure nodes and time per iteration [s] for each horizon [s] of ``robot``'s hold
    task (IF1-hold for the IF1)."""
    settings = scaling_settings(settings)
    prob, x0, p = robot_hold_case(robot)
    solver = SlqSolver(prob, settings)
    solver.solve(x0, 0.0, horizons[0], p=p)  # warm the caches
    nodes, tpi, iters, status = [], [], [], []
    for T in horizons:
        per_it, n_nodes = [], []
        for _ in range(runs):
            res = solver.solve(x0, 0.0, T, p=p)
            per_it += [it.wall_s for it in res.iterations]
            n_nodes += [it.nodes for it in res.iterations]
        nodes.append(int(np.median(n_nodes)))
        tpi.append(float(np.median(per_it)))
        iters.append(res.n_iterations)
        status.append(res.status.value)
    slope = float(np.polyfit(np.log(horizons), np.log(tpi), 1)[0])
    node_slope = float(np.polyfit(np.log(horizons), np.log(nodes), 1)[0])
    return {'problem': prob.name, 'horizons_s': list(horizons), 'nodes': nodes,
            'time_per_iteration_s': tpi, 'loglog_slope': slope, 'nodes_loglog_slope': node_slope,
            'iterations': iters, 'status': status, 'runs': runs,
            'settings': {'rtol_forward': settings.rtol_forward,
                         'max_step_s': settings.max_step_s},
            'robot': robot, 'nx': prob.nx}


def plot(result: dict, path: Path) -> None:
    """Log-log plot of time per iteration and nodes against the horizon."""
    h = np.array(result['horizons_s'])
    t = np.array(result['time_per_iteration_s']) * 1e3
    fig = Figure(figsize=(5, 3.5))
    ax = fig.subplots()
    ax.loglog(h, t, 'o-', label=f'time / iteration (slope {result["loglog_slope"]:.2f})')
    ax.loglog(h, t[0] * h / h[0], 'k:', label='linear reference')
    ax.set_xlabel('horizon [s]')
    ax.set_ylabel('time per iteration [ms]')
    ax2 = ax.twinx()
    ax2.loglog(h, result['nodes'], 's--', color='tab:orange', label='nodes')
    ax2.set_ylabel('nodes')
    ax.legend(loc='upper left', fontsize=8)
    ax.grid(True, which='both', alpha=0.3)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> int:
    """CLI entry: JSON (and optional PNG) of the scaling runs."""
    ap = argparse.ArgumentParser(prog='slq-mpc bench scaling', description=__doc__)
    ap.add_argument('--json', type=Path, default=None, help=json_help('scaling[_<robot>]'))
    ap.add_argument('--png', type=Path, help='optional log-log plot')
    ap.add_argument('--runs', type=int, default=3)
    ap.add_argument('--robot', default=DEFAULT_ROBOT, help=ROBOT_HELP)
    ap.add_argument('--horizons', type=float, nargs='+', default=list(SCALING_HORIZONS_S),
                    help='horizons [s] (default: %(default)s)')
    args = ap.parse_args(argv)
    res = run(tuple(args.horizons), runs=args.runs, robot=args.robot)
    print(f'problem {res["problem"]}')
    print(f'{"horizon [s]":>12} {"nodes":>7} {"ms/iter":>9} {"iters":>6}')
    for h, n, t, k in zip(res['horizons_s'], res['nodes'], res['time_per_iteration_s'],
                          res['iterations']):
        print(f'{h:12.1f} {n:7d} {t * 1e3:9.3f} {k:6d}')
    print(f'log-log slope of time per iteration: {res["loglog_slope"]:.3f} '
          f'(nodes: {res["nodes_loglog_slope"]:.3f})')
    write_json(json_path(args.json, robot_json_name('scaling', args.robot)), res,
               command_settings(args, solvers={SECTION: scaling_settings()}))
    if args.png:
        plot(res, args.png)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
