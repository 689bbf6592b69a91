"""Lockstep: the simulator, controller and planner wait for each other, so two runs of the
same seed give the same ground truth, bit for bit, whatever the load (slow: two short runs
of experiment B with the node processes)."""
from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from slq_mpc.bags.bagfile import BagReader  # noqa: E402
from slq_mpc.experiments import demo  # noqa: E402
from slq_mpc.experiments.scenarios import experiment  # noqa: E402

TRUTH = '/ground_truth/odom'


def _truth(bag) -> dict:
    """{stamp ns: (x, y, z, qz, qw, v_x, omega)} of the recorded ground truth."""
    out = {}
    with BagReader(bag) as r:
        for _, m in r.decoded([TRUTH]):
            p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            out[stamp] = (p.x, p.y, p.z, q.z, q.w, tw.linear.x, tw.angular.z)
    return out


@pytest.mark.slow
@pytest.mark.ros
def test_lockstep_runs_repeat_bit_for_bit(tmp_path):
    exp = experiment('B', 3)
    rows = [demo.run_once(exp, tmp_path / f'run{i}', 1.0, 51 + i, max_duration_s=6.0,
                          sync='lockstep') for i in range(2)]
    for r in rows:
        assert r['status'] == 'time_limit' and r['bag_valid'], r['bag_errors']
    a, b = (_truth(r['bag']) for r in rows)
    common = sorted(set(a) & set(b))
    goal_ns = int(demo.LOCKSTEP_GOAL_TIME_S * 1e9)
    moving = [t for t in common if t > goal_ns]
    assert len(moving) > 250             # 50 Hz ground truth over the 6 s after the goal
    assert a[moving[-1]][0] > 0.05       # the base moved
    assert [a[t] for t in common] == [b[t] for t in common]
