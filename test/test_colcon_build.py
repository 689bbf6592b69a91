"""colcon builds slq_mpc as ros.ament_python; its executables resolve like ``ros2 run`` would
(ament index: get_package_prefix + lib/<pkg>/<exe>) and the nodes start. Domains 14-15."""
from __future__ import annotations

import os
import selectors
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    if shutil.which('colcon') is None:
        pytest.skip('colcon not installed')
    base = tmp_path_factory.mktemp('colcon')
    res = subprocess.run(
        ['colcon', '--log-base', str(base / 'log'), 'build', '--base-paths', str(REPO),
         '--build-base', str(base / 'build'), '--install-base', str(base / 'install')],
        cwd=base, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return base / 'install'


def _env(install: Path, domain: int) -> dict:
    env = dict(os.environ)
    prefix = install / 'slq_mpc'
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    # what `source install/setup.bash` does for this package (its hooks set these two)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [str(prefix)] + [p for p in [env.get('AMENT_PREFIX_PATH', ''), sys.prefix] if p])
    env['PYTHONPATH'] = os.pathsep.join([str(site)] + [p for p in [env.get('PYTHONPATH')] if p])
    env['ROS_DOMAIN_ID'] = str(domain)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_LOGGING_BUFFERED_STREAM'] = '0'
    env.pop('SLQ_MPC_CONFIG_DIR', None)
    return env


def test_colcon_build_is_ament_python(colcon_install):
    prefix = colcon_install / 'slq_mpc'
    hooks = prefix / 'share' / 'slq_mpc' / 'hook'
    assert (hooks / 'ament_prefix_path.dsv').is_file(), 'built as plain python, not ament'
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'slq_mpc').is_file()
    for name in ('slq_mpc', 'solver', 'if1'):
        assert (prefix / 'share' / 'slq_mpc' / 'config' / f'{name}.yaml').is_file()


def _resolve(env: dict, exe: str) -> Path:
    code = ('import os, sys\n'
            'from ament_index_python.packages import get_package_prefix\n'
            f'print(os.path.join(get_package_prefix("slq_mpc"), "lib", "slq_mpc", "{exe}"))\n')
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                         text=True, timeout=60, check=True).stdout.strip()
    return Path(out)


@pytest.mark.parametrize('exe', ['planner', 'controller', 'simulator', 'slq-mpc'])
def test_colcon_executables_resolve_through_ament_index(colcon_install, exe):
    path = _resolve(_env(colcon_install, 14), exe)
    assert path == colcon_install / 'slq_mpc' / 'lib' / 'slq_mpc' / exe
    assert path.is_file() and os.access(path, os.X_OK)


def _start_and_wait(cmd, env, marker: str, timeout_s: float = 120.0) -> str:
    """Start ``cmd``, wait for ``marker`` in its output, then stop it; return the output."""
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    out = ''
    try:
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        end = time.monotonic() + timeout_s
        while marker not in out and time.monotonic() < end and proc.poll() is None:
            if sel.select(timeout=0.5):
                line = proc.stdout.readline()
                out += line
        assert marker in out, f'{cmd[0]} did not print {marker!r}:\n{out}'
    finally:
        if proc.poll() is None:
            proc.send_signal(subprocess.signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        proc.stdout.close()
    return out


@pytest.mark.parametrize('exe, ready', [
    ('controller', 'controller at 125.0 Hz'),
    ('planner', 'planner ready'),
])
def test_colcon_node_starts_with_installed_config(colcon_install, exe, ready):
    env = _env(colcon_install, 15)
    path = _resolve(env, exe)
    args = ['--ros-args', '-p', 'control_rate_hz:=125.0'] if exe == 'controller' else []
    out = _start_and_wait([str(path)] + args, env, ready)
    # the robot description is the installed one (share/slq_mpc/config), found via ament
    share_cfg = (colcon_install / 'slq_mpc' / 'share' / 'slq_mpc' / 'config' / 'robots'
                 / 'if1.yaml')
    assert f"robot 'if1' from {share_cfg}" in out, out
    assert 'Traceback' not in out
