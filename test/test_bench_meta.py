"""Provenance of the benchmark JSON: the ``meta`` block of slq_mpc.bench.common and the
scaling and replan commands that write it."""
import json
import os
import platform
import shlex
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest

from slq_mpc.bench import common, replan, scaling
from slq_mpc.core.slq import Status

ROOT = Path(__file__).resolve().parents[1]


def _git_head():
    try:
        res = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=ROOT, capture_output=True,
                             text=True, check=False)
    except OSError:
        return None
    return res.stdout.strip() if res.returncode == 0 else None


def test_run_metadata_records_commit_command_date_and_machine():
    meta = common.run_metadata({'runs': 3})
    assert meta['settings'] == {'runs': 3}
    head = _git_head()
    assert meta['git']['commit'] == head
    assert isinstance(meta['git']['dirty'], bool) if head else meta['git']['dirty'] is None
    assert meta['command'] == shlex.join(sys.orig_argv)
    date = datetime.fromisoformat(meta['date_utc'])
    assert date.tzinfo == timezone.utc
    assert abs((datetime.now(timezone.utc) - date).total_seconds()) < 60
    m = meta['machine']
    assert m['cores'] == os.cpu_count() and m['python'] == platform.python_version()
    assert m['platform'] == platform.platform() and isinstance(m['cpu_model'], str)
    if Path('/proc/cpuinfo').exists() and 'model name' in Path('/proc/cpuinfo').read_text():
        assert m['cpu_model']


def test_run_metadata_outside_a_repository(monkeypatch):
    monkeypatch.setattr(common, '_git', lambda *args: None)
    assert common.run_metadata({})['git'] == {'commit': None, 'dirty': None}


def test_write_json_adds_meta_and_writes_plain_values(tmp_path):
    path = tmp_path / 'a' / 'b.json'
    status = list(Status)[0]
    out = common.write_json(path, {'x': np.float64(1.5), 'v': np.arange(3), 'p': Path('/q'),
                                   's': status}, {'json': path})
    data = json.loads(path.read_text(encoding='utf-8'))
    assert list(data) == ['x', 'v', 'p', 's', 'meta'] and list(out) == list(data)
    assert (data['x'], data['v'], data['p'], data['s']) == (1.5, [0, 1, 2], '/q',
                                                            status.value)
    assert data['meta']['settings'] == {'json': str(path)}
    with pytest.raises(TypeError, match='object'):
        common.write_json(path, {'bad': object()}, {})


def test_bench_scaling_cli_writes_its_keys_and_meta(tmp_path):
    path = tmp_path / 'scaling.json'
    assert scaling.main(['--json', str(path), '--runs', '1']) == 0
    data = json.loads(path.read_text())
    assert list(data) == ['problem', 'horizons_s', 'nodes', 'time_per_iteration_s',
                          'loglog_slope', 'nodes_loglog_slope', 'iterations', 'status',
                          'runs', 'settings', 'robot', 'nx', 'meta']
    assert data['problem'] == 'if1_hold_velocity'
    assert data['horizons_s'] == [5.0, 10.0, 15.0, 30.0, 60.0]
    solver = data['meta']['settings']['solver']['receding_horizon']
    assert solver['max_iterations'] >= 30 and solver['max_step_s'] == data['settings'][
        'max_step_s']
    assert data['meta']['settings']['options']['runs'] == 1


def test_bench_replan_cli_writes_meta(tmp_path):
    path = tmp_path / 'replan.json'
    assert replan.main(['--json', str(path), '--replans', '2']) == 0
    data = json.loads(path.read_text())
    assert data['replans'] == 2 and data['problem'] == 'if1_hold_velocity'
    assert data['meta']['settings']['options'] == {'json': str(path), 'replans': 2, 'seed': 0,
                                                   'robot': 'if1', 'docking_weight': 0.0}
    assert 'receding_horizon' in data['meta']['settings']['solver']


def test_results_default_path_and_its_override(tmp_path, monkeypatch):
    from slq_mpc.bench import results
    monkeypatch.delenv(results.RESULTS_ENV, raising=False)
    assert results.results_dir() == ROOT / 'docs' / 'results'
    assert results.json_path(None, 'replan') == ROOT / 'docs' / 'results' / 'replan.json'
    assert results.json_path(tmp_path / 'x.json', 'replan') == tmp_path / 'x.json'
    monkeypatch.setenv(results.RESULTS_ENV, str(tmp_path))
    assert results.json_path(None, 'soak') == tmp_path / 'soak.json'


def test_bench_estimator_and_soak_write_meta_to_the_results_dir(tmp_path, monkeypatch):
    """Without --json both write <results>/<name>.json with a meta block (their runs are
    replaced by stand-ins: only the writing is checked)."""
    from slq_mpc.bench import estimator
    from slq_mpc.bench.results import RESULTS_ENV
    from slq_mpc.experiments import soak
    monkeypatch.setenv(RESULTS_ENV, str(tmp_path))
    monkeypatch.setattr(estimator, 'load_run', lambda bag: ())
    monkeypatch.setattr(estimator, '_row', lambda name, run, s, enc: dict(
        bag=name, minmax=[1.0, 2.0, 0.5]))
    assert estimator.main(['some/bag']) == 0
    data = json.loads((tmp_path / 'estimator.json').read_text())
    assert data['runs'] == [{'bag': 'some/bag', 'minmax': [1.0, 2.0, 0.5]}]
    assert data['meta']['settings']['options']['json'] is None
    assert data['meta']['settings']['estimator'] == data['settings']
    monkeypatch.setattr(soak, 'run', lambda s, out: {'deaths': {}, 'rss_growth': {'a': 0.01},
                                                     'goals_missed': 0,
                                                     'sim_minutes': s.sim_minutes})
    assert soak.main(['--sim-minutes', '2']) == 0
    data = json.loads((tmp_path / 'soak.json').read_text())
    assert data['sim_minutes'] == 2.0 and data['meta']['settings']['options']['sim_minutes'] == 2
    assert data['meta']['git']['commit'] == _git_head()
