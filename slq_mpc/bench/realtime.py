"""``slq-mpc bench realtime``: the running system's real-time contract, measured.

``slq-mpc bench realtime [--runs 3] [--seed 0] [--series idle,busy] [--json PATH]
[--markdown PATH]``

Runs the five processes of the demo (simulator in real time, controller, planner, bag
recorder and this process's monitor) on experiment B for ``--runs`` seeds, once per series:
``idle`` (nothing else running) and ``busy`` (one extra busy process per core beside them).
For every run, from the moment the goal is sent until the run ends:

* CPU per process [% of one core] (``/proc/<pid>/stat`` user + system time; the monitor from
  ``os.times``) and their sum;
* the controller's tick lateness against its 250 Hz schedule (p50, p99, max [ms], ticks
  late by more than 1 and 10 ms), from its diagnostics after a ``~/reset_statistics`` call
  at the goal, and the plan age when a plan was used (p50, p99 [ms]);
* the fraction of 4 ms control steps during which the simulator received a fresh track
  command (its ``control_steps`` / ``fresh_steps`` counters);
* the replanning rate in the loop (median, p5 [Hz]) from the arrival times of the planned
  paths.

The baseline in the same run is the planner alone: ``bench replan``'s warm-started replan
rate on this machine, measured first. The targets (``TARGETS``) are checked per series.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from std_srvs.srv import Trigger

from slq_mpc.bench import replan
from slq_mpc.bench.common import command_settings, write_json
from slq_mpc.bench.profile import ProcessProfiles, py_spy
from slq_mpc.bench.report_realtime import render_realtime, rt_ms as _ms, rt_pct as _pct
from slq_mpc.bench.results import json_help, json_path
from slq_mpc.env import apply_ros_env_defaults
from slq_mpc.experiments import demo
from slq_mpc.experiments.scenarios import experiment

TARGETS = {'lateness_p99_ms': 1.0, 'lateness_max_ms': 10.0, 'fresh_command_fraction': 0.99,
           'replan_hz_median': 100.0, 'replan_p5_over_median': 0.5,
           'cpu_total_percent_of_one_core': 150.0}
SERIES = ('idle', 'busy')
PROCESSES = ('simulator', 'controller', 'planner', 'recorder', 'monitor')
CLK_TCK = os.sysconf('SC_CLK_TCK')
RESET_SERVICE = 'controller/reset_statistics'


def process_cpu_s(pid: int) -> float | None:
    """User + system CPU time [s] of process ``pid`` (None once it has gone)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def own_cpu_s() -> float:
    t = os.times()
    return t.user + t.system


class RealtimeProbe:
    """Measures one run between :meth:`started` (goal sent) and :meth:`finished`; with
    ``profile_s``, also py-spy profiles of the node processes over that wall time."""

    def __init__(self, profile_s: float | None = None, profile_dir: Path | None = None):
        self._cpu0: dict = {}
        self._out: dict = {}
        self._profile = (profile_s, profile_dir)
        self._profiles: ProcessProfiles | None = None

    def started(self, kids, mon) -> None:
        self._out['statistics_reset'] = _reset_statistics(mon)
        if self._profile[0]:
            pids = {n: kids.pid(n) for n in PROCESSES if n in kids.names}
            self._profiles = ProcessProfiles(pids, self._profile[0], self._profile[1])
        self._wall0 = time.monotonic()
        self._cpu0 = self._cpu(kids)
        self._sim0 = _sim_counters(mon.log)
        self._paths0 = len(mon.log.path_wall)

    def finished(self, kids, mon) -> None:
        wall = time.monotonic() - self._wall0
        cpu1 = self._cpu(kids)
        mon.spin(1.5)       # the controller's and the simulator's next 1 Hz reports
        sim1 = _sim_counters(mon.log)
        cpu = {n: 100.0 * (cpu1[n] - self._cpu0[n]) / wall for n in PROCESSES
               if cpu1.get(n) is not None and self._cpu0.get(n) is not None}
        steps = sim1[0] - self._sim0[0]
        rates = demo.rates_hz(mon.log.path_wall[self._paths0:])
        self._out.update(
            wall_s=wall, cpu_percent=cpu, cpu_total_percent=float(sum(cpu.values())),
            control_steps=steps,
            fresh_command_fraction=(sim1[1] - self._sim0[1]) / steps if steps > 0 else None,
            replan_hz_median=float(np.median(rates)) if rates.size else 0.0,
            replan_hz_p5=float(np.percentile(rates, 5)) if rates.size else 0.0,
            controller=demo.controller_timing(mon.log))
        if self._profiles is not None:
            self._out['profile'] = self._profiles.collect()

    def result(self) -> dict:
        return dict(self._out)

    @staticmethod
    def _cpu(kids) -> dict:
        out = {n: process_cpu_s(kids.pid(n)) for n in PROCESSES if n in kids.names}
        out['monitor'] = own_cpu_s()
        return out


def _sim_counters(log) -> tuple[int, int]:
    kv = log.diagnostics.get('simulator', {})
    return int(kv.get('control_steps', 0)), int(kv.get('fresh_steps', 0))


def _reset_statistics(mon) -> bool:
    """Call the controller's ``~/reset_statistics``; whether it answered with success."""
    res = mon.call_service(Trigger, RESET_SERVICE, Trigger.Request(), timeout_s=5.0)
    return bool(res is not None and res.success)


def parse_node_params(items: list[str]) -> dict:
    """``['simulator.realtime_priority=70', ...]`` -> ``{'simulator': {...}}`` (values as
    YAML scalars); ValueError naming a malformed item."""
    out: dict = {}
    for item in items:
        key, eq, value = item.partition('=')
        node, dot, param = key.partition('.')
        if not (eq and dot and param) or node not in ('simulator', 'controller', 'planner'):
            raise ValueError(f'--set {item!r}: expected NODE.PARAM=VALUE with NODE one of '
                             'simulator, controller, planner')
        out.setdefault(node, {})[param] = yaml.safe_load(value)
    return out


def busy_processes(n: int) -> list[subprocess.Popen]:
    """``n`` processes spinning on the CPU (normal priority) until killed."""
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(n)]


def run_series(name: str, seeds: list[int], out: Path, domain_id: int,
               node_params: dict | None = None) -> dict:
    """The runs of one series (``idle`` or ``busy``) and their aggregate; ``node_params``
    ({node: {parameter: value}}) on top of the demo's."""
    hogs = busy_processes(os.cpu_count() or 1) if name == 'busy' else []
    runs = []
    try:
        for seed in seeds:
            exp = experiment('B', seed)
            print(f'== {name}: experiment B, seed {seed} ==', flush=True)
            probe = RealtimeProbe()
            row = demo.run_once(exp, out / f'{name}_B_seed{seed}', 1.0, domain_id,
                                probe=probe, node_params=node_params)
            runs.append(_run_row(row))
            _print_run(runs[-1])
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    return {'series': name, 'busy_processes': len(hogs), 'runs': runs,
            'aggregate': aggregate(runs)}


def _run_row(row: dict) -> dict:
    p = row['probe']
    c = p.get('controller', {})
    keep = ('seed', 'status', 'final_position_error_m', 'final_heading_error_rad',
            'ee_minmax_mm', 'replans')
    return dict({k: row[k] for k in keep},
                statistics_reset=p['statistics_reset'], wall_s=p['wall_s'],
                cpu_percent=p['cpu_percent'], cpu_total_percent=p['cpu_total_percent'],
                lateness_p50_ms=c.get('lateness_p50_ms'), lateness_p99_ms=c.get('lateness_p99_ms'),
                lateness_max_ms=c.get('lateness_max_ms'), ticks=c.get('ticks'),
                ticks_late_over_1ms=c.get('ticks_late_over_1ms'),
                ticks_late_over_10ms=c.get('ticks_late_over_10ms'),
                plan_age_p50_ms=c.get('plan_age_p50_ms'), plan_age_p99_ms=c.get('plan_age_p99_ms'),
                fresh_command_fraction=p['fresh_command_fraction'],
                control_steps=p['control_steps'],
                replan_hz_median=p['replan_hz_median'], replan_hz_p5=p['replan_hz_p5'])


def _worst(runs: list[dict], key: str, fn=max):
    vals = [r[key] for r in runs if r.get(key) is not None]
    return fn(vals) if vals else None


def aggregate(runs: list[dict]) -> dict:
    """Worst case over the runs (the lowest rates and fractions, the highest latencies and
    CPU) and the CPU per process averaged over the runs."""
    cpu = {n: float(np.mean([r['cpu_percent'][n] for r in runs if n in r['cpu_percent']]))
           for n in PROCESSES if any(n in r['cpu_percent'] for r in runs)}
    return dict(runs=len(runs), all_settled=all(r['status'] == 'settled' for r in runs),
                lateness_p50_ms_max=_worst(runs, 'lateness_p50_ms'),
                lateness_p99_ms_max=_worst(runs, 'lateness_p99_ms'),
                lateness_max_ms=_worst(runs, 'lateness_max_ms'),
                plan_age_p99_ms_max=_worst(runs, 'plan_age_p99_ms'),
                fresh_command_fraction_min=_worst(runs, 'fresh_command_fraction', min),
                replan_hz_median_min=_worst(runs, 'replan_hz_median', min),
                replan_hz_p5_min=_worst(runs, 'replan_hz_p5', min),
                cpu_percent_mean=cpu, cpu_total_percent_max=_worst(runs, 'cpu_total_percent'))


def check_targets(agg: dict, solo_hz: float) -> dict:
    """Each target: the measured worst case, the bound and whether it is met. The replanning
    bound is 100 Hz or the planner's solo rate where that is lower."""
    replan_bound = min(TARGETS['replan_hz_median'], solo_hz)
    med, p5 = agg['replan_hz_median_min'], agg['replan_hz_p5_min']

    def row(value, bound, below: bool):
        met = value is not None and (value < bound if below else value >= bound)
        return {'value': value, 'bound': bound, 'met': bool(met)}

    return {
        'lateness_p99_ms': row(agg['lateness_p99_ms_max'], TARGETS['lateness_p99_ms'], True),
        'lateness_max_ms': row(agg['lateness_max_ms'], TARGETS['lateness_max_ms'], True),
        'fresh_command_fraction': row(agg['fresh_command_fraction_min'],
                                      TARGETS['fresh_command_fraction'], False),
        'replan_hz_median': row(med, replan_bound, False),
        'replan_hz_p5': row(p5, TARGETS['replan_p5_over_median'] * (med or 0.0), False),
        'cpu_total_percent': row(agg['cpu_total_percent_max'],
                                 TARGETS['cpu_total_percent_of_one_core'], True),
    }


def _print_run(r: dict) -> None:
    print(f'  {r["status"]}: lateness p50/p99/max {_ms(r["lateness_p50_ms"])}/'
          f'{_ms(r["lateness_p99_ms"])}/{_ms(r["lateness_max_ms"])} ms, fresh commands '
          f'{_pct(r["fresh_command_fraction"])}, replan {r["replan_hz_median"]:.0f} Hz median '
          f'/ {r["replan_hz_p5"]:.0f} Hz p5, CPU '
          + ', '.join(f'{n} {v:.0f} %' for n, v in r['cpu_percent'].items())
          + f' (sum {r["cpu_total_percent"]:.0f} %)', flush=True)


def profile_run(seed: int, out: Path, domain_id: int, profile_s: float,
                node_params: dict | None = None) -> dict:
    """One more run of B with py-spy on every node (not part of the timing series: the
    sampler takes CPU of its own); the profiles and the run's CPU shares."""
    print(f'== profile: experiment B, seed {seed}, {profile_s:g} s of py-spy ==', flush=True)
    probe = RealtimeProbe(profile_s, out / 'profiles')
    row = demo.run_once(experiment('B', seed), out / f'profile_B_seed{seed}', 1.0, domain_id,
                        probe=probe, node_params=node_params)
    p = row['probe']
    return {'seed': seed, 'duration_s': profile_s, 'cpu_percent': p['cpu_percent'],
            'processes': p.get('profile', {})}


def run(runs: int = 3, seed: int = 0, series=SERIES, out: Path | None = None,
        domain_id: int = 0, solo_replans: int = 300, profile_s: float | None = None,
        node_params: dict | None = None) -> dict:
    """The solo baseline, then each series, then the profile run when ``profile_s``;
    returns the result dict."""
    out = Path(out or tempfile.mkdtemp(prefix='slq_realtime_'))
    print(f'planner alone: {solo_replans} warm-started replans', flush=True)
    solo = replan.run(solo_replans)
    print(f'  {solo["replan_rate_hz_median"]:.0f} Hz median', flush=True)
    seeds = list(range(seed, seed + runs))
    result = {'experiment': 'B', 'seeds': seeds, 'targets': TARGETS, 'solo_replan': solo,
              'node_params': node_params or {}, 'series': []}
    for name in series:
        s = run_series(name, seeds, out, domain_id, node_params)
        s['targets'] = check_targets(s['aggregate'], solo['replan_rate_hz_median'])
        result['series'].append(s)
    if profile_s:
        result['profile'] = profile_run(seed, out, domain_id, profile_s, node_params)
    return result


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog='slq-mpc bench realtime', description=__doc__)
    ap.add_argument('--json', type=Path, default=None, help=json_help('realtime'))
    ap.add_argument('--markdown', type=Path, default=None,
                    help='also write the Markdown tables there (they are printed anyway)')
    ap.add_argument('--runs', type=int, default=3)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--series', default=','.join(SERIES),
                    help='comma-separated: idle (nothing else running), busy (one busy '
                    'process per core beside the nodes)')
    ap.add_argument('--out', type=Path, default=None, help='run directories (logs, bags)')
    ap.add_argument('--profile-s', type=float, default=None, metavar='S',
                    help='also one profiled run: py-spy on every node for S s of wall time '
                    "(needs the profile extra: pip install -e '.[profile]')")
    ap.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                    help='a node parameter on top of the demo\'s, e.g. '
                    'simulator.realtime_priority=70 (repeatable)')
    ap.add_argument('--domain-id', type=int,
                    default=int(os.environ.get('ROS_DOMAIN_ID', '0') or 0))
    args = ap.parse_args(argv)
    series = [s for s in args.series.split(',') if s]
    bad = [s for s in series if s not in SERIES]
    if bad:
        ap.error(f'unknown series {bad[0]!r}; choose from {", ".join(SERIES)}')
    if args.profile_s and py_spy() is None:
        ap.error("--profile-s needs py-spy: pip install -e '.[profile]'")
    apply_ros_env_defaults()
    demo.prebuild()
    try:
        node_params = parse_node_params(args.set)
    except ValueError as exc:
        ap.error(str(exc))
    result = run(args.runs, args.seed, series, args.out, args.domain_id,
                 profile_s=args.profile_s, node_params=node_params)
    path = json_path(args.json, 'realtime')
    write_json(path, result, command_settings(args, ('receding_horizon',)))
    md = '\n'.join(render_realtime(result)) + '\n'
    if args.markdown is not None:
        args.markdown.write_text(md)
    print('\n' + md)
    return 0 if all(t['met'] for s in result['series'] for t in s['targets'].values()) else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
