"""The published results tables: one renderer per results JSON (:data:`TABLES`) and the
provenance line under each (:func:`provenance`); :mod:`slq_mpc.bench.report` puts them into
README.md and docs/*.md.

Renderers take the JSON (with its ``meta`` block) and return Markdown lines. Timing tables
lead with ratios to a baseline measured in the same run; absolute times are labelled with
the machine's CPU model (:func:`machine_label`).
"""
from __future__ import annotations

import dataclasses
import math
import os
import shlex
from dataclasses import dataclass
from typing import Callable

from slq_mpc.bench.report_realtime import render_realtime, render_realtime_summary
from slq_mpc.bench.results import source_root


@dataclass(frozen=True)
class TableSpec:
    """A published table: the command that writes ``docs/results/<name>.json`` and the
    renderer of its body (Markdown lines, without the provenance line)."""

    command: str
    render: Callable[[dict], list[str]]
    views: dict[str, Callable[[dict], list[str]]] = dataclasses.field(default_factory=dict)


# ----------------------------------------------------------------------------- formatting
def _num(v, fmt: str = '.3g') -> str:
    """``v`` formatted, '-' for None and NaN."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return '-'
    return format(v, fmt)


def _ms(v, fmt: str = '.2f') -> str:
    return '-' if v is None else _num(1e3 * v, fmt)


def _triple(v, fmt: str = '.1f') -> str:
    return ' / '.join(_num(x, fmt) for x in v) if v else '-'


def machine_label(meta: dict) -> str:
    """'<CPU model>, <n> cores' of a meta block."""
    m = meta.get('machine') or {}
    cpu = m.get('cpu_model') or 'unknown CPU'
    return f'{cpu}, {m.get("cores", "?")} cores'


def display_command(command: str) -> str:
    """A recorded command line as a user types it: ``slq-mpc ...`` for the console script
    or ``python -m slq_mpc.cli``, paths inside the source tree relative to it."""
    try:
        words = shlex.split(command)
    except ValueError:
        return command
    if len(words) >= 3 and words[1] == '-m' and words[2] == 'slq_mpc.cli':
        words = ['slq-mpc', *words[3:]]
    elif len(words) >= 2 and os.path.basename(words[1]) == 'slq-mpc':   # python script ...
        words = ['slq-mpc', *words[2:]]
    elif words and os.path.basename(words[0]) == 'slq-mpc':
        words = ['slq-mpc', *words[1:]]
    root = source_root()
    if root is not None:
        words = [os.path.relpath(w, root) if w.startswith(str(root) + os.sep) else w
                 for w in words]
    return shlex.join(words)


def provenance(meta: dict) -> str:
    """The line under every table: command, commit, date and machine of its run."""
    git = meta.get('git') or {}
    commit = (git.get('commit') or 'unknown')[:10]
    dirty = ' with uncommitted changes' if git.get('dirty') else ''
    date = str(meta.get('date_utc', '?'))[:10]
    m = meta.get('machine') or {}
    py = f', Python {m["python"]}' if m.get('python') else ''
    return (f'command: `{display_command(str(meta.get("command", "?")))}`; commit `{commit}`'
            f'{dirty}; {date}; machine: {machine_label(meta)}{py}.')


# ----------------------------------------------------------------------------- renderers
def render_table1(d: dict) -> list[str]:
    """Table I: iterations, ISE and CPU time per task beside the paper's row."""
    cpu = machine_label(d['meta'])
    runs = max((r.get('runs', 1) for r in d['tasks']), default=1)
    lines = ['| task | horizon [s] | iterations (paper) | constraint ISE (paper bound) '
             f'| converged | CPU [s], mean of {runs} on {cpu} (paper: C++, i7 2.3 GHz) '
             '| original stopping rule: iterations, CPU [s] |',
             '|---|---:|---:|---:|---|---:|---:|']
    for r in d['tasks']:
        p, o = r.get('paper') or {}, r.get('original_rule') or {}
        orig = '-' if o.get('iterations') is None else \
            f'{o["iterations"]}, {_num(o.get("cpu_time_s"), ".3f")}'
        lines.append(
            f'| {r["name"]} | {_num(r["horizon_s"], "g")} | {r["iterations"]} '
            f'({_num(p.get("iterations"), "d")}) | {_num(r["constraint_ise"], ".2g")} '
            f'(< {_num(p.get("ise_bound"), ".0e")}) | {"yes" if r["converged"] else "no"} '
            f'| {_num(r["cpu_time_s"], ".3f")} ({_num(p.get("cpu_time_s"), ".2f")}) '
            f'| {orig} |')
    return lines


def render_replan(d: dict) -> list[str]:
    """Warm-started replanning, headed by its speed-up over the cold solve of the same run."""
    cpu = machine_label(d['meta'])
    statuses = ', '.join(f'{k} {v}' for k, v in sorted(d.get('status_counts', {}).items()))
    return [
        '| quantity | value |', '|---|---:|',
        f'| **warm replan speed-up over the cold solve** (median, same run) '
        f'| **{_num(d["speedup_vs_cold"], ".1f")}x** |',
        f'| problem | {d["problem"]}: {d["nodes"]} nodes, {_num(d["horizon_s"], "g")} s horizon |',
        f'| replans, every [s] of simulated time | {d["replans"]}, {_num(d["period_s"], "g")} |',
        f'| cold solve (baseline), wall [ms] on {cpu} | {_ms(d["cold_solve_s"], ".1f")} '
        f'({d["cold_iterations"]} iterations) |',
        f'| warm replan, wall median / p95 [ms] | {_ms(d["replan_wall_median_s"])} / '
        f'{_ms(d["replan_wall_p95_s"])} |',
        f'| replanning rate it allows, median / at p95 [Hz] | '
        f'{_num(d["replan_rate_hz_median"], ".0f")} / {_num(d["replan_rate_hz_p5"], ".0f")} |',
        f'| line-search updates per replan, median / max | '
        f'{_num(d["iterations_median"], "g")} / {d["iterations_max"]} |',
        f'| statuses | {statuses or "-"} |']


def render_scaling(d: dict) -> list[str]:
    """Time per iteration against the horizon, as ratios to the shortest horizon."""
    cpu = machine_label(d['meta'])
    hs, tpi = d['horizons_s'], d['time_per_iteration_s']
    h0, t0 = hs[0], tpi[0]
    lines = [f'Log-log slope of time per iteration against horizon: '
             f'**{_num(d["loglog_slope"], ".2f")}** (1 = linear; nodes: '
             f'{_num(d["nodes_loglog_slope"], ".2f")}).', '',
             f'| horizon [s] | horizon / {_num(h0, "g")} s | time per iteration / at '
             f'{_num(h0, "g")} s (same run) | nodes | time per iteration [ms] on {cpu} '
             '| iterations | status |',
             '|---:|---:|---:|---:|---:|---:|---|']
    for i, h in enumerate(hs):
        lines.append(f'| {_num(h, "g")} | {_num(h / h0, ".1f")} | **{_num(tpi[i] / t0, ".2f")}** '
                     f'| {d["nodes"][i]} | {_ms(tpi[i])} | {d["iterations"][i]} '
                     f'| {d["status"][i]} |')
    return lines


def _peer_rows(entry: dict) -> list[dict]:
    """slq_mpc's row first (the baseline), then the peers in their order."""
    rows = entry['solvers']
    return [r for r in rows if r['solver'] == 'slq_mpc'] + \
        [r for r in rows if r['solver'] != 'slq_mpc']


def _compact_peers(names: list[str]) -> list[str]:
    """The peers of the first build mode (JIT when there is one), slq_mpc variants left out."""
    peers = [n for n in names if not n.startswith('slq_mpc')]
    jit = [n for n in peers if n.endswith('-jit')]
    return (jit + [n for n in peers if not n.endswith(('-jit', '-sx'))]) if jit else peers


def render_peers(d: dict) -> list[str]:
    """Peer solvers, one row per problem: each peer's CPU time over slq_mpc's, same run."""
    cpu = machine_label(d['meta'])
    probs = d.get('problems', [])
    names = _compact_peers(list(dict.fromkeys(r['solver'] for e in probs
                                              for r in e['solvers'])))
    lines = ['CPU time of each peer / CPU time of slq_mpc, same run (> 1: slq_mpc faster).', '',
             f'| problem | slq_mpc CPU [s] on {cpu} (iterations) | ' + ' | '.join(names) + ' |',
             '|---|---:|' + '---:|' * len(names)]
    for e in probs:
        rows = {r['solver']: r for r in e['solvers'] if 'error' not in r}
        slq = rows.get('slq_mpc', {})
        cells = [f'**{_num(rows[n].get("cpu_speedup_of_slq"), ".2f")}**' if n in rows else '-'
                 for n in names]
        lines.append(f'| {e["name"]} ({_num(e["horizon_s"], "g")} s, {e["intervals"]} '
                     f'intervals) | {_num(slq.get("cpu_s"), ".4f")} '
                     f'({slq.get("iterations", "-")}) | ' + ' | '.join(cells) + ' |')
    return lines


def render_peers_full(d: dict) -> list[str]:
    """Peer solvers: CPU, cost and ISE as ratios to slq_mpc in the same run."""
    cpu = machine_label(d['meta'])
    runs = (d.get('setup') or {}).get('runs', '?')
    lines = ['| problem | solver | **CPU / CPU of slq_mpc** (same run) | cost / slq_mpc '
             f'| ISE / slq_mpc | iterations | converged | CPU [s], median of {runs} on {cpu} |',
             '|---|---|---:|---:|---:|---:|---|---:|']
    for e in d.get('problems', []):
        prob = f'{e["name"]} ({_num(e["horizon_s"], "g")} s, {e["intervals"]} intervals)'
        for r in _peer_rows(e):
            if 'error' in r:
                lines.append(f'| {prob} | {r["solver"]} | error: {r["error"][:60]} |||||')
                continue
            lines.append(
                f'| {prob} | {r["solver"]} | **{_num(r.get("cpu_speedup_of_slq"), ".2f")}** '
                f'| {_num(r.get("cost_ratio_to_slq"), ".4f")} '
                f'| {_num(r.get("ise_ratio_to_slq"), ".3g")} | {r["iterations"]} '
                f'| {"yes" if r["converged"] else "no"} | {_num(r["cpu_s"], ".4f")} |')
    if d.get('scaling'):
        names = list(dict.fromkeys(r['solver'] for e in d['scaling'] for r in e['solvers']
                                   if r['solver'] != 'slq_mpc'))
        lines += ['', f'Horizon scaling of {d["scaling"][0]["name"]}: CPU of each peer / CPU of '
                  'slq_mpc (same run).', '',
                  f'| horizon [s] | intervals | slq_mpc CPU [s] on {cpu} | '
                  + ' | '.join(names) + ' |',
                  '|---:|---:|---:|' + '---:|' * len(names)]
        for e in d['scaling']:
            rows = {r['solver']: r for r in e['solvers'] if 'error' not in r}
            slq = rows.get('slq_mpc', {})
            cells = [_num(rows[n].get('cpu_speedup_of_slq'), '.2f') if n in rows else '-'
                     for n in names]
            lines.append(f'| {_num(e["horizon_s"], "g")} | {e["intervals"]} '
                         f'| {_num(slq.get("cpu_s"), ".4f")} | ' + ' | '.join(cells) + ' |')
    return lines


def render_peers_precision(d: dict) -> list[str]:
    """Work-precision: slq_mpc's speed-up over each peer at matched quality."""
    tol = (d.get('setup') or {}).get('cost_tol')
    lines = [f'Matched: the slq_mpc run with ISE at most the peer\'s and cost within '
             f'{_num(None if tol is None else 100 * tol, "g")} %; speed-up = peer CPU / slq_mpc '
             'CPU, both from the same run.', '',
             '| problem | peer | **least favourable matched speed-up** | at | interpolated '
             '| unmatched grids (intervals) |', '|---|---|---:|---|---:|---|']
    for e in d['precision']:
        for s in e['summary']:
            at = '-' if s.get('at_intervals') is None else f'{s["at_intervals"]} intervals'
            um = ', '.join(str(n) for n in s.get('unmatched_intervals') or []) or 'none'
            sp = s.get('min_matched_speedup')
            lines.append(f'| {e["name"]} | {s["solver"]} | '
                         f'**{"-" if sp is None else _num(sp, ".2f") + "x"}** | {at} | '
                         f'{_num(s.get("min_interpolated_speedup"), ".2f")} | {um} |')
    return lines


def render_demo(d: dict) -> list[str]:
    """A closed-loop series: one row per run, then the aggregate against the targets."""
    cpu = machine_label(d['meta'])
    tgt = d.get('targets') or {}
    lines = [f'Sync: {d.get("sync", "realtime")}; final errors read '
             f'{_num(tgt.get("final_errors_read_after_settling_s"), "g")} s after the base '
             'first settles.', '',
             '| seed | status | settle time [s] | final position error [mm] '
             '| final heading error [mrad] | EE min-max x / y / z [mm] | EE std x / y / z [mm] '
             f'| replanning median / p5 [Hz] on {cpu} | tick lateness p99 [ms] | targets |',
             '|---:|---|---:|---:|---:|---:|---:|---:|---:|---|']
    for r in d['runs']:
        lines.append(
            f'| {r["seed"]} | {r["status"]} | {_num(r.get("settle_time_s"), ".1f")} '
            f'| {_num(1e3 * r["final_position_error_m"], ".1f")} '
            f'| {_num(1e3 * r["final_heading_error_rad"], ".1f")} | {_triple(r["ee_minmax_mm"])} '
            f'| {_triple(r["ee_std_mm"])} | {_num(r["replan_hz_median"], ".0f")} / '
            f'{_num(r["replan_hz_p5"], ".0f")} '
            f'| {_num(r.get("controller_lateness_p99_ms"), ".2f")} '
            f'| {"met" if r.get("meets_targets") else "not met"} |')
    a = d['aggregate']

    def mm(v):
        return None if v is None else 1e3 * v

    lines += ['', f'{a["runs"]} runs, all settled: {_yes(a["all_settled"])}, all bags valid: '
              f'{_yes(a["all_bags_valid"])}, meeting every target: '
              f'{a.get("runs_meeting_targets", "-")}; worst final position error '
              f'{_num(mm(a["max_final_position_error_m"]), ".1f")} mm (target < '
              f'{_num(mm(tgt.get("final_position_error_m")), "g")} mm), worst heading error '
              f'{_num(mm(a.get("max_final_heading_error_rad")), ".1f")} mrad (target < '
              f'{_num(mm(tgt.get("final_heading_error_rad")), "g")} mrad), worst EE min-max '
              f'x / y / z {_triple(a["max_ee_minmax_mm"])} mm (target < '
              f'{_num(tgt.get("ee_minmax_mm"), "g")} mm).']
    return lines


def _yes(v) -> str:
    return 'yes' if v else 'no'


def render_soak(d: dict) -> list[str]:
    """The soak: survival, goals, memory growth, tick lateness."""
    growth = ', '.join(f'{n} {_num(None if g is None else 100 * g, ".2f")} %'
                       for n, g in d['rss_growth'].items())
    settings = d['settings']
    return [
        '| quantity | value |', '|---|---:|',
        f'| sync | {settings.get("sync", "realtime")} |',
        f'| simulated / wall minutes | {_num(d["sim_minutes"], ".1f")} / '
        f'{_num(d["wall_minutes"], ".1f")} |',
        f'| real-time factor achieved | {_num(d["real_time_factor_achieved"], ".2f")} |',
        f'| node deaths | {", ".join(d["deaths"]) or "none"} |',
        f'| memory (RSS) growth after the warm-up | {growth} |',
        f'| goals sent / completed / missed | {d["goals_sent"]} / '
        f'{d.get("goals_completed", "-")} / {d.get("goals_missed", "-")} |',
        f'| controller tick lateness p99 / max [ms] on {machine_label(d["meta"])} '
        f'| {_num(d.get("controller_lateness_p99_ms"), ".2f")} / '
        f'{_num(d.get("controller_lateness_max_ms"), ".1f")} |',
        f'| ticks late by more than 10 ms | {d.get("controller_ticks_late_over_10ms", "-")} of '
        f'{d.get("controller_ticks", "-")} |',
        f'| track command gaps > 2 periods (simulated time) '
        f'| {d["command_gaps_over_2_periods_sim"]} of {d["track_commands_received"]} commands |',
        f'| planner solves / overruns / rejected | {d["planner_solves"]} / '
        f'{d["planner_overruns"]} / {d["planner_rejected_solves"]} |']


def render_estimator(d: dict) -> list[str]:
    """Open-loop estimator replays: error against ground truth per bag."""
    lines = ['| bag | min-max x / y [mm], yaw [mrad] | RMS x / y [mm], yaw [mrad] '
             '| worst [mm] at t [s] | poses gated | offsets absorbed |',
             '|---|---:|---:|---:|---:|---:|']
    for r in d['runs']:
        lines.append(f'| {r["bag"]} | {_triple(r["minmax"])} | {_triple(r["rms"])} '
                     f'| {_num(r["worst_position_mm"], ".1f")} at {_num(r["worst_t_s"], ".2f")} '
                     f'| {r["poses_gated"]} | {r["offsets_absorbed"]} |')
    return lines


def render_generic(d: dict) -> list[str]:
    """A JSON's own ``table``: {"columns": [...], "rows": [[...], ...]}."""
    t = d['table']
    cols = [str(c) for c in t['columns']]
    lines = ['| ' + ' | '.join(cols) + ' |', '|' + '---|' * len(cols)]
    lines += ['| ' + ' | '.join(str(c) for c in row) + ' |' for row in t['rows']]
    return lines


#: every table the project publishes: marker / JSON name -> producing command and renderer
TABLES: dict[str, TableSpec] = {
    'table1': TableSpec('slq-mpc bench table1 --runs 20', render_table1),
    'replan': TableSpec('slq-mpc bench replan', render_replan),
    'scaling': TableSpec('slq-mpc bench scaling', render_scaling),
    'replan_tiago': TableSpec('slq-mpc bench replan --robot tiago', render_replan),
    'replan_omni_panda': TableSpec('slq-mpc bench replan --robot omni_panda', render_replan),
    'scaling_tiago': TableSpec('slq-mpc bench scaling --robot tiago', render_scaling),
    'scaling_omni_panda': TableSpec('slq-mpc bench scaling --robot omni_panda',
                                    render_scaling),
    'peers': TableSpec('slq-mpc bench peers', render_peers, {'full': render_peers_full}),
    'peers_precision': TableSpec('slq-mpc bench peers --precision', render_peers_precision),
    'demo_A': TableSpec('slq-mpc demo --experiment A --runs 3', render_demo),
    'demo_B': TableSpec('slq-mpc demo --experiment B --runs 10', render_demo),
    'demo_C': TableSpec('slq-mpc demo --experiment C --runs 3', render_demo),
    'demo_R': TableSpec('slq-mpc demo --experiment R --runs 10', render_demo),
    'demo_tiago_B': TableSpec('slq-mpc demo --robot tiago --experiment B --runs 3',
                              render_demo),
    'demo_omni_panda_B': TableSpec('slq-mpc demo --robot omni_panda --experiment B --runs 3',
                                   render_demo),
    'soak': TableSpec('slq-mpc soak --sim-minutes 30', render_soak),
    'estimator': TableSpec('slq-mpc bench estimator out/demo/B_seed*/bag', render_estimator),
    'realtime': TableSpec('slq-mpc bench realtime --runs 3 --profile-s 20', render_realtime,
                          {'summary': render_realtime_summary}),
}
