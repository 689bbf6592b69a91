"""Soak: 30 simulated minutes of repeated goals with the three nodes as processes.

Deselected by default (``addopts = -m "not soak"`` in setup.cfg); run it with
``python -m pytest -m soak test/test_reliability_soak.py`` (or ``slq-mpc soak``). Takes
~6 min of wall time on an otherwise idle 2-core machine. Domain 97.
"""
from __future__ import annotations

import json
import os

import pytest

from slq_mpc.experiments.soak import SoakSettings, run

pytest.importorskip('rclpy')


@pytest.mark.soak
@pytest.mark.ros
def test_reliability_soak(tmp_path):
    minutes = float(os.environ.get('SLQ_SOAK_MINUTES', '30'))
    s = run(SoakSettings(sim_minutes=minutes, goal_period_s=30.0, warmup_s=120.0, domain=97),
            out=tmp_path)
    print(json.dumps(s, indent=2))
    assert not s['deaths'], s['deaths']
    assert s['sim_minutes'] >= 0.98 * minutes
    print(f"real-time factor achieved: {s['real_time_factor_achieved']:.3f}")
    for name, g in s['rss_growth'].items():
        assert g < 0.10, f'{name} RSS grew by {100 * g:.1f} % after warm-up'
    assert s['planner_solves'] > 100 and s['track_commands_received'] > 1000


def test_soak_parser_defaults_and_float_options():
    """Every float option of ``slq-mpc soak`` defaults to its SoakSettings field and parses
    a given value."""
    from slq_mpc.experiments.soak import FLOAT_OPTIONS, _parser

    d, args = SoakSettings(), _parser().parse_args([])
    for name in FLOAT_OPTIONS:
        field = name.replace('-', '_')
        assert getattr(args, field) == getattr(d, field)
        assert getattr(_parser().parse_args([f'--{name}', '1.5']), field) == 1.5
    assert args.max_catch_up_s == d.max_catch_up_s and args.sync == d.sync
    assert args.domain == d.domain and args.max_growth == 0.10
