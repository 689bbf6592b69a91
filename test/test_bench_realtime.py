"""``slq-mpc bench realtime``: its aggregation, target checks and Markdown (synthetic runs;
the benchmark itself runs the nodes and is a measurement, not a test)."""
from __future__ import annotations

import os

import pytest

pytest.importorskip('rclpy')

from slq_mpc.bench import realtime  # noqa: E402
from slq_mpc.bench.report_realtime import render_realtime  # noqa: E402


def _run(**kw):
    row = dict(seed=0, status='settled', final_position_error_m=0.003,
               final_heading_error_rad=0.004, ee_minmax_mm=[5.0, 6.0, 1.0], replans=900,
               statistics_reset=True, wall_s=40.0,
               cpu_percent={'simulator': 40.0, 'controller': 20.0, 'planner': 60.0,
                            'recorder': 5.0, 'monitor': 3.0},
               cpu_total_percent=128.0, lateness_p50_ms=0.05, lateness_p99_ms=0.4,
               lateness_max_ms=3.0, ticks=10000, ticks_late_over_1ms=20,
               ticks_late_over_10ms=0, plan_age_p50_ms=12.0, plan_age_p99_ms=30.0,
               fresh_command_fraction=0.998, control_steps=10000, replan_hz_median=90.0,
               replan_hz_p5=60.0)
    row.update(kw)
    return row


def test_aggregate_takes_the_worst_run():
    agg = realtime.aggregate([_run(), _run(lateness_max_ms=12.0, replan_hz_p5=30.0,
                                           fresh_command_fraction=0.97,
                                           cpu_total_percent=160.0)])
    assert agg['lateness_max_ms'] == 12.0
    assert agg['replan_hz_p5_min'] == 30.0
    assert agg['fresh_command_fraction_min'] == 0.97
    assert agg['cpu_total_percent_max'] == 160.0
    assert agg['cpu_percent_mean']['planner'] == 60.0


def test_targets_use_the_solo_rate_where_it_is_lower():
    agg = realtime.aggregate([_run()])
    fast = realtime.check_targets(agg, solo_hz=250.0)
    slow = realtime.check_targets(agg, solo_hz=80.0)
    assert fast['replan_hz_median'] == {'value': 90.0, 'bound': 100.0, 'met': False}
    assert slow['replan_hz_median']['bound'] == 80.0 and slow['replan_hz_median']['met']
    assert slow['replan_hz_p5'] == {'value': 60.0, 'bound': 45.0, 'met': True}
    assert all(slow[k]['met'] for k in ('lateness_p99_ms', 'lateness_max_ms',
                                        'fresh_command_fraction', 'cpu_total_percent'))
    late = realtime.check_targets(realtime.aggregate([_run(lateness_p99_ms=1.5)]), 80.0)
    assert not late['lateness_p99_ms']['met']


def test_a_missing_measurement_is_not_met():
    agg = realtime.aggregate([_run(lateness_p99_ms=None, lateness_max_ms=None)])
    t = realtime.check_targets(agg, 80.0)
    assert not t['lateness_p99_ms']['met'] and t['lateness_p99_ms']['value'] is None


def test_markdown_has_one_row_per_series_and_every_target():
    runs = [_run()]
    agg = realtime.aggregate(runs)
    series = [dict(series=n, busy_processes=0, runs=runs, aggregate=agg,
                   targets=realtime.check_targets(agg, 120.0)) for n in realtime.SERIES]
    solo = {'replan_rate_hz_median': 120.0, 'replan_wall_median_s': 1 / 120.0}
    md = '\n'.join(render_realtime({'solo_replan': solo, 'series': series}))
    assert md.count('| idle |') == 1 + len(series[0]['targets'])
    assert '| 0.75 |' in md          # replanning in the loop over the solo rate: 90 / 120


def test_process_cpu_time_reads_proc():
    t = realtime.process_cpu_s(os.getpid())
    assert t is not None and t > 0.0
    assert realtime.process_cpu_s(2 ** 22 + 12345) is None


def test_collapsed_stacks_reduce_to_self_and_inclusive_shares():
    from slq_mpc.bench.profile import summarize_collapsed
    text = ('main (/x/slq_mpc/ros/node_main.py:10);spin (/usr/lib/rclpy/executors.py:5);'
            'wait (/usr/lib/rclpy/executors.py:9) 30\n'
            'main (/x/slq_mpc/ros/node_main.py:10);_tick (/x/slq_mpc/ros/controller_node.py:3);'
            'step (/x/slq_mpc/mpc/control.py:7) 60\n'
            'main (/x/slq_mpc/ros/node_main.py:10);_tick (/x/slq_mpc/ros/controller_node.py:4) '
            '10\n'
            'garbage line\n')
    s = summarize_collapsed(text)
    assert s.samples == 100
    assert s.top_self[0] == ['step (slq_mpc/mpc/control.py)', 0.6]
    assert ['wait (executors.py)', 0.3] in s.top_self
    incl = dict(s.top_inclusive)
    assert incl['main (slq_mpc/ros/node_main.py)'] == 1.0
    assert incl['_tick (slq_mpc/ros/controller_node.py)'] == pytest.approx(0.7)
    assert 'wait (executors.py)' not in incl


def test_node_parameters_from_the_command_line():
    assert realtime.parse_node_params(['simulator.realtime_priority=70',
                                       'planner.replan_rate_hz=50.5']) == {
        'simulator': {'realtime_priority': 70}, 'planner': {'replan_rate_hz': 50.5}}
    for bad in ('simulator=3', 'robot.x=1', 'planner.rate'):
        with pytest.raises(ValueError, match='NODE.PARAM=VALUE'):
            realtime.parse_node_params([bad])
