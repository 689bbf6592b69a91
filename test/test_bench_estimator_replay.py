"""Open-loop estimator replay (slq-mpc bench estimator): events from the ROS-free PyBullet
simulation with the default slip and pose noise, scored against its ground truth."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from slq_mpc.bench.estimator import main, replay
from slq_mpc.control import EstimatorSettings
from slq_mpc.models.if1 import If1Params
from slq_mpc.sim.world import SimConfig, Simulation


def _drive(seed: int = 3, duration_s: float = 20.0):
    """Events (t, 'odom' | 'cmd', values) and truth (n, 4) of a straight drive at 0.2 m/s
    with a slow turn, 250 Hz commands, the default slip and fiducial noise."""
    params = If1Params.from_config()
    cfg = dataclasses.replace(SimConfig.from_config(), seed=seed)
    events, truth = [], []
    with Simulation(params, cfg) as sim:
        while sim.t < duration_s:
            ev = sim.step()
            t = sim.t
            if sim.world.step_count % 2 == 0:
                cmd = (0.2, 0.2) if t < 1.0 or t > 12.0 else (0.17, 0.23)
                sim.world.set_track_command(*cmd)
                events.append((t, 'cmd', cmd))
            if ev.odom:
                events.append((t, 'odom', tuple(sim.last_estimate)))
            if ev.ground_truth:
                truth.append((t, *sim.world.pose))
    return events, np.array(truth)


@pytest.fixture(scope='module')
def drive():
    return _drive()


def test_estimator_replay_scores_the_filter_against_ground_truth(drive):
    r = replay(*drive, EstimatorSettings())
    assert len(r['rms']) == 3 and all(np.isfinite(r['rms']))
    assert r['rms'][0] < 8.0 and r['rms'][1] < 8.0       # mm: a few mm of pose noise
    # without the slip states, dead reckoning runs 3 % (+ ICR) off between poses and the
    # error grows: the replay must see that
    no_slip = dataclasses.replace(EstimatorSettings(), scale_init_std=0.0,
                                  pos_scale_init_std=0.0)
    r0 = replay(*drive, no_slip)
    assert max(r0['rms'][:2]) > 1.5 * max(r['rms'][:2])
    # the gate rejects something on this noisy stream; switching it off rejects nothing
    assert r['poses_gated'] > 0
    assert replay(*drive, dataclasses.replace(EstimatorSettings(),
                                              gate_sigma=0.0))['poses_gated'] == 0


def test_estimator_replay_cli_rejects_a_bag_without_the_topics(capsys):
    assert main([str(Path(__file__).resolve().parents[1] / 'bags' / 'B')]) == 2
    assert 'not in bag' in capsys.readouterr().err
