"""``slq-mpc report``: results tables rendered from docs/results JSONs, the marked blocks of
README.md and docs/*.md replaced, ``--check`` failing on a hand-edited table, and the
repository's published tables equal to what their JSONs render."""
import json
from pathlib import Path

import pytest

from slq_mpc.bench import report
from slq_mpc.bench.report import ReportError

ROOT = Path(__file__).resolve().parents[1]

META = dict(git=dict(commit='0123456789abcdef0123', dirty=False),
            command='/opt/venv/bin/slq-mpc bench replan --replans 4', settings={'replans': 4},
            date_utc='2026-01-02T03:04:05+00:00',
            machine=dict(cpu_model='Test CPU 9000', cores=2, python='3.11.2', platform='Linux'))

REPLAN = dict(problem='if1_hold_velocity', horizon_s=15.0, replans=4, period_s=0.01, nodes=151,
              cold_solve_s=0.040, cold_iterations=9, replan_wall_median_s=0.005,
              replan_wall_p95_s=0.008, replan_wall_max_s=0.009, replan_rate_hz_median=200.0,
              replan_rate_hz_p5=125.0, iterations_median=0.0, iterations_max=2,
              status_counts={'converged': 4}, speedup_vs_cold=8.0)

SCALING = dict(problem='if1_hold_velocity', horizons_s=[5.0, 10.0, 20.0], nodes=[51, 101, 201],
               time_per_iteration_s=[0.001, 0.002, 0.0045], loglog_slope=1.08,
               nodes_loglog_slope=0.99, iterations=[8, 7, 9],
               status=['converged', 'converged', 'max_iterations'], runs=1, settings={})


def _write(results: Path, name: str, payload: dict, meta: dict | None = META) -> Path:
    results.mkdir(parents=True, exist_ok=True)
    path = results / f'{name}.json'
    data = dict(payload, meta=meta) if meta is not None else dict(payload)
    path.write_text(json.dumps(data), encoding='utf-8')
    return path


def _tree(tmp_path: Path, readme: str, page: str = '') -> Path:
    (tmp_path / 'docs' / 'results').mkdir(parents=True)
    (tmp_path / 'README.md').write_text(readme, encoding='utf-8')
    if page:
        (tmp_path / 'docs' / 'page.md').write_text(page, encoding='utf-8')
    return tmp_path


def _block(name: str, body: str = 'stale') -> str:
    return f'<!-- results:{name} -->\n{body}\n<!-- /results:{name} -->'


def test_report_replan_headline_is_the_ratio_to_the_cold_solve_of_the_same_run(tmp_path):
    _write(tmp_path, 'replan', REPLAN)
    text = report.render_block('replan', tmp_path)
    first = text.splitlines()[2]
    # the ratio row comes first and equals cold / median warm of the fixture
    assert 'speed-up over the cold solve' in first
    assert f'**{REPLAN["cold_solve_s"] / REPLAN["replan_wall_median_s"]:.1f}x**' in first
    # absolute times are labelled with the machine
    assert '| cold solve (baseline), wall [ms] on Test CPU 9000, 2 cores | 40.0' in text
    assert '| warm replan, wall median / p95 [ms] | 5.00 / 8.00 |' in text


def test_report_provenance_line_names_command_commit_date_and_machine(tmp_path):
    _write(tmp_path, 'replan', REPLAN)
    last = report.render_block('replan', tmp_path).splitlines()[-1]
    assert last == ('command: `slq-mpc bench replan --replans 4`; commit `0123456789`; '
                    '2026-01-02; machine: Test CPU 9000, 2 cores, Python 3.11.2.')


def test_report_provenance_marks_a_modified_tree_and_python_m_commands():
    meta = dict(META, git=dict(commit='abcdef1234567', dirty=True),
                command='/usr/bin/python3 -m slq_mpc.cli bench scaling --runs 1')
    line = report.provenance(meta)
    assert line.startswith('command: `slq-mpc bench scaling --runs 1`; commit `abcdef1234` '
                           'with uncommitted changes;')
    # a console script as the interpreter runs it (sys.orig_argv)
    script = report.provenance(dict(META, command='/v/bin/python3 /v/bin/slq-mpc demo --runs 3'))
    assert script.startswith('command: `slq-mpc demo --runs 3`;')


def test_report_scaling_ratios_to_the_shortest_horizon(tmp_path):
    _write(tmp_path, 'scaling', SCALING)
    rows = [r for r in report.render_block('scaling', tmp_path).splitlines()
            if r.startswith('| 20 |')]
    (row,) = rows
    cells = [c.strip() for c in row.strip('|').split('|')]
    assert cells[1] == '4.0'                                     # horizon ratio 20 / 5
    assert cells[2] == f'**{0.0045 / 0.001:.2f}**'               # time per iteration ratio
    assert cells[4] == '4.50' and cells[6] == 'max_iterations'   # ms; status


def test_report_peers_ratio_columns_and_full_view(tmp_path):
    rows = [dict(solver='slq_mpc', cpu_s=0.02, iterations=6, converged=True,
                 cpu_speedup_of_slq=1.0, cost_ratio_to_slq=1.0, ise_ratio_to_slq=1.0),
            dict(solver='ipopt-ms-jit', cpu_s=0.05, iterations=4, converged=True,
                 cpu_speedup_of_slq=2.5, cost_ratio_to_slq=1.01, ise_ratio_to_slq=30.0),
            dict(solver='ipopt-ms-sx', cpu_s=0.08, iterations=4, converged=True,
                 cpu_speedup_of_slq=4.0, cost_ratio_to_slq=1.01, ise_ratio_to_slq=30.0),
            dict(solver='fatrop-ms-jit', error='did not build')]
    peers = dict(problems=[dict(name='P', horizon_s=5.0, intervals=50, solvers=rows)],
                 scaling=[], setup=dict(runs=3))
    _write(tmp_path, 'peers', peers)
    compact = report.render_block('peers', tmp_path)
    assert '| problem | slq_mpc CPU [s] on Test CPU 9000, 2 cores (iterations) | ipopt-ms-jit ' \
           '| fatrop-ms-jit |' in compact                     # JIT peers only
    assert '| P (5 s, 50 intervals) | 0.0200 (6) | **2.50** | - |' in compact
    full = report.render_block('peers.full', tmp_path)
    assert '| P (5 s, 50 intervals) | ipopt-ms-sx | **4.00** | 1.0100 | 30 | 4 | yes | 0.0800 |' \
        in full
    assert 'fatrop-ms-jit | error: did not build' in full
    with pytest.raises(ReportError, match='no view'):
        report.render_block('peers.wide', tmp_path)


def test_report_table_without_json_says_which_command_measures_it(tmp_path):
    assert report.render_block('table1', tmp_path) == (
        'Not yet measured: run `slq-mpc bench table1 --runs 20` '
        '(writes docs/results/table1.json).')


def test_report_refuses_a_json_without_meta(tmp_path):
    _write(tmp_path, 'replan', REPLAN, meta=None)
    with pytest.raises(ReportError, match=r'replan\.json: no meta block'):
        report.render_block('replan', tmp_path)
    _write(tmp_path, 'replan', REPLAN, meta={'git': {}, 'command': 'x'})
    with pytest.raises(ReportError, match='lacks settings, date_utc, machine'):
        report.render_block('replan', tmp_path)


def test_report_refuses_unknown_tables_and_missing_fields(tmp_path):
    with pytest.raises(ReportError, match="'nosuch'.*known tables"):
        report.render_block('nosuch', tmp_path)
    _write(tmp_path, 'replan', {'problem': 'x'})
    with pytest.raises(ReportError, match='missing or bad field'):
        report.render_block('replan', tmp_path)


def test_report_generic_table_of_a_json_with_its_own_table(tmp_path):
    _write(tmp_path, 'network', {'table': {'columns': ['link', 'ratio'],
                                           'rows': [['loopback', '1.00'], ['wifi', '3.20']]}})
    lines = report.render_block('network', tmp_path).splitlines()
    assert lines[:4] == ['| link | ratio |', '|---|---|', '| loopback | 1.00 |',
                         '| wifi | 3.20 |']


def test_report_replaces_only_marked_blocks_and_check_detects_edits(tmp_path):
    readme = f'# title\n\ntext before\n\n{_block("replan")}\n\ntext after\n'
    page = f'intro\n{_block("scaling")}\n{_block("table1")}\nend\n'
    root = _tree(tmp_path, readme, page)
    _write(root / 'docs' / 'results', 'replan', REPLAN)
    _write(root / 'docs' / 'results', 'scaling', SCALING)
    assert sorted(report.report(root, check=True)) == [
        'README.md: replan', 'docs/page.md: scaling', 'docs/page.md: table1']
    assert (root / 'README.md').read_text() == readme               # --check wrote nothing
    assert sorted(report.report(root)) == [
        'README.md: replan', 'docs/page.md: scaling', 'docs/page.md: table1']
    new = (root / 'README.md').read_text()
    expected = _block('replan', report.render_block('replan', root / 'docs' / 'results'))
    assert new == f'# title\n\ntext before\n\n{expected}\n\ntext after\n'
    assert (root / 'docs' / 'page.md').read_text().startswith('intro\n<!-- results:scaling')
    assert report.report(root, check=True) == []                    # idempotent
    edited = new.replace('| **8.0x** |', '| **9.0x** |')
    assert edited != new
    (root / 'README.md').write_text(edited)
    assert report.report(root, check=True) == ['README.md: replan']
    assert report.main(['--root', str(root), '--check']) == 1
    assert report.main(['--root', str(root)]) == 0
    assert report.main(['--root', str(root), '--check']) == 0
    assert (root / 'README.md').read_text() == new


def test_report_cli_exit_2_names_the_file_of_a_bad_json(tmp_path, capsys):
    root = _tree(tmp_path, f'{_block("replan")}\n')
    _write(root / 'docs' / 'results', 'replan', REPLAN, meta=None)
    assert report.main(['--root', str(root), '--check']) == 2
    err = capsys.readouterr().err
    assert 'README.md' in err and 'replan.json: no meta block' in err


def test_report_repository_tables_equal_their_json():
    """Every published table is what ``slq-mpc report`` renders from docs/results: a
    hand-edited table or a JSON newer than its table fails here."""
    assert report.report(ROOT, check=True) == [], 'run `slq-mpc report`'


def test_report_repository_results_all_have_meta_and_a_marker():
    results = ROOT / 'docs' / 'results'
    names = {n.partition('.')[0] for n in report.marker_names(ROOT)}
    for path in sorted(results.glob('*.json')):
        report.load_result(path)
        assert path.stem in names, f'{path.name} is published nowhere'
    for name in names:
        assert name in report.TABLES or (results / f'{name}.json').is_file(), name


DEMO_RUN = dict(seed=3, status='settled', final_position_error_m=0.0042,
                final_heading_error_rad=0.003, ee_minmax_mm=[12.0, 7.5, 0.6],
                ee_std_mm=[3.0, 2.0, 0.1], replan_hz_median=71.6, replan_hz_p5=30.2,
                controller_lateness_p99_ms=0.85, settle_time_s=21.3, meets_targets=True)
FIXTURES = {
    'table1': dict(tasks=[dict(name='IF1-inf', horizon_s=5.0, iterations=6,
                               constraint_ise=1.9e-6, converged=True, cpu_time_s=0.0201,
                               runs=20, paper=dict(iterations=8, ise_bound=1e-4,
                                                   cpu_time_s=0.091),
                               original_rule=dict(iterations=4, cpu_time_s=0.013))]),
    'peers_precision': dict(setup=dict(cost_tol=0.005), precision=[dict(name='IF2-A', summary=[
        dict(solver='fatrop-foh-jit', min_matched_speedup=15.5, at_intervals=60,
             min_interpolated_speedup=23.4, unmatched_intervals=[])])]),
    'demo_B': dict(runs=[DEMO_RUN], sync='realtime',
                   targets=dict(final_position_error_m=0.005, final_heading_error_rad=0.01,
                                ee_minmax_mm=20.0, final_errors_read_after_settling_s=5.0),
                   aggregate=dict(runs=1, all_settled=True, all_bags_valid=True,
                                  runs_meeting_targets=1, max_final_position_error_m=0.0042,
                                  max_final_heading_error_rad=0.003,
                                  max_ee_minmax_mm=[12.0, 7.5, 0.6])),
    'soak': dict(settings=dict(rtf=5.25), sim_minutes=30.0, wall_minutes=5.7,
                 real_time_factor_achieved=5.25, deaths={}, rss_growth={'planner': 0.0074},
                 goals_sent=60, goals_reached=14, goals_completed=59, goals_missed=0,
                 controller_lateness_p99_ms=0.62, controller_lateness_max_ms=7.5,
                 controller_ticks=450000, controller_ticks_late_over_10ms=0,
                 command_gaps_over_2_periods_sim=10, track_commands_received=100,
                 planner_solves=5983, planner_overruns=446, planner_rejected_solves=0),
    'estimator': dict(runs=[dict(bag='out/demo/B_seed0/bag', minmax=[9.0, 5.0, 2.0],
                                 rms=[3.0, 1.5, 0.6], worst_position_mm=9.5, worst_t_s=12.25,
                                 poses_gated=3, offsets_absorbed=0)]),
}
EXPECTED_ROW = {
    'table1': '| IF1-inf | 5 | 6 (8) | 1.9e-06 (< 1e-04) | yes | 0.020 (0.09) | 4, 0.013 |',
    'peers_precision': '| IF2-A | fatrop-foh-jit | **15.50x** | 60 intervals | 23.40 | none |',
    'demo_B': '| 3 | settled | 21.3 | 4.2 | 3.0 | 12.0 / 7.5 / 0.6 | 3.0 / 2.0 / 0.1 | 72 / 30 '
              '| 0.85 | met |',
    'soak': '| memory (RSS) growth after the warm-up | planner 0.74 % |',
    'estimator': '| out/demo/B_seed0/bag | 9.0 / 5.0 / 2.0 | 3.0 / 1.5 / 0.6 | 9.5 at 12.25 '
                 '| 3 | 0 |',
}


@pytest.mark.parametrize('name', sorted(FIXTURES))
def test_report_renders_each_table_from_its_fields(name, tmp_path):
    _write(tmp_path, name, FIXTURES[name])
    lines = report.render_block(name, tmp_path).splitlines()
    assert EXPECTED_ROW[name] in lines
    assert lines[-1].startswith('command: `slq-mpc bench replan --replans 4`; commit ')
