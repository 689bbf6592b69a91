"""``slq-mpc demo`` end to end: simulator, controller, planner and recorder as separate ROS 2
processes on their own domain; experiment B (seed 0: 2.46 m) runs to completion (slow:
~1.5 min)."""
import json
import os
import subprocess
import sys

import pytest

pytest.importorskip('rclpy')

REQUIRED = ('final_position_error_m', 'final_heading_error_rad', 'ee_minmax_mm', 'ee_std_mm',
            'replan_hz_median', 'replan_hz_p5', 'iterations_median',
            'controller_lateness_p99_ms', 'settle_time_s', 'meets_targets', 'replans',
            'bag')


@pytest.mark.slow
def test_demo_experiment_B_settles_with_valid_bag(tmp_path):
    out = tmp_path / 'demo_B.json'
    env = dict(os.environ, ROS_DOMAIN_ID='31', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    res = subprocess.run([sys.executable, '-m', 'slq_mpc.cli', 'demo', '--experiment', 'B',
                          '--runs', '1', '--json', str(out)], env=env, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert 'goal sent' in res.stdout and 'base' in res.stdout   # progress was printed
    summary = json.loads(out.read_text())
    (run,) = summary['runs']
    for key in REQUIRED:
        assert key in run, key
    assert run['status'] == 'settled'
    assert run['bag_valid'], run['bag_errors']
    assert run['final_position_error_m'] < 0.01
    assert run['final_heading_error_rad'] < 0.01
    assert run['replans'] > 100 and run['replan_hz_median'] > 10.0
    # held: the base moves 2.46 m, the end effector stays within 0.1 m of its hold point
    # (the < 20 mm target over 10 runs is a measurement, README "Results", not a unit test)
    assert run['ee_max_deviation_mm'] < 100.0
    assert (tmp_path / 'B_seed0' / 'overhead.png').stat().st_size > 10_000
    assert (out.parent / summary['ee_stats_png']).is_file()   # relative to the JSON
    assert summary['runs'][0]['overhead_png'] == os.path.join('B_seed0', 'overhead.png')
    assert summary['meta']['settings']['options']['json'] == str(out)
