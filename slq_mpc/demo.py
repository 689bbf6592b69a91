"""``slq-mpc demo``: the paper's IF1 experiments A, B, C in closed loop with the real nodes.

``slq-mpc demo --experiment A|B|C [--runs N] [--seed S] --json PATH [--out DIR] [--rtf R]``

For every run: start the simulator, controller and planner as ROS 2 nodes in separate
processes (DDS on loopback, ``use_sim_time``), plus a bag recorder process; send the
experiment's goal (``/goal_pose``, or ``/goal_path`` for C); watch ground truth until the base
has settled at the goal or the run times out; stop everything, validate the bag, and compute
the summary from the simulator's ground-truth topics. Prints progress while it runs; writes
the JSON summary and PNG plots (overhead paths like Fig. 5, end-effector statistics like
Fig. 6) next to the JSON.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from slq_mpc.env import apply_ros_env_defaults, nice_preexec
from slq_mpc.experiments import EXPERIMENTS, Experiment, experiment, settled, summarize

RECORD_TOPICS = ('/odom', '/joint_states', '/goal_pose', '/goal_path', '/slq_mpc/plan',
                 '/slq_mpc/planned_path', '/diagnostics', '/track_controller/commands',
                 '/arm_controller/commands', '/sim/ground_truth/odom',
                 '/sim/ground_truth/ee_point', '/slq_mpc/base_estimate')
# plans are ~130 kB at up to 100 Hz: keep 2 consecutive of every 50 (warm-start pairs for
# the regression, see slq_mpc/bags/regress.py)
RECORD_EVERY = ('/slq_mpc/plan:50:2',)
# small reference bags (bags/A, bags/B, bags/C): inputs, goals and sampled plan pairs
REFERENCE_TOPICS = ('/odom', '/joint_states', '/goal_pose', '/goal_path', '/slq_mpc/plan',
                    '/diagnostics', '/slq_mpc/base_estimate')
REFERENCE_EVERY = ('/slq_mpc/plan:100:2', '/joint_states:10')
REFERENCE_DURATION_S = 8.0
TARGET_POSITION_M = 0.01   # final base position error target (paper's robot: < 2 cm)
TARGET_EE_MINMAX_MM = 20.0  # end-effector min-max target over the runs (paper: 76.4 mm)


@dataclass
class RunLog:
    """What the orchestrator collects during one run (sim times in s)."""

    t_goal: float | None = None
    truth_t: list = field(default_factory=list)
    truth_pose: list = field(default_factory=list)
    ee_t: list = field(default_factory=list)
    ee: list = field(default_factory=list)
    path_wall: list = field(default_factory=list)   # wall receive times of planned paths
    paths: list = field(default_factory=list)       # (sim t, (K, 2) xy) of planned paths
    iterations: list = field(default_factory=list)
    ctrl_p99_ms: list = field(default_factory=list)
    ctrl_missed: int = 0
    planner_status: str = ''   # last /diagnostics message of the planner


class Children:
    """The node processes of one run; logs go to ``<run_dir>/<name>.log``."""

    def __init__(self, run_dir: Path, env: dict):
        self.run_dir, self.env, self.procs = run_dir, env, {}

    def start(self, name: str, args: list[str]) -> None:
        """Start ``slq-mpc ARGS`` as ``name``, at the niceness of ``env.NICENESS``."""
        log = open(self.run_dir / f'{name}.log', 'w')
        self.procs[name] = (subprocess.Popen(
            [sys.executable, '-u', '-m', 'slq_mpc.cli', *args], env=self.env, stdout=log,
            stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=nice_preexec(name)),
            log)

    def dead(self) -> list[str]:
        return [n for n, (p, _) in self.procs.items() if p.poll() is not None]

    def log_tail(self, name: str, lines: int = 15) -> str:
        text = (self.run_dir / f'{name}.log').read_text(errors='replace').splitlines()
        return '\n'.join(text[-lines:])

    def stop(self, names: list[str] | None = None, timeout: float = 10.0) -> None:
        for n in names or list(self.procs):
            p, log = self.procs.pop(n, (None, None))
            if p is None:
                continue
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(timeout)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5)
            log.close()


def _node_args(exp: Experiment, seed: int, rtf: float) -> dict[str, list[str]]:
    x0 = '[' + ','.join(repr(float(v)) for v in exp.x0) + ']'
    sim = ['simulator', '--ros-args', '-p', f'initial_state:={x0}', '-p', f'seed:={seed}',
           '-p', f'real_time_factor:={float(rtf)!r}']
    sim_time = ['--ros-args', '-p', 'use_sim_time:=true']
    return {'simulator': sim, 'controller': ['controller', *sim_time],
            'planner': ['planner', *sim_time]}


def _make_node(ctx, log: RunLog, plot_every_path: int = 100):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, PoseStamped
    from nav_msgs.msg import Odometry
    from nav_msgs.msg import Path as PathMsg
    from rclpy.serialization import deserialize_message

    from slq_mpc.ros.conversions import quaternion_to_yaw

    # no use_sim_time: "now" is the newest ground-truth stamp (sim time), which spares this
    # process the 250 Hz /clock callbacks on a machine the nodes already share
    node = rclpy.create_node('slq_mpc_demo', context=ctx)
    clock = [0.0]

    def now() -> float:
        return clock[0]

    def stamp(m) -> float:
        clock[0] = max(clock[0], m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
        return clock[0]

    def on_truth(m: Odometry) -> None:
        log.truth_t.append(stamp(m))
        log.truth_pose.append((m.pose.pose.position.x, m.pose.pose.position.y,
                               quaternion_to_yaw(m.pose.pose.orientation)))

    def on_ee(m: PointStamped) -> None:
        log.ee_t.append(stamp(m))
        log.ee.append((m.point.x, m.point.y, m.point.z))

    def on_path(data: bytes) -> None:
        # raw: only every Nth path is deserialised (for the Fig. 5 plot); the others only
        # give their arrival time (replanning rate) without building Python messages
        log.path_wall.append(time.monotonic())
        if len(log.path_wall) % plot_every_path == 1 or plot_every_path == 1:
            m = deserialize_message(data, PathMsg)
            xy = np.array([(p.pose.position.x, p.pose.position.y) for p in m.poses])
            log.paths.append((now(), xy))

    def on_diag(m: DiagnosticArray) -> None:
        for st in m.status:
            kv = {v.key: v.value for v in st.values}
            if st.name == 'slq_mpc/planner':
                log.planner_status = st.message
            if st.name == 'slq_mpc/planner' and 'lq_iterations' in kv and \
                    log.t_goal is not None:
                # SLQ iterations as the paper counts them (warm starts: 1-3), i.e. LQ
                # approximations incl. the one that finds convergence
                log.iterations.append(float(kv['lq_iterations']))
            if st.name == 'slq_mpc/controller' and 'period_p99_ms' in kv:
                log.ctrl_p99_ms.append(float(kv['period_p99_ms']))
                log.ctrl_missed = max(log.ctrl_missed, int(kv.get('missed_deadlines', 0)))

    node.create_subscription(Odometry, '/sim/ground_truth/odom', on_truth, 50)
    node.create_subscription(PointStamped, '/sim/ground_truth/ee_point', on_ee, 50)
    node.create_subscription(PathMsg, '/slq_mpc/planned_path', on_path, 10, raw=True)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
    pubs = {'pose': node.create_publisher(PoseStamped, '/goal_pose', 10),
            'path': node.create_publisher(PathMsg, '/goal_path', 10)}
    return node, now, pubs


def _goal_message(exp: Experiment, pubs: dict, t: float):
    """(publisher, message): /goal_pose for one waypoint, /goal_path for several."""
    from slq_mpc.ros.conversions import goal_path_to_msg, goal_pose_to_msg
    if len(exp.waypoints) == 1:
        return pubs['pose'], goal_pose_to_msg(t, 'world', *map(float, exp.waypoints[0]))
    return pubs['path'], goal_path_to_msg(t, 'world', exp.waypoints)


def run_once(exp: Experiment, run_dir: Path, rtf: float, domain_id: int,
             topics=RECORD_TOPICS, every=RECORD_EVERY, max_duration_s: float | None = None,
             ready_timeout_s: float = 120.0) -> dict:
    """One closed-loop run with the node processes; returns its summary row.

    Ends when the base settled at the goal, after the experiment's timeout, or after
    ``max_duration_s`` of simulated time from the goal when given.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from slq_mpc.bags.validate import validate_bag

    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    env = apply_ros_env_defaults(dict(os.environ))
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['PYTHONUNBUFFERED'] = '1'
    kids = Children(run_dir, env)
    log = RunLog()
    from rclpy.signals import SignalHandlerOptions
    ctx = rclpy.Context()
    # Ctrl-C must raise KeyboardInterrupt here (children are stopped in the finally below),
    # not silently shut the context down and let the next run start
    rclpy.init(context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    bag = run_dir / 'bag'
    try:
        for name, args in _node_args(exp, exp.seed, rtf).items():
            kids.start(name, args)
        kids.start('recorder', ['record', '-o', str(bag), '--topics', *topics,
                                '--every', *every, '--ros-args', '-p', 'use_sim_time:=true'])
        node, now, pubs = _make_node(ctx, log)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        _wait_ready(node, ex, kids, log, ready_timeout_s)
        pub, msg = _goal_message(exp, pubs, now())
        pub.publish(msg)
        log.t_goal = now()
        print(f'[{exp.name}/seed {exp.seed}] goal sent at t = {log.t_goal:.2f} s: '
              f'{exp.description}', flush=True)
        status = _monitor(exp, node, ex, kids, log, now, max_duration_s)
    finally:
        kids.stop(['recorder'])
        kids.stop()
        rclpy.try_shutdown(context=ctx)
    report = validate_bag(bag)
    return _summary_row(exp, log, status, bag, report)


def _wait_ready(node, ex, kids: Children, log: RunLog, timeout_s: float,
                settle_s: float = 2.0) -> None:
    """Until the clock runs, the planner has a state and listens for goals, the controller
    commands and the recorder is subscribed; then ``settle_s`` more (start-up load)."""
    t_end = time.monotonic() + timeout_s
    last_msg = 0.0
    while time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.05)
        dead = kids.dead()
        if dead:
            raise RuntimeError(f'{dead[0]} exited during start-up:\n{kids.log_tail(dead[0])}')
        clock_ok = bool(log.truth_t)   # the simulator runs
        goal_subs = node.count_subscribers('/goal_pose') >= 2 and \
            node.count_subscribers('/goal_path') >= 2   # planner + recorder
        cmds = node.count_publishers('/track_controller/commands') >= 1
        # the recorder (and the controller) listen to the plans before the first one; the
        # controller and the recorder to /odom, the planner and the recorder to the estimate
        rec = node.count_subscribers('/slq_mpc/plan') >= 2 and \
            node.count_subscribers('/odom') >= 2 and \
            node.count_subscribers('/slq_mpc/base_estimate') >= 2
        state = bool(log.planner_status) and 'no state' not in log.planner_status
        if clock_ok and goal_subs and cmds and rec and state:
            t_settle = time.monotonic() + settle_s   # recorder graph poll, start-up load
            while time.monotonic() < t_settle:
                ex.spin_once(timeout_sec=0.05)
            return
        if time.monotonic() - last_msg > 5.0:
            print(f'  waiting for nodes: clock {clock_ok}, goal subscribers {goal_subs}, '
                  f'controller {cmds}, recorder {rec}, planner state {state}', flush=True)
            last_msg = time.monotonic()
    raise RuntimeError(f'nodes not ready after {timeout_s:.0f} s; logs in {kids.run_dir}')


def _monitor(exp: Experiment, node, ex, kids: Children, log: RunLog, now,
             max_duration_s: float | None = None) -> str:
    from slq_mpc.ros.params import spin_for
    since, last_print = None, -1e9
    while True:
        spin_for(ex, 0.02)
        dead = kids.dead()
        if dead:
            print(f'  {dead[0]} died:\n{kids.log_tail(dead[0])}', flush=True)
            return f'{dead[0]} died'
        t = now()
        if not log.truth_pose or t < log.t_goal:
            continue
        pose = np.array(log.truth_pose[-1])
        done, since = settled(t, pose, exp.waypoints[-1], since)
        if done:
            return 'settled'
        if t - log.t_goal > exp.timeout_s:
            return 'timeout'
        if max_duration_s is not None and t - log.t_goal > max_duration_s:
            return 'time_limit'
        if t - last_print >= 5.0:
            last_print = t
            goal = exp.waypoints[-1]
            ee = np.array(log.ee[-1]) if log.ee else exp.ee_hold
            rate = _rates(log.path_wall[-200:])
            print(f'  t = {t - log.t_goal:6.1f} s  base {np.hypot(*(pose[:2] - goal[:2])):6.3f} m'
                  f' from goal  heading err {abs(_wrap(pose[2] - goal[2])):5.3f} rad  '
                  f'EE dev {1e3 * np.linalg.norm(ee - exp.ee_hold):5.1f} mm  replan '
                  f'{np.median(rate) if len(rate) else 0:5.1f} Hz', flush=True)


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _rates(walls: list) -> np.ndarray:
    d = np.diff(np.asarray(walls, float))
    d = d[d > 0]
    return 1.0 / d if d.size else np.array([])


def _summary_row(exp: Experiment, log: RunLog, status: str, bag: Path, report) -> dict:
    t_goal = log.t_goal if log.t_goal is not None else 0.0
    bt, bp = np.array(log.truth_t), np.array(log.truth_pose)
    et, ee = np.array(log.ee_t), np.array(log.ee)
    kb, ke = bt >= t_goal, et >= t_goal
    m = summarize(exp.waypoints[-1], bt[kb], bp[kb], et[ke], ee[ke], exp.ee_hold)
    rates = _rates(log.path_wall)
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
        'controller_period_p99_ms': float(np.max(log.ctrl_p99_ms)) if log.ctrl_p99_ms
        else None,
        'controller_missed_deadlines': log.ctrl_missed,
        'replans': len(log.path_wall), 'duration_s': m.duration_s,
        'bag': str(bag), 'bag_valid': report.ok,
        'bag_errors': list(report.errors)[:5],
        '_paths': log.paths, '_truth': bp[kb].tolist(), '_ee': ee[ke].tolist(),
    }


# ------------------------------------------------------------------------------ plots
def plot_overhead(row: dict, exp: Experiment, path: Path) -> None:
    """Every Nth replanned base path (red -> blue) and the executed path (black), Fig. 5."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 5))
    paths = row['_paths']
    cmap = plt.get_cmap('coolwarm_r')
    for i, (_, xy) in enumerate(paths):
        if len(xy):
            c = cmap(i / max(1, len(paths) - 1))
            ax.plot(xy[:, 0], xy[:, 1], '-', color=c, lw=0.8)
            ax.plot(xy[0, 0], xy[0, 1], 'o', color=c, ms=3, mfc='none')
    tr = np.array(row['_truth'])
    if len(tr):
        ax.plot(tr[:, 0], tr[:, 1], 'k-', lw=2, label='executed (ground truth)')
    wp = exp.waypoints
    ax.plot(wp[:, 0], wp[:, 1], 'g*', ms=12, label='goal / waypoints')
    ax.plot(*exp.ee_hold[:2], 'mx', ms=10, label='end-effector hold point')
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(f'Experiment {exp.name}, seed {exp.seed}: every 100th plan')
    ax.legend(fontsize=8, loc='best')
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_ee_stats(rows: list[dict], path: Path) -> None:
    """Min-max and standard deviation of the end-effector position per run, Fig. 6."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    n = len(rows)
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.5))
    w = 0.25
    idx = np.arange(n)
    for k, ax_name in enumerate('xyz'):
        axs[0].bar(idx + (k - 1) * w, [r['ee_minmax_mm'][k] for r in rows], w, label=ax_name)
        axs[1].bar(idx + (k - 1) * w, [r['ee_std_mm'][k] for r in rows], w, label=ax_name)
    axs[0].axhline(TARGET_EE_MINMAX_MM, color='r', ls='--', lw=1, label='target')
    axs[0].set_title('end-effector min-max [mm]')
    axs[1].set_title('end-effector std [mm]')
    for ax in axs:
        ax.set_xlabel('run (seed)')
        ax.set_xticks(idx, [str(r['seed']) for r in rows])
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, axis='y')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ------------------------------------------------------------------------------ main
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


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog='slq-mpc demo', description=__doc__.split('\n')[0])
    ap.add_argument('--experiment', choices=EXPERIMENTS, default='B')
    ap.add_argument('--runs', type=int, default=1)
    ap.add_argument('--seed', type=int, default=0, help='seed of the first run (+1 per run)')
    ap.add_argument('--json', type=Path, default=None,
                    help='summary JSON path (required unless --reference-bags)')
    ap.add_argument('--out', type=Path, default=None,
                    help='run directories (logs, bags); default: next to the JSON')
    ap.add_argument('--rtf', type=float, default=1.0, help='simulator real-time factor')
    ap.add_argument('--domain-id', type=int,
                    default=int(os.environ.get('ROS_DOMAIN_ID', '0') or 0))
    ap.add_argument('--max-duration', type=float, default=None,
                    help='end each run this many simulated seconds after the goal')
    ap.add_argument('--reference-bags', type=Path, default=None, metavar='DIR',
                    help='regenerate the small reference bags DIR/A, DIR/B, DIR/C instead')
    args = ap.parse_args(argv)
    if args.json is None and args.reference_bags is None:
        ap.error('the following arguments are required: --json')
    apply_ros_env_defaults()
    if args.reference_bags is not None:
        return reference_bags(args.reference_bags, args.rtf, args.domain_id)
    out = args.out or args.json.parent
    out.mkdir(parents=True, exist_ok=True)
    _prebuild()
    rows, exps = [], []
    for i in range(args.runs):
        exp = experiment(args.experiment, args.seed + i)
        print(f'== experiment {exp.name}, run {i + 1}/{args.runs} (seed {exp.seed}) ==',
              flush=True)
        run_dir = out / f'{exp.name}_seed{exp.seed}'
        row = run_once(exp, run_dir, args.rtf, args.domain_id,
                       max_duration_s=args.max_duration)
        plot_overhead(row, exp, run_dir / 'overhead.png')
        row['overhead_png'] = str(run_dir / 'overhead.png')
        rows.append(row)
        exps.append(exp)
        print(f'  -> {row["status"]}: final error {1e3 * row["final_position_error_m"]:.1f} mm, '
              f'EE min-max {np.round(row["ee_minmax_mm"], 1).tolist()} mm, bag '
              f'{"valid" if row["bag_valid"] else "INVALID"}', flush=True)
    ee_png = args.json.with_name(args.json.stem + '_ee_stats.png')
    plot_ee_stats(rows, ee_png)
    _print_summary(rows)
    clean = [{k: v for k, v in r.items() if not k.startswith('_')} for r in rows]
    summary = {'experiment': args.experiment, 'runs': clean, 'aggregate': aggregate(clean),
               'ee_stats_png': str(ee_png),
               'targets': {'final_position_error_m': TARGET_POSITION_M,
                           'ee_minmax_mm': TARGET_EE_MINMAX_MM}}
    args.json.write_text(json.dumps(summary, indent=2))
    print(f'\nsummary: {args.json}\naggregate: {summary["aggregate"]}')
    ok = ('settled', 'time_limit') if args.max_duration is not None else ('settled',)
    return 0 if all(r['status'] in ok and r['bag_valid'] for r in clean) else 1


def reference_bags(dest: Path, rtf: float, domain_id: int) -> int:
    """Record the small reference bags of experiments A, B, C (seed 0) into ``dest``."""
    import tempfile

    from slq_mpc.bags.regress import run_regression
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
    from slq_mpc.planning import Planner
    Planner.from_config()
    print(f'planner problem ready ({time.perf_counter() - t0:.1f} s)', flush=True)


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
