"""Text, Markdown and plots of the ``bench peers`` results: the problem table and the horizon
scaling (:func:`format_rows`, :func:`markdown_tables`, :func:`plot_scaling`) and the
work-precision comparison of ``--precision`` (:func:`precision_markdown`,
:func:`plot_precision`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure


def format_rows(entry: dict) -> str:
    """Text table of one problem's rows."""
    lines = [f'{entry["name"]} (T = {entry["horizon_s"]:g} s, {entry["intervals"]} intervals, '
             f'fine grid {entry["fine_steps"]} steps)',
             f'  {"solver":<26} {"cpu [s]":>9} {"wall [s]":>9} {"build [s]":>9} {"iter":>5} '
             f'{"cost":>12} {"ISE":>9} {"c/c_slq":>8} {"J/J_slq":>9}']
    for r in entry['solvers']:
        if 'error' in r:
            lines.append(f'  {r["solver"]:<26} ERROR {r["error"][:70]}')
            continue
        lines.append(f'  {r["solver"]:<26} {r["cpu_s"]:>9.4f} {r["wall_s"]:>9.4f} '
                     f'{r["build_s"]:>9.2f} {r["iterations"]:>5d} {r["cost"]:>12.6g} '
                     f'{r["constraint_ise"]:>9.2e} {r["cpu_speedup_of_slq"]:>8.2f} '
                     f'{r["cost_ratio_to_slq"]:>9.5f}')
    return '\n'.join(lines)


def markdown_tables(out: dict) -> str:
    """Markdown tables of a bench result (problem table and horizon scaling)."""
    lines = []
    for e in out['problems']:
        lines += [f'**{e["name"]}** (T = {e["horizon_s"]:g} s, nx = {e["nx"]}, nu = {e["nu"]}, '
                  f'n1 = {e["n1"]}, n2 = {e["n2"]}; peers: {e["intervals"]} intervals; '
                  f'fine grid {e["fine_steps"]} steps)', '',
                  '| solver | CPU [s] | wall [s] | build [s] | iter | cost | constraint ISE '
                  '| CPU / CPU_slq | wall / wall_slq | J / J_slq | ISE / ISE_slq | converged |',
                  '|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|']
        for r in e['solvers']:
            if 'error' in r:
                lines.append(f'| {r["solver"]} | error: {r["error"][:80]} |||||||||||')
                continue
            lines.append(
                f'| {r["solver"]} | {r["cpu_s"]:.4f} | {r["wall_s"]:.4f} | {r["build_s"]:.1f} '
                f'| {r["iterations"]} | {r["cost"]:.6f} | {r["constraint_ise"]:.2e} '
                f'| {r["cpu_speedup_of_slq"]:.2f} | {r["speedup_of_slq"]:.2f} '
                f'| {r["cost_ratio_to_slq"]:.5f} | {r["ise_ratio_to_slq"]:.3g} '
                f'| {r["converged"]} |')
        lines.append('')
    if out.get('scaling'):
        names = []
        for e in out['scaling']:
            for r in e['solvers']:
                if r['solver'] not in names:
                    names.append(r['solver'])
        lines += [f'**Scaling: {out["scaling"][0]["name"]}**, median solve CPU time [s] '
                  '(iterations)', '',
                  '| horizon [s] | intervals | ' + ' | '.join(names) + ' |',
                  '|---:|---:|' + '---:|' * len(names)]
        for e in out['scaling']:
            rows = {r['solver']: r for r in e['solvers']}
            cells = [f'{rows[n]["cpu_s"]:.4f} ({rows[n]["iterations"]})'
                     if n in rows and 'wall_s' in rows[n] else '-' for n in names]
            lines.append(f'| {e["horizon_s"]:g} | {e["intervals"]} | ' + ' | '.join(cells) + ' |')
        lines.append('')
    return '\n'.join(lines)


def plot_scaling(scaling: list[dict], path: Path) -> None:
    """Log-log plot of median solve CPU time against horizon, one line per solver."""
    series: dict[str, tuple[list, list]] = {}
    for entry in scaling:
        for r in entry['solvers']:
            if 'cpu_s' in r:
                s = series.setdefault(r['solver'], ([], []))
                s[0].append(entry['horizon_s'])
                s[1].append(r['cpu_s'])
    fig = Figure(figsize=(6.5, 4.5))
    ax = fig.subplots()
    for name, (hs, ws) in series.items():
        ax.loglog(hs, ws, 'o-' if name == 'slq_mpc' else 's--', label=name,
                  lw=2.5 if name == 'slq_mpc' else 1.2)
    hs = np.array(sorted({e['horizon_s'] for e in scaling}))
    if len(hs) > 1 and 'slq_mpc' in series:
        w0 = series['slq_mpc'][1][0]
        ax.loglog(hs, w0 * hs / hs[0], 'k:', lw=0.8, label='O(N) reference')
    ax.set_xlabel('horizon [s] (0.1-s node spacing)')
    ax.set_ylabel('median solve CPU time [s] (process_time)')
    ax.set_title(f'{scaling[0]["name"]}: solve time vs horizon')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def precision_markdown(entries: list[dict]) -> str:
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


def plot_precision(entries: list[dict], path: Path) -> None:
    """CPU time against constraint ISE (log-log), one line per solver and problem."""
    fig = Figure(figsize=(4.6 * len(entries), 4.2))
    axes = fig.subplots(1, len(entries), squeeze=False)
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
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
