"""The live view's time series (slq_mpc.experiments.live_metrics), ROS-free."""
import math

import numpy as np
import pytest

from slq_mpc.experiments import live_metrics as lm


def test_rate_meter_counts_the_last_window():
    m = lm.RateMeter(window_s=1.0)
    assert m.rate(0.0) == 0.0
    for k in range(31):                       # 10 Hz for 3 s
        m.add(0.1 * k)
    assert m.rate(3.0) == pytest.approx(10.0)
    assert m.total == 31
    assert m.rate(10.0) == 0.0                # nothing in the last second
    assert m.total == 31


def test_throttle_passes_at_most_the_rate():
    th = lm.Throttle(10.0)
    passed = [t for t in np.arange(0.0, 1.0, 0.01) if th.ready(t)]
    assert len(passed) == 10 and passed[0] == 0.0
    assert all(th2 - th1 >= 0.1 - 1e-9 for th1, th2 in zip(passed, passed[1:]))


def test_tracking_errors_to_goal_plan_and_estimate():
    path_t = np.array([1.0, 2.0, 3.0])
    path_xy = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]])
    e = lm.tracking_errors(2.5, (1.5, 0.1, 3.1), goal=(4.0, 1.0, -3.1), path_t=path_t,
                           path_xy=path_xy, estimate=(1.5, 0.4, 3.0))
    assert e['base_to_goal_m'] == pytest.approx(math.hypot(2.5, 0.9))
    assert e['heading_to_goal_rad'] == pytest.approx(2 * math.pi - 6.2)   # wrapped
    assert e['base_to_plan_m'] == pytest.approx(math.hypot(0.0, 0.4))
    assert e['estimate_error_m'] == pytest.approx(0.3)
    late = lm.tracking_errors(3.5, (0.0, 0.0, 0.0), path_t=path_t, path_xy=path_xy)
    assert late['base_to_plan_m'] is None and late['base_to_goal_m'] is None


def test_ee_deviation_and_diagnostic_numbers():
    d = lm.ee_deviation(4.0, (1.003, 2.0, 1.796), (1.0, 2.0, 1.8))
    assert d['deviation_mm'] == pytest.approx(5.0)
    assert (d['dx_mm'], d['dz_mm']) == (pytest.approx(3.0), pytest.approx(-4.0))
    assert lm.number('12.5') == 12.5
    assert lm.number(None) is None and lm.number('nan') is None and lm.number('x') is None
