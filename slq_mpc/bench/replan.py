"""``slq-mpc bench replan``: warm-started receding-horizon replanning rate of the IF1 problem.

The IF1 hold repositioning (9 states, 9 inputs, 15 s horizon, non-holonomic and
end-effector-hold constraints) is solved cold once; then the robot follows the plan in
simulated time with small state disturbances (seeded) and the planner replans every
``period`` seconds, warm-started from the previous plan, as the planner node does. Reported:
wall time per replan (median, p95), the rate it allows (1 / median), iterations per replan.
The baseline in the same process is the cold solve. The same run then repeats the replans
with the end effector held in the position form (g2, by multipliers) and reports it under
``position_form`` with its median's ratio to the velocity form's and the failed line
searches of both. Under ``planner`` it replans IF1-reposition through the planner core in the
planner node's settings (``Planner.from_config``: solver section ``receding_horizon``, 8
iterations cold, 3 warm, docking weight ``--docking-weight``), both forms alternately.
``--robot``: another robot's experiment B (run 0) instead of IF1-hold and IF1-reposition.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from slq_mpc.bench.common import command_settings, write_json
from slq_mpc.bench.results import json_help, json_path
from slq_mpc.core.problem import OcpProblem
from slq_mpc.core.slq import SlqSettings, SlqSolver
from slq_mpc.experiments.scenarios import experiment
from slq_mpc.models.robot import load_robot
from slq_mpc.models.tasks import IF1_REPOSITION_GOAL, IF1_REPOSITION_X0, if1_hold_case
from slq_mpc.mpc.planning import Planner, PlannerSettings


#: robot of ``bench replan`` and ``bench scaling`` unless ``--robot`` names another
DEFAULT_ROBOT = 'if1'
ROBOT_HELP = ('robot: a name in config/robots/ (if1, tiago, omni_panda) or the path of a '
              'robot YAML; if1: the IF1-hold task, another: experiment B (run 0) as a hold '
              'task')


def robot_hold_case(robot: str = DEFAULT_ROBOT, ee_form: str = 'velocity'
                    ) -> tuple[OcpProblem, np.ndarray, np.ndarray]:
    """(problem, x0 (nx,), p (np,)) of the hold task of ``bench replan`` / ``bench scaling``:
    IF1-hold for the IF1, otherwise experiment B (run 0) of ``robot``: the base from x0 to
    the last waypoint [m, m, rad], the end effector held at the experiment's hold point."""
    if robot == DEFAULT_ROBOT:
        return if1_hold_case(ee_form=ee_form)
    exp, rb = experiment('B', 0, robot=robot), load_robot(robot)
    xg = exp.x0.copy()
    xg[:3] = exp.waypoints[-1]
    return rb.problem('hold', ee_form), exp.x0.copy(), rb.parameters(xg, exp.ee_hold)


def robot_json_name(command: str, robot: str) -> str:
    """Default JSON name of ``command`` for ``robot``: ``<command>`` for the IF1,
    ``<command>_<robot name>`` otherwise."""
    return command if robot == DEFAULT_ROBOT else f'{command}_{load_robot(robot).name}'


def run(replans: int = 300, period_s: float = 0.01, horizon_s: float = 15.0,
        noise_m: float = 0.002, seed: int = 0, ee_form: str = 'velocity',
        robot: str = DEFAULT_ROBOT) -> dict:
    """Cold solve then ``replans`` warm replans every ``period_s`` [s] over ``horizon_s``
    [s] of ``robot``'s hold task, the state disturbed by ``noise_m`` (std) [m, rad]."""
    settings = SlqSettings.from_config(section='receding_horizon')
    prob, x0, p = robot_hold_case(robot, ee_form)
    solver = SlqSolver(prob, settings)
    t_cold = time.perf_counter()
    res = solver.solve(x0, 0.0, horizon_s, p=p)
    cold_s = time.perf_counter() - t_cold
    cold_iters = res.n_iterations
    rng = np.random.default_rng(seed)
    pol, t = res.policy, 0.0
    walls, iters, statuses = [], [], {}
    for _ in range(replans):
        t += period_s
        x = pol.nominal(t)[0] + rng.normal(0.0, noise_m, prob.nx)
        w0 = time.perf_counter()
        r = solver.solve(x, t, horizon_s, p=p, init_policy=pol)
        walls.append(time.perf_counter() - w0)
        iters.append(r.n_iterations)
        statuses[r.status.value] = statuses.get(r.status.value, 0) + 1
        pol = r.policy
    walls = np.array(walls)
    return {'problem': prob.name, 'horizon_s': horizon_s, 'replans': replans,
            'period_s': period_s, 'nodes': int(len(pol.times)),
            'cold_solve_s': cold_s, 'cold_iterations': cold_iters,
            'replan_wall_median_s': float(np.median(walls)),
            'replan_wall_p95_s': float(np.percentile(walls, 95)),
            'replan_wall_max_s': float(walls.max()),
            'replan_rate_hz_median': float(1.0 / np.median(walls)),
            'replan_rate_hz_p5': float(1.0 / np.percentile(walls, 95)),
            'iterations_median': float(np.median(iters)), 'iterations_max': int(max(iters)),
            'status_counts': statuses,
            'speedup_vs_cold': float(cold_s / np.median(walls)), 'nx': prob.nx}


def _planner_task(robot: str, ee_form: str, docking_weight: float):
    """(planner, x0 (nx,), goal (x, y, yaw) [m, m, rad], end-effector hold point (3,) [m]
    or None: the planner's own) of :func:`planner_runs`."""
    settings = PlannerSettings(ee_form=ee_form, docking_weight=docking_weight)
    if robot == DEFAULT_ROBOT:
        return Planner.from_config(settings), IF1_REPOSITION_X0, IF1_REPOSITION_GOAL, None
    exp = experiment('B', 0, robot=robot)
    return (Planner(load_robot(robot), settings), exp.x0, tuple(exp.waypoints[-1]),
            exp.ee_hold)


def planner_runs(replans: int = 300, period_s: float = 0.01, noise_m: float = 0.002,
                 seed: int = 0, robot: str = DEFAULT_ROBOT,
                 docking_weight: float = 0.0) -> dict:
    """IF1-reposition (another robot: its experiment B, run 0) replanned through
    :class:`Planner` in the node's settings with ``docking_weight`` [1/m] (-1: the robot's),
    the two forms alternately (the same state noise for both, so both see the same machine
    load): per form the wall time per replan (median, p95), the statuses and the cold
    solve's; the position form's median over the velocity form's; the docking weight used."""
    forms = ('velocity', 'position')
    tasks = {f: _planner_task(robot, f, docking_weight) for f in forms}
    planners = {f: task[0] for f, task in tasks.items()}
    out = {}
    for f, (pl, x0, goal, hold) in tasks.items():
        pl.set_state(0.0, x0)
        pl.set_goal_pose(0.0, *goal)
        if hold is not None:
            pl.ee_hold = np.asarray(hold, float).copy()
        cold = pl.replan(0.0)
        out[f] = {'ee_form': f, 'replans': replans, 'cold_status': cold.status.value,
                  'cold_iterations': cold.n_iterations, 'cold_ise_g2': float(cold.ise_g2),
                  'walls': [], 'status_counts': {}}
    rngs = {f: np.random.default_rng(seed) for f in forms}
    t = 0.0
    for _ in range(replans):
        t += period_s
        for f, pl in planners.items():
            pl.set_state(t, pl.plan.nominal(t)[0]
                         + rngs[f].normal(0.0, noise_m, pl.robot.nx))
            w0 = time.perf_counter()
            r = pl.replan(t)
            out[f]['walls'].append(time.perf_counter() - w0)
            counts = out[f]['status_counts']
            counts[r.status.value] = counts.get(r.status.value, 0) + 1
    for q in out.values():
        walls = np.array(q.pop('walls'))
        q.update(replan_wall_median_s=float(np.median(walls)),
                 replan_wall_p95_s=float(np.percentile(walls, 95)),
                 line_search_failures=q['status_counts'].get('line_search_failed', 0))
    out['median_vs_velocity'] = (out['position']['replan_wall_median_s']
                                 / out['velocity']['replan_wall_median_s'])
    pl = planners['velocity']
    out['docking_weight'] = float(pl.robot.docking_weight if docking_weight < 0
                                  else docking_weight)
    return out


def with_position_form(velocity: dict, position: dict) -> dict:
    """The velocity-form result with the position form's under ``position_form``: its
    median and p95 over the velocity form's, and both forms' failed line searches."""
    failed = 'line_search_failed'
    return dict(velocity, line_search_failures=velocity['status_counts'].get(failed, 0),
                position_form=dict(
                    position, line_search_failures=position['status_counts'].get(failed, 0),
                    median_vs_velocity=position['replan_wall_median_s']
                    / velocity['replan_wall_median_s'],
                    p95_vs_velocity=position['replan_wall_p95_s']
                    / velocity['replan_wall_p95_s']))


def _print(r: dict) -> None:
    print(f'{r["problem"]}: {r["nodes"]} nodes, horizon {r["horizon_s"]} s')
    print(f'cold solve {r["cold_solve_s"] * 1e3:.1f} ms ({r["cold_iterations"]} iterations)')
    print(f'warm replan: median {r["replan_wall_median_s"] * 1e3:.2f} ms, '
          f'p95 {r["replan_wall_p95_s"] * 1e3:.2f} ms -> {r["replan_rate_hz_median"]:.0f} Hz '
          f'median, {r["replan_rate_hz_p5"]:.0f} Hz at p95; iterations median '
          f'{r["iterations_median"]:.0f}, max {r["iterations_max"]}; {r["status_counts"]}')


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog='slq-mpc bench replan', description=__doc__)
    ap.add_argument('--json', type=Path, default=None, help=json_help('replan[_<robot>]'))
    ap.add_argument('--replans', type=int, default=300)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--robot', default=DEFAULT_ROBOT, help=ROBOT_HELP)
    ap.add_argument('--docking-weight', type=float, default=0.0,
                    help="the planner's docking weight [1/m] (-1: the robot's; default 0)")
    args = ap.parse_args(argv)
    vel = run(args.replans, seed=args.seed, robot=args.robot)
    pos = run(args.replans, seed=args.seed, ee_form='position', robot=args.robot)
    for r in (vel, pos):
        _print(r)
    r = with_position_form(vel, pos)
    r['robot'] = args.robot
    print(f'position form: median {r["position_form"]["median_vs_velocity"]:.2f}x the '
          f'velocity form\'s; failed line searches: velocity {r["line_search_failures"]}, '
          f'position {r["position_form"]["line_search_failures"]}')
    r['planner'] = planner_runs(args.replans, seed=args.seed, robot=args.robot,
                                docking_weight=args.docking_weight)
    task = 'IF1-reposition' if args.robot == DEFAULT_ROBOT else f'{args.robot} experiment B'
    for q in (r['planner']['velocity'], r['planner']['position']):
        print(f'planner, {task}, {q["ee_form"]} form: cold {q["cold_status"]} '
              f'({q["cold_iterations"]} iterations); replans median '
              f'{q["replan_wall_median_s"] * 1e3:.2f} ms, p95 {q["replan_wall_p95_s"] * 1e3:.2f} '
              f'ms; {q["status_counts"]}')
    print(f'planner: position form median {r["planner"]["median_vs_velocity"]:.2f}x')
    write_json(json_path(args.json, robot_json_name('replan', args.robot)), r,
               command_settings(args, ('receding_horizon',)))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
