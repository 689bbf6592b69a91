"""Check a robot description without writing Python::

    python -m slq_mpc.models.check_robot config/robots/tiago.yaml   # or a name: tiago

Loads the YAML and its URDF as the planner and the simulator will (every check of
:func:`slq_mpc.models.robot.load_robot`) and prints what they will use: sizes, the chain,
limits, the base, the end effector at the home posture and the fingerprint. A bad input is
one line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from slq_mpc.errors import ConfigError
from slq_mpc.models.robot import MobileManipulator, load_robot


def describe(robot: MobileManipulator) -> str:
    """A summary of ``robot`` for people (several lines)."""
    b = robot.base
    base = ', '.join(f'{k}={getattr(b, k):g}' for k in b.__dataclass_fields__)
    lines = [f'robot {robot.name}: {robot.description}'.rstrip(': '),
             f'  source {robot.source}', f'  urdf {robot.urdf_path}',
             f'  fingerprint {robot.fingerprint}',
             f'  state nx = {robot.nx}: x, y, theta, then {robot.n_arm} arm joints',
             f'  base {b.kind} ({base}); base_link {robot.base_link} at '
             f'{robot.base_height_m:g} m; commands {", ".join(b.command_names)}',
             f'  chain {robot.base_link} -> {robot.ee_link}:']
    for j, lo, hi, v, q in zip(robot.chain.joints, robot.q_lower, robot.q_upper,
                               robot.qd_max, robot.q_home):
        lines.append(f'    {j.name:<24} {j.kind:<10} [{lo:+.4g}, {hi:+.4g}]  speed {v:.4g}'
                     f'  home {q:+.4g}')
    ee = robot.ee_position(robot.home_state())
    lines.append(f'  {robot.ee_link} at home: {np.array2string(ee, precision=4)} m (world, '
                 'base at the origin)')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m slq_mpc.models.check_robot',
                                 description='Check a robot YAML and its URDF.')
    ap.add_argument('robot', help='a name in config/robots/ or a path to a robot YAML')
    args = ap.parse_args(argv)
    try:
        print(describe(load_robot(args.robot)))
    except ConfigError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
