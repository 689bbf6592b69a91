"""Time per SLQ iteration of the URDF robots (ROS-free), for per-robot benchmarks.

:func:`iteration_profile` solves a robot's end-effector hold repositioning
(:func:`slq_mpc.models.tasks.robot_hold_task`, the IF1-hold task of ``bench scaling`` /
``bench replan`` for any robot) and reports wall time per iteration and node counts;
:func:`synthetic_robot` gives robots of any joint count (an omnidirectional or differential
base carrying an n-joint arm of alternating z / y axes), so the growth of the time per
iteration with the number of joints can be measured::

    python -m slq_mpc.models.profile if1 tiago omni_panda --joints 2 4 6 8 12 16

Times are wall-clock on whatever machine runs it (a shared machine gives noisy numbers).
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys

import numpy as np

from slq_mpc.config import load_yaml
from slq_mpc.core.slq import SlqSettings, SlqSolver
from slq_mpc.errors import ConfigError
from slq_mpc.models.base import DifferentialBase, OmniBase
from slq_mpc.models.robot import MobileManipulator, build_robot, load_robot
from slq_mpc.models.robot_config import DifferentialFields, OmniFields, PlannerDefaults, RobotSpec
from slq_mpc.models.tasks import ROBOT_HOLD_GOAL, robot_hold_task


def synthetic_urdf(n: int, link_m: float = 0.3) -> str:
    """URDF of an n-joint serial arm (revolute, axes z, y, y, z, y, y, ...; links of
    ``link_m`` [m]) mounted 0.5 m above ``base_link``; the end effector is ``tool``."""
    out = ['<robot name="arm%d">' % n, '<link name="base_link"/>']
    parent = 'base_link'
    for i in range(n):
        axis = '0 0 1' if i % 3 == 0 else '0 1 0'
        z = 0.5 if i == 0 else link_m
        out += [f'<link name="l{i}"/>',
                f'<joint name="j{i}" type="revolute"><parent link="{parent}"/>'
                f'<child link="l{i}"/><origin xyz="0 0 {z}"/><axis xyz="{axis}"/>'
                '<limit lower="-2.9" upper="2.9" effort="10" velocity="2.0"/></joint>']
        parent = f'l{i}'
    out += ['<link name="tool"/>', f'<joint name="tool_joint" type="fixed"><parent link='
            f'"{parent}"/><child link="tool"/><origin xyz="{link_m} 0 0"/></joint>',
            '</robot>']
    return '\n'.join(out)


def synthetic_robot(n: int, kind: str = 'omnidirectional') -> MobileManipulator:
    """A robot of ``n`` arm joints (:func:`synthetic_urdf`) on a ``kind`` base; home posture
    0.4 rad on every y joint (away from the stretched singularity)."""
    if kind == 'differential':
        base = DifferentialBase(0.3, 0.0, 1.0, 0.5, 0.6)
        fields = DifferentialFields(half_gauge_m=0.3, max_wheel_speed_mps=1.0)
    else:
        base, fields = OmniBase(0.5, 0.6), OmniFields()
    home = {f'j{i}': 0.4 for i in range(n) if i % 3}
    spec = RobotSpec(f'arm{n}_{kind[:4]}', '', synthetic_urdf(n), None, 'base_link', 'tool',
                     base, fields, PlannerDefaults(), home=home, where=f'synthetic arm {n}')
    return build_robot(spec)


def iteration_profile(robot: MobileManipulator, goal=ROBOT_HOLD_GOAL, horizon_s: float = 15.0,
                      section: str = 'default', repeats: int = 3) -> dict:
    """Solve :func:`slq_mpc.models.tasks.robot_hold_task` ``repeats`` times (after one
    warm-up that compiles) and return robot, nx, n1, iterations, nodes (last iteration),
    wall time per iteration [ms] (median over the repeats of the mean over iterations),
    cost and status."""
    task = robot_hold_task(robot, goal, horizon_s, section)
    presets = load_yaml('solver')
    if section not in presets:
        raise ConfigError(f'config/solver.yaml has no section {section!r}')
    solver = SlqSolver(task.problem, SlqSettings.from_dict(presets[section]))
    solver.solve(task.x0, 0.0, horizon_s, p=task.p)
    per_it, res = [], None
    for _ in range(repeats):
        res = solver.solve(task.x0, 0.0, horizon_s, p=task.p)
        its = res.iterations
        per_it.append(1e3 * sum(i.wall_s for i in its) / max(1, len(its)))
    return {'robot': robot.name, 'nx': robot.nx, 'n1': task.problem.n1,
            'iterations': len(res.iterations),
            'nodes': res.iterations[-1].nodes if res.iterations else 0,
            'ms_per_iteration': statistics.median(per_it), 'cost': res.cost,
            'status': res.status.value}


def scaling_fit(rows: list[dict]) -> float:
    """Exponent k of ms_per_iteration ~ nx^k (least squares in log-log)."""
    nx = np.log([r['nx'] for r in rows])
    ms = np.log([r['ms_per_iteration'] for r in rows])
    return float(np.polyfit(nx, ms, 1)[0]) if len(rows) > 1 else math.nan


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m slq_mpc.models.profile',
                                 description=__doc__.split('\n\n')[0])
    ap.add_argument('robots', nargs='*', help='robot names or YAML paths')
    ap.add_argument('--joints', nargs='*', type=int, default=[],
                    help='joint counts of synthetic omnidirectional robots')
    ap.add_argument('--section', default='default', help='config/solver.yaml section')
    args = ap.parse_args(argv)
    rows = [iteration_profile(load_robot(r), section=args.section) for r in args.robots]
    synth = [iteration_profile(synthetic_robot(n), section=args.section) for n in args.joints]
    for r in rows + synth:
        print(json.dumps(r))
    if len(synth) > 1:
        print(json.dumps({'ms_per_iteration_exponent_in_nx': scaling_fit(synth)}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
