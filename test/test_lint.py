"""flake8 (ROS style: 99 columns, config in setup.cfg) over the package and the tests."""
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_lint_flake8_clean():
    pytest.importorskip('flake8')
    res = subprocess.run([sys.executable, '-m', 'flake8', 'slq_mpc', 'test', 'setup.py'],
                         cwd=ROOT, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
