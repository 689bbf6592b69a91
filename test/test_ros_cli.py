"""`slq-mpc planner|controller` entry points: --help, and a start with config/ defaults.

Domain 21.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from slq_mpc import cli
from slq_mpc.config import config_path

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('node, param', [('planner', 'replan_rate_hz'),
                                         ('controller', 'control_rate_hz')])
def test_ros_cli_help_lists_parameters(node, param, capsys):
    assert cli.main([node, '--help']) == 0
    out = capsys.readouterr().out
    assert f'slq-mpc {node}' in out and param in out


def test_ros_cli_controller_starts_with_config_defaults():
    env = dict(os.environ, ROS_DOMAIN_ID='21', PYTHONUNBUFFERED='1',
               RCUTILS_LOGGING_BUFFERED_STREAM='0')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    proc = subprocess.Popen([sys.executable, '-m', 'slq_mpc.cli', 'controller'], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = ''
    try:
        end = time.monotonic() + 60
        while 'parameters from' not in out and time.monotonic() < end and proc.poll() is None:
            out += proc.stdout.readline()
        assert f'parameters from {config_path("controller")}' in out, out
        assert 'controller at 250.0 Hz' in out, out     # the rate of config/controller.yaml
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=15) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        proc.stdout.close()


def test_ros_cli_console_scripts_in_environment_bin():
    """pip puts the console scripts into the environment's bin/ (colcon into lib/slq_mpc:
    test_colcon_build); a legacy `setup.py develop` would follow setup.cfg's script_dir."""
    if sys.prefix == sys.base_prefix:
        pytest.skip('not in a virtual environment (e.g. a colcon / system install)')
    for exe in ('slq-mpc', 'planner', 'controller', 'simulator'):
        assert os.path.exists(os.path.join(sys.prefix, 'bin', exe)), exe


def test_ros_cli_demo_json_required_except_for_reference_bags(capsys):
    """``slq-mpc demo`` without --json is a usage error, as the README documents
    ``slq-mpc demo --reference-bags bags`` without one (argument parsing only)."""
    from slq_mpc import demo
    with pytest.raises(SystemExit) as exc:
        demo.main(['--experiment', 'B'])
    assert exc.value.code == 2
    assert '--json' in capsys.readouterr().err
