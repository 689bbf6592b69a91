"""The published table of ``slq-mpc bench realtime`` (:func:`render_realtime`): one row per
series, the targets, and the profile of the node processes when there is one."""
from __future__ import annotations


#: the processes of ``bench realtime``, in its tables' order
RT_PROCESSES = ('simulator', 'controller', 'planner', 'recorder', 'monitor')


def rt_ms(v) -> str:
    """Milliseconds with two decimals, - for None."""
    return '-' if v is None else f'{v:.2f}'


def rt_pct(v) -> str:
    """A fraction as a percentage with two decimals, - for None."""
    return '-' if v is None else f'{100.0 * v:.2f} %'


def render_realtime_summary(result: dict) -> list[str]:
    """``bench realtime`` without the profile (the README's view)."""
    return render_realtime({k: v for k, v in result.items() if k != 'profile'})


def render_realtime(result: dict) -> list[str]:
    """``bench realtime``: one row per series (worst case over its runs), the targets, and
    the profile when there is one."""
    solo = result['solo_replan']
    lines = [f'Planner alone (`bench replan`, same run): {solo["replan_rate_hz_median"]:.0f} Hz '
             f'median ({1e3 * solo["replan_wall_median_s"]:.2f} ms per replan).', '',
             '| series | runs | lateness p50 / p99 / max [ms] | fresh commands | replan median '
             '/ p5 [Hz] | replan median / solo | plan age p99 [ms] | CPU sim / ctrl / plan / '
             'rec / mon [%] | CPU sum [%] |',
             '|---|---|---|---|---|---|---|---|---|']
    for s in result['series']:
        a = s['aggregate']
        cpu = a['cpu_percent_mean']
        lines.append(
            f'| {s["series"]} | {a["runs"]} | {rt_ms(a["lateness_p50_ms_max"])} / '
            f'{rt_ms(a["lateness_p99_ms_max"])} / {rt_ms(a["lateness_max_ms"])} | '
            f'{rt_pct(a["fresh_command_fraction_min"])} | {a["replan_hz_median_min"]:.0f} / '
            f'{a["replan_hz_p5_min"]:.0f} | '
            f'{a["replan_hz_median_min"] / solo["replan_rate_hz_median"]:.2f} | '
            f'{rt_ms(a["plan_age_p99_ms_max"])} | '
            + ' / '.join(f'{cpu.get(n, float("nan")):.0f}' for n in RT_PROCESSES)
            + f' | {a["cpu_total_percent_max"]:.0f} |')
    lines += ['', 'Worst case over the runs of a series; CPU in % of one core (2 cores: 200 %).',
              '', '| series | target | measured | bound | met |', '|---|---|---|---|---|']
    for s in result['series']:
        for k, t in s['targets'].items():
            v = t['value']
            lines.append(f'| {s["series"]} | {k} | {"-" if v is None else f"{v:.4g}"} | '
                         f'{t["bound"]:.4g} | {"yes" if t["met"] else "no"} |')
    if 'profile' in result:
        lines += profile_markdown(result['profile'])
    return lines


def profile_markdown(profile: dict, top: int = 8) -> list[str]:
    """Per process: its CPU share and the functions with the most self time."""
    lines = ['', f'Profile (py-spy, {profile["duration_s"]:g} s of one run, seed '
             f'{profile["seed"]}): functions by share of the process\'s CPU samples.', '']
    for name, p in profile['processes'].items():
        cpu = profile['cpu_percent'].get(name)
        lines.append(f'**{name}** ({"-" if cpu is None else f"{cpu:.0f}"} % of a core)')
        if 'error' in p:
            lines += ['', f'not profiled: {p["error"]}', '']
            continue
        lines += ['', '| self | function | inclusive | function (slq_mpc) |', '|---|---|---|---|']
        rows = max(len(p['top_self'][:top]), len(p['top_inclusive'][:top]))
        for i in range(rows):
            a = p['top_self'][i] if i < len(p['top_self']) else ('', None)
            b = p['top_inclusive'][i] if i < len(p['top_inclusive']) else ('', None)
            lines.append(f'| {_share(a[1])} | `{a[0]}` | {_share(b[1])} | `{b[0]}` |')
        lines.append('')
    return lines


def _share(v) -> str:
    return '' if v is None else f'{100.0 * v:.1f} %'
