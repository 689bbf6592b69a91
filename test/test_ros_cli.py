"""`slq-mpc planner|controller|simulator` entry points: --help, a start with the defaults, a
bad parameter value as one line and exit status 2.

Domain 21.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from slq_mpc import cli

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('node, param', [('planner', 'replan_rate_hz'),
                                         ('controller', 'control_rate_hz')])
def test_ros_cli_help_lists_parameters(node, param, capsys):
    assert cli.main([node, '--help']) == 0
    out = capsys.readouterr().out
    assert f'slq-mpc {node}' in out and param in out


def test_ros_cli_controller_starts_with_defaults():
    env = dict(os.environ, ROS_DOMAIN_ID='21', PYTHONUNBUFFERED='1',
               RCUTILS_LOGGING_BUFFERED_STREAM='0')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    proc = subprocess.Popen([sys.executable, '-m', 'slq_mpc.cli', 'controller'], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = ''
    try:
        end = time.monotonic() + 60
        while 'controller at' not in out and time.monotonic() < end and proc.poll() is None:
            out += proc.stdout.readline()
        assert 'controller at 250.0 Hz' in out, out     # the default rate
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=15) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        proc.stdout.close()


@pytest.mark.parametrize('node, args, words', [
    ('controller', ['-p', 'plan_timeout_s:=-1.0'], 'plan_timeout_s=-1.0 s is not in (0, 60]'),
    ('planner', ['-p', 'horizon_s:=abc'], "horizon_s='abc': expected a number"),
    ('planner', ['-p', 'R_diag:=[1.0, 2.0]'], 'R_diag must have 9 entries'),
    ('simulator', ['-p', 'slip.chi:=0.5'], 'slip.chi=0.5 is not in [1, 10]'),
    ('controller', ['--params-file', '/nonexistent/params.yaml'], 'cannot start'),
])
def test_ros_cli_bad_parameter_is_one_line_and_exit_2(node, args, words):
    env = dict(os.environ, ROS_DOMAIN_ID='21')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    res = subprocess.run([sys.executable, '-m', 'slq_mpc.cli', node, '--ros-args', *args],
                         env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith(f'slq-mpc {node}:')]
    assert len(errors) == 1 and words in errors[0], res.stderr
    assert 'Traceback' not in res.stderr + res.stdout


def test_ros_cli_console_scripts_in_environment_bin():
    """pip puts the console scripts into the environment's bin/ (colcon into lib/slq_mpc:
    test_colcon_build); a legacy `setup.py develop` would follow setup.cfg's script_dir."""
    if sys.prefix == sys.base_prefix:
        pytest.skip('not in a virtual environment (e.g. a colcon / system install)')
    for exe in ('slq-mpc', 'planner', 'controller', 'simulator'):
        assert os.path.exists(os.path.join(sys.prefix, 'bin', exe)), exe


def test_ros_cli_demo_writes_to_docs_results_unless_told(tmp_path):
    """``slq-mpc demo`` without --json writes docs/results/demo_<experiment>.json and runs
    under out/demo; with --json next to it; --out wins (argument parsing only)."""
    from slq_mpc.bench.results import results_dir
    from slq_mpc.experiments import demo
    ap = demo._parser()
    assert demo.summary_paths(ap.parse_args(['--experiment', 'A'])) == (
        results_dir() / 'demo_A.json', Path('out') / 'demo')
    given = tmp_path / 'x' / 'B.json'
    assert demo.summary_paths(ap.parse_args(['--json', str(given)])) == (given, given.parent)
    assert demo.summary_paths(ap.parse_args(['--json', str(given), '--out', 'o'])) == (
        given, Path('o'))
