"""``slq-mpc bench table1``: reproduce Table I (IF2-A, IF2-B, IF1-inf) beside the paper's row.

Each task is solved ``--runs`` times from the zero policy with a solver built once (code
generation excluded from the timing); CPU time is ``time.process_time`` per solve (this
process, all threads), mean over runs. Writes JSON and, with ``--png-dir``, top-view snapshots
(like Fig. 3a-c) and the wrist-singularity distance of IF1-inf (like Fig. 4).

With all tasks selected, the JSON also compares the two end-effector forms (``position_form``):
IF1-inf and the planner's hold repositioning (IF1-reposition, 'default' section), each solved in
the velocity form (g1) and the position form (g2, by multipliers) in the same run, round-robin,
with the position form's nodes and CPU time over the velocity form's.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from slq_mpc.bench.common import command_settings, interleaved, result_ise, write_json
from slq_mpc.bench.results import json_help, json_path
from slq_mpc.core.slq import SlqSettings, SlqSolver, SolveResult
from slq_mpc.errors import ConfigError
from slq_mpc.models import if1, if2
from slq_mpc.models.irb4600 import wrist_singularity_distance
from slq_mpc.models.tasks import (Task, if1_inf_task, if1_reposition_task, select_tasks,
                                  table1_tasks)


#: The stopping rule of the C++ original (GSLQP, OCS2's SLQ of the paper's time, its
#: defaults): converged when |J_k - J_k-1| <= 1e-3 (absolute) or no step length >= 0.05 was
#: accepted, with ISE(g1) <= 1e-3. slq_mpc's own rule is stricter (docs/algorithm.md).
ORIGINAL_RULE = dict(abs_cost_change=1e-3, min_step=0.05, ise_g1=1e-3)


def original_rule_stop(iterations: list,
                       abs_cost_change: float = ORIGINAL_RULE['abs_cost_change'],
                       min_step: float = ORIGINAL_RULE['min_step'],
                       ise_g1: float = ORIGINAL_RULE['ise_g1']) -> dict:
    """Where the C++ original's stopping rule would have ended slq_mpc's own iterates
    (``SolveResult.iterations``): {iterations, cost, wall_fraction} (the share of the solve's
    iteration wall time spent up to there), or iterations None if it never fires."""
    walls = np.array([it.wall_s for it in iterations], float)
    for k in range(1, len(iterations)):
        it = iterations[k]
        small = abs(it.cost - iterations[k - 1].cost) <= abs_cost_change or it.alpha < min_step
        if small and it.ise_g1 <= ise_g1:
            total = walls.sum()
            return dict(iterations=k + 1, cost=float(it.cost),
                        wall_fraction=float(walls[:k + 1].sum() / total) if total > 0 else 1.0)
    return dict(iterations=None, cost=None, wall_fraction=None)


def solve_task(task: Task, runs: int,
               settings: SlqSettings | None = None) -> tuple[dict, SolveResult]:
    """Solve ``task`` ``runs`` times (settings default: the task's section of
    config/solver.yaml); return (JSON row, last SolveResult)."""
    settings = settings or SlqSettings.from_config(section=task.solver_section)
    solver = SlqSolver(task.problem, settings)
    cpu, wall, res = [], [], None
    for _ in range(max(1, runs)):
        c0, w0 = time.process_time(), time.perf_counter()
        res = solver.solve(task.x0, 0.0, task.horizon_s, p=task.p)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    row = dict(name=task.name, horizon_s=task.horizon_s, iterations=len(res.iterations),
               constraint_ise=result_ise(res), ise_g1=float(res.ise_g1), ise_g2=float(res.ise_g2),
               ise_bound=task.ise_bound, cpu_time_s=float(np.mean(cpu)),
               cpu_time_std_s=float(np.std(cpu)), wall_time_s=float(np.mean(wall)),
               runs=len(cpu), converged=bool(res.converged), status=res.status.value,
               reason=res.reason, cost=float(res.cost),
               paper=dict(iterations=task.paper.iterations, ise_bound=task.paper.ise_bound,
                          cpu_time_s=task.paper.cpu_time_s))
    stop = original_rule_stop(res.iterations)
    row['original_rule'] = dict(stop, cpu_time_s=None if stop['wall_fraction'] is None
                                else row['cpu_time_s'] * stop['wall_fraction'])
    if task.robot == 'if1':
        row['ee_position_ise'] = ee_position_ise(task, res)
    return row, res


def form_tasks() -> list[tuple[Task, Task]]:
    """(velocity form, position form) of IF1-inf and IF1-reposition."""
    return [(if1_inf_task(ee_form='velocity'), if1_inf_task(ee_form='position')),
            (if1_reposition_task('velocity'), if1_reposition_task('position'))]


def form_row(task: Task, res: SolveResult, cpus: list[float]) -> dict:
    """One form's row: iterations, nodes, mean CPU time, ISEs, cost and status."""
    return dict(section=task.solver_section, iterations=len(res.iterations),
                nodes=int(len(res.policy.times)), cpu_time_s=float(np.mean(cpus)),
                ise_g1=float(res.ise_g1), ise_g2=float(res.ise_g2), cost=float(res.cost),
                converged=bool(res.converged), status=res.status.value)


def compare_forms(pair: tuple[Task, Task], runs: int) -> dict:
    """Both forms of one task solved ``runs`` times round-robin (one warm-up solve each):
    their rows and the position form's nodes and CPU time over the velocity form's."""
    solves = {}
    for form, task in zip(('velocity', 'position'), pair):
        solver = SlqSolver(task.problem, SlqSettings.from_config(section=task.solver_section))
        solver.solve(task.x0, 0.0, task.horizon_s, p=task.p)
        solves[form] = (lambda s=solver, t=task: s.solve(t.x0, 0.0, t.horizon_s, p=t.p))
    timed = interleaved(solves, {form: max(1, runs) for form in solves})
    rows = {form: form_row(task, timed[form][0], timed[form][2])
            for form, task in zip(('velocity', 'position'), pair)}
    vel, pos = rows['velocity'], rows['position']
    return dict(name=pair[0].name, velocity=vel, position=pos,
                nodes_ratio=pos['nodes'] / vel['nodes'],
                cpu_ratio=pos['cpu_time_s'] / vel['cpu_time_s'])


def format_forms(rows: list[dict]) -> str:
    """The end-effector form comparison, one line per task and form."""
    lines = [f'{"task":<15} {"form":<9} {"#iter":>5} {"nodes":>6} {"CPU [s]":>8} '
             f'{"ISE(g2)":>9} {"cost":>9} status']
    for r in rows:
        for form in ('velocity', 'position'):
            f = r[form]
            lines.append(f'{r["name"]:<15} {form:<9} {f["iterations"]:>5d} {f["nodes"]:>6d} '
                         f'{f["cpu_time_s"]:>8.4f} {f["ise_g2"]:>9.2e} {f["cost"]:>9.5f} '
                         f'{f["status"]}')
        lines.append(f'{"":<15} position/velocity: nodes {r["nodes_ratio"]:.2f}x, '
                     f'CPU {r["cpu_ratio"]:.2f}x')
    return '\n'.join(lines)


def ee_position_ise(task: Task, res: SolveResult, n: int = 5001) -> float:
    """int |r_ee(x_nom(t)) - r_ref(t)|^2 dt [m^2 s] of an IF1 tracking solution on a fine
    uniform grid of n points (the position-level tracking error, whichever form of eq. 11
    was solved)."""
    prm = if1.If1Params.from_config()
    pol = res.policy
    ts = np.linspace(pol.t_start, pol.t_end, n)
    xs = np.array([pol.nominal(t)[0] for t in ts])
    e = if1.ee_positions(prm, xs) - if1.figure_eight_np(ts, task.p)
    return float(np.trapezoid(np.sum(e ** 2, axis=1), ts))


def format_table(rows: list[dict]) -> str:
    """Measured rows beside the paper's Table I."""
    head = (f'{"task":<8} {"T [s]":>6} | {"#iter":>5} {"ISE":>9} {"CPU [s]":>9} {"conv":>5} |'
            f' {"orig. rule #iter":>16} {"CPU [s]":>8} |'
            f' {"paper #iter":>11} {"ISE":>7} {"CPU [s]":>8}')
    lines = [head, '-' * len(head)]
    for r in rows:
        pp, orr = r['paper'], r.get('original_rule') or {}
        o_it = '-' if orr.get('iterations') is None else str(orr['iterations'])
        o_cpu = '-' if orr.get('cpu_time_s') is None else f'{orr["cpu_time_s"]:.4f}'
        lines.append(
            f'{r["name"]:<8} {r["horizon_s"]:>6.1f} | {r["iterations"]:>5d} '
            f'{r["constraint_ise"]:>9.2e} {r["cpu_time_s"]:>9.4f} {str(r["converged"]):>5} |'
            f' {o_it:>16} {o_cpu:>8} |'
            f' {pp["iterations"]:>11d} {"<%.0e" % pp["ise_bound"]:>7} {pp["cpu_time_s"]:>8.3f}')
    return '\n'.join(lines)


# ----------------------------------------------------------------------------- plots
def _rect(ax, cx: float, cy: float, yaw: float, length: float, width: float, **kw) -> None:
    """Outline of a length x width [m] rectangle centred at (cx, cy), heading yaw [rad]."""
    c, s = np.cos(yaw), np.sin(yaw)
    pts = np.array([[length, width], [length, -width], [-length, -width], [-length, width],
                    [length, width]]) / 2
    w = pts @ np.array([[c, s], [-s, c]]) + [cx, cy]
    ax.plot(w[:, 0], w[:, 1], **kw)


def _save(fig: Figure, path: Path) -> None:
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def plot_if2(task: Task, res: SolveResult, path: Path, n_snap: int = 7) -> None:
    """Top view of an IF2 solution: trunk outline and wheels at equidistant times."""
    prm = if2.If2Params.from_config()
    pol = res.policy
    fig = Figure(figsize=(6, 6))
    ax = fig.subplots()
    ax.plot(pol.x_nom[:, 3], pol.x_nom[:, 4], 'k-', lw=1, label='trunk path')
    cmap = matplotlib.colormaps['viridis']
    length = 2 * (np.max(prm.hips[:, 0]) + prm.hip_offset)
    width = 2 * np.max(prm.hips[:, 1])
    for k, t in enumerate(np.linspace(pol.t_start, pol.t_end, n_snap)):
        x, _ = pol.nominal(t)
        col = cmap(k / max(1, n_snap - 1))
        _rect(ax, x[3], x[4], x[2], length, width, color=col, lw=1)
        C, _, A = if2.wheel_frames(prm, x)
        for c, a in zip(C, A):
            head = np.array([a[1], -a[0]])
            head /= max(np.linalg.norm(head), 1e-9)
            seg = np.array([c[:2] - head * prm.wheel_radius, c[:2] + head * prm.wheel_radius])
            ax.plot(seg[:, 0], seg[:, 1], color='r', lw=3, alpha=0.4 + 0.6 * k / n_snap)
    ax.plot(task.p[3], task.p[4], 'bx', ms=10, label='goal')
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(f'{task.name}: top view, {n_snap} equidistant snapshots (red: wheels)')
    ax.legend(loc='best')
    _save(fig, path)


def plot_if1(task: Task, res: SolveResult, path: Path, n_snap: int = 9) -> None:
    """Top view of the IF1-inf solution: base, arm projection, end-effector path vs reference."""
    prm = if1.If1Params.from_config()
    pol = res.policy
    ts = np.linspace(pol.t_start, pol.t_end, 400)
    xs = np.array([pol.nominal(t)[0] for t in ts])
    ee = if1.ee_positions(prm, xs)
    ref = if1.figure_eight_np(ts, task.p)
    g = prm.base_geometry
    fig = Figure(figsize=(7, 5))
    ax = fig.subplots()
    ax.plot(ref[:, 0], ref[:, 1], 'r--', lw=1, label='reference r_ref(t)')
    ax.plot(ee[:, 0], ee[:, 1], 'b-', lw=1, label='end effector')
    ax.plot(xs[:, 0], xs[:, 1], 'k-', lw=2, label='base reference point')
    cmap = matplotlib.colormaps['viridis']
    for k, t in enumerate(np.linspace(pol.t_start, pol.t_end, n_snap)):
        x, _ = pol.nominal(t)
        col = cmap(k / max(1, n_snap - 1))
        _rect(ax, x[0], x[1], x[2], float(g.get('length', 1.6)),
              2 * prm.b + float(g.get('track_width', 0.25)), color=col, lw=1)
        c, s = np.cos(x[2]), np.sin(x[2])
        mx, my = prm.mount_xyz[:2]
        m = [x[0] + c * mx - s * my, x[1] + s * mx + c * my]
        e = if1.ee_position(prm, x)
        ax.plot([m[0], e[0]], [m[1], e[1]], '-', color=col, lw=2)
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(f'{task.name}: top view (arm projected, {n_snap} snapshots)')
    ax.legend(loc='best', fontsize=8)
    _save(fig, path)


def plot_singularity(task: Task, res: SolveResult, path: Path) -> None:
    """Fig. 4: delta = q5^2 (squared distance to the q5 = 0 wrist singularity) over time."""
    pol = res.policy
    ts = np.linspace(pol.t_start, pol.t_end, 400)
    q = np.array([pol.nominal(t)[0][3:9] for t in ts])
    fig = Figure(figsize=(6, 3))
    ax = fig.subplots()
    ax.plot(ts, wrist_singularity_distance(q), 'b-')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('delta = q5^2 [rad^2]')
    ax.set_title(f'{task.name}: distance to the wrist singularity (joints 4, 6)')
    ax.grid(True)
    _save(fig, path)


def main(argv: list[str] | None = None) -> int:
    """CLI entry: solve the tasks, print the table, write JSON (and snapshot PNGs)."""
    ap = argparse.ArgumentParser(prog='slq-mpc bench table1', description=__doc__.split('\n')[0])
    ap.add_argument('--json', type=Path, default=None, help=json_help('table1'))
    ap.add_argument('--runs', type=int, default=20, help='solves per task (CPU time is the mean)')
    ap.add_argument('--png-dir', type=Path, default=None, help='write snapshot PNGs here')
    ap.add_argument('--tasks', nargs='*', default=None, help='subset of task names')
    args = ap.parse_args(argv)
    if args.runs < 1:
        print('--runs must be >= 1', file=sys.stderr)
        return 2
    try:
        tasks = select_tasks(table1_tasks(), args.tasks)
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return 2
    rows = []
    for task in tasks:
        row, res = solve_task(task, args.runs)
        rows.append(row)
        if args.png_dir:
            stem = task.name.lower().replace('-', '_')
            if task.robot == 'if2':
                plot_if2(task, res, args.png_dir / f'{stem}_top.png')
            else:
                plot_if1(task, res, args.png_dir / f'{stem}_top.png')
                plot_singularity(task, res, args.png_dir / f'{stem}_singularity.png')
    print(format_table(rows))
    payload, sections = {'tasks': rows}, [t.solver_section for t in tasks]
    if not args.tasks:
        pairs = form_tasks()
        forms = [compare_forms(pair, args.runs) for pair in pairs]
        print(format_forms(forms))
        payload['position_form'] = forms
        sections += [t.solver_section for pair in pairs for t in pair]
    write_json(json_path(args.json, 'table1'), payload, command_settings(args, sections))
    return 0


if __name__ == '__main__':
    sys.exit(main())
