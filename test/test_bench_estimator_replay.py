"""Open-loop estimator replay (slq-mpc bench estimator): events from the ROS-free PyBullet
simulation with the default slip and pose noise, scored against its ground truth."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from slq_mpc.bench.estimator import main, replay, resimulate
from slq_mpc.models.if1 import If1Params
from slq_mpc.mpc.estimation import EstimatorSettings
from slq_mpc.sim.config import SimConfig
from slq_mpc.sim.simulation import Simulation


def _drive(seed: int = 3, duration_s: float = 20.0):
    """Events (t, 'odom' | 'cmd', values) and truth (n, 4) of a straight drive at 0.2 m/s
    with a slow turn, 250 Hz commands, the default slip and fiducial noise."""
    params = If1Params.from_config()
    cfg = dataclasses.replace(SimConfig(), seed=seed)
    events, truth = [], []
    with Simulation(params, cfg) as sim:
        while sim.t < duration_s:
            ev = sim.step()
            t = sim.t
            if sim.world.step_count % 2 == 0:
                cmd = (0.2, 0.2) if t < 1.0 or t > 12.0 else (0.17, 0.23)
                sim.world.set_track_command(*cmd)
                events.append((t, 'cmd', cmd))
            if ev.pose:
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
    assert 'needs base pose and ground-truth messages' in capsys.readouterr().err


def test_estimator_resimulate_redrives_commands_with_fresh_noise():
    """--resimulate: the same commands through the simulation with a new seed give the
    same motion (slip is deterministic here) under different pose noise; one seed twice
    is the identical run."""
    tracks = [(0.004 * k, (0.2, 0.2)) for k in range(1, 1250)]      # 5 s straight, 250 Hz
    arm = [(0.004 * k, (0.0,) * 6) for k in range(1, 1250, 5)]
    ev_a, tr_a = resimulate(tracks, arm, seed=11)
    ev_b, tr_b = resimulate(tracks, arm, seed=11)
    ev_c, tr_c = resimulate(tracks, arm, seed=12)
    odom = [[v for _, k, v in ev if k == 'odom'] for ev in (ev_a, ev_b, ev_c)]
    assert odom[0] == odom[1] and np.array_equal(tr_a, tr_b)
    assert len(odom[0]) > 80 and odom[0] != odom[2]
    # 0.2 m/s for ~5 s, minus the default 3 % longitudinal slip
    assert 0.9 < tr_a[-1, 1] < 1.0 and abs(tr_a[-1, 1] - tr_c[-1, 1]) < 1e-3
    assert sum(k == 'cmd' for _, k, _ in ev_a) == len(tracks)
    r = replay(ev_c, tr_c, EstimatorSettings())
    assert max(r['rms'][:2]) < 8.0


def test_estimator_resimulate_late_start_is_harmless_with_track_encoders():
    """--command-delay: the robot starts 0.15 s after the commands say. The encoder speeds
    ('enc' events) keep the estimate on the truth; dead reckoning from the commands runs
    ahead by ~0.15 s x 0.3 m/s and the poses are gated out (a lockout)."""
    tracks = [(0.004 * k, (0.0, 0.0) if k < 500 else (0.3, 0.3)) for k in range(1, 2000)]
    arm = [(0.004 * k, (0.0,) * 6) for k in range(1, 2000, 5)]
    ev, tr = resimulate(tracks, arm, seed=22, command_delay_s=0.15)
    assert sum(k == 'enc' for _, k, _ in ev) > 1500
    with_enc = replay(ev, tr, EstimatorSettings(), skip_s=1.0)
    without = replay(ev, tr, EstimatorSettings(), skip_s=1.0, encoders=False)
    assert with_enc['worst_position_mm'] < 8.0, with_enc
    assert without['worst_position_mm'] > 2.0 * with_enc['worst_position_mm'], without
