"""``slq-mpc``: the single command-line entry point.

Each subcommand lives in its own module, imported only when used, with a
``main(argv: list[str]) -> int`` function.
"""
from __future__ import annotations

import importlib
import os
import sys

from slq_mpc.env import apply_ros_env_defaults

SUBCOMMANDS = {
    'planner': ('slq_mpc.ros.planner_node', 'outer-loop Constrained SLQ planner node'),
    'controller': ('slq_mpc.ros.controller_node', 'inner-loop 250 Hz controller node'),
    'simulator': ('slq_mpc.ros.simulator_node', 'PyBullet IF1 simulator node'),
    'demo': ('slq_mpc.experiments.demo', 'closed-loop experiments A, B, C'),
    'live-view': ('slq_mpc.experiments.live_view',
                  'the running system in the Foxglove app (WebSocket on 127.0.0.1)'),
    'bench': ('slq_mpc.bench.cli',
              'benchmarks: scaling, table1, peers, replan, estimator, network'),
    'plan-bridge': ('slq_mpc.ros.plan_bridge',
                    'carry plans between two hosts packed (float32): encode / decode'),
    'record': ('slq_mpc.bags.record', 'record topics to a rosbag2 MCAP bag'),
    'replay': ('slq_mpc.bags.replay', 'replay a bag with its original timing'),
    'regress': ('slq_mpc.bags.regress', 'replay a bag through the planner and compare plans'),
    'params': ('slq_mpc.ros.parameter_files',
               'generate or check config/slq_mpc.yaml and docs/parameters.md'),
    'soak': ('slq_mpc.experiments.soak',
             'long closed-loop run of the nodes: memory, deaths, deadlines'),
    'report': ('slq_mpc.bench.report',
               'regenerate (or --check) the results tables of README.md and docs/'),
}


#: Benchmarks time single-threaded solvers (the paper: one core): one BLAS / OpenMP thread
#: unless the user set otherwise. Otherwise a peer's BLAS pool spins on the second core and
#: process CPU time no longer measures one solver's work.
BENCH_ENV = {'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1'}


def _usage() -> str:
    lines = ['usage: slq-mpc <command> [args...]', '', 'commands:']
    lines += [f'  {k:<11} {v[1]}' for k, v in SUBCOMMANDS.items()]
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help'):
        print(_usage())
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd not in SUBCOMMANDS:
        print(f'slq-mpc: unknown command {cmd!r}\n\n{_usage()}', file=sys.stderr)
        return 2
    apply_ros_env_defaults()
    if cmd == 'bench':
        for k, v in BENCH_ENV.items():
            os.environ.setdefault(k, v)
    module = importlib.import_module(SUBCOMMANDS[cmd][0])
    return int(module.main(rest) or 0)


if __name__ == '__main__':
    sys.exit(main())
