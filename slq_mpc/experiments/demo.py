"""``slq-mpc demo``: the paper's IF1 experiments A, B, C in closed loop with the real nodes.

``slq-mpc demo --experiment A|B|C [--runs N] [--seed S] [--json PATH] [--out DIR] [--rtf R]``

For every run: start the simulator, controller and planner as ROS 2 nodes in separate
processes (DDS on loopback, ``use_sim_time``), plus a bag recorder process; send the
experiment's goal (``goal_pose``, or ``goal_path`` for C); watch ground truth until the base
has settled at the goal or the run times out; stop everything, validate the bag, and compute
the summary from the simulator's ground-truth topics. Prints progress while it runs; writes
the JSON summary (with a ``meta`` block: commit, command, settings, date, machine; default
docs/results/demo_<experiment>.json) and the end-effector statistics plot (like Fig. 6) next
to it, and each run's directory (logs, bag, overhead plot like Fig. 5) under ``--out``
(default: next to ``--json`` when given, else ``out/demo``). Paths in the summary are
relative to the JSON's directory.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from slq_mpc.bags.regress import run_regression
from slq_mpc.bags.validate import validate_bag
from slq_mpc.bench.common import write_json
from slq_mpc.bench.results import json_path
from slq_mpc.env import apply_ros_env_defaults
from slq_mpc.experiments.launcher import NodeProcesses, node_command, system_env
from slq_mpc.experiments.metrics import settled, summarize
from slq_mpc.experiments.monitor import SystemLog, SystemMonitor
from slq_mpc.experiments.plots import TARGET_EE_MINMAX_MM, plot_ee_stats, plot_overhead
from slq_mpc.experiments.scenarios import EXPERIMENTS, Experiment, experiment
from slq_mpc.models.planar import wrap_angle
from slq_mpc.mpc.planning import Planner
from slq_mpc.ros.foxglove_bridge import FoxgloveMissing, require_foxglove

RECORD_TOPICS = ('pose', 'joint_states', 'goal_pose', 'goal_path', 'plan', 'planned_path',
                 '/diagnostics', 'track_controller/commands', 'arm_controller/commands',
                 'ground_truth/odom', 'ground_truth/ee_point', 'base_estimate')
# plans are ~130 kB at up to 100 Hz: keep 2 consecutive of every 50 (warm-start pairs for
# the regression, see slq_mpc/bags/regress.py)
RECORD_EVERY = ('plan:50:2',)
# small reference bags (bags/A, bags/B, bags/C): inputs, goals and sampled plan pairs
REFERENCE_TOPICS = ('pose', 'joint_states', 'goal_pose', 'goal_path', 'plan', '/diagnostics',
                    'base_estimate')
REFERENCE_EVERY = ('plan:100:2', 'joint_states:10')
REFERENCE_DURATION_S = 8.0
TARGET_POSITION_M = 0.01   # final base position error target (paper's robot: < 2 cm)


def _node_commands(exp: Experiment, rtf: float) -> dict[str, list[str]]:
    sim = {'initial_state': [float(v) for v in exp.x0], 'seed': exp.seed,
           'real_time_factor': float(rtf)}
    return {'simulator': node_command('simulator', sim), 'controller': node_command('controller'),
            'planner': node_command('planner')}


def _recorder_command(bag: Path, topics, every) -> list[str]:
    return ['record', '-o', str(bag), '--topics', *topics, '--every', *every,
            '--ros-args', '-p', 'use_sim_time:=true']


def run_once(exp: Experiment, run_dir: Path, rtf: float, domain_id: int,
             topics=RECORD_TOPICS, every=RECORD_EVERY, max_duration_s: float | None = None,
             ready_timeout_s: float = 120.0, foxglove_port: int | None = None) -> dict:
    """One closed-loop run with the node processes; returns its summary row.

    Ends when the base settled at the goal, after the experiment's timeout, or after
    ``max_duration_s`` of simulated time from the goal when given. With ``foxglove_port``,
    ``slq-mpc live-view`` runs beside the nodes on that port (docs/visualisation.md).
    """
    if run_dir.exists():
        shutil.rmtree(run_dir)
    bag = run_dir / 'bag'
    with NodeProcesses(run_dir, system_env(domain_id)) as kids:
        for name, args in _node_commands(exp, rtf).items():
            kids.start(name, args)
        kids.start('recorder', _recorder_command(bag, topics, every))
        if foxglove_port is not None:
            kids.start('live_view', ['live-view', '--port', str(foxglove_port)], nice=10)
            print(f'[{exp.name}/seed {exp.seed}] Foxglove live view: ws://127.0.0.1:'
                  f'{foxglove_port}', flush=True)
        with SystemMonitor(domain_id) as mon:
            listeners = 2 if foxglove_port is None else 3    # planner, recorder, live view
            _wait_ready(mon, kids, ready_timeout_s, goal_listeners=listeners)
            mon.send_goal(exp.waypoints)
            t_goal = mon.now()
            print(f'[{exp.name}/seed {exp.seed}] goal sent at t = {t_goal:.2f} s: '
                  f'{exp.description}', flush=True)
            status = _monitor(exp, mon, kids, t_goal, max_duration_s)
        kids.stop(['recorder'])
    return _summary_row(exp, mon.log, t_goal, status, bag, validate_bag(bag))


def _wait_ready(mon: SystemMonitor, kids: NodeProcesses, timeout_s: float,
                settle_s: float = 2.0, goal_listeners: int = 2) -> None:
    """Until the clock runs, the planner has a state and ``goal_listeners`` listen for goals
    (planner, recorder and a live view), the controller commands and the recorder is
    subscribed; then ``settle_s`` more (start-up load)."""
    t_end = time.monotonic() + timeout_s
    last_msg = 0.0
    while time.monotonic() < t_end:
        mon.spin(0.05)
        dead = kids.dead()
        if dead:
            raise RuntimeError(f'{dead[0]} exited during start-up:\n{kids.log_tail(dead[0])}')
        checks = {
            'clock': bool(mon.log.truth_t),
            'goal subscribers': mon.count_subscribers('goal_pose') >= goal_listeners
            and mon.count_subscribers('goal_path') >= goal_listeners,
            'controller': mon.count_publishers('track_controller/commands') >= 1,
            'recorder': mon.count_subscribers('plan') >= 2 and mon.count_subscribers('pose') >= 2
            and mon.count_subscribers('base_estimate') >= 2,
            'planner state': 'planner' in mon.log.status
            and 'no state' not in mon.log.status['planner'],
        }
        if all(checks.values()):
            mon.spin(settle_s)
            return
        if time.monotonic() - last_msg > 5.0:
            print('  waiting for nodes: ' + ', '.join(f'{k} {v}' for k, v in checks.items()),
                  flush=True)
            last_msg = time.monotonic()
    raise RuntimeError(f'nodes not ready after {timeout_s:.0f} s; logs in {kids.run_dir}')


def _monitor(exp: Experiment, mon: SystemMonitor, kids: NodeProcesses, t_goal: float,
             max_duration_s: float | None = None) -> str:
    since, last_print = None, -1e9
    log = mon.log
    while True:
        mon.spin(0.02)
        dead = kids.dead()
        if dead:
            print(f'  {dead[0]} died:\n{kids.log_tail(dead[0])}', flush=True)
            return f'{dead[0]} died'
        t = mon.now()
        if not log.truth_pose or t < t_goal:
            continue
        pose = np.array(log.truth_pose[-1])
        done, since = settled(t, pose, exp.waypoints[-1], since)
        if done:
            return 'settled'
        if t - t_goal > exp.timeout_s:
            return 'timeout'
        if max_duration_s is not None and t - t_goal > max_duration_s:
            return 'time_limit'
        if t - last_print >= 5.0:
            last_print = t
            _print_progress(exp, log, t - t_goal, pose)


def _print_progress(exp: Experiment, log: SystemLog, t: float, pose: np.ndarray) -> None:
    goal = exp.waypoints[-1]
    ee = np.array(log.ee[-1]) if log.ee else exp.ee_hold
    rate = rates_hz(log.path_wall[-200:])
    print(f'  t = {t:6.1f} s  base {np.hypot(*(pose[:2] - goal[:2])):6.3f} m from goal  '
          f'heading err {abs(wrap_angle(float(pose[2] - goal[2]))):5.3f} rad  EE dev '
          f'{1e3 * np.linalg.norm(ee - exp.ee_hold):5.1f} mm  replan '
          f'{np.median(rate) if len(rate) else 0:5.1f} Hz', flush=True)


def rates_hz(walls: list) -> np.ndarray:
    """Rates [Hz] from consecutive arrival times [s]."""
    d = np.diff(np.asarray(walls, float))
    d = d[d > 0]
    return 1.0 / d if d.size else np.array([])


def _controller_timing(log: SystemLog) -> tuple[float | None, int]:
    reports = [kv for _, kv in log.reports.get('controller', []) if 'period_p99_ms' in kv]
    if not reports:
        return None, 0
    return (max(float(kv['period_p99_ms']) for kv in reports),
            max(int(kv.get('missed_deadlines', 0)) for kv in reports))


def _summary_row(exp: Experiment, log: SystemLog, t_goal: float, status: str, bag: Path,
                 report) -> dict:
    bt, bp = np.array(log.truth_t), np.array(log.truth_pose)
    et, ee = np.array(log.ee_t), np.array(log.ee)
    kb, ke = bt >= t_goal, et >= t_goal
    m = summarize(exp.waypoints[-1], bt[kb], bp[kb], et[ke], ee[ke], exp.ee_hold)
    rates = rates_hz(log.path_wall)
    p99, missed = _controller_timing(log)
    return {
        'experiment': exp.name, 'seed': exp.seed, 'status': status,
        'description': exp.description,
        'final_position_error_m': m.final_position_error_m,
        'final_heading_error_rad': m.final_heading_error_rad,
        'ee_minmax_mm': list(m.ee_minmax_mm), 'ee_std_mm': list(m.ee_std_mm),
        'ee_max_deviation_mm': m.ee_max_deviation_mm,
        'replan_hz_median': float(np.median(rates)) if rates.size else 0.0,
        'replan_hz_p5': float(np.percentile(rates, 5)) if rates.size else 0.0,
        'iterations_median': float(np.median(log.iterations)) if log.iterations else None,
        'controller_period_p99_ms': p99, 'controller_missed_deadlines': missed,
        'replans': len(log.path_wall), 'duration_s': m.duration_s,
        'bag': str(bag), 'bag_valid': report.ok,
        'bag_errors': list(report.errors)[:5],
        '_paths': log.paths, '_truth': bp[kb].tolist(), '_ee': ee[ke].tolist(),
    }


def _print_summary(rows: list[dict]) -> None:
    print('\nrun  status    pos err [mm]  yaw err [mrad]  EE min-max x/y/z [mm]   EE std '
          'x/y/z [mm]   replan Hz (med/p5)  iters  ctrl p99 [ms]')
    for r in rows:
        mm, sd = r['ee_minmax_mm'], r['ee_std_mm']
        p99 = r['controller_period_p99_ms']
        print(f'{r["seed"]:3d}  {r["status"]:8s} {1e3 * r["final_position_error_m"]:9.1f}  '
              f'{1e3 * r["final_heading_error_rad"]:12.1f}    {mm[0]:5.1f}/{mm[1]:5.1f}/'
              f'{mm[2]:5.1f}      {sd[0]:4.1f}/{sd[1]:4.1f}/{sd[2]:4.1f}     '
              f'{r["replan_hz_median"]:6.1f}/{r["replan_hz_p5"]:5.1f}    '
              f'{r["iterations_median"] if r["iterations_median"] is not None else "-"}   '
              f'{p99 if p99 is None else round(p99, 2)}')


def aggregate(rows: list[dict]) -> dict:
    """Over all runs: worst final error, worst EE min-max per axis, target checks."""
    if not rows:
        return {}
    mm = np.array([r['ee_minmax_mm'] for r in rows])
    pos = max(r['final_position_error_m'] for r in rows)
    return {'runs': len(rows), 'max_final_position_error_m': pos,
            'max_ee_minmax_mm': mm.max(0).tolist(),
            'all_settled': all(r['status'] == 'settled' for r in rows),
            'all_bags_valid': all(r['bag_valid'] for r in rows),
            'target_position_met': pos < TARGET_POSITION_M,
            'target_ee_minmax_met': bool(mm.max() < TARGET_EE_MINMAX_MM)}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='slq-mpc demo', description=__doc__.split('\n')[0])
    ap.add_argument('--experiment', choices=EXPERIMENTS, default='B')
    ap.add_argument('--runs', type=int, default=1)
    ap.add_argument('--seed', type=int, default=0, help='seed of the first run (+1 per run)')
    ap.add_argument('--json', type=Path, default=None,
                    help='summary JSON path (default: docs/results/demo_<experiment>.json)')
    ap.add_argument('--out', type=Path, default=None,
                    help='run directories (logs, bags); default: next to --json when given, '
                    'else out/demo')
    ap.add_argument('--rtf', type=float, default=1.0, help='simulator real-time factor')
    ap.add_argument('--domain-id', type=int,
                    default=int(os.environ.get('ROS_DOMAIN_ID', '0') or 0))
    ap.add_argument('--max-duration', type=float, default=None,
                    help='end each run this many simulated seconds after the goal')
    ap.add_argument('--reference-bags', type=Path, default=None, metavar='DIR',
                    help='regenerate the small reference bags DIR/A, DIR/B, DIR/C instead')
    ap.add_argument('--foxglove', type=int, nargs='?', const=8765, default=None,
                    metavar='PORT', help='also run slq-mpc live-view on ws://127.0.0.1:PORT '
                    '(default 8765) for the Foxglove app; needs foxglove-sdk')
    return ap


def summary_paths(args: argparse.Namespace) -> tuple[Path, Path]:
    """(summary JSON, directory of the run directories) of parsed demo options."""
    summary = json_path(args.json, f'demo_{args.experiment}')
    if args.out is not None:
        return summary, args.out
    return summary, args.json.parent if args.json is not None else Path('out') / 'demo'


def _relative(path: str | Path, base: Path) -> str:
    """``path`` relative to the directory ``base`` (both resolved)."""
    return os.path.relpath(Path(path).resolve(), base.resolve())


def main(argv: list[str]) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    apply_ros_env_defaults()
    if args.foxglove is not None:
        try:
            require_foxglove()
        except FoxgloveMissing as exc:
            print(f'slq-mpc demo --foxglove: {exc}', file=sys.stderr)
            return 2
    if args.reference_bags is not None:
        return reference_bags(args.reference_bags, args.rtf, args.domain_id)
    summary_json, out = summary_paths(args)
    out.mkdir(parents=True, exist_ok=True)
    summary_json.parent.mkdir(parents=True, exist_ok=True)
    _prebuild()
    rows = []
    for i in range(args.runs):
        exp = experiment(args.experiment, args.seed + i)
        print(f'== experiment {exp.name}, run {i + 1}/{args.runs} (seed {exp.seed}) ==',
              flush=True)
        run_dir = out / f'{exp.name}_seed{exp.seed}'
        row = run_once(exp, run_dir, args.rtf, args.domain_id,
                       max_duration_s=args.max_duration, foxglove_port=args.foxglove)
        plot_overhead(row, exp, run_dir / 'overhead.png')
        row['overhead_png'] = str(run_dir / 'overhead.png')
        rows.append(row)
        print(f'  -> {row["status"]}: final error {1e3 * row["final_position_error_m"]:.1f} mm, '
              f'EE min-max {np.round(row["ee_minmax_mm"], 1).tolist()} mm, bag '
              f'{"valid" if row["bag_valid"] else "INVALID"}', flush=True)
    ee_png = summary_json.with_name(summary_json.stem + '_ee_stats.png')
    plot_ee_stats(rows, ee_png)
    _print_summary(rows)
    base = summary_json.parent
    clean = [{k: (_relative(v, base) if k in ('bag', 'overhead_png') else v)
              for k, v in r.items() if not k.startswith('_')} for r in rows]
    summary = {'experiment': args.experiment, 'runs': clean, 'aggregate': aggregate(clean),
               'ee_stats_png': _relative(ee_png, base),
               'targets': {'final_position_error_m': TARGET_POSITION_M,
                           'ee_minmax_mm': TARGET_EE_MINMAX_MM}}
    write_json(summary_json, summary, dict(options=vars(args)))
    print(f'\nsummary: {summary_json}\naggregate: {summary["aggregate"]}')
    ok = ('settled', 'time_limit') if args.max_duration is not None else ('settled',)
    return 0 if all(r['status'] in ok and r['bag_valid'] for r in clean) else 1


def reference_bags(dest: Path, rtf: float, domain_id: int) -> int:
    """Record the small reference bags of experiments A, B, C (seed 0) into ``dest``."""
    _prebuild()
    dest.mkdir(parents=True, exist_ok=True)
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for name in EXPERIMENTS:
            exp = experiment(name, 0)
            print(f'== reference bag {name}: {exp.description} ==', flush=True)
            row = run_once(exp, Path(tmp) / name, rtf, domain_id, REFERENCE_TOPICS,
                           REFERENCE_EVERY, max_duration_s=REFERENCE_DURATION_S)
            target = dest / name
            if target.exists():
                shutil.rmtree(target)
            shutil.copytree(row['bag'], target)
            rep = run_regression(target)
            print(f'  {target}: bag {"valid" if row["bag_valid"] else "INVALID"}, '
                  f'regression {rep.compared} plans compared, '
                  f'{"PASS" if rep.passed else "FAIL"}', flush=True)
            ok = ok and row['bag_valid'] and rep.passed
    return 0 if ok else 1


def _prebuild() -> None:
    """Compile the planner's problem once here so the planner node starts at once."""
    t0 = time.perf_counter()
    Planner.from_config()
    print(f'planner problem ready ({time.perf_counter() - t0:.1f} s)', flush=True)


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
