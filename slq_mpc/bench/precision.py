"""Work-precision comparison (``slq-mpc bench peers --precision``): each solver on a range of
grids, and the speed-up of slq_mpc at matched solution quality.

The problem table of ``bench peers`` gives every solver the same grid. There the solutions
differ in quality: held-input multiple shooting violates the state-input constraints
between its nodes 100-4000x more than slq_mpc. This module compares speed *at* matched
quality: cost within 0.5 % and equal or lower constraint ISE.

* slq_mpc runs with its node spacing (``max_step_s``) scaled by ``slq_factors``. The ISE
  bound of its convergence test scales with the spacing to the fourth power (the
  interpolation floor of a linear policy), so a coarse run can still converge.
* The peers run first-order-hold multiple shooting (``foh``: piecewise-linear inputs, the
  quality class of slq_mpc's policy) on ``peer_factors`` times slq_mpc's node count.
* Matching: for each peer run, the fastest converged slq_mpc run with ISE <= the peer's ISE
  and cost <= the peer's cost * (1 + cost_tol). Its speed-up is peer CPU / slq_mpc CPU.
  Also reported: the speed-up against slq_mpc's CPU time interpolated (log-log) to the
  peer's ISE between the two slq_mpc runs that bracket it (how a work-precision plot is
  read; none outside slq_mpc's range).
  A peer's headline is its least favourable matched speed-up over its grids (the peer's
  best grid). A peer run that no slq_mpc run matches is reported as unmatched.

Timing as in ``bench peers``: built and warmed up first, then timed round-robin.
"""
from __future__ import annotations

import math
from typing import Callable

from slq_mpc.bench import common
from slq_mpc.core.slq import SlqSettings, SolveResult
from slq_mpc.models.tasks import Task

SLQ_FACTORS = (0.5, 1.0, 2.0, 4.0)
PEER_FACTORS = (0.5, 1.0, 2.0)
COST_TOL = 5e-3


def _slq_variant(task: Task, factor: float) -> tuple[dict, Callable, SolveResult]:
    """(row, solve, warm-up result) of slq_mpc with the node spacing scaled by ``factor``."""
    base = SlqSettings.from_config(section=task.solver_section)
    s = base.replace(max_step_s=base.max_step_s * factor,
                     ise_tol=base.ise_tol * max(1.0, factor) ** 4)
    _, solve, res = common.build_slq(task, settings=s)
    return dict(solver='slq_mpc', factor=factor, max_step_s=s.max_step_s,
                ise_tol=s.ise_tol), solve, res


def precision_problem(task: Task, runs: int, tol: float, mode: str = 'jit',
                      slq_factors: tuple[float, ...] = SLQ_FACTORS,
                      peer_factors: tuple[float, ...] = PEER_FACTORS,
                      cost_tol: float = COST_TOL, log=print) -> dict:
    """All runs of one task, their fine-grid quality, and the matched speed-ups."""
    entries, n_base, failed = _build_runs(task, tol, mode, slq_factors, peer_factors, log)
    timed = common.interleaved({k: v[1] for k, v in entries.items()},
                               {k: max(1, runs) for k in entries})
    m = common.grid_steps(n_base, task.horizon_s)
    rows = [_evaluated_row(task, key, row, cfg, timed[key], m, log)
            for key, (row, _, cfg) in entries.items()]
    slq_rows = [r for r in rows if r['solver'] == 'slq_mpc']
    peer_rows = [r for r in rows if r['solver'] != 'slq_mpc']
    for r in peer_rows:
        r.update(match_slq(r, slq_rows, cost_tol))
    return dict(name=task.name, horizon_s=task.horizon_s, slq_nodes=n_base + 1, fine_steps=m,
                cost_tol=cost_tol, runs=slq_rows + peer_rows + failed,
                summary=summarise(peer_rows))


def _build_runs(task: Task, tol: float, mode: str, slq_factors: tuple[float, ...],
                peer_factors: tuple[float, ...], log) -> tuple[dict, int, list]:
    """Build (and warm up) every run: ({key: (row, solve, peer cfg or None)}, slq_mpc's base
    interval count, [failed peer rows])."""
    entries, n_base = {}, None
    for f in slq_factors:
        row, solve, res = _slq_variant(task, f)
        entries[f'slq_mpc x{f:g}'] = (row, solve, None)
        if f == 1.0:
            n_base = len(res.policy.times) - 1
    if n_base is None:
        n_base = len(_slq_variant(task, 1.0)[2].policy.times) - 1
    failed = []
    for solver in ('ipopt', 'fatrop'):
        cfg = common.peer_config(solver, 'foh', mode)
        for f in peer_factors:
            n = max(2, int(round(n_base * f)))
            try:
                row, solve = common.build_nlp_peer(task, cfg, n, tol)
            except Exception as exc:   # reported, not fatal
                failed.append(dict(solver=cfg.name, intervals=n,
                                   error=f'{type(exc).__name__}: {exc}'[:300]))
                log(f'  {cfg.name} n={n}: FAILED {exc}')
                continue
            row['factor'] = f
            entries[f'{cfg.name} n{n}'] = (row, solve, cfg)
    return entries, n_base, failed


def _evaluated_row(task: Task, key: str, row: dict, cfg: common.PeerConfig | None,
                   timed: tuple, m: int, log) -> dict:
    """``row`` with its timing and its fine-grid cost and ISE (m steps)."""
    out, walls, cpus = timed
    row.update(common.timing_stats(walls, cpus))
    if cfg is None:
        common.evaluate_slq(task, task.horizon_s, out, m, row)
    else:
        row.update(iterations=int(out.iterations), converged=bool(out.success))
        e = common.evaluate_peer(task, task.horizon_s, out, cfg.transcription, m)
        row.update(cost=e.cost, constraint_ise=e.ise)
    log(f'  {task.name} {key}: {row["cpu_s"]:.4f} s CPU, {row["iterations"]} it, '
        f'J={row["cost"]:.6g}, ISE={row["constraint_ise"]:.3g}, ok={row["converged"]}')
    return row


def match_slq(peer: dict, slq_rows: list[dict], cost_tol: float) -> dict:
    """The fastest converged slq_mpc run at least as good as ``peer`` (ISE <= the peer's,
    cost <= the peer's * (1 + cost_tol)) and the speed-ups against it and against the
    interpolated CPU time; None fields where no slq_mpc run qualifies."""
    ok = [r for r in slq_rows if r['converged'] and r['constraint_ise'] <= peer['constraint_ise']
          and r['cost'] <= peer['cost'] * (1.0 + cost_tol)]
    if not peer.get('converged') or not ok:
        return dict(matched_slq_factor=None, matched_speedup=None,
                    interpolated_speedup=None)
    best = min(ok, key=lambda r: r['cpu_s'])
    cpu_at = slq_cpu_at_ise(slq_rows, peer['constraint_ise'], peer['cost'] * (1.0 + cost_tol))
    return dict(matched_slq_factor=best['factor'], matched_slq_cpu_s=best['cpu_s'],
                matched_speedup=peer['cpu_s'] / best['cpu_s'],
                interpolated_speedup=None if cpu_at is None else peer['cpu_s'] / cpu_at)


def slq_cpu_at_ise(slq_rows: list[dict], ise: float, cost_max: float) -> float | None:
    """slq_mpc's CPU time at constraint ISE ``ise``, interpolated log-log between the two
    converged runs that bracket it (both with cost <= cost_max); None outside their range."""
    rs = sorted((r for r in slq_rows if r['converged'] and r['constraint_ise'] > 0),
                key=lambda r: r['constraint_ise'])
    for a, b in zip(rs, rs[1:]):
        if a['constraint_ise'] <= ise <= b['constraint_ise'] and \
                max(a['cost'], b['cost']) <= cost_max:
            la, lb = math.log(a['constraint_ise']), math.log(b['constraint_ise'])
            w = 0.0 if lb == la else (math.log(ise) - la) / (lb - la)
            return math.exp((1 - w) * math.log(a['cpu_s']) + w * math.log(b['cpu_s']))
    return None


def summarise(peer_rows: list[dict]) -> list[dict]:
    """Per peer solver: its least favourable matched speed-up, and its unmatched grids."""
    out = []
    for name in dict.fromkeys(r['solver'] for r in peer_rows):
        rs = [r for r in peer_rows if r['solver'] == name]
        matched = [r for r in rs if r['matched_speedup'] is not None]
        worst = min(matched, key=lambda r: r['matched_speedup']) if matched else None
        interp = [r['interpolated_speedup'] for r in rs
                  if r.get('interpolated_speedup') is not None]
        out.append(dict(
            solver=name,
            min_matched_speedup=worst['matched_speedup'] if worst else None,
            min_interpolated_speedup=min(interp) if interp else None,
            at_intervals=worst['intervals'] if worst else None,
            unmatched_intervals=[r['intervals'] for r in rs
                                 if r['matched_speedup'] is None and r.get('converged')],
            not_converged_intervals=[r['intervals'] for r in rs if not r.get('converged')]))
    return out


def run(tasks: list[Task], runs: int, tol: float, mode: str, log=print) -> list[dict]:
    """:func:`precision_problem` of each task."""
    out = []
    for task in tasks:
        log(f'[precision] {task.name}')
        out.append(precision_problem(task, runs, tol, mode, log=log))
    return out
