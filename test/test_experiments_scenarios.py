"""Experiment set-ups and the settle rule of the closed-loop metrics (ROS-free)."""
from __future__ import annotations

import numpy as np
import pytest

from slq_mpc.errors import ConfigError
from slq_mpc.experiments.metrics import (FINAL_AFTER_S, NEAR_POSITION_M, RunMetrics,
                                         SettleWatch, meets_targets)
from slq_mpc.experiments.scenarios import (IK_TOLERANCE_M, R_FIRST_SEED, R_MAX_HEADING_RAD,
                                           R_MAX_LATERAL_M, experiment)
from slq_mpc.models.if1 import If1Params, ee_position


def test_experiment_r_draws_reachable_unseen_goals():
    params = If1Params.from_config()
    goals = []
    for seed in range(R_FIRST_SEED, R_FIRST_SEED + 10):
        exp = experiment('R', seed, params)
        (goal,) = exp.waypoints
        goals.append(goal)
        assert abs(goal[1]) <= R_MAX_LATERAL_M and abs(goal[2]) <= R_MAX_HEADING_RAD
        assert np.linalg.norm(ee_position(params, exp.x0) - exp.ee_hold) < IK_TOLERANCE_M
        np.testing.assert_array_equal(experiment('R', seed, params).waypoints, exp.waypoints)
    goals = np.array(goals)
    # the set covers turns both ways and offsets to both sides, some beyond 30 deg
    assert goals[:, 2].min() < -0.5 and goals[:, 2].max() > 0.5
    assert goals[:, 1].min() < -0.2 and goals[:, 1].max() > 0.2


def test_experiment_r_refuses_the_tuning_seeds():
    with pytest.raises(ConfigError, match='seeds >= 1000'):
        experiment('R', 5)


def _poses(t, goal, approach_s):
    """A base that drives to ``goal`` linearly over ``approach_s``, then stays."""
    a = np.clip(t / approach_s, 0.0, 1.0)[:, None]
    return a * np.asarray(goal)[None, :]


def test_settle_watch_waits_for_stillness_then_five_seconds():
    goal = np.array([1.0, 0.0, 0.3])
    t = np.arange(0.0, 20.0, 0.1)
    watch = SettleWatch(goal)
    done_at = None
    for ti, p in zip(t, _poses(t, goal, 8.0)):
        if watch.update(ti, p):
            done_at = ti
            break
    # near the goal (5 cm) from ~7.6 s on, but still only once it stopped at 8 s + 1 s window
    assert 8.9 <= watch.settled_at <= 9.2, watch.settled_at
    assert done_at == pytest.approx(watch.settled_at + FINAL_AFTER_S, abs=0.11)


def test_settle_watch_ignores_a_base_parked_off_goal():
    goal = np.array([1.0, 0.0, 0.0])
    watch = SettleWatch(goal)
    off = goal + [2 * NEAR_POSITION_M, 0.0, 0.0]
    assert not any(watch.update(t, off) for t in np.arange(0.0, 30.0, 0.1))
    assert watch.settled_at is None


def test_settle_watch_ignores_a_base_creeping_through_the_goal():
    goal = np.array([1.0, 0.0, 0.0])
    watch = SettleWatch(goal)
    for t in np.arange(0.0, 30.0, 0.1):          # 5 mm/s through the goal region
        watch.update(t, np.array([0.95 + 0.005 * t, 0.0, 0.0]))
    assert watch.settled_at is None


def test_meets_targets_checks_every_bound():
    good = RunMetrics(0.004, 0.009, (10.0, 19.0, 5.0), (1.0, 1.0, 1.0), 12.0, 30.0)
    assert meets_targets(good)
    for bad in (dict(final_position_error_m=0.006), dict(final_heading_error_rad=0.011),
                dict(ee_minmax_mm=(10.0, 21.0, 5.0))):
        assert not meets_targets(RunMetrics(**dict(good.__dict__, **bad)))
