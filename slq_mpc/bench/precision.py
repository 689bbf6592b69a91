"""Work-precision comparison (``slq-mpc bench peers --precision``): each solver on a range of
grids, and the speed-up of slq_mpc at matched solution quality.

The problem table of ``bench peers`` gives every solver the same grid. There the solutions
differ in quality: held-input multiple shooting violates the state-input constraints
between its nodes 100-4000x more than slq_mpc. The issue's targets compare speed *at* cost
within 0.5 % and equal or lower constraint ISE. This module measures that directly.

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
from pathlib import Path

from slq_mpc.bench import peers as pb

SLQ_FACTORS = (0.5, 1.0, 2.0, 4.0)
PEER_FACTORS = (0.5, 1.0, 2.0)
COST_TOL = 5e-3


def _slq_variant(bp: pb.BenchProblem, factor: float):
    """(row, solve, warm-up result) of slq_mpc with the node spacing scaled by ``factor``."""
    from slq_mpc.core.slq import SlqSettings, SlqSolver
    base = SlqSettings.from_config(section=bp.settings_section)
    s = base.replace(max_step_s=base.max_step_s * factor,
                     ise_tol=base.ise_tol * max(1.0, factor) ** 4)
    solver = SlqSolver(bp.problem, s)

    def solve():
        return solver.solve(bp.x0, 0.0, bp.horizon_s, p=bp.p)

    res = solve()
    return dict(solver='slq_mpc', factor=factor, max_step_s=s.max_step_s,
                ise_tol=s.ise_tol), solve, res


def precision_problem(bp: pb.BenchProblem, runs: int, tol: float, mode: str = 'jit',
                      slq_factors=SLQ_FACTORS, peer_factors=PEER_FACTORS,
                      cost_tol: float = COST_TOL, log=print) -> dict:
    """All runs of one problem, their fine-grid quality, and the matched speed-ups."""
    entries, n_base, failed = _build_runs(bp, tol, mode, slq_factors, peer_factors, log)
    timed = pb._interleaved({k: v[1] for k, v in entries.items()},
                            {k: max(1, runs) for k in entries})
    m = pb._grid_steps(n_base, bp.horizon_s)
    rows = [_evaluated_row(bp, key, row, cfg, timed[key], m, log)
            for key, (row, _, cfg) in entries.items()]
    slq_rows = [r for r in rows if r['solver'] == 'slq_mpc']
    peer_rows = [r for r in rows if r['solver'] != 'slq_mpc']
    for r in peer_rows:
        r.update(match_slq(r, slq_rows, cost_tol))
    return dict(name=bp.name, horizon_s=bp.horizon_s, slq_nodes=n_base + 1, fine_steps=m,
                cost_tol=cost_tol, runs=slq_rows + peer_rows + failed,
                summary=summarise(peer_rows))


def _build_runs(bp: pb.BenchProblem, tol: float, mode: str, slq_factors, peer_factors, log):
    """Build (and warm up) every run: ({key: (row, solve, peer cfg or None)}, slq_mpc's base
    interval count, [failed peer rows])."""
    entries, n_base = {}, None
    for f in slq_factors:
        row, solve, res = _slq_variant(bp, f)
        entries[f'slq_mpc x{f:g}'] = (row, solve, None)
        if f == 1.0:
            n_base = len(res.policy.times) - 1
    if n_base is None:
        n_base = len(pb.build_slq(bp)[2].policy.times) - 1
    failed = []
    for solver in ('ipopt', 'fatrop'):
        cfg = (f'{solver}-foh-{mode}', solver, 'foh', mode == 'jit', mode == 'sx')
        for f in peer_factors:
            n = max(2, int(round(n_base * f)))
            try:
                row, solve = pb.build_peer(bp, cfg, n, tol, bp.horizon_s)
            except Exception as exc:   # reported, not fatal
                failed.append(dict(solver=cfg[0], intervals=n,
                                   error=f'{type(exc).__name__}: {exc}'[:300]))
                log(f'  {cfg[0]} n={n}: FAILED {exc}')
                continue
            row['factor'] = f
            entries[f'{cfg[0]} n{n}'] = (row, solve, cfg)
    return entries, n_base, failed


def _evaluated_row(bp: pb.BenchProblem, key: str, row: dict, cfg, timed, m: int, log) -> dict:
    """``row`` with its timing and its fine-grid cost and ISE (m steps)."""
    out, walls, cpus = timed
    row.update(pb._timing(walls, cpus))
    if cfg is None:
        row.update(pb._slq_result_fields(out))
        pb._eval_slq(bp, bp.horizon_s, out, m, row)
    else:
        row.update(iterations=int(out.iterations), converged=bool(out.success))
        e = pb.evaluate_on_grid(bp.problem, bp.x0, 0.0, bp.horizon_s, bp.p,
                                pb.linear_signal(out.t, out.u), m)
        row.update(cost=e.cost, constraint_ise=e.ise)
    log(f'  {bp.name} {key}: {row["cpu_s"]:.4f} s CPU, {row["iterations"]} it, '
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


def markdown(entries: list[dict]) -> str:
    """Markdown: per problem the runs (CPU, cost, ISE, matched speed-up) and the summary."""
    lines = []
    for e in entries:
        lines += [f'**{e["name"]}** (T = {e["horizon_s"]:g} s; slq_mpc base grid '
                  f'{e["slq_nodes"]} nodes; fine grid {e["fine_steps"]} steps)', '',
                  '| run | grid | CPU [s] | iter | cost | constraint ISE | converged '
                  '| matched slq_mpc run | CPU / CPU_slq (matched) | (interpolated) |',
                  '|---|---|---:|---:|---:|---:|---|---|---:|---:|']
        for r in e['runs']:
            if 'error' in r:
                lines.append(f'| {r["solver"]} | {r["intervals"]} intervals | error: '
                             f'{r["error"][:60]} ||||||')
                continue
            if r['solver'] == 'slq_mpc':
                grid = f'{r["nodes"]} nodes (max step {r["max_step_s"]:g} s)'
                match = speed = interp = ''
            else:
                grid = f'{r["intervals"]} intervals'
                f = r['matched_slq_factor']
                match = '-' if f is None else f'x{f:g}'
                speed = '-' if f is None else f'{r["matched_speedup"]:.2f}'
                ip = r.get('interpolated_speedup')
                interp = '-' if ip is None else f'{ip:.2f}'
            lines.append(f'| {r["solver"]} | {grid} | {r["cpu_s"]:.4f} | {r["iterations"]} '
                         f'| {r["cost"]:.6f} | {r["constraint_ise"]:.2e} | {r["converged"]} '
                         f'| {match} | {speed} | {interp} |')
        lines += ['', '| peer | least favourable matched speed-up | at | (interpolated) '
                  '| unmatched grids |', '|---|---:|---|---:|---|']
        for s in e['summary']:
            sp = '-' if s['min_matched_speedup'] is None else f'{s["min_matched_speedup"]:.2f}x'
            at = '-' if s['at_intervals'] is None else f'{s["at_intervals"]} intervals'
            um = ', '.join(str(n) for n in s['unmatched_intervals']) or 'none'
            ip = s.get('min_interpolated_speedup')
            ip = '-' if ip is None else f'{ip:.2f}x'
            lines.append(f'| {s["solver"]} | {sp} | {at} | {ip} | {um} |')
        lines.append('')
    return '\n'.join(lines)


def plot(entries: list[dict], path: Path) -> None:
    """CPU time against constraint ISE (log-log), one line per solver and problem."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(entries), figsize=(4.6 * len(entries), 4.2), squeeze=False)
    for ax, e in zip(axes[0], entries):
        for name in dict.fromkeys(r['solver'] for r in e['runs'] if 'error' not in r):
            rs = sorted((r for r in e['runs'] if r.get('solver') == name and 'error' not in r),
                        key=lambda r: r['constraint_ise'])
            ax.loglog([r['constraint_ise'] for r in rs], [r['cpu_s'] for r in rs],
                      'o-' if name == 'slq_mpc' else 's--', label=name,
                      lw=2.2 if name == 'slq_mpc' else 1.2)
        ax.set_xlabel('constraint ISE (fine grid)')
        ax.set_ylabel('median solve CPU time [s]')
        ax.set_title(f'{e["name"]}: work vs precision', fontsize=10)
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(problems: list[pb.BenchProblem], runs: int, tol: float, mode: str, log=print) -> list:
    """precision_problem for each problem."""
    out = []
    for bp in problems:
        log(f'[precision] {bp.name}')
        out.append(precision_problem(bp, runs, tol, mode, log=log))
    return out
