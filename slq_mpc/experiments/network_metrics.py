"""Summaries of the two-host runs (``slq-mpc bench network``), ROS-free: plan latency,
zero-command intervals, the answer to a partition, the controller's safety log, Markdown."""
from __future__ import annotations

import re

import numpy as np

_ZERO_RE = re.compile(r'zero commands: (.*)$')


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


COLUMNS = ('condition', 'status', 'final pos err [mm]', 'EE max dev [mm]',
           'EE min-max x/y/z [mm]', 'replan at robot [Hz] med/p5',
           'plan latency [ms] p50/p95/max', 'plan age [ms] p50/p95', 'plan [kB]',
           'link planner->robot / robot->planner [kB/s]', 'zero commands [s]',
           'partition: zero after / resumed after [s]', 'eth0 DDS packets', 'real-time factor',
           'load')


def table(result: dict) -> dict:
    """The series as ``{"columns": [...], "rows": [[...], ...]}`` (the ``table`` entry that
    ``slq-mpc report`` renders), one row per condition."""
    rows = []
    for c in result['conditions']:
        if 'error' in c:
            rows.append([c['condition'], f'error: {c["error"]}'] + [''] * (len(COLUMNS) - 2))
            continue
        lat, age, part = c['plan_latency_ms'], c['plan_age_ms'], c.get('partition')
        pb = c.get('packed_plan_bytes')
        rows.append([
            c['condition'], c['status'], _f(1e3 * c['final_position_error_m'], 1),
            _f(c['ee_max_deviation_mm'], 1), '/'.join(_f(v, 1) for v in c['ee_minmax_mm']),
            f'{_f(c["replan_hz_median"], 1)}/{_f(c["replan_hz_p5"], 1)}',
            f'{_f(lat["p50"], 1)}/{_f(lat["p95"], 1)}/{_f(lat["p100"], 1)}',
            f'{_f(age["p50"], 0)}/{_f(age["p95"], 0)}',
            _f(c['plan_bytes'] / 1e3, 1) + (f' (packed {pb / 1e3:.1f})' if pb else ''),
            f'{_f(c["link"]["planner_to_robot_kBps"], 0)} / '
            f'{_f(c["link"]["robot_to_planner_kBps"], 0)}',
            _f(c['zero_command_s'], 2),
            (f'{_f(part["zero_after_s"], 2)} / {_f(part["resumed_after_heal_s"], 2)}'
             if part else '-'),
            str(c.get('eth0_dds_packets', '-')), _f(c.get('real_time_factor'), 2),
            '-'.join(_f(v, 1) for v in c.get('load_average', ())) or '-'])
    return {'columns': list(COLUMNS), 'rows': rows}


def markdown(result: dict) -> str:
    """The series' :func:`table` as Markdown, and its notes."""
    t = table(result)
    lines = ['| ' + ' | '.join(t['columns']) + ' |', '|' + '---|' * len(t['columns'])]
    lines += ['| ' + ' | '.join(r) + ' |' for r in t['rows']]
    lines.append(f'\nLoad: {result.get("load", "")}. Link backend: {result.get("backend")}; '
                 f'discovery: {result.get("discovery")}.')
    return '\n'.join(lines) + '\n'


def _f(v, nd: int) -> str:
    return '-' if v is None else f'{v:.{nd}f}'


# ----------------------------------------------------------------------------- probe
