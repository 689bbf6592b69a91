"""``slq-mpc bench network``: experiment B with the planner on a second host, over a real
network stack with delay, loss and a partition (docs/two_hosts.md).

``slq-mpc bench network --discovery subnet|static [--conditions none delay10 ...] [--json PATH]``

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
required: loopback stays the default everywhere else. Writes the series' JSON (default
docs/results/network.json, with a ``table`` entry that ``slq-mpc report`` publishes) and,
under ``--out``, ``network.md`` and ``<cond>/<cond>.json`` / ``<cond>.md`` per condition.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

from slq_mpc.experiments.netns import (BACKENDS, DISCOVERY_MODES, TwoHosts,
                                       unavailable_reason)
from slq_mpc.experiments.packet_watch import PacketWatch
from slq_mpc.bench.results import json_help, json_path
from slq_mpc.experiments.network_metrics import markdown, table
from slq_mpc.experiments.two_hosts import CONDITIONS, REACHED_M, Condition


# ----------------------------------------------------------------------------- series
#: what a two-host run should show (measured against, never asserted by the benchmark)
TARGETS = {'final_position_error_m': 0.01,        # the demo's target (README "Results")
           'ee_minmax_mm': 20.0,                   # the demo's end-effector target
           'partition_zero_after_s': 'plan_timeout_s (1.0 s)',
           'eth0_dds_packets': 0}


def _spec(cond: Condition, link: TwoHosts, args, run_dir: Path) -> dict:
    return {'condition': cond.name, 'impairment': asdict(cond.impairment),
            'partition_at_s': cond.partition_at_s, 'partition_s': cond.partition_s,
            'tag': link.tag, 'backend': link.backend, 'link_dir': str(link.work_dir),
            'run_dir': str(run_dir), 'seed': args.seed, 'domain_id': args.domain_id,
            'discovery': args.discovery, 'max_duration_s': args.max_duration,
            'planner_params': _planner_params(args.planner_param),
            'stop_when_reached': args.stop_when_reached, 'plan_encoding': args.plan_encoding,
            'plan_link_qos': args.plan_link_qos, 'dds_max_message': args.dds_max_message}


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
            t0, load_c = time.monotonic(), os.getloadavg()[0]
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
            res['load_average'] = [load_c, os.getloadavg()[0]]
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


def collect(args) -> dict:
    """The series from the per-condition results already in ``args.out``
    (``--summarize-only``: rewrite the JSON and Markdown without running)."""
    results = []
    for name in args.conditions:
        path = args.out / name / f'{name}.json'
        results.append(json.loads(path.read_text()) if path.exists() else
                       {'condition': name, 'error': f'no result in {path}'})
    loads = [c['load_average'] for c in results if 'load_average' in c]
    specs = [args.out / n / 'spec.json' for n in args.conditions]
    backend = next((json.loads(p.read_text())['backend'] for p in specs if p.exists()),
                   args.backend)
    return {'conditions': results, 'backend': backend, 'discovery': args.discovery,
            'summarized_from': str(args.out),
            'load': ('load average per condition ' + ', '.join(
                f'{a:.1f}-{b:.1f}' for a, b in loads) + f' ({os.cpu_count()} cores)')}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='slq-mpc bench network',
                                 description=__doc__.splitlines()[0])
    ap.add_argument('--discovery', choices=DISCOVERY_MODES, required=True,
                    help='DDS discovery of the namespaced processes: subnet '
                    '(ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET) or static (ROS_STATIC_PEERS)')
    ap.add_argument('--conditions', nargs='+', choices=list(CONDITIONS),
                    default=list(CONDITIONS))
    ap.add_argument('--json', type=Path, default=None, help=json_help('network'))
    ap.add_argument('--out', type=Path, default=None, help='run directories (logs, '
                    'per-condition JSON and Markdown; default: out/network)')
    ap.add_argument('--domain-id', type=int, default=77, help='ROS_DOMAIN_ID, also the '
                    'namespaces\' tag and subnet 10.ID.0.0/24')
    ap.add_argument('--backend', choices=BACKENDS, default='auto',
                    help='link: veth + tc netem, tun + user-space emulator, auto')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--max-duration', type=float, default=120.0,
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
    ap.add_argument('--plan-link-qos', choices=('best_effort', 'reliable'),
                    default='best_effort', help='QoS of the packed plan on the link '
                    '(with --plan-encoding float64 / float32)')
    ap.add_argument('--dds-max-message', type=int, default=None, metavar='BYTES',
                    help='Fast DDS UDP datagrams of at most BYTES (e.g. 1400: RTPS fragments '
                    'instead of IP fragments) for the namespaced processes')
    ap.add_argument('--summarize-only', action='store_true',
                    help='write the JSON and Markdown from the per-condition results already '
                    'in the run directories, without running')
    ap.add_argument('--interface', default='eth0', help='host interface watched for DDS')
    ap.add_argument('--nice', type=int, default=5, help='niceness of the runs')
    return ap


def main(argv: list[str]) -> int:
    if argv and argv[0] in ('inner', 'probe'):
        from slq_mpc.experiments import two_hosts
        return (two_hosts.run_main if argv[0] == 'inner' else two_hosts.probe_main)(argv[1:])
    args = _parser().parse_args(argv)
    reason = None if args.summarize_only else unavailable_reason()
    if reason:
        print(f'slq-mpc bench network: {reason}', file=sys.stderr)
        return 2
    args.json = json_path(args.json, 'network')
    args.out = args.out or Path('out') / 'network'
    from slq_mpc.bench.common import write_json
    if args.summarize_only:
        result = collect(args)
    else:
        from slq_mpc.mpc.planning import Planner
        t0 = time.perf_counter()
        Planner.from_config()     # compile the problem once, before the nodes start
        print(f'planner problem ready ({time.perf_counter() - t0:.1f} s)', flush=True)
        result = run_series(args)
    settings = {'options': {k: (str(v) if isinstance(v, Path) else v)
                            for k, v in vars(args).items()},
                'conditions': {n: asdict(CONDITIONS[n]) for n in args.conditions}}
    result['targets'] = TARGETS
    result['table'] = table(result)
    write_json(args.json, result, settings)
    md = markdown(result)
    (args.out / 'network.md').write_text(md)
    for c in result['conditions']:
        (args.out / f'{c["condition"]}.md').write_text(markdown(dict(result, conditions=[c])))
    print(md)
    ok = all(c.get('status') in ('settled', 'reached') and c.get('eth0_dds_packets') == 0
             for c in result['conditions'])
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
