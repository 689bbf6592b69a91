"""``slq-mpc demo``: the paper's IF1 experiments A, B, C in closed loop with the real nodes.

``slq-mpc demo --experiment A|B|C|R [--runs N] [--seed S] [--sync realtime|lockstep]
[--json PATH] [--out DIR] [--rtf R]``

For every run: start the simulator, controller and planner as ROS 2 nodes in separate
processes (DDS on loopback, ``use_sim_time``), plus a bag recorder process; send the
experiment's goal (``goal_pose``, or ``goal_path`` for C); watch ground truth until the base
has settled at the goal or the run times out; stop everything, validate the bag, and compute
the summary from the simulator's ground-truth topics (final errors 5 s after the base first
settles). Prints progress while it runs; writes the JSON summary (with a ``meta`` block:
commit, command, settings, date, machine; default docs/results/demo_<experiment>.json) and
the end-effector statistics plot (like Fig. 6) next to it, and each run's directory (logs,
bag, overhead plot like Fig. 5) under ``--out`` (default: next to ``--json`` when given, else
``out/demo``). Paths in the summary are relative to the JSON's directory.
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
from slq_mpc.experiments.metrics import (FINAL_AFTER_S, TARGET_EE_MINMAX_MM,
                                         TARGET_HEADING_RAD, TARGET_POSITION_M,
                                         SettleWatch, meets_targets, summarize)
from slq_mpc.experiments.monitor import SystemLog, SystemMonitor, wait_ready
from slq_mpc.experiments.plots import plot_ee_stats, plot_overhead
from slq_mpc.experiments.scenarios import EXPERIMENTS, R_FIRST_SEED, Experiment, experiment
from slq_mpc.models.planar import wrap_angle
from slq_mpc.models.robot import load_robot
from slq_mpc.mpc.planning import Planner
from slq_mpc.ros.foxglove_bridge import FoxgloveMissing, require_foxglove

# (not planned_path: the plan has the nominal path; ~55 large messages a second less for the
# recorder)
RECORD_TOPICS = ('pose', 'joint_states', 'goal_pose', 'goal_path', 'plan',
                 '/diagnostics', 'track_controller/commands', 'cmd_vel',
                 'arm_controller/commands', 'ground_truth/odom', 'ground_truth/ee_point',
                 'base_estimate', 'robot_identity')
# plans are ~130 kB at up to 100 Hz: keep 2 consecutive of every 50 (warm-start pairs for
# the regression, see slq_mpc/bags/regress.py)
RECORD_EVERY = ('plan:50:2',)
# small reference bags (bags/A, bags/B, bags/C): inputs, goals and sampled plan pairs
REFERENCE_TOPICS = ('pose', 'joint_states', 'goal_pose', 'goal_path', 'plan', '/diagnostics',
                    'base_estimate', 'robot_identity')
REFERENCE_EVERY = ('plan:100:2', 'joint_states:10')
REFERENCE_DURATION_S = 8.0
REFERENCE_EXPERIMENTS = ('A', 'B', 'C')
#: lockstep: the goal's stamp [s, sim]; the planner takes it from then on, whenever it arrives
LOCKSTEP_GOAL_TIME_S = 10.0
SYNC_MODES = ('realtime', 'lockstep')


def _node_commands(exp: Experiment, rtf: float, sync: str = 'realtime',
                   node_params: dict | None = None) -> dict[str, list[str]]:
    """The three nodes' commands: the experiment's start state and seed, the real-time
    factor and sync mode, the controller waiting to be activated, plus ``node_params``
    ({node: {parameter: value}})."""
    extra = node_params or {}
    common = {'sync.mode': sync, 'robot': exp.robot}
    ctrl = dict(common, autostart=False, **extra.get('controller', {}))
    sim = dict(common, initial_state=[float(v) for v in exp.x0], seed=exp.seed,
               real_time_factor=float(rtf), **extra.get('simulator', {}))
    return {'simulator': node_command('simulator', sim),
            'controller': node_command('controller', ctrl),
            'planner': node_command('planner', dict(common, **extra.get('planner', {})))}


def _recorder_command(bag: Path, topics, every) -> list[str]:
    return ['record', '-o', str(bag), '--topics', *topics, '--every', *every,
            '--ros-args', '-p', 'use_sim_time:=true']


def run_once(exp: Experiment, run_dir: Path, rtf: float, domain_id: int,
             topics=RECORD_TOPICS, every=RECORD_EVERY, max_duration_s: float | None = None,
             ready_timeout_s: float = 120.0, foxglove_port: int | None = None,
             sync: str = 'realtime', goal_time_s: float = LOCKSTEP_GOAL_TIME_S,
             node_params: dict | None = None, probe=None) -> dict:
    """One closed-loop run with the node processes; returns its summary row.

    Ends 5 s (simulated) after the base first settled at the goal, after the experiment's
    timeout, or after ``max_duration_s`` of simulated time from the goal when given. With
    ``foxglove_port``, ``slq-mpc live-view`` runs beside the nodes on that port
    (docs/visualisation.md). ``sync='lockstep'``: the nodes run in lockstep and the goal is
    stamped ``goal_time_s`` (sim time), so a run is deterministic for its seed. ``probe``
    (optional) has ``started(kids, mon)``, called when the goal is sent, ``finished(kids,
    mon)``, called before the nodes stop, and ``result()``, stored in the row as ``probe``.
    """
    if run_dir.exists():
        shutil.rmtree(run_dir)
    bag = run_dir / 'bag'
    lockstep = sync == 'lockstep'
    commands = _node_commands(exp, rtf, sync, node_params)
    # lockstep: the simulator starts last, once the goal (stamped in sim time) is with the
    # planner, so that when it arrived cannot change the run
    first = [n for n in commands if not (lockstep and n == 'simulator')]
    with NodeProcesses(run_dir, system_env(domain_id)) as kids:
        for name in first:
            kids.start(name, commands[name])
        kids.start('recorder', _recorder_command(bag, topics, every))
        if foxglove_port is not None:
            kids.start('live_view', ['live-view', '--port', str(foxglove_port)], nice=10)
            print(f'[{exp.name}/seed {exp.seed}] Foxglove live view: ws://127.0.0.1:'
                  f'{foxglove_port}', flush=True)
        with SystemMonitor(domain_id) as mon:
            listeners = 2 if foxglove_port is None else 3    # planner, recorder, live view
            _wait_ready(mon, kids, ready_timeout_s, goal_listeners=listeners,
                        inputs_only=lockstep)
            mon.activate_controller()
            t_goal = mon.send_goal(exp.waypoints, stamp=goal_time_s if lockstep else None)
            print(f'[{exp.name}/seed {exp.seed}] goal sent, stamped t = {t_goal:.2f} s: '
                  f'{exp.description}', flush=True)
            if lockstep:
                mon.spin(1.0)                    # delivered (reliable) before time starts
                kids.start('simulator', commands['simulator'])
            if probe is not None:
                probe.started(kids, mon)
            status, settled_at = _monitor(exp, mon, kids, t_goal, max_duration_s)
            if probe is not None:
                probe.finished(kids, mon)
        kids.stop(['recorder'])
    row = _summary_row(exp, mon.log, t_goal, status, bag, validate_bag(bag))
    row['settle_time_s'] = None if settled_at is None else settled_at - t_goal
    row['sync'] = sync
    if probe is not None:
        row['probe'] = probe.result()
    return row


def _wait_ready(mon: SystemMonitor, kids: NodeProcesses, timeout_s: float,
                settle_s: float = 2.0, goal_listeners: int = 2, inputs_only: bool = False) -> None:
    """Until the clock runs, the planner has a state and ``goal_listeners`` listen for goals
    (planner, recorder and a live view), the controller commands and the recorder is
    subscribed; then ``settle_s`` more (start-up load). ``inputs_only`` (lockstep, before
    the simulator starts): only until the goal's listeners are there and the recorder has
    subscribed to the plan and the estimate."""
    def checks() -> dict:
        state = {
            'clock': bool(mon.log.truth_t),
            'goal subscribers': mon.count_subscribers('goal_pose') >= goal_listeners
            and mon.count_subscribers('goal_path') >= goal_listeners,
            'controller': mon.count_publishers('arm_controller/commands') >= 1,
            'recorder': mon.count_subscribers('plan') >= 2 and mon.count_subscribers('pose') >= 2
            and mon.count_subscribers('base_estimate') >= 2,
            'planner state': 'planner' in mon.log.status
            and 'no state' not in mon.log.status['planner'],
        }
        if inputs_only:     # no simulator yet: the recorder cannot know its topics' types
            state = {'goal subscribers': state['goal subscribers'],
                     'recorder': mon.count_subscribers('plan') >= 2
                     and mon.count_subscribers('base_estimate') >= 2}
        return state

    wait_ready(mon, kids, checks, timeout_s, 0.0 if inputs_only else settle_s,
               'waiting for nodes', 5.0)


def _monitor(exp: Experiment, mon: SystemMonitor, kids: NodeProcesses, t_goal: float,
             max_duration_s: float | None = None) -> tuple[str, float | None]:
    """Watch the run until it ends; its status and the sim time the base first settled."""
    watch, last_print = SettleWatch(exp.waypoints[-1]), -1e9
    log = mon.log
    while True:
        mon.spin(0.02)
        dead = kids.dead()
        if dead:
            print(f'  {dead[0]} died:\n{kids.log_tail(dead[0])}', flush=True)
            return f'{dead[0]} died', watch.settled_at
        t = mon.now()
        if not log.truth_pose or t < t_goal:
            continue
        pose = np.array(log.truth_pose[-1])
        if watch.update(t, pose):
            return 'settled', watch.settled_at
        if t - t_goal > exp.timeout_s:
            return 'timeout', watch.settled_at
        if max_duration_s is not None and t - t_goal > max_duration_s:
            return 'time_limit', watch.settled_at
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


CONTROLLER_TIMING_KEYS = ('lateness_p50_ms', 'lateness_p99_ms', 'lateness_max_ms',
                          'ticks', 'ticks_late_over_1ms', 'ticks_late_over_10ms',
                          'plan_age_p50_ms', 'plan_age_p99_ms')


def controller_timing(log: SystemLog) -> dict:
    """The controller's newest tick statistics (diagnostics): lateness against the control
    schedule [ms], tick counts, plan age when used [ms]; {} before its first report."""
    reports = [kv for _, kv in log.reports.get('controller', []) if 'lateness_p99_ms' in kv]
    if not reports:
        return {}
    return {k: float(reports[-1][k]) for k in CONTROLLER_TIMING_KEYS if k in reports[-1]}


def _summary_row(exp: Experiment, log: SystemLog, t_goal: float, status: str, bag: Path,
                 report) -> dict:
    bt, bp = np.array(log.truth_t), np.array(log.truth_pose)
    et, ee = np.array(log.ee_t), np.array(log.ee)
    kb, ke = bt >= t_goal, et >= t_goal
    m = summarize(exp.waypoints[-1], bt[kb], bp[kb], et[ke], ee[ke], exp.ee_hold)
    rates = rates_hz(log.path_wall)
    timing = controller_timing(log)
    return {
        'experiment': exp.name, 'seed': exp.seed, 'status': status,
        'description': exp.description,
        'final_position_error_m': m.final_position_error_m,
        'final_heading_error_rad': m.final_heading_error_rad,
        'ee_minmax_mm': list(m.ee_minmax_mm), 'ee_std_mm': list(m.ee_std_mm),
        'ee_max_deviation_mm': m.ee_max_deviation_mm,
        'meets_targets': status == 'settled' and meets_targets(m),
        'replan_hz_median': float(np.median(rates)) if rates.size else 0.0,
        'replan_hz_p5': float(np.percentile(rates, 5)) if rates.size else 0.0,
        'iterations_median': float(np.median(log.iterations)) if log.iterations else None,
        'controller_lateness_p99_ms': timing.get('lateness_p99_ms'),
        'controller_lateness_max_ms': timing.get('lateness_max_ms'),
        'replans': len(log.path_wall), 'duration_s': m.duration_s,
        'bag': str(bag), 'bag_valid': report.ok,
        'bag_errors': list(report.errors)[:5],
        '_paths': log.paths, '_truth': bp[kb].tolist(), '_ee': ee[ke].tolist(),
    }


def _print_summary(rows: list[dict]) -> None:
    print('\nseed  status    pos err [mm]  yaw err [mrad]  EE min-max x/y/z [mm]   EE std '
          'x/y/z [mm]   replan Hz (med/p5)  iters  lateness p99 [ms]')
    for r in rows:
        mm, sd = r['ee_minmax_mm'], r['ee_std_mm']
        p99 = r['controller_lateness_p99_ms']
        print(f'{r["seed"]:4d}  {r["status"]:8s} {1e3 * r["final_position_error_m"]:9.1f}  '
              f'{1e3 * r["final_heading_error_rad"]:12.1f}    {mm[0]:5.1f}/{mm[1]:5.1f}/'
              f'{mm[2]:5.1f}      {sd[0]:4.1f}/{sd[1]:4.1f}/{sd[2]:4.1f}     '
              f'{r["replan_hz_median"]:6.1f}/{r["replan_hz_p5"]:5.1f}    '
              f'{r["iterations_median"] if r["iterations_median"] is not None else "-"}   '
              f'{"-" if p99 is None else round(p99, 2)}')


TARGETS = {'final_position_error_m': TARGET_POSITION_M,
           'final_heading_error_rad': TARGET_HEADING_RAD,
           'ee_minmax_mm': TARGET_EE_MINMAX_MM,
           'final_errors_read_after_settling_s': FINAL_AFTER_S}


def aggregate(rows: list[dict]) -> dict:
    """Over all runs: worst final errors, worst EE min-max per axis, target checks."""
    if not rows:
        return {}
    mm = np.array([r['ee_minmax_mm'] for r in rows])
    pos = max(r['final_position_error_m'] for r in rows)
    yaw = max(r['final_heading_error_rad'] for r in rows)
    return {'runs': len(rows), 'max_final_position_error_m': pos,
            'max_final_heading_error_rad': yaw,
            'max_ee_minmax_mm': mm.max(0).tolist(),
            'all_settled': all(r['status'] == 'settled' for r in rows),
            'all_bags_valid': all(r['bag_valid'] for r in rows),
            'runs_meeting_targets': sum(bool(r['meets_targets']) for r in rows),
            'target_position_met': pos < TARGET_POSITION_M,
            'target_heading_met': yaw < TARGET_HEADING_RAD,
            'target_ee_minmax_met': bool(mm.max() < TARGET_EE_MINMAX_MM)}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='slq-mpc demo', description=__doc__.split('\n')[0])
    ap.add_argument('--robot', default='if1',
                    help='robot: a name in config/robots (if1, tiago, omni_panda) or a robot '
                    'YAML path (docs/robots.md); other robots than the IF1 have A, B and C')
    ap.add_argument('--experiment', choices=EXPERIMENTS, default='B')
    ap.add_argument('--runs', type=int, default=1)
    ap.add_argument('--seed', type=int, default=None,
                    help='seed of the first run (+1 per run; default 0, R: 1000)')
    ap.add_argument('--sync', choices=SYNC_MODES, default='realtime',
                    help='realtime (default) or lockstep: the nodes wait for each other and '
                    'a run is deterministic for its seed')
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
    ap.add_argument('--reference-experiments', nargs='+', choices=REFERENCE_EXPERIMENTS,
                    default=list(REFERENCE_EXPERIMENTS), metavar='NAME',
                    help='with --reference-bags: these experiments only')
    ap.add_argument('--foxglove', type=int, nargs='?', const=8765, default=None,
                    metavar='PORT', help='also run slq-mpc live-view on ws://127.0.0.1:PORT '
                    '(default 8765) for the Foxglove app; needs foxglove-sdk')
    return ap


def summary_paths(args: argparse.Namespace) -> tuple[Path, Path]:
    """(summary JSON, directory of the run directories) of parsed demo options."""
    prefix = '' if args.robot == 'if1' else f'{Path(args.robot).stem}_'
    summary = json_path(args.json, f'demo_{prefix}{args.experiment}')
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
        return reference_bags(args.reference_bags, args.rtf, args.domain_id, args.robot,
                              tuple(args.reference_experiments))
    summary_json, out = summary_paths(args)
    out.mkdir(parents=True, exist_ok=True)
    summary_json.parent.mkdir(parents=True, exist_ok=True)
    prebuild(args.robot)
    rows = []
    first_seed = args.seed if args.seed is not None else (
        R_FIRST_SEED if args.experiment == 'R' else 0)
    for i in range(args.runs):
        exp = experiment(args.experiment, first_seed + i, robot=args.robot)
        print(f'== experiment {exp.name}, run {i + 1}/{args.runs} (seed {exp.seed}) ==',
              flush=True)
        run_dir = out / f'{exp.name}_seed{exp.seed}'
        row = run_once(exp, run_dir, args.rtf, args.domain_id,
                       max_duration_s=args.max_duration, foxglove_port=args.foxglove,
                       sync=args.sync)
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
    summary = {'robot': args.robot, 'experiment': args.experiment, 'sync': args.sync,
               'runs': clean,
               'aggregate': aggregate(clean), 'ee_stats_png': _relative(ee_png, base),
               'targets': TARGETS}
    write_json(summary_json, summary, dict(options=vars(args)))
    print(f'\nsummary: {summary_json}\naggregate: {summary["aggregate"]}')
    ok = ('settled', 'time_limit') if args.max_duration is not None else ('settled',)
    return 0 if all(r['status'] in ok and r['bag_valid'] for r in clean) else 1


def reference_bags(dest: Path, rtf: float, domain_id: int, robot: str = 'if1',
                   names: tuple = REFERENCE_EXPERIMENTS) -> int:
    """Record the small reference bags of experiments ``names`` (seed 0) of ``robot`` into
    ``dest``."""
    prebuild(robot)
    dest.mkdir(parents=True, exist_ok=True)
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            exp = experiment(name, 0, robot=robot)
            print(f'== reference bag {name}: {exp.description} ==', flush=True)
            # the whole horizon in each plan: the regression warm-starts from them
            row = run_once(exp, Path(tmp) / name, rtf, domain_id, REFERENCE_TOPICS,
                           REFERENCE_EVERY, max_duration_s=REFERENCE_DURATION_S,
                           node_params={'planner': {'plan_window_s': 0.0}})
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


def prebuild(robot: str = 'if1') -> None:
    """Compile the planner's problem of ``robot`` once here so the planner node starts at
    once."""
    t0 = time.perf_counter()
    Planner(load_robot(robot))
    print(f'planner problem ready ({time.perf_counter() - t0:.1f} s)', flush=True)


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
