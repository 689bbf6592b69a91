"""``slq-mpc soak``: a long closed-loop run of the real nodes with repeated goals (issue 9).

``slq-mpc soak [--sim-minutes 30] [--rtf 5.25] [--goal-period-s 30] [--warmup-s 120]
[--domain 97] [--out DIR] [--json PATH]``

Starts the simulator (``real_time_factor`` = ``--rtf``), the planner and the controller as
separate processes (DDS on loopback, own ``ROS_DOMAIN_ID``, ``use_sim_time``), sends a new
goal every ``--goal-period-s`` of simulated time (a fixed cycle of nearby poses), and
samples every ``--sample-s`` of wall time:

* the resident set size (``VmRSS`` of /proc/PID/status) of each node process;
* the controller's /diagnostics (``period_p99_ms``, ``missed_deadlines``: wall-clock periods
  over its last 2500 ticks) and the planner's (``solves``, ``overruns``, ``rejected_solves``,
  ``solve_time_ms``);
* the sim-time gaps between track commands received here (a gap > 2 control periods of
  simulated time is a missed controller deadline as the robot sees it).

Memory growth is measured after the warm-up: ``(mean of the last 10 % of samples) /
(mean of the first 10 %) - 1`` per process. The summary (JSON) also has the achieved real
time factor (simulated time over the wall time between the first and the last ground-truth
message; the node start-up before that is ``startup_s``), node deaths and the number of goals
reached. Exit code 0 when every node
survived and each growth is below ``--max-growth`` (0.10).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from slq_mpc.env import apply_ros_env_defaults, nice_preexec

GOALS = ((0.6, 0.0, 0.0), (0.6, 0.4, 0.5), (0.0, 0.4, 0.0), (0.0, 0.0, 0.0))
NODES = ('simulator', 'planner', 'controller')


def rss_kib(pid: int) -> int | None:
    """Resident set size of process ``pid`` [KiB], None if it is gone."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def growth(samples: list[float]) -> float:
    """Relative growth: mean of the last 10 % over the mean of the first 10 %, minus 1."""
    if len(samples) < 4:
        return math.nan
    k = max(1, len(samples) // 10)
    return float(np.mean(samples[-k:]) / np.mean(samples[:k]) - 1.0)


def _start(name: str, args: list[str], env: dict, out: Path) -> subprocess.Popen:
    log = open(out / f'{name}.log', 'w')
    return subprocess.Popen([sys.executable, '-m', 'slq_mpc.cli', name, '--ros-args'] + args,
                            env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True, preexec_fn=nice_preexec(name))


def _stop(procs: dict) -> dict:
    codes = {}
    for name, p in procs.items():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for name, p in procs.items():
        try:
            codes[name] = p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
            codes[name] = p.wait()
    return codes


def run(sim_minutes: float = 30.0, rtf: float = 5.25, goal_period_s: float = 30.0,
        warmup_s: float = 120.0, domain: int = 97, out: Path | None = None,
        sample_s: float = 2.0, progress=print, planner_rate_hz: float = 20.0,
        physics_rate_hz: float = 500.0, joint_state_rate_hz: float = 125.0,
        controller_executor: str = 'events', ground_truth_rate_hz: float = 10.0,
        odom_rate_hz: float = 20.0, simulator_executor: str = 'events',
        max_catch_up_s: float = 1.0) -> dict:
    """Run the soak; return the summary dict (see the module docstring)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from geometry_msgs.msg import PoseStamped

    from slq_mpc.config import node_params
    from slq_mpc.ros import conversions as cv
    from slq_mpc.ros.params import spin_for
    from slq_mpc.ros.planner_node import GOAL_QOS

    control_hz = float(node_params('controller', 'controller')['control_rate_hz'])
    out = Path(out or tempfile.mkdtemp(prefix='slq_soak_'))
    out.mkdir(parents=True, exist_ok=True)
    env = apply_ros_env_defaults(dict(os.environ))
    env['ROS_DOMAIN_ID'] = str(domain)
    apply_ros_env_defaults()
    sim_t = ['-p', 'use_sim_time:=true']
    sim_args = ['-p', f'real_time_factor:={float(rtf)!r}',
                '-p', f'ground_truth_rate_hz:={float(ground_truth_rate_hz)!r}',
                '-p', f'odom_rate_hz:={float(odom_rate_hz)!r}',
                '-p', f'physics_rate_hz:={float(physics_rate_hz)!r}',
                '-p', f'clock_rate_hz:={float(min(physics_rate_hz, control_hz))!r}',
                '-p', f'command_rate_hz:={control_hz!r}',
                '-p', f'joint_state_rate_hz:={float(joint_state_rate_hz)!r}',
                '-p', f'executor:={simulator_executor}',
                '-p', f'max_catch_up_s:={float(max_catch_up_s)!r}']
    procs = {'simulator': _start('simulator', sim_args, env, out),
             'planner': _start('planner', sim_t + [
                 '-p', f'replan_rate_hz:={float(planner_rate_hz)!r}'], env, out),
             'controller': _start('controller', sim_t + [
                 '-p', f'executor:={controller_executor}'], env, out)}
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    # no use_sim_time: the monitor takes sim time from the ground-truth stamps (one /clock
    # subscriber fewer at 5x real time)
    node = rclpy.create_node('soak_monitor', context=ctx)
    st = {'clock': None, 'clock_wall': None, 'truth': None, 'ctrl': [], 'plan': {},
          'plan_solve_ms': [], 'sim': {}}
    rel = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    def on_truth(m):
        # sim time from the ground-truth stamps: the monitor does not subscribe to /clock
        st['clock'] = cv.time_to_sec(m.header.stamp)
        st['clock_wall'] = time.monotonic()
        p = m.pose.pose
        st['truth'] = (p.position.x, p.position.y,
                       2.0 * math.atan2(p.orientation.z, p.orientation.w))

    def on_diag(m):
        for s in m.status:
            kv = {k.key: k.value for k in s.values}
            if s.name == 'slq_mpc/controller' and 'period_p99_ms' in kv:
                st['ctrl'].append((st['clock'], float(kv['period_p99_ms']),
                                   int(kv['missed_deadlines']), int(kv['samples'])))
            elif s.name == 'slq_mpc/planner' and 'solves' in kv:
                st['plan'] = kv
                st['plan_solve_ms'].append(float(kv['solve_time_ms']))
            elif s.name == 'slq_mpc/simulator' and 'command_gaps' in kv:
                st['sim'] = kv

    node.create_subscription(Odometry, '/sim/ground_truth/odom', on_truth, rel)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
    goal_pub = node.create_publisher(PoseStamped, '/goal_pose', GOAL_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    rss = {n: [] for n in NODES}
    rss_all = {n: [] for n in NODES}
    deaths: dict[str, int] = {}
    goals_sent = goals_reached = 0
    goal = None
    reached_this = False
    t_end = None
    wall0 = time.monotonic()
    next_sample = wall0
    t_sim0 = wall_sim0 = None
    next_goal_t = 5.0
    try:
        while True:
            spin_for(ex, 0.02)
            for n, p in procs.items():
                if p.poll() is not None and n not in deaths:
                    deaths[n] = p.returncode
                    progress(f'soak: {n} died with exit code {p.returncode}')
            if deaths:
                break
            t = st['clock']
            if t is None:
                if time.monotonic() - wall0 > 120.0:
                    raise RuntimeError('no /clock from the simulator within 120 s')
                continue
            if t_sim0 is None:
                t_sim0, wall_sim0 = t, st['clock_wall']
                t_end = t_sim0 + 60.0 * sim_minutes
            if t >= next_goal_t and goal_pub.get_subscription_count() > 0:
                goal = GOALS[goals_sent % len(GOALS)]
                goal_pub.publish(cv.goal_pose_to_msg(t, 'world', *goal))
                goals_sent += 1
                reached_this = False
                next_goal_t = t + goal_period_s
            if goal is not None and st['truth'] is not None and not reached_this:
                x, y, _ = st['truth']
                if math.hypot(x - goal[0], y - goal[1]) < 0.05:
                    goals_reached += 1
                    reached_this = True
            now = time.monotonic()
            if now >= next_sample:
                next_sample = now + sample_s
                for n, p in procs.items():
                    r = rss_kib(p.pid)
                    if r is not None:
                        rss_all[n].append((t, r))
                        if t >= warmup_s:
                            rss[n].append(r)
                if len(rss['planner']) % 30 == 1:
                    rate = (t - t_sim0) / max(1e-9, now - wall_sim0)
                    progress(f"soak: sim {t:7.1f} s, rtf {rate:.2f}, "
                             f'RSS ' + ', '.join(f'{n} {rss_all[n][-1][1] / 1024:.0f} MiB'
                                                 for n in NODES if rss_all[n])
                             + f', goals {goals_reached}/{goals_sent}')
            if t >= t_end:
                break
    finally:
        wall = time.monotonic() - wall0
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        codes = _stop(procs)
    t_last = st['clock'] or 0.0
    # the real-time factor over the simulated span: sim time and wall time between the first
    # and the last ground-truth message (node start-up before the first one is reported apart)
    span_wall = (st['clock_wall'] - wall_sim0) if t_sim0 is not None else 0.0
    ctrl = st['ctrl']
    plan = st['plan']
    summary = {
        'sim_minutes': (t_last - (t_sim0 or 0.0)) / 60.0,
        'wall_minutes': wall / 60.0,
        'startup_s': (wall_sim0 - wall0) if t_sim0 is not None else None,
        'real_time_factor_requested': rtf,
        'planner_replan_rate_hz_wall': planner_rate_hz,
        'physics_rate_hz': physics_rate_hz, 'joint_state_rate_hz': joint_state_rate_hz,
        'controller_executor': controller_executor,
        'simulator_executor': simulator_executor, 'max_catch_up_s': max_catch_up_s,
        'real_time_factor_achieved': (t_last - (t_sim0 or 0.0)) / max(1e-9, span_wall),
        'real_time_factor_incl_startup': (t_last - (t_sim0 or 0.0)) / max(1e-9, wall),
        'deaths': deaths, 'exit_codes': codes,
        'rss_mib_first_last': {n: [rss[n][0] / 1024, rss[n][-1] / 1024] if rss[n] else None
                               for n in NODES},
        'rss_growth': {n: growth(rss[n]) for n in NODES},
        'rss_samples': {n: len(rss[n]) for n in NODES},
        'goals_sent': goals_sent, 'goals_reached': goals_reached,
        # counted by the simulator on arrival, in sim time (its /diagnostics)
        'track_commands_received': int(st['sim'].get('track_commands', 0)),
        'command_gaps_over_2_periods_sim': int(st['sim'].get('command_gaps', 0)),
        'max_command_gap_sim_s': float(st['sim'].get('max_command_gap_s', 'nan')),
        'track_commands_expected': int(control_hz * (t_last - (t_sim0 or 0.0))),
        'controller_period_p99_ms_median': float(np.median([c[1] for c in ctrl]))
        if ctrl else None,
        'controller_period_p99_ms_max': max((c[1] for c in ctrl), default=None),
        # windows of 2500 ticks: sum every window-th report to count each tick once
        'controller_missed_deadlines_total': _sum_windows(ctrl, control_hz),
        'planner_solves': int(plan.get('solves', 0)),
        'planner_overruns': int(plan.get('overruns', 0)),
        'planner_rejected_solves': int(plan.get('rejected_solves', 0)),
        'planner_solve_ms_median': float(np.median(st['plan_solve_ms']))
        if st['plan_solve_ms'] else None,
        'planner_solve_ms_max': max(st['plan_solve_ms'], default=None),
        'logs': str(out),
    }
    (out / 'rss.json').write_text(json.dumps(rss_all))
    return summary


def _sum_windows(ctrl: list, control_hz: float) -> int | None:
    """Total missed deadlines from overlapping reports of the last-2500-ticks window (one
    report per second of sim time = ``control_hz`` ticks)."""
    if not ctrl:
        return None
    total, ticks_since = 0, None
    window = max(c[3] for c in ctrl)
    for _, _, missed, samples in ctrl:
        if ticks_since is None or ticks_since >= window:
            total += missed
            ticks_since = 0
        ticks_since += control_hz
    return int(total)


def main(argv: list[str] | None = None) -> int:
    """Run the soak from the command line; prints and optionally writes the JSON summary."""
    from slq_mpc.ros.params import EXECUTORS
    p = argparse.ArgumentParser(prog='slq-mpc soak', description=__doc__.splitlines()[0])
    p.add_argument('--sim-minutes', type=float, default=30.0)
    p.add_argument('--rtf', type=float, default=5.25,
                   help='simulator real_time_factor (a ceiling: the simulator never runs '
                   'faster, so 5.25 is asked for to show >= 5x)')
    p.add_argument('--goal-period-s', type=float, default=30.0, help='[s] sim time')
    p.add_argument('--warmup-s', type=float, default=120.0, help='[s] sim time')
    p.add_argument('--sample-s', type=float, default=2.0, help='[s] wall time')
    p.add_argument('--planner-rate-hz', type=float, default=20.0,
                   help='planner replan_rate_hz (a wall-clock cap: at --rtf 5, 20 Hz wall is '
                        '4 Hz of simulated time)')
    p.add_argument('--physics-rate-hz', type=float, default=500.0,
                   help='simulator physics rate [Hz] (/clock at min(this, the controller '
                   'rate))')
    p.add_argument('--joint-state-rate-hz', type=float, default=125.0,
                   help='simulator joint-state rate [Hz] (must divide the physics rate)')
    p.add_argument('--ground-truth-rate-hz', type=float, default=10.0,
                   help='simulator ground-truth rate [Hz] (the monitor reads it for the goal '
                   'checks only)')
    p.add_argument('--odom-rate-hz', type=float, default=20.0,
                   help='simulator fiducial pose rate [Hz]')
    p.add_argument('--controller-executor', choices=EXECUTORS, default='events')
    p.add_argument('--simulator-executor', choices=EXECUTORS, default='events')
    p.add_argument('--max-catch-up-s', type=float, default=1.0,
                   help='[s] wall: how far behind schedule the simulator still catches up '
                   '(throughput; the command gaps this causes are counted)')
    p.add_argument('--domain', type=int, default=97)
    p.add_argument('--max-growth', type=float, default=0.10)
    p.add_argument('--out', type=Path, default=None, help='directory for the node logs')
    p.add_argument('--json', type=Path, default=None)
    a = p.parse_args(argv)
    s = run(a.sim_minutes, a.rtf, a.goal_period_s, a.warmup_s, a.domain, a.out, a.sample_s,
            planner_rate_hz=a.planner_rate_hz, physics_rate_hz=a.physics_rate_hz,
            joint_state_rate_hz=a.joint_state_rate_hz,
            controller_executor=a.controller_executor,
            simulator_executor=a.simulator_executor, max_catch_up_s=a.max_catch_up_s,
            ground_truth_rate_hz=a.ground_truth_rate_hz, odom_rate_hz=a.odom_rate_hz)
    text = json.dumps(s, indent=2)
    print(text)
    if a.json:
        a.json.write_text(text)
    ok = not s['deaths'] and all(g < a.max_growth for g in s['rss_growth'].values())
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
