"""``slq-mpc bench replan`` and ``bench scaling`` on small settings (a few replans, one run
per horizon): the JSON's keys, times that are positive and ordered, rates and ratios that
follow from the recorded times, and the recorded settings; per robot (``--robot``, default
JSON name ``<command>_<robot>``) and with ``--docking-weight``."""
import json

import numpy as np
import pytest

from slq_mpc.bench import replan, scaling
from slq_mpc.bench.results import RESULTS_ENV
from slq_mpc.core.slq import SlqSettings
from slq_mpc.models.robot import load_robot
from slq_mpc.models.tasks import SCALING_HORIZONS_S

REPLANS = 3
RUN_KEYS = {'problem', 'nx', 'horizon_s', 'replans', 'period_s', 'nodes', 'cold_solve_s',
            'cold_iterations', 'replan_wall_median_s', 'replan_wall_p95_s',
            'replan_wall_max_s', 'replan_rate_hz_median', 'replan_rate_hz_p5',
            'iterations_median', 'iterations_max', 'status_counts', 'speedup_vs_cold',
            'line_search_failures'}
PLANNER_KEYS = {'ee_form', 'replans', 'cold_status', 'cold_iterations', 'cold_ise_g2',
                'status_counts', 'replan_wall_median_s', 'replan_wall_p95_s',
                'line_search_failures'}


def _check_run(r: dict, problem: str, nx: int = 9) -> None:
    """One form's warm replans: times [s] > 0 and ordered, rates [Hz] = 1 / time."""
    max_it = SlqSettings.from_config(section='receding_horizon').max_iterations
    assert RUN_KEYS <= set(r), RUN_KEYS - set(r)
    assert r['problem'] == problem and r['replans'] == REPLANS and r['nx'] == nx
    assert r['horizon_s'] == 15.0 and r['period_s'] == 0.01 and r['nodes'] > 100
    med, p95, top = r['replan_wall_median_s'], r['replan_wall_p95_s'], r['replan_wall_max_s']
    assert 0.0 < med <= p95 <= top < 10.0 and 0.0 < r['cold_solve_s'] < 60.0
    assert r['replan_rate_hz_median'] == pytest.approx(1.0 / med, rel=1e-12)
    assert r['replan_rate_hz_p5'] == pytest.approx(1.0 / p95, rel=1e-12)
    assert r['speedup_vs_cold'] == pytest.approx(r['cold_solve_s'] / med, rel=1e-12)
    assert 0 <= r['iterations_median'] <= r['iterations_max'] <= max_it
    assert 1 <= r['cold_iterations'] <= max_it
    assert sum(r['status_counts'].values()) == REPLANS
    assert r['line_search_failures'] == r['status_counts'].get('line_search_failed', 0)


def _check_planner(q: dict, cold=('converged',)) -> None:
    """The planner core's replans of IF1-reposition in one form (node settings)."""
    assert set(q) == PLANNER_KEYS
    assert q['replans'] == REPLANS and q['cold_status'] in cold
    assert 0.0 < q['replan_wall_median_s'] <= q['replan_wall_p95_s'] < 10.0
    assert sum(q['status_counts'].values()) == REPLANS
    assert q['cold_ise_g2'] >= 0.0 and (q['ee_form'] == 'position') == (q['cold_ise_g2'] > 0)


def test_bench_replan_cli_json(tmp_path):
    out = tmp_path / 'replan.json'
    assert replan.main(['--json', str(out), '--replans', str(REPLANS), '--seed', '3']) == 0
    d = json.loads(out.read_text())
    _check_run(d, 'if1_hold_velocity')
    assert d['robot'] == 'if1'
    pos = d['position_form']
    _check_run(pos, 'if1_hold_position')
    assert pos['median_vs_velocity'] == pytest.approx(
        pos['replan_wall_median_s'] / d['replan_wall_median_s'], rel=1e-12)
    assert pos['p95_vs_velocity'] == pytest.approx(
        pos['replan_wall_p95_s'] / d['replan_wall_p95_s'], rel=1e-12)
    pl = d['planner']
    assert set(pl) == {'velocity', 'position', 'median_vs_velocity', 'docking_weight'}
    assert pl['docking_weight'] == 0.0
    for form in ('velocity', 'position'):
        assert pl[form]['ee_form'] == form
        _check_planner(pl[form])
    assert pl['median_vs_velocity'] == pytest.approx(
        pl['position']['replan_wall_median_s'] / pl['velocity']['replan_wall_median_s'],
        rel=1e-12)
    meta = d['meta']['settings']
    assert meta['options'] == {'json': str(out), 'replans': REPLANS, 'seed': 3,
                               'robot': 'if1', 'docking_weight': 0.0}
    rh = SlqSettings.from_config(section='receding_horizon')
    assert meta['solver']['receding_horizon']['max_iterations'] == rh.max_iterations
    assert meta['solver']['receding_horizon']['rtol_forward'] == rh.rtol_forward


def test_bench_scaling_cli_json(tmp_path):
    out, png = tmp_path / 'scaling.json', tmp_path / 'scaling.png'
    assert scaling.main(['--json', str(out), '--runs', '1', '--png', str(png)]) == 0
    d = json.loads(out.read_text())
    assert {'problem', 'horizons_s', 'nodes', 'time_per_iteration_s', 'loglog_slope',
            'nodes_loglog_slope', 'iterations', 'status', 'runs', 'settings'} <= set(d)
    h = np.array(d['horizons_s'])
    assert d['problem'] == 'if1_hold_velocity' and d['runs'] == 1
    assert d['robot'] == 'if1' and d['nx'] == 9
    assert list(h) == list(SCALING_HORIZONS_S)
    tpi, nodes = np.array(d['time_per_iteration_s']), np.array(d['nodes'])
    assert len(tpi) == len(nodes) == len(d['iterations']) == len(d['status']) == len(h)
    assert np.all((tpi > 0) & (tpi < 10.0)) and np.all(np.diff(nodes) > 0)
    # the slopes are those of the recorded times and nodes
    assert d['loglog_slope'] == pytest.approx(np.polyfit(np.log(h), np.log(tpi), 1)[0],
                                              rel=1e-9)
    assert d['nodes_loglog_slope'] == pytest.approx(
        np.polyfit(np.log(h), np.log(nodes), 1)[0], rel=1e-9)
    assert 0.9 < d['nodes_loglog_slope'] < 1.1          # max_step_s bounds the node spacing
    assert all(1 <= k <= 30 for k in d['iterations'])
    rh = SlqSettings.from_config(section=scaling.SECTION)
    assert d['settings'] == {'rtol_forward': rh.rtol_forward, 'max_step_s': rh.max_step_s}
    solver = d['meta']['settings']['solver'][scaling.SECTION]
    assert solver['max_iterations'] == max(rh.max_iterations, 30)
    assert d['meta']['settings']['options']['runs'] == 1
    assert png.stat().st_size > 1000


def test_bench_replan_robot_default_json(tmp_path, monkeypatch):
    """``--robot tiago``: experiment B's hold task, JSON ``replan_tiago.json`` by default."""
    monkeypatch.setenv(RESULTS_ENV, str(tmp_path))
    assert replan.main(['--robot', 'tiago', '--replans', str(REPLANS)]) == 0
    d = json.loads((tmp_path / 'replan_tiago.json').read_text())
    nx = load_robot('tiago').nx
    assert d['robot'] == 'tiago' and d['nx'] == nx > 9
    _check_run(d, 'tiago_hold_velocity', nx)
    _check_run(d['position_form'], 'tiago_hold_position', nx)
    for form in ('velocity', 'position'):
        _check_planner(d['planner'][form], ('converged', 'max_iterations'))
    assert d['meta']['settings']['options']['robot'] == 'tiago'


def test_bench_replan_docking_weight(tmp_path):
    """``--docking-weight``: the planner's weight [1/m] is the one given, -1 the robot's."""
    out = tmp_path / 'replan.json'
    assert replan.main(['--json', str(out), '--replans', '1', '--docking-weight', '2.5']) == 0
    d = json.loads(out.read_text())
    assert d['planner']['docking_weight'] == 2.5
    assert d['meta']['settings']['options']['docking_weight'] == 2.5
    robot_w = replan.planner_runs(1, robot='omni_panda', docking_weight=-1.0)['docking_weight']
    assert robot_w == load_robot('omni_panda').docking_weight


def test_bench_scaling_robot_default_json(tmp_path, monkeypatch):
    """``--robot omni_panda --horizons``: JSON ``scaling_omni_panda.json`` by default, with
    the robot, its nx and the horizons given."""
    monkeypatch.setenv(RESULTS_ENV, str(tmp_path))
    assert scaling.main(['--robot', 'omni_panda', '--runs', '1', '--horizons', '2', '4']) == 0
    d = json.loads((tmp_path / 'scaling_omni_panda.json').read_text())
    assert d['robot'] == 'omni_panda' and d['nx'] == load_robot('omni_panda').nx
    assert d['problem'] == 'omni_panda_hold_velocity' and d['horizons_s'] == [2.0, 4.0]
    assert len(d['nodes']) == len(d['time_per_iteration_s']) == 2 and d['nodes'][1] > d['nodes'][0]
    assert d['meta']['settings']['options']['horizons'] == [2.0, 4.0]


def test_bench_robot_json_names():
    """The default JSON names: the command's for the IF1, ``<command>_<robot name>``
    otherwise (a robot YAML path by the name it gives)."""
    from slq_mpc.models.resources import robots_dir

    assert replan.robot_json_name('replan', 'if1') == 'replan'
    assert replan.robot_json_name('scaling', 'tiago') == 'scaling_tiago'
    assert replan.robot_json_name('replan', str(robots_dir() / 'omni_panda.yaml')) == \
        'replan_omni_panda'
