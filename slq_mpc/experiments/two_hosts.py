"""One closed-loop run of experiment B with the planner on the other host of a
:class:`~slq_mpc.experiments.netns.TwoHosts` pair (``slq-mpc bench network``,
docs/two_hosts.md).

This process runs in the robot namespace: it starts the simulator and the controller here
and the planner (and a plan probe, and with ``plan_encoding`` the plan bridge's encoder)
in the planner namespace through an ``ip netns exec`` prefix, watches the robot side,
impairs or partitions the link on schedule, and summarises the run.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from slq_mpc.experiments import network_metrics as nm
from slq_mpc.experiments.netns import Impairment, TwoHosts, discovery_env, fastdds_profile

REACHED_M = 0.02         #: "reached": base within this of the goal (the paper's < 2 cm)
NODES = ('simulator', 'controller', 'planner')


@dataclass(frozen=True)
class Condition:
    """One link condition: a steady impairment, and optionally a partition of
    ``partition_s`` seconds (wall) starting ``partition_at_s`` after the goal (sim time)."""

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


class TwoHostRun:
    """The run described by ``spec`` (a dict, see ``slq_mpc.bench.network``)."""

    def __init__(self, spec: dict):
        from slq_mpc.experiments.scenarios import experiment
        self.spec = spec
        self.cond = Condition(spec['condition'], Impairment(**spec['impairment']),
                              spec['partition_at_s'], spec['partition_s'])
        self.link = TwoHosts(spec['tag'], spec['backend'], Path(spec['link_dir']))
        self.run_dir = Path(spec['run_dir'])
        self.exp = experiment('B', spec['seed'])
        self.bridge = spec.get('plan_encoding', 'direct') != 'direct'
        self.probe_file = self.run_dir / 'plans_at_planner.txt'
        self.rec = dict(plans=[], cmd_t=[], cmd_zero=[], raw=None)
        self.part: dict = {}

    # ------------------------------------------------------------------ processes
    def dds_env(self) -> dict:
        """FASTRTPS_DEFAULT_PROFILES_FILE of a :func:`fastdds_profile` written into the run
        directory when ``dds_max_message`` is set (all namespaced processes), else {}."""
        n = self.spec.get('dds_max_message')
        if not n:
            return {}
        path = self.run_dir / 'fastdds_profile.xml'
        path.write_text(fastdds_profile(int(n)))
        return {'FASTRTPS_DEFAULT_PROFILES_FILE': str(path)}

    def start(self, kids) -> None:
        from slq_mpc.experiments.launcher import node_command
        exp, ns = self.exp, self.link.planner.prefix()
        penv = dict(discovery_env(self.spec['discovery'], self.link.robot.address),
                    **self.dds_env())
        sim = {'initial_state': [float(v) for v in exp.x0], 'seed': exp.seed,
               'real_time_factor': 1.0}
        kids.start('simulator', node_command('simulator', sim))
        kids.start('controller', node_command('controller'))
        planner = node_command('planner', self.spec['planner_params'])
        if self.bridge:       # the plan crosses the link packed (slq_mpc.ros.plan_bridge)
            planner += ['-r', 'plan:=plan_out']
            kids.start('bridge_encode', ['plan-bridge', 'encode', '--encoding',
                                         self.spec['plan_encoding'], '--link-qos',
                                         self.spec.get('plan_link_qos', 'best_effort')],
                       prefix=ns, env=penv)
            kids.start('bridge_decode', ['plan-bridge', 'decode'])
        kids.start('planner', planner, prefix=ns, env=penv)
        kids.start('plan_probe', ['bench', 'network', 'probe', '--out', str(self.probe_file),
                                  '--topic', 'plan_out' if self.bridge else 'plan'],
                   nice=10, prefix=ns, env=penv)

    def watch(self, mon) -> None:
        """Plans (seq, arrival, plan_start, bytes) and track commands on the robot side."""
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import Float64MultiArray

        from slq_mpc.ros.qos import PLAN_QOS
        rec = self.rec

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
        mon.node.create_subscription(Float64MultiArray, 'plan', on_plan, PLAN_QOS, raw=True)
        mon.node.create_subscription(Float64MultiArray, 'track_controller/commands', on_cmd,
                                     10)

    def ready(self, mon, kids, timeout_s: float = 180.0, settle_s: float = 2.0) -> None:
        """Until the clock runs, the planner listens for goals and has a state, the
        controller commands and the plan readers are matched (controller, monitor and the
        planner host's probe; with the bridge: controller, monitor and the decoder)."""
        from slq_mpc.experiments.monitor import wait_ready

        def checks() -> dict:
            readers = (mon.count_subscribers('plan') >= 2
                       and mon.count_subscribers('plan_packed') >= 1) if self.bridge \
                else mon.count_subscribers('plan') >= 3
            return {
                'clock': bool(mon.log.truth_t), 'plan readers': readers,
                'planner subscribed to goals': mon.count_subscribers('goal_pose') >= 1,
                'controller': mon.count_publishers('track_controller/commands') >= 1,
                'planner state': 'planner' in mon.log.status
                and 'no state' not in mon.log.status['planner'],
            }

        wait_ready(mon, kids, checks, timeout_s, settle_s, 'waiting', 10.0)

    # ------------------------------------------------------------------ the motion
    def _schedule(self, t_since_goal: float) -> None:
        cond, part = self.cond, self.part
        if cond.partition_s <= 0.0:
            return
        if 't0' not in part and t_since_goal >= cond.partition_at_s:
            self.link.partition()
            part['t0'] = time.monotonic()
        elif 't0' in part and 't1' not in part and \
                time.monotonic() - part['t0'] >= cond.partition_s:
            self.link.heal()
            part['t1'] = time.monotonic()

    def drive(self, mon, kids, t_goal: float) -> tuple[str, float | None]:
        """Until settled (or reached, with ``stop_when_reached``), a death or the time
        limit; returns (status, sim time to within :data:`REACHED_M` of the goal)."""
        from slq_mpc.experiments.metrics import SettleWatch
        exp, log, goal = self.exp, mon.log, self.exp.waypoints[-1]
        watch, reach_t = SettleWatch(goal), None
        limit = min(exp.timeout_s, self.spec['max_duration_s'])
        while True:
            mon.spin(0.02)
            if kids.dead():
                return f'{kids.dead()[0]} died', reach_t
            t = mon.now()
            self._schedule(t - t_goal)
            if not log.truth_pose or t < t_goal:
                continue
            pose = np.array(log.truth_pose[-1])
            if reach_t is None and np.hypot(*(pose[:2] - goal[:2])) < REACHED_M:
                reach_t = t - t_goal
            healed = self.cond.partition_s <= 0.0 or 't1' in self.part
            if watch.update(t, pose) and healed:
                return 'settled', reach_t
            if self.spec.get('stop_when_reached') and reach_t is not None and healed and \
                    time.monotonic() - self.part.get('t1', 0.0) > 2.0:
                return 'reached', reach_t
            if t - t_goal > limit:
                return 'timeout', reach_t

    def run(self) -> dict:
        from slq_mpc.experiments.launcher import NodeProcesses, system_env
        from slq_mpc.experiments.monitor import SystemMonitor
        env = system_env(self.spec['domain_id'])
        env.update(discovery_env(self.spec['discovery'], self.link.planner.address))
        env.update(self.dds_env())
        os.environ.update(env)        # this process's monitor is on the robot host too
        with NodeProcesses(self.run_dir, env) as kids:
            self.start(kids)
            with SystemMonitor(self.spec['domain_id'], paths=False) as mon:
                self.watch(mon)
                self.ready(mon, kids)
                rss0 = {n: kids.rss_kib(n) for n in NODES}
                c0, w0 = self.link.counters(self.link.robot), time.monotonic()
                mon.send_goal(self.exp.waypoints)
                t_goal = mon.now()
                try:
                    status, reach_t = self.drive(mon, kids, t_goal)
                finally:
                    if 't0' in self.part and 't1' not in self.part:
                        self.link.heal()
                        self.part['t1'] = time.monotonic()
                c1, w1 = self.link.counters(self.link.robot), time.monotonic()
                rss1 = {n: kids.rss_kib(n) for n in NODES}
            codes = kids.stop()
        res = self.summary(mon.log, t_goal, w0, w1, c0, c1)
        res.update(status=status, reached_2cm_after_s=reach_t, rss_kib_before=rss0,
                   rss_kib_after=rss1, exit_codes=codes)
        return res

    # ------------------------------------------------------------------ summary
    def _sent(self) -> dict:
        sent = {}
        if self.probe_file.exists():
            for line in self.probe_file.read_text().splitlines():
                s, t = line.split()
                sent.setdefault(int(s), float(t))
        return sent

    def summary(self, log, t_goal: float, w_goal: float, w1: float, c0: dict,
                c1: dict) -> dict:
        from slq_mpc.experiments.demo import rates_hz
        from slq_mpc.experiments.metrics import summarize
        exp, rec, spec = self.exp, self.rec, self.spec
        sent = self._sent()
        plans = [p for p in rec['plans'] if p[1] >= w_goal]
        bt, bp, tw = np.array(log.truth_t), np.array(log.truth_pose), np.array(log.truth_wall)
        et, ee = np.array(log.ee_t), np.array(log.ee)
        kb, ke = bt >= t_goal, et >= t_goal
        m = summarize(exp.waypoints[-1], bt[kb], bp[kb], et[ke], ee[ke], exp.ee_hold)

        def to_sim(w):
            # sim time of a wall time: interpolated between the ground-truth samples (their
            # stamps against their arrival here); the controller's timeouts count sim time
            return np.interp(w, tw, bt) if len(tw) > 1 else np.asarray(w, float)
        rates = rates_hz([p[1] for p in plans])
        dt = max(w1 - w_goal, 1e-9)
        ct, cz = np.array(rec['cmd_t']), np.array(rec['cmd_zero'], bool)
        keep = (ct >= w_goal) & (ct <= w1)
        zeros = nm.zero_intervals(ct[keep], cz[keep]) if keep.any() else []
        sent_after = {s for s, t in sent.items() if t >= w_goal}
        out = {
            'condition': self.cond.name, 'impairment': asdict(self.cond.impairment),
            'partition_at_s': self.cond.partition_at_s, 'partition_s': self.cond.partition_s,
            'seed': exp.seed, 'description': exp.description, **m.as_dict(),
            'real_time_factor': (float(bt[-1] - bt[0]) / float(tw[-1] - tw[0])
                                 if len(tw) > 1 else None),
            'replans_received': len(plans), 'plans_published': len(sent_after),
            'plans_not_received': len(sent_after - {p[0] for p in plans}),
            'replan_hz_median': float(np.median(rates)) if rates.size else 0.0,
            'replan_hz_p5': float(np.percentile(rates, 5)) if rates.size else 0.0,
            'plan_latency_ms': nm.percentiles(nm.plan_latencies_ms(
                sent, [(p[0], p[1]) for p in plans])),
            'plan_age_ms': nm.percentiles([1e3 * (float(to_sim(w)) - s)
                                           for _, w, s, _ in plans]),
            'plan_bytes': float(np.median([p[3] for p in plans])) if plans else 0.0,
            'plan_kBps_per_reader': sum(p[3] for p in plans) / 1e3 / dt,
            'plan_encoding': spec.get('plan_encoding', 'direct'),
            'plan_link_qos': (spec.get('plan_link_qos', 'best_effort') if self.bridge
                              else 'reliable'),
            'packed_plan_bytes': packed_bytes(rec['raw'], spec.get('plan_encoding', 'direct')),
            'plan_readers_across_link': 1 if self.bridge else 2,
            'dds_max_message': spec.get('dds_max_message'),
            'link': link_rates(c0, c1, dt),
            'zero_command_s': float(sum(b - a for a, b in zeros)),
            'zero_command_intervals': len(zeros),
            'longest_zero_command_s': max((b - a for a, b in zeros), default=0.0),
            'safety': nm.safety_from_log((self.run_dir / 'controller.log').read_text(
                errors='replace')),
        }
        if 't0' in self.part:
            p0, p1 = self.part['t0'], self.part['t1']
            wall = nm.partition_response(ct, cz, p0, p1)
            sim = nm.partition_response(to_sim(ct), cz, float(to_sim(p0)), float(to_sim(p1)))
            out['partition'] = dict(sim, **{f'{k}_wall': v for k, v in wall.items()},
                                    wall_s=p1 - p0, sim_s=float(to_sim(p1) - to_sim(p0)),
                                    plan_timeout_s=plan_timeout_s())
        return out


def link_rates(c0: dict, c1: dict, dt: float) -> dict:
    """kB/s and packets/s both ways from the robot end's counters at two times."""
    return {'planner_to_robot_kBps': (c1['rx_bytes'] - c0['rx_bytes']) / 1e3 / dt,
            'robot_to_planner_kBps': (c1['tx_bytes'] - c0['tx_bytes']) / 1e3 / dt,
            'planner_to_robot_pps': (c1['rx_packets'] - c0['rx_packets']) / dt,
            'robot_to_planner_pps': (c1['tx_packets'] - c0['tx_packets']) / dt,
            'seconds': dt}


def packed_bytes(raw: bytes | None, encoding: str) -> int | None:
    """Size [bytes] of the plan ``raw`` (a serialised plan message) packed as ``encoding``
    by slq_mpc.ros.plan_bridge (None without the bridge)."""
    if raw is None or encoding == 'direct':
        return None
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    from slq_mpc.ros.plan_bridge import pack_plan
    from slq_mpc.ros.plan_message import plan_from_msg
    pm = plan_from_msg(deserialize_message(raw, Float64MultiArray))
    return len(pack_plan(pm.policy, pm.seq, encoding))


def plan_timeout_s() -> float:
    """The controller's ``plan_timeout_s`` as the nodes load it (config/slq_mpc.yaml)."""
    import yaml

    from slq_mpc.config import config_path
    try:
        doc = yaml.safe_load(Path(config_path('slq_mpc')).read_text())
        return float(doc['controller']['ros__parameters']['plan_timeout_s'])
    except (OSError, KeyError, TypeError, ValueError):
        from slq_mpc.mpc.control import ControllerSettings
        return float(ControllerSettings().plan_timeout_s)


def run_main(argv: list[str]) -> int:
    """``slq-mpc bench network inner SPEC.json``: the run, its result to
    ``<run_dir>/result.json``."""
    spec = json.loads(Path(argv[0]).read_text())
    try:
        res = TwoHostRun(spec).run()
    except Exception as exc:  # noqa: BLE001 - reported in the JSON, the series goes on
        res = {'condition': spec['condition'], 'error': f'{type(exc).__name__}: {exc}'}
    Path(spec['run_dir'], 'result.json').write_text(json.dumps(res, indent=2))
    return 0 if 'error' not in res else 1


def probe_main(argv: list[str]) -> int:
    """``slq-mpc bench network probe --out FILE [--topic plan]``: on the planner host, one
    line ``seq monotonic`` per plan as it arrives there (read raw, seq decoded)."""
    ap = argparse.ArgumentParser(prog='slq-mpc bench network probe')
    ap.add_argument('--out', type=Path, required=True)
    ap.add_argument('--topic', default='plan')
    args, _ = ap.parse_known_args(argv)
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    from slq_mpc.ros.observer import GraphObserver
    from slq_mpc.ros.qos import PLAN_QOS
    graph = GraphObserver('slq_mpc_plan_probe')
    out = open(args.out, 'w', buffering=1)

    def on_plan(data: bytes) -> None:
        t = time.monotonic()
        m = deserialize_message(data, Float64MultiArray)
        out.write(f'{int(m.data[m.layout.dim[4].stride])} {t:.6f}\n')
    graph.node.create_subscription(Float64MultiArray, args.topic, on_plan, PLAN_QOS,
                                   raw=True)

    def _term(*_):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, _term)
    try:
        while graph.ok():
            graph.spin(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        out.close()
        graph.close()
    return 0
