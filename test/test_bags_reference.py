"""The reference bags in bags/ (experiments A, B, C of the IF1, recorded from the real nodes
with ``slq-mpc demo --reference-bags bags``; B of TIAGo and of omni_panda with ``--robot NAME
--reference-bags bags/NAME --reference-experiments B``): valid rosbag2 MCAP, and the planner
regression reproduces their plans with the robot the bag names; a deliberately changed
weight is caught."""
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

from slq_mpc.bags.regress import bag_robot, default_planner_factory, run_regression  # noqa: E402
from slq_mpc.bags.validate import validate_bag  # noqa: E402

BAGS = Path(__file__).resolve().parents[1] / 'bags'


@pytest.mark.parametrize('name', ['A', 'B', 'C', 'tiago/B', 'omni_panda/B'])
def test_bags_reference_valid_and_regression_passes(name):
    bag = BAGS / name
    assert validate_bag(bag).ok, str(validate_bag(bag))
    assert bag_robot(bag) == (name.split('/')[0] if '/' in name else 'if1')
    rep = run_regression(bag)
    assert rep.compared >= 3, str(rep)
    assert rep.passed, str(rep)
    # unchanged planner: the recorded plans are reproduced to rounding error
    assert max(c.max_dx for c in rep.comparisons if not c.skipped) < 1e-9


@pytest.mark.parametrize('name', ['B'])
def test_bags_reference_regression_catches_changed_weight(name):
    from slq_mpc.models.if1 import If1Params
    R = np.asarray(If1Params.from_config().R_diag, float)
    changed = default_planner_factory({'R_diag': [float(v) for v in R * 1.5]})
    rep = run_regression(BAGS / name, changed)
    assert not rep.passed
    assert rep.n_failed >= rep.compared - 1, str(rep)


def test_bags_reference_robot_changed_since_recording_is_refused(tmp_path, monkeypatch):
    """A bag whose robot no longer has the recorded fingerprint: BagError naming it."""
    from slq_mpc.bags import regress
    from slq_mpc.bags.errors import BagError
    tiago = regress.load_robot('tiago')
    monkeypatch.setattr(regress, 'load_robot',
                        lambda name: tiago.with_(k_ee=tiago.k_ee * 2.0))
    with pytest.raises(BagError, match="robot 'tiago' of fingerprint"):
        bag_robot(BAGS / 'tiago' / 'B')


def test_bags_reference_legacy_layout_still_regresses():
    """A bag of the layout before REP-105 (the pose as Odometry in world, ground truth in
    world) still validates and regresses."""
    bag = BAGS / 'legacy' / 'B'
    assert validate_bag(bag).ok, str(validate_bag(bag))
    rep = run_regression(bag)
    assert rep.compared >= 3 and rep.passed, str(rep)
