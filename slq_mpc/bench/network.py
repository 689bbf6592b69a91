"""``slq-mpc bench network``: experiment B with the planner on a second host, over a real
network stack with delay, loss and a partition (docs/two_hosts.md).

``slq-mpc bench network --discovery subnet|static [--conditions none delay10 ...] --json PATH``

Two network namespaces on this machine stand for the two hosts (root or CAP_NET_ADMIN):
the robot side (simulator, controller, this bench's monitor) in one, the planner in the
other, joined by one link (:class:`slq_mpc.experiments.netns.TwoHosts`). Per condition the
link is impaired, experiment B runs to the goal, and the robot side measures: plan latency
host to host (a probe on the planner host records each plan's arrival there; both hosts
share this machine's monotonic clock), the plan's age at arrival from its ``plan_start``
stamp, plan size and bandwidth, the link's bytes both ways (kernel counters), the
replanning rate the robot side sees, tracking and end-effector metrics from ground truth,
what the controller's safety layer did (zero-command intervals, its log), the nodes'
memory before and after, and DDS packets seen on the host's eth0 (tcpdump, must be 0).

The processes in the namespaces use ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (``--discovery
subnet``) or ROS_STATIC_PEERS to the other host (``--discovery static``); the option is
required: loopback stays the default everywhere else. Writes ``PATH`` (all conditions) and
``PATH.md``, and ``<cond>.json`` / ``<cond>.md`` per condition next to it.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from slq_mpc.experiments.netns import (BACKENDS, DISCOVERY_MODES, Impairment, PacketWatch,
                                       TwoHosts, discovery_env, unavailable_reason)


@dataclass(frozen=True)
class Condition:
    """One link condition: a steady impairment, and optionally a partition of
    ``partition_s`` seconds starting ``partition_at_s`` after the goal (sim time)."""

    name: str
    impairment: Impairment = field(default_factory=Impairment)
    partition_at_s: float = 0.0
    partition_s: float = 0.0


CONDITIONS = {
    'none': Condition('none'),
    'delay10': Condition('delay10', Impairment(delay_ms=10.0)),
    'delay50': Condition('delay50', Impairment(delay_ms=50.0)),
    'loss5': Condition('loss5', Impairment(loss_pct=5.0)),
    'partition3': Condition('partition3', partition_at_s=4.0, partition_s=3.0),
}

REACHED_M = 0.02         #: "reached": base within this of the goal (the paper's < 2 cm)
_ZERO_RE = re.compile(r'zero commands: (.*)$')


# ----------------------------------------------------------------------------- summaries
def percentiles(values, qs=(50, 95, 100)) -> dict:
    """{'p50': .., 'p95': .., 'p100': ..} of ``values`` (None entries if empty)."""
    v = np.asarray([a for a in values if a is not None], float)
    return {f'p{q}': (float(np.percentile(v, q)) if v.size else None) for q in qs}


def plan_latencies_ms(sent: dict, received: list) -> list[float]:
    """Host-to-host latency [ms] per plan: arrival on the robot side minus arrival on the
    planner side (``sent``: seq -> monotonic time; ``received``: (seq, monotonic))."""
    return [1e3 * (t - sent[s]) for s, t in received if s in sent]


def zero_intervals(t: np.ndarray, zero: np.ndarray) -> list[tuple[float, float]]:
    """The [start, end) times of the runs of all-zero commands (``t`` increasing)."""
    out, start = [], None
    for ti, z in zip(t, zero):
        if z and start is None:
            start = ti
        elif not z and start is not None:
            out.append((start, ti))
            start = None
    if start is not None:
        out.append((start, float(t[-1])))
    return [(float(a), float(b)) for a, b in out]


def partition_response(t: np.ndarray, zero: np.ndarray, t0: float, t1: float) -> dict:
    """How the commands answered a partition from ``t0`` to ``t1`` (times [s]): the
    delay of the first all-zero command after ``t0``, whether every command from then
    until ``t1`` was zero, and the delay of the first non-zero command after ``t1``."""
    t, zero = np.asarray(t, float), np.asarray(zero, bool)
    after = (t >= t0) & zero
    first_zero = float(t[after][0] - t0) if after.any() else None
    held = None
    if first_zero is not None:
        during = (t >= t0 + first_zero) & (t < t1)
        held = bool(zero[during].all())
    resumed = (t >= t1) & ~zero
    return {'zero_after_s': first_zero, 'zero_until_heal': held,
            'resumed_after_heal_s': float(t[resumed][0] - t1) if resumed.any() else None}


def safety_from_log(text: str) -> dict:
    """The controller's zero-command transitions from its log: count per reason (numbers
    masked) and how often commands resumed."""
    reasons: dict = {}
    for line in text.splitlines():
        m = _ZERO_RE.search(line)
        if m:
            key = re.sub(r'-?\d+(\.\d+)?(e-?\d+)?', '#', m.group(1)).strip()
            reasons[key] = reasons.get(key, 0) + 1
    return {'zero_command_logs': reasons, 'commands_resumed': text.count('commands resumed')}


def markdown(result: dict) -> str:
    """One Markdown table row per condition, and the conditions' notes."""
    head = ('| condition | status | final pos err [mm] | EE max dev [mm] | EE min-max x/y/z '
            '[mm] | replan at robot [Hz] med/p5 | plan latency [ms] p50/p95/max | plan age '
            '[ms] p50/p95 | plan [kB] | link planner->robot / robot->planner [kB/s] | zero '
            'commands [s] | partition: zero after / resumed after [s] | eth0 DDS packets |')
    rows = [head, '|' + '---|' * (head.count('|') - 1)]
    for c in result['conditions']:
        if 'error' in c:
            rows.append(f'| {c["condition"]} | error: {c["error"]} |'
                        + ' |' * (head.count('|') - 3))
            continue
        lat, age = c['plan_latency_ms'], c['plan_age_ms']
        part = c.get('partition')
        ptxt = (f'{_f(part["zero_after_s"], 2)} / {_f(part["resumed_after_heal_s"], 2)}'
                if part else '-')
        rows.append(
            f'| {c["condition"]} | {c["status"]} | {_f(1e3 * c["final_position_error_m"], 1)}'
            f' | {_f(c["ee_max_deviation_mm"], 1)} | '
            f'{"/".join(_f(v, 1) for v in c["ee_minmax_mm"])} | '
            f'{_f(c["replan_hz_median"], 1)}/{_f(c["replan_hz_p5"], 1)} | '
            f'{_f(lat["p50"], 1)}/{_f(lat["p95"], 1)}/{_f(lat["p100"], 1)} | '
            f'{_f(age["p50"], 0)}/{_f(age["p95"], 0)} | {_f(c["plan_bytes"] / 1e3, 1)} | '
            f'{_f(c["link"]["planner_to_robot_kBps"], 0)} / '
            f'{_f(c["link"]["robot_to_planner_kBps"], 0)} | {_f(c["zero_command_s"], 2)} | '
            f'{ptxt} | {c.get("eth0_dds_packets", "-")} |')
    notes = [f'\nLoad: {result.get("load", "")}. Link backend: {result.get("backend")}; '
             f'discovery: {result.get("discovery")}.']
    return '\n'.join(rows + notes) + '\n'


def _f(v, nd: int) -> str:
    return '-' if v is None else f'{v:.{nd}f}'


# ----------------------------------------------------------------------------- probe
def probe_main(argv: list[str]) -> int:
    """``slq-mpc bench network probe --out FILE``: on the planner host, one line
    ``seq monotonic`` per plan as it arrives there (plan read raw, seq decoded)."""
    ap = argparse.ArgumentParser(prog='slq-mpc bench network probe')
    ap.add_argument('--out', type=Path, required=True)
    ap.add_argument('--topic', default='plan')
    args, _ = ap.parse_known_args(argv)
    from std_msgs.msg import Float64MultiArray

    from slq_mpc.ros.observer import GraphObserver
    from slq_mpc.ros.qos import PLAN_QOS
    from rclpy.serialization import deserialize_message
    graph = GraphObserver('slq_mpc_plan_probe')
    out = open(args.out, 'w', buffering=1)

    def on_plan(data: bytes) -> None:
        t = time.monotonic()
        m = deserialize_message(data, Float64MultiArray)
        out.write(f'{int(m.data[m.layout.dim[4].stride])} {t:.6f}\n')
    graph.node.create_subscription(Float64MultiArray, args.topic, on_plan, PLAN_QOS,
                                   raw=True)
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        while graph.ok():
            graph.spin(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        out.close()
        graph.close()
    return 0


# ----------------------------------------------------------------------------- one run
def run_condition(spec: dict) -> dict:
    """One experiment-B run under ``spec`` (built by :func:`_spec`); runs in the robot
    namespace. Returns the condition's result."""
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    from slq_mpc.experiments.demo import rates_hz
    from slq_mpc.experiments.launcher import NodeProcesses, node_command, system_env
    from slq_mpc.experiments.metrics import settled, summarize
    from slq_mpc.experiments.monitor import SystemMonitor
    from slq_mpc.experiments.scenarios import experiment
    from slq_mpc.ros.qos import PLAN_QOS

    cond = Condition(spec['condition'], Impairment(**spec['impairment']),
                     spec['partition_at_s'], spec['partition_s'])
    link = TwoHosts(spec['tag'], spec['backend'], Path(spec['link_dir']))
    run_dir = Path(spec['run_dir'])
    exp = experiment('B', spec['seed'])
    domain = spec['domain_id']
    env = system_env(domain)
    env.update(discovery_env(spec['discovery'], link.planner.address))
    os.environ.update(env)        # this process's monitor is on the robot host too
    planner_env = discovery_env(spec['discovery'], link.robot.address)
    sim = {'initial_state': [float(v) for v in exp.x0], 'seed': exp.seed,
           'real_time_factor': 1.0}
    probe_file = run_dir / 'plans_at_planner.txt'
    rec = dict(plans=[], cmd_t=[], cmd_zero=[])
    result = {'condition': cond.name, 'impairment': asdict(cond.impairment),
              'partition_at_s': cond.partition_at_s, 'partition_s': cond.partition_s}
    with NodeProcesses(run_dir, env) as kids:
        kids.start('simulator', node_command('simulator', sim))
        kids.start('controller', node_command('controller'))
        bridge = spec.get('plan_encoding', 'direct') != 'direct'
        planner_args = node_command('planner', spec['planner_params'])
        if bridge:       # the plan crosses the link packed (slq_mpc.ros.plan_bridge)
            planner_args += ['-r', 'plan:=plan_out']
            kids.start('bridge_encode', ['plan-bridge', 'encode', '--encoding',
                                         spec['plan_encoding']],
                       prefix=link.planner.prefix(), env=planner_env)
            kids.start('bridge_decode', ['plan-bridge', 'decode'])
        kids.start('planner', planner_args, prefix=link.planner.prefix(), env=planner_env)
        kids.start('plan_probe', ['bench', 'network', 'probe', '--out', str(probe_file),
                                  '--topic', 'plan_out' if bridge else 'plan'],
                   nice=10, prefix=link.planner.prefix(), env=planner_env)
        with SystemMonitor(domain, paths=False) as mon:
            def on_plan(data: bytes) -> None:
                w = time.monotonic()
                m = deserialize_message(data, Float64MultiArray)
                d = m.layout.dim
                rec['plans'].append((int(m.data[d[4].stride]), w, float(m.data[d[3].stride]),
                                     len(data)))
                rec['raw'] = data

            def on_cmd(m) -> None:
                rec['cmd_t'].append(time.monotonic())
                rec['cmd_zero'].append(all(v == 0.0 for v in m.data))
            mon.node.create_subscription(Float64MultiArray, 'plan', on_plan, PLAN_QOS,
                                         raw=True)
            mon.node.create_subscription(Float64MultiArray, 'track_controller/commands',
                                         on_cmd, 10)
            _ready(mon, kids, bridge)
            rss0 = {n: kids.rss_kib(n) for n in ('simulator', 'controller', 'planner')}
            c0, w0 = link.counters(link.robot), time.monotonic()
            mon.send_goal(exp.waypoints)
            t_goal, w_goal = mon.now(), time.monotonic()
            status, since, part, reach_t = 'timeout', None, {}, None
            log = mon.log
            while True:
                mon.spin(0.02)
                if kids.dead():
                    status = f'{kids.dead()[0]} died'
                    break
                t = mon.now()
                if cond.partition_s > 0.0:
                    if 't0' not in part and t - t_goal >= cond.partition_at_s:
                        link.partition()
                        part['t0'] = time.monotonic()
                    elif 't0' in part and 't1' not in part and \
                            time.monotonic() - part['t0'] >= cond.partition_s:
                        link.heal()
                        part['t1'] = time.monotonic()
                if not log.truth_pose or t < t_goal:
                    continue
                pose = np.array(log.truth_pose[-1])
                dist = float(np.hypot(*(pose[:2] - exp.waypoints[-1][:2])))
                if reach_t is None and dist < REACHED_M:
                    reach_t = t - t_goal
                healed = cond.partition_s == 0.0 or 't1' in part
                done, since = settled(t, pose, exp.waypoints[-1], since)
                if done and healed:
                    status = 'settled'
                    break
                if spec.get('stop_when_reached') and reach_t is not None and healed and \
                        time.monotonic() - part.get('t1', 0.0) > 2.0:
                    status = 'reached'
                    break
                if t - t_goal > min(exp.timeout_s, spec['max_duration_s']):
                    break
            if 't0' in part and 't1' not in part:
                link.heal()
                part['t1'] = time.monotonic()
            c1, w1 = link.counters(link.robot), time.monotonic()
            rss1 = {n: kids.rss_kib(n) for n in ('simulator', 'controller', 'planner')}
        codes = kids.stop()
    ctrl_log = (run_dir / 'controller.log').read_text(errors='replace')
    sent = {}
    if probe_file.exists():
        for line in probe_file.read_text().splitlines():
            s, t = line.split()
            sent.setdefault(int(s), float(t))
    plans = [p for p in rec['plans'] if p[1] >= w_goal]
    bt, bp = np.array(log.truth_t), np.array(log.truth_pose)
    et, ee = np.array(log.ee_t), np.array(log.ee)
    kb, ke = bt >= t_goal, et >= t_goal
    m = summarize(exp.waypoints[-1], bt[kb], bp[kb], et[ke], ee[ke], exp.ee_hold)
    # sim time of a wall time: interpolated between the ground-truth samples (their stamps
    # against their arrival here); the controller's timeouts count sim time
    tw = np.array(log.truth_wall)

    def to_sim(w):
        return np.interp(w, tw, bt) if len(tw) > 1 else np.asarray(w, float)
    ages = [1e3 * (float(to_sim(w)) - start) for _, w, start, _ in plans]
    rtf = (float(bt[-1] - bt[0]) / float(tw[-1] - tw[0])) if len(tw) > 1 else None
    rates = rates_hz([p[1] for p in plans])
    dt = max(w1 - w0, 1e-9)
    ct = np.array(rec['cmd_t'])
    cz = np.array(rec['cmd_zero'], bool)
    keep = (ct >= w_goal) & (ct <= w1)
    intervals = zero_intervals(ct[keep], cz[keep]) if keep.any() else []
    seqs_recv = {p[0] for p in plans}
    sent_after = {s for s, t in sent.items() if t >= w_goal}
    result.update({
        'status': status, 'seed': exp.seed, 'description': exp.description,
        'reached_2cm_after_s': reach_t, 'real_time_factor': rtf,
        **m.as_dict(),
        'replans_received': len(plans), 'plans_published': len(sent_after),
        'plans_not_received': len(sent_after - seqs_recv),
        'replan_hz_median': float(np.median(rates)) if rates.size else 0.0,
        'replan_hz_p5': float(np.percentile(rates, 5)) if rates.size else 0.0,
        'plan_latency_ms': percentiles(plan_latencies_ms(sent, [(p[0], p[1]) for p in plans])),
        'plan_age_ms': percentiles(ages),
        'plan_bytes': float(np.median([p[3] for p in plans])) if plans else 0.0,
        'plan_kBps_per_reader': (sum(p[3] for p in plans) / 1e3 / dt),
        'plan_readers_across_link': 1 if bridge else 2,
        'plan_encoding': spec.get('plan_encoding', 'direct'),
        'packed_plan_bytes': _packed_bytes(rec.get('raw'), spec.get('plan_encoding', 'direct')),
        'link': {'planner_to_robot_kBps': (c1['rx_bytes'] - c0['rx_bytes']) / 1e3 / dt,
                 'robot_to_planner_kBps': (c1['tx_bytes'] - c0['tx_bytes']) / 1e3 / dt,
                 'planner_to_robot_pps': (c1['rx_packets'] - c0['rx_packets']) / dt,
                 'robot_to_planner_pps': (c1['tx_packets'] - c0['tx_packets']) / dt,
                 'seconds': dt},
        'zero_command_s': float(sum(b - a for a, b in intervals)),
        'zero_command_intervals': len(intervals),
        'longest_zero_command_s': max((b - a for a, b in intervals), default=0.0),
        'safety': safety_from_log(ctrl_log),
        'rss_kib_before': rss0, 'rss_kib_after': rss1, 'exit_codes': codes,
    })
    if 't0' in part:
        wall = partition_response(ct, cz, part['t0'], part['t1'])
        sim = partition_response(to_sim(ct), cz, float(to_sim(part['t0'])),
                                 float(to_sim(part['t1'])))
        result['partition'] = dict(sim, **{f'{k}_wall': v for k, v in wall.items()},
                                   wall_s=part['t1'] - part['t0'],
                                   sim_s=float(to_sim(part['t1']) - to_sim(part['t0'])),
                                   plan_timeout_s=_plan_timeout_s())
    return result


def _packed_bytes(raw: bytes | None, encoding: str) -> int | None:
    """Size [bytes] of the plan ``raw`` (a serialised plan message) packed as
    ``encoding`` by slq_mpc.ros.plan_bridge."""
    if raw is None or encoding == 'direct':
        return None
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    from slq_mpc.ros.plan_bridge import pack_plan
    from slq_mpc.ros.plan_message import plan_from_msg
    pm = plan_from_msg(deserialize_message(raw, Float64MultiArray))
    return len(pack_plan(pm.policy, pm.seq, encoding))


def _plan_timeout_s() -> float:
    """The controller's ``plan_timeout_s`` as the nodes load it (config/slq_mpc.yaml)."""
    import yaml

    from slq_mpc.config import config_path
    try:
        doc = yaml.safe_load(Path(config_path('slq_mpc')).read_text())
        return float(doc['controller']['ros__parameters']['plan_timeout_s'])
    except (OSError, KeyError, TypeError, ValueError):
        from slq_mpc.mpc.control import ControllerSettings
        return float(ControllerSettings().plan_timeout_s)


def _ready(mon, kids, bridge: bool, timeout_s: float = 180.0, settle_s: float = 2.0) -> None:
    """Until the clock runs, the planner listens for goals and has a state, the controller
    commands and the plan readers are matched: controller, monitor and the planner host's
    probe, or with the bridge controller and monitor, and the decoder."""
    t_end, last = time.monotonic() + timeout_s, 0.0
    while time.monotonic() < t_end:
        mon.spin(0.05)
        if kids.dead():
            d = kids.dead()[0]
            raise RuntimeError(f'{d} exited during start-up:\n{kids.log_tail(d)}')
        checks = {
            'clock': bool(mon.log.truth_t),
            'planner subscribed to goals': mon.count_subscribers('goal_pose') >= 1,
            'controller': mon.count_publishers('track_controller/commands') >= 1,
            'plan readers': (mon.count_subscribers('plan') >= 2
                             and mon.count_subscribers('plan_packed') >= 1) if bridge
            else mon.count_subscribers('plan') >= 3,
            'planner state': 'planner' in mon.log.status
            and 'no state' not in mon.log.status['planner'],
        }
        if all(checks.values()):
            mon.spin(settle_s)
            return
        if time.monotonic() - last > 10.0:
            print('  waiting: ' + ', '.join(f'{k} {v}' for k, v in checks.items()), flush=True)
            last = time.monotonic()
    raise RuntimeError(f'nodes not ready after {timeout_s:.0f} s; logs in {kids.run_dir}')


def inner_main(argv: list[str]) -> int:
    """``slq-mpc bench network inner SPEC.json``: :func:`run_condition`, result to
    ``<run_dir>/result.json``."""
    spec = json.loads(Path(argv[0]).read_text())
    try:
        res = run_condition(spec)
    except Exception as exc:  # noqa: BLE001 - reported in the JSON, the series goes on
        res = {'condition': spec['condition'], 'error': f'{type(exc).__name__}: {exc}'}
    Path(spec['run_dir'], 'result.json').write_text(json.dumps(res, indent=2))
    return 0 if 'error' not in res else 1


# ----------------------------------------------------------------------------- series
def _spec(cond: Condition, link: TwoHosts, args, run_dir: Path) -> dict:
    return {'condition': cond.name, 'impairment': asdict(cond.impairment),
            'partition_at_s': cond.partition_at_s, 'partition_s': cond.partition_s,
            'tag': link.tag, 'backend': link.backend, 'link_dir': str(link.work_dir),
            'run_dir': str(run_dir), 'seed': args.seed, 'domain_id': args.domain_id,
            'discovery': args.discovery, 'max_duration_s': args.max_duration,
            'planner_params': _planner_params(args.planner_param),
            'stop_when_reached': args.stop_when_reached, 'plan_encoding': args.plan_encoding}


def _planner_params(items: list[str]) -> dict:
    out = {}
    for it in items or ():
        k, _, v = it.partition(':=')
        try:
            out[k] = float(v) if '.' in v or 'e' in v.lower() else int(v)
        except ValueError:
            out[k] = v
    return out


def run_series(args) -> dict:
    """Every condition of ``args.conditions`` on one pair of namespaces."""
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    results = []
    load0 = os.getloadavg()
    with TwoHosts(args.domain_id, args.backend, out / 'link') as link:
        print(f'two hosts: {link.robot.namespace} ({link.robot.address}) <-> '
              f'{link.planner.namespace} ({link.planner.address}), link {link.backend}, '
              f'discovery {args.discovery}', flush=True)
        for name in args.conditions:
            cond = CONDITIONS[name]
            run_dir = out / name
            run_dir.mkdir(parents=True, exist_ok=True)
            link.impair(cond.impairment)
            spec_path = run_dir / 'spec.json'
            spec_path.write_text(json.dumps(_spec(cond, link, args, run_dir)))
            print(f'== {name}: {cond.impairment} partition {cond.partition_s} s ==',
                  flush=True)
            t0 = time.monotonic()
            with PacketWatch(run_dir / 'eth0.pcap', args.domain_id, args.interface) as watch:
                subprocess.run([*link.robot.prefix(), 'nice', '-n', str(args.nice),
                                sys.executable, '-m', 'slq_mpc.cli', 'bench', 'network',
                                'inner', str(spec_path)], env=dict(os.environ),
                               timeout=args.max_duration + 300)
                packets = watch.stop()
            res_path = run_dir / 'result.json'
            res = (json.loads(res_path.read_text()) if res_path.exists() else
                   {'condition': name, 'error': 'no result'})
            res['eth0_dds_packets'] = packets
            res['wall_s'] = time.monotonic() - t0
            (run_dir / f'{name}.json').write_text(json.dumps(res, indent=2))
            results.append(res)
            print(f'  -> {res.get("status", res.get("error"))}: '
                  f'{json.dumps({k: res.get(k) for k in ("final_position_error_m", "ee_max_deviation_mm", "replan_hz_median", "plan_latency_ms", "eth0_dds_packets")})}',  # noqa: E501
                  flush=True)
        leftover = link.exists()
    load1 = os.getloadavg()
    return {'conditions': results, 'backend': link.backend, 'discovery': args.discovery,
            'namespaces_left': leftover and link.exists(),
            'load': f'load average {load0[0]:.2f} at the start, {load1[0]:.2f} at the end '
                    f'({os.cpu_count()} cores)'}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='slq-mpc bench network',
                                 description=__doc__.splitlines()[0])
    ap.add_argument('--discovery', choices=DISCOVERY_MODES, required=True,
                    help='DDS discovery of the namespaced processes: subnet '
                    '(ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET) or static (ROS_STATIC_PEERS)')
    ap.add_argument('--conditions', nargs='+', choices=list(CONDITIONS),
                    default=list(CONDITIONS))
    ap.add_argument('--json', type=Path, default=Path('bench_network.json'))
    ap.add_argument('--out', type=Path, default=None, help='run directories (default: '
                    'next to the JSON)')
    ap.add_argument('--domain-id', type=int, default=77, help='ROS_DOMAIN_ID, also the '
                    'namespaces\' tag and subnet 10.ID.0.0/24')
    ap.add_argument('--backend', choices=BACKENDS, default='auto',
                    help='link: veth + tc netem, tun + user-space emulator, auto')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--max-duration', type=float, default=90.0,
                    help='end a run this many simulated seconds after the goal')
    ap.add_argument('--planner-param', action='append', default=[], metavar='NAME:=VALUE',
                    help='planner parameter for every run (e.g. plan_window_s:=1.5)')
    ap.add_argument('--stop-when-reached', action='store_true',
                    help=f'end a run once the base is within {REACHED_M * 1e3:.0f} mm of the '
                    'goal (and 2 s after a partition healed) instead of when it settled')
    ap.add_argument('--plan-encoding', choices=('direct', 'float64', 'float32'),
                    default='direct', help='direct: the plan topic crosses the link as it '
                    'is; float64 / float32: packed by slq-mpc plan-bridge on the planner '
                    'host, unpacked on the robot host (one copy on the link)')
    ap.add_argument('--interface', default='eth0', help='host interface watched for DDS')
    ap.add_argument('--nice', type=int, default=5, help='niceness of the runs')
    return ap


def main(argv: list[str]) -> int:
    if argv and argv[0] == 'inner':
        return inner_main(argv[1:])
    if argv and argv[0] == 'probe':
        return probe_main(argv[1:])
    args = _parser().parse_args(argv)
    reason = unavailable_reason()
    if reason:
        print(f'slq-mpc bench network: {reason}', file=sys.stderr)
        return 2
    args.out = args.out or args.json.with_suffix('')
    from slq_mpc.bench.common import write_json
    from slq_mpc.mpc.planning import Planner
    t0 = time.perf_counter()
    Planner.from_config()     # compile the problem once, before the nodes start
    print(f'planner problem ready ({time.perf_counter() - t0:.1f} s)', flush=True)
    result = run_series(args)
    settings = {'options': {k: (str(v) if isinstance(v, Path) else v)
                            for k, v in vars(args).items()},
                'conditions': {n: asdict(CONDITIONS[n]) for n in args.conditions}}
    write_json(args.json, result, settings)
    md = markdown(result)
    args.json.with_suffix('.md').write_text(md)
    for c in result['conditions']:
        (args.out / f'{c["condition"]}.md').write_text(markdown(dict(result, conditions=[c])))
    print(md)
    ok = all(c.get('status') in ('settled', 'reached') and c.get('eth0_dds_packets') == 0
             for c in result['conditions'])
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
