"""``slq-mpc soak``: a long closed-loop run of the real nodes with repeated goals.

``slq-mpc soak [--sim-minutes 30] [--rtf 5.25] [--sync realtime|lockstep]
[--goal-period-s 30] [--warmup-s 120] [--domain 97] [--out DIR] [--json PATH]``

Starts the simulator (``real_time_factor`` = ``--rtf``), the planner and the controller as
separate processes (:mod:`slq_mpc.experiments.launcher`), sends a new goal every
``--goal-period-s`` of simulated time (a fixed cycle of nearby poses; a goal counts as
reached when the base comes within ``GOAL_REACHED_M`` of it before the next one), and
samples every
``--sample-s`` of wall time:

* the resident set size (``VmRSS``) of each node process;
* the controller's /diagnostics (tick lateness against its schedule: ``lateness_p99_ms``,
  ``lateness_max_ms``, ``ticks_late_over_10ms``) and the planner's (``solves``,
  ``overruns``, ``rejected_solves``, ``solve_time_ms``);
* the simulator's count of track commands and of gaps > 2 control periods of simulated time
  between them (a missed controller deadline as the robot sees it).

Memory growth is measured after the warm-up: ``(mean of the last 10 % of samples) /
(mean of the first 10 %) - 1`` per process. The summary (JSON) also has the achieved real
time factor (simulated time over the wall time between the first and the last ground-truth
message; the node start-up before that is ``startup_s``), node deaths and the number of goals
reached. With ``--sync lockstep`` the nodes wait for each other and the simulation runs as
fast as the machine allows (``--rtf`` is then not used). Exit code 0 when every node
survived, every goal whose period ended was reached and each growth is below
``--max-growth``.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from slq_mpc.bench.results import json_help, json_path
from slq_mpc.experiments.launcher import NodeProcesses, node_command, system_env
from slq_mpc.experiments.monitor import SystemMonitor
from slq_mpc.ros.controller_node import ControllerNodeSettings
from slq_mpc.ros.node_main import EXECUTORS

GOALS = ((0.6, 0.0, 0.0), (0.6, 0.4, 0.5), (0.0, 0.4, 0.0), (0.0, 0.0, 0.0))
NODES = ('simulator', 'planner', 'controller')
GOAL_REACHED_M = 0.01
SYNC_MODES = ('realtime', 'lockstep')


@dataclass(frozen=True)
class SoakSettings:
    """The soak's options (``slq-mpc soak --help``)."""

    sim_minutes: float = 30.0
    rtf: float = 5.25
    goal_period_s: float = 30.0
    warmup_s: float = 120.0
    domain: int = 97
    sample_s: float = 2.0
    planner_rate_hz: float = 20.0
    physics_rate_hz: float = 500.0
    joint_state_rate_hz: float = 125.0
    ground_truth_rate_hz: float = 10.0
    pose_rate_hz: float = 20.0
    controller_executor: str = 'events'
    simulator_executor: str = 'events'
    max_catch_up_s: float = 1.0
    sync: str = 'realtime'


def growth(samples: list[float]) -> float:
    """Relative growth: mean of the last 10 % over the mean of the first 10 %, minus 1."""
    if len(samples) < 4:
        return math.nan
    k = max(1, len(samples) // 10)
    return float(np.mean(samples[-k:]) / np.mean(samples[:k]) - 1.0)


def _commands(s: SoakSettings, control_hz: float) -> dict[str, list[str]]:
    sim = {'real_time_factor': s.rtf, 'ground_truth_rate_hz': s.ground_truth_rate_hz,
           'pose_rate_hz': s.pose_rate_hz, 'physics_rate_hz': s.physics_rate_hz,
           'clock_rate_hz': float(min(s.physics_rate_hz, control_hz)),
           'command_rate_hz': control_hz, 'joint_state_rate_hz': s.joint_state_rate_hz,
           'executor': s.simulator_executor, 'max_catch_up_s': s.max_catch_up_s,
           'sync.mode': s.sync}
    return {'simulator': node_command('simulator', sim),
            'planner': node_command('planner', {'replan_rate_hz': s.planner_rate_hz,
                                                'sync.mode': s.sync}),
            'controller': node_command('controller', {'executor': s.controller_executor,
                                                      'sync.mode': s.sync})}


@dataclass
class _Progress:
    goals_sent: int = 0
    goals_reached: int = 0
    goal: tuple | None = None
    reached_this: bool = False
    results: list = field(default_factory=list)     # reached? per goal whose period ended
    next_goal_t: float = 5.0
    t_sim0: float | None = None
    wall_sim0: float | None = None
    rss: dict = field(default_factory=lambda: {n: [] for n in NODES})
    rss_all: dict = field(default_factory=lambda: {n: [] for n in NODES})
    deaths: dict = field(default_factory=dict)


def _step_goals(mon: SystemMonitor, pr: _Progress, s: SoakSettings, t: float) -> None:
    if t >= pr.next_goal_t and mon.goal_listeners() > 0:
        if pr.goal is not None:
            pr.results.append(pr.reached_this)
        pr.goal = GOALS[pr.goals_sent % len(GOALS)]
        mon.send_goal(np.array([pr.goal]))
        pr.goals_sent += 1
        pr.reached_this = False
        pr.next_goal_t = t + s.goal_period_s
    if pr.goal is not None and mon.log.truth_pose and not pr.reached_this:
        x, y, _ = mon.log.truth_pose[-1]
        if math.hypot(x - pr.goal[0], y - pr.goal[1]) < GOAL_REACHED_M:
            pr.goals_reached += 1
            pr.reached_this = True


def _sample(kids: NodeProcesses, pr: _Progress, s: SoakSettings, t: float, progress) -> None:
    for n in NODES:
        r = kids.rss_kib(n)
        if r is not None:
            pr.rss_all[n].append((t, r))
            if t >= s.warmup_s:
                pr.rss[n].append(r)
    if len(pr.rss['planner']) % 30 == 1:
        rate = (t - pr.t_sim0) / max(1e-9, time.monotonic() - pr.wall_sim0)
        progress(f'soak: sim {t:7.1f} s, rtf {rate:.2f}, RSS '
                 + ', '.join(f'{n} {pr.rss_all[n][-1][1] / 1024:.0f} MiB'
                             for n in NODES if pr.rss_all[n])
                 + f', goals {pr.goals_reached}/{pr.goals_sent}')


def _loop(mon: SystemMonitor, kids: NodeProcesses, pr: _Progress, s: SoakSettings,
          progress) -> None:
    wall0 = time.monotonic()
    next_sample, t_end = wall0, None
    while True:
        mon.spin(0.02)
        for n in kids.dead():
            if n not in pr.deaths:
                pr.deaths[n] = kids.returncode(n)
                progress(f'soak: {n} died with exit code {pr.deaths[n]}')
        if pr.deaths:
            return
        if not mon.log.truth_t:
            if time.monotonic() - wall0 > 120.0:
                raise RuntimeError('no ground truth from the simulator within 120 s')
            continue
        t = mon.now()
        if pr.t_sim0 is None:
            pr.t_sim0, pr.wall_sim0 = t, mon.log.truth_wall[-1]
            t_end = t + 60.0 * s.sim_minutes
        _step_goals(mon, pr, s, t)
        if time.monotonic() >= next_sample:
            next_sample = time.monotonic() + s.sample_s
            _sample(kids, pr, s, t, progress)
        if t >= t_end:
            return


def run(s: SoakSettings = SoakSettings(), out: Path | None = None, progress=print) -> dict:
    """Run the soak; return the summary dict (see the module docstring)."""
    control_hz = ControllerNodeSettings().control_rate_hz
    out = Path(out or tempfile.mkdtemp(prefix='slq_soak_'))
    pr = _Progress()
    wall0 = time.monotonic()
    with NodeProcesses(out, system_env(s.domain)) as kids:
        for name, args in _commands(s, control_hz).items():
            kids.start(name, args)
        with SystemMonitor(s.domain, ee=False, paths=False, name='soak_monitor') as mon:
            try:
                _loop(mon, kids, pr, s, progress)
            finally:
                wall = time.monotonic() - wall0
                codes = kids.stop()
    summary = _summary(s, mon, pr, codes, wall, wall0, control_hz)
    summary['logs'] = str(out)
    (out / 'rss.json').write_text(json.dumps(pr.rss_all))
    return summary


def _summary(s: SoakSettings, mon: SystemMonitor, pr: _Progress, codes: dict, wall: float,
             wall0: float, control_hz: float) -> dict:
    log = mon.log
    t0 = pr.t_sim0 or 0.0
    t_last = mon.now()
    span_wall = (log.truth_wall[-1] - pr.wall_sim0) if pr.t_sim0 is not None else 0.0
    ctrl = log.diagnostics.get('controller', {})
    plan = log.diagnostics.get('planner', {})
    solve_ms = [float(kv['solve_time_ms']) for _, kv in log.reports.get('planner', [])
                if 'solve_time_ms' in kv]
    sim = log.diagnostics.get('simulator', {})
    return dict(
        settings=asdict(s), sim_minutes=(t_last - t0) / 60.0, wall_minutes=wall / 60.0,
        startup_s=(pr.wall_sim0 - wall0) if pr.t_sim0 is not None else None,
        real_time_factor_achieved=(t_last - t0) / max(1e-9, span_wall),
        real_time_factor_incl_startup=(t_last - t0) / max(1e-9, wall),
        deaths=pr.deaths, exit_codes=codes,
        rss_mib_first_last={n: [pr.rss[n][0] / 1024, pr.rss[n][-1] / 1024] if pr.rss[n]
                            else None for n in NODES},
        rss_growth={n: growth(pr.rss[n]) for n in NODES},
        rss_samples={n: len(pr.rss[n]) for n in NODES},
        goals_sent=pr.goals_sent, goals_reached=pr.goals_reached,
        goals_completed=len(pr.results), goals_missed=pr.results.count(False),
        track_commands_received=int(sim.get('track_commands', 0)),
        command_gaps_over_2_periods_sim=int(sim.get('command_gaps', 0)),
        max_command_gap_sim_s=float(sim.get('max_command_gap_s', 'nan')),
        track_commands_expected=int(control_hz * (t_last - t0)),
        controller_lateness_p99_ms=_float(ctrl.get('lateness_p99_ms')),
        controller_lateness_max_ms=_float(ctrl.get('lateness_max_ms')),
        controller_ticks=int(ctrl.get('ticks', 0)),
        controller_ticks_late_over_10ms=int(ctrl.get('ticks_late_over_10ms', 0)),
        planner_solves=int(plan.get('solves', 0)),
        planner_overruns=int(plan.get('overruns', 0)),
        planner_rejected_solves=int(plan.get('rejected_solves', 0)),
        planner_solve_ms_median=float(np.median(solve_ms)) if solve_ms else None,
        planner_solve_ms_max=max(solve_ms, default=None))


def _float(value) -> float | None:
    return None if value is None else float(value)


#: float options of ``slq-mpc soak`` in help order (defaults from :class:`SoakSettings`):
#: name -> help text (None: none)
FLOAT_OPTIONS = {
    'sim-minutes': None,
    'rtf': 'simulator real_time_factor (a ceiling: the simulator never runs faster, so 5.25 '
           'is asked for to show >= 5x)',
    'goal-period-s': '[s] sim time',
    'warmup-s': '[s] sim time',
    'sample-s': '[s] wall time',
    'planner-rate-hz': 'planner replan_rate_hz (a wall-clock cap: at --rtf 5, 20 Hz wall is '
                       '4 Hz of simulated time)',
    'physics-rate-hz': 'simulator physics rate [Hz] (/clock at min(this, the controller '
                       'rate))',
    'joint-state-rate-hz': 'simulator joint-state rate [Hz] (must divide the physics rate)',
    'ground-truth-rate-hz': 'simulator ground-truth rate [Hz] (for the goal checks only)',
    'pose-rate-hz': 'simulator fiducial pose rate [Hz]',
}


def _parser() -> argparse.ArgumentParser:
    d = SoakSettings()
    p = argparse.ArgumentParser(prog='slq-mpc soak', description=__doc__.splitlines()[0])
    for name, text in FLOAT_OPTIONS.items():
        p.add_argument(f'--{name}', type=float, default=getattr(d, name.replace('-', '_')),
                       help=text)
    p.add_argument('--controller-executor', choices=EXECUTORS, default=d.controller_executor)
    p.add_argument('--simulator-executor', choices=EXECUTORS, default=d.simulator_executor)
    p.add_argument('--max-catch-up-s', type=float, default=d.max_catch_up_s,
                   help='[s] wall: how far behind schedule the simulator still catches up '
                   '(throughput; the command gaps this causes are counted)')
    p.add_argument('--sync', choices=SYNC_MODES, default=d.sync,
                   help='realtime, or lockstep (the nodes wait for each other; as fast as the '
                   'machine allows)')
    p.add_argument('--domain', type=int, default=d.domain)
    p.add_argument('--max-growth', type=float, default=0.10)
    p.add_argument('--out', type=Path, default=None, help='directory for the node logs')
    p.add_argument('--json', type=Path, default=None, help=json_help('soak'))
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the soak from the command line; prints the summary and writes it as JSON (with
    a ``meta`` block) to ``--json`` or docs/results/soak.json."""
    from slq_mpc.bench.common import write_json
    a = _parser().parse_args(argv)
    s = SoakSettings(**{k: getattr(a, k) for k in SoakSettings.__dataclass_fields__})
    summary = run(s, a.out)
    print(json.dumps(summary, indent=2))
    write_json(json_path(a.json, 'soak'), summary, dict(options=vars(a)))
    ok = (not summary['deaths'] and summary['goals_missed'] == 0
          and all(g < a.max_growth for g in summary['rss_growth'].values()))
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
