"""Base-pose estimator of the inner loop (slq_mpc.mpc.estimation.BaseEstimator), ROS-free.

Oracle tests against a hand-made truth: a base driven by a constant commanded velocity with
a known slip (speed loss, yaw-rate scale), 20 Hz noisy poses from a seeded generator, and
injected jumps, steps, NaNs and dropouts.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from slq_mpc.mpc.estimation import BaseEstimator, EstimatorSettings

DT = 1.0 / 250.0        # controller step [s]
N_MEAS = 12             # one pose every 12 steps (~20 Hz)
SIGMA = (0.0025, 0.0025, 0.0026)   # white noise of the poses [m, m, rad]
CMD = np.array([0.15, -0.10, 0.20])                 # commanded world velocity
SLIP = np.array([1.0 - 0.03, 1.0 - 0.03, 0.97 / 1.3])   # true / commanded velocity


#: the oracle's poses have white noise only: the filter without its pose-source bias state
WHITE = replace(EstimatorSettings(), pose_bias_std=0.0, pose_bias_yaw_std=0.0)


def _run(settings=WHITE, t_end=30.0, seed=0, offset=None, drop=None,
         lag_s=0.05, sigma=SIGMA, start_delay_s=0.0, encoders=False):
    """Drive the estimator along the slipping truth; returns (estimator, t, truth, est).

    offset(t) -> (3,) is added to the measurements (jumps, steps); drop(t) -> True skips a
    measurement (dropout); ``lag_s`` [s] lags the true velocity behind the command (the track
    drives; the estimator's default ``command_lag_s`` models the same lag); the truth starts
    moving only ``start_delay_s`` after the command (a late command delivery). With
    ``encoders`` the estimator dead-reckons from the drives' speed (the true velocity without
    the slip, as track encoders measure it) instead of the command.
    """
    rng = np.random.default_rng(seed)
    est = BaseEstimator(settings)
    truth, v = np.zeros(3), np.zeros(3)
    ts, tr, es = [], [], []
    for k in range(int(round(t_end / DT)) + 1):
        t = k * DT
        if k:
            if encoders:
                est.predict(DT, v / SLIP, measured=True)
            else:
                est.predict(DT, CMD)
            a = 1.0 if lag_s <= 0 else -math.expm1(-DT / lag_s)
            v = v + a * (CMD * SLIP * (t > start_delay_s) - v)
            truth = truth + v * DT
        if k % N_MEAS == 0 and not (drop is not None and drop(t)):
            z = truth + rng.normal(0.0, sigma)
            if offset is not None:
                z = z + offset(t)
            assert est.correct(t, *z)
        ts.append(t)
        tr.append(truth.copy())
        es.append(est.pose.copy())
    return est, np.array(ts), np.array(tr), np.array(es)


def test_control_estimator_learns_slip_and_converges():
    est, t, truth, e = _run(t_end=40.0)
    # the scale states converge to the true slip: -3 % in x, y and 0.97 / 1.3 - 1 in yaw
    np.testing.assert_allclose(est.scale, SLIP - 1.0, atol=0.004)
    late = t > 30.0
    err = np.abs(e[late] - truth[late])
    assert np.all(err.max(0) < 0.8 * np.array(SIGMA)), err.max(0)   # always < 1 sigma
    # far better than the raw poses: RMS error several times below the white noise
    rms = np.sqrt(np.mean((e[late] - truth[late]) ** 2, 0))
    assert np.all(rms < 0.35 * np.array(SIGMA)), rms


def test_control_estimator_bridges_dropouts_by_dead_reckoning():
    # no measurements for 0.5 s every 5 s: the learned slip keeps the estimate on track
    def drop(t):
        return t > 10.0 and (t % 5.0) < 0.5
    est, t, truth, e = _run(t_end=30.0, drop=drop)
    gap = (t > 20.0) & (t % 5.0 < 0.5)
    assert gap.sum() > 200
    err = np.abs(e[gap] - truth[gap])
    # raw dead reckoning over 0.5 s would be off by 3 % * 0.18 m/s * 0.5 s = 2.7 mm in
    # position and 25 % * 0.2 * 0.5 = 26 mrad in yaw
    assert np.all(err.max(0) < [0.0015, 0.0015, 0.002]), err.max(0)


def test_control_estimator_rejects_a_decaying_jump():
    jump = np.array([0.02, 0.0, 0.0087])        # 2 cm and 0.5 deg, decaying back in ~1 s

    def offset(t):
        return jump * math.exp(-(t - 20.0) / 1.0) if t >= 20.0 else np.zeros(3)
    est0, t, truth, e0 = _run(t_end=26.0)
    est, _, _, e = _run(t_end=26.0, offset=offset)
    win = t >= 20.0
    # the effect of the jump on the estimate: the same noise sequence with and without it
    dev = np.abs(e[win] - e0[win]).max(0)
    assert dev[0] < 0.2 * jump[0], dev
    assert dev[2] < 0.2 * jump[2], dev
    assert est.n_gated > 0 and est.n_forced == 0
    # the same filter with a plain (non-robust) Kalman update takes in much more of it
    no_gate = replace(WHITE, gate_sigma=0.0, huber_sigma=0.0)
    _, _, _, f0 = _run(no_gate, t_end=26.0)
    _, _, _, f = _run(no_gate, t_end=26.0, offset=offset)
    dev_ungated = np.abs(f[win] - f0[win]).max(0)
    assert dev[0] < 0.5 * dev_ungated[0] and dev[2] < 0.5 * dev_ungated[2], (dev, dev_ungated)


def test_control_estimator_absorbs_a_persistent_offset():
    s = EstimatorSettings()
    step = np.array([0.05, -0.03, 0.02])     # a real re-anchoring of the pose source

    def offset(t):
        return step if t >= 10.0 else np.zeros(3)
    est, t, truth, e = _run(t_end=10.0 + s.max_reject_s + 2.0, offset=offset)
    assert est.n_forced >= 1
    after = t >= 10.0 + s.max_reject_s + 1.0
    err = np.abs(e[after] - truth[after] - step)
    assert np.all(err.max(0) < [0.003, 0.003, 0.003]), err.max(0)
    # while it was still being rejected, the estimate kept dead reckoning (no jump)
    early = (t >= 10.0) & (t < 10.0 + 0.5 * s.max_reject_s)
    assert np.abs(e[early] - truth[early]).max() < 0.003


def test_control_estimator_ignores_non_finite_poses():
    est = BaseEstimator()
    assert not est.correct(0.0, math.nan, 0.0, 0.0)
    assert est.pose is None and est.t_meas is None
    assert est.correct(0.0, 1.0, 2.0, 0.5)
    for bad in ((math.inf, 0.0, 0.0), (0.0, math.nan, 0.0), (0.0, 0.0, -math.inf)):
        assert not est.correct(0.1, *bad)
    assert not est.correct(math.nan, 1.0, 2.0, 0.5)
    np.testing.assert_array_equal(est.pose, [1.0, 2.0, 0.5])
    assert est.t_meas == 0.0
    est.predict(0.1, [math.nan, 0.0, 0.0])          # a non-finite command is skipped too
    np.testing.assert_array_equal(est.pose, [1.0, 2.0, 0.5])
    assert np.all(np.isfinite(est.cov))


def test_control_estimator_yaw_is_continuous_across_pi():
    est = BaseEstimator(EstimatorSettings(command_lag_s=0.0))   # the truth below has no lag
    est.correct(0.0, 0.0, 0.0, math.pi - 0.01)
    for k in range(1, 200):
        est.predict(0.01, [0.0, 0.0, 0.5])
        if k % 5 == 0:
            true_yaw = math.pi - 0.01 + 0.5 * 0.01 * k
            wrapped = (true_yaw + math.pi) % (2 * math.pi) - math.pi
            est.correct(0.01 * k, 0.0, 0.0, wrapped)
    assert est.pose[2] == pytest.approx(math.pi - 0.01 + 0.5 * 1.99, abs=1e-3)


def test_control_estimator_rejects_invalid_settings():
    with pytest.raises(ValueError, match='max_reject_s'):
        EstimatorSettings(max_reject_s=-1.0)
    with pytest.raises(ValueError, match='pos_meas_noise'):
        EstimatorSettings(pos_meas_noise=0.0)
    with pytest.raises(ValueError, match='command_lag_s'):
        replace(EstimatorSettings(), command_lag_s=math.nan)


def test_control_estimator_does_not_learn_slip_from_a_jump_tail():
    """A pose fused within slip_hold_s of a rejected one (the decaying tail of a fiducial
    jump) moves the position but not the slip state k; with slip_hold_s = 0 it teaches k
    (the lockout of docs/estimator.md: a tail learnt as slip made dead reckoning drift)."""
    def run(hold: float):
        est = BaseEstimator(replace(WHITE, slip_hold_s=hold))
        x, t = 0.0, 0.0
        est.correct(t, x, 0.0, 0.0)
        for k in range(60):                  # 3 s at 0.2 m/s, exact poses every 50 ms
            for _ in range(10):
                est.predict(0.005, np.array([0.2, 0.0, 0.0]))
                x, t = x + 0.001, t + 0.005
            if k < 58:
                est.correct(t, x, 0.0, 0.0)
            elif k == 58:
                gated = est.n_gated
                est.correct(t, x + 0.03, 0.0, 0.0)     # 3-cm jump: rejected
                assert est.n_gated == gated + 1
                k_before, x_before = est.scale[0], est.pose[0]
            else:
                est.correct(t, x + 0.004, 0.0, 0.0)    # its tail, inside the gate: fused
                assert est.n_gated == gated + 1
        return est, k_before, x_before
    held, k0, x0 = run(1.0)
    assert held.scale[0] == k0 and held.pose[0] != x0
    free, k1, _ = run(0.0)
    assert abs(free.scale[0] - k1) > 1e-4


def test_control_estimator_without_encoders_gates_out_a_late_start():
    """The base starts 0.15 s after the commanded velocity step (a late delivery) and the
    estimator dead-reckons from the commands: the estimate runs ahead by > 20 mm and the
    correct poses are gated out. Track encoders remove the case (below)."""
    est, t, truth, e = _run(t_end=12.0, seed=0, start_delay_s=0.15)
    assert est.n_gated >= 10 and np.abs(e - truth)[t > 1.0, :2].max() > 0.02


@pytest.mark.parametrize('delay_s', [0.15, 0.5])
def test_control_estimator_with_track_encoders_ignores_a_late_start(delay_s):
    """Dead reckoning from the measured drive speeds: a start 0.15-0.5 s after the command
    leaves no offset (the default settings), and the slip is still
    learnt (the encoders measure the belts, not the ground)."""
    for seed in range(3):
        est, t, truth, e = _run(t_end=12.0, seed=seed, start_delay_s=delay_s, encoders=True)
        err = np.abs(e - truth)[:, :2].max(1)
        assert err[t > 1.0].max() < 0.005, (seed, err[t > 1.0].max())
        assert est.n_forced == 0
        np.testing.assert_allclose(est.scale[:2], SLIP[:2] - 1.0, atol=0.01)


def test_control_estimator_bias_state_keeps_a_wandering_pose_source_inside_the_gate():
    """Poses with the simulator's bias (random walk 1 mm/sqrt(s) clipped at 5 mm per axis)
    on top of the white noise, no jumps: with the Gauss-Markov bias state (the defaults) the
    innovations are as large as the filter expects, so the 3-sigma gate rejects fewer of
    these correct poses than without it (``pose_bias_std`` 0, same gate), for every seed, and
    the x/y error min-max over 10-60 s is no worse on average (5 seeds)."""
    def biased(seed):
        rng = np.random.default_rng(100 + seed)
        b, walk = np.zeros(3), {}
        for k in range(0, int(60.0 / DT) + 1, N_MEAS):
            b[:2] = np.clip(b[:2] + 0.001 * math.sqrt(N_MEAS * DT) * rng.normal(size=2),
                            -0.005, 0.005)
            walk[k] = b.copy()
        return lambda t: walk[int(round(t / DT))]
    gated, spread = {}, {}
    for name, st in (('bias state', EstimatorSettings()), ('white only', WHITE)):
        for seed in range(5):
            est, t, truth, e = _run(st, t_end=60.0, seed=seed, offset=biased(seed))
            err = (e - truth)[t > 10.0, :2]
            gated.setdefault(name, []).append(est.n_gated)
            spread.setdefault(name, []).append(float((err.max(0) - err.min(0)).max()))
    assert all(a < b for a, b in zip(gated['bias state'], gated['white only'])), gated
    assert np.mean(spread['bias state']) <= np.mean(spread['white only']), spread


@pytest.mark.parametrize('release', [0.0, 2.0])
def test_control_estimator_keeps_rejecting_a_jump_tail_until_it_is_small(release):
    """A 30-mm jump of the pose source at rest, then its tail at 2.8-2.5 sigma (inside the
    3-sigma gate, beyond 2 sigma; no Huber weighting): with ``jump_release_sigma`` 2 (the
    default) the tail stays rejected and the estimate stays put; with 0 (release at the
    gate) the tail is fused and pulls the estimate. A small innovation releases it."""
    # a fast position random walk keeps the position variance as large as at a start
    est = BaseEstimator(replace(WHITE, jump_release_sigma=release, pos_process_noise=1e-4,
                                huber_sigma=0.0))

    def sd():
        return math.sqrt(est.var[0] + est.settings.pos_meas_noise)

    t = 0.0
    for _ in range(40):                                      # 2 s of exact poses at rest
        est.predict(0.05, np.zeros(3), measured=True)
        est.correct(t, 0.0, 0.0, 0.0)
        t += 0.05
    tail = (2.8, 2.7, 2.6, 2.5)                              # [sigma] at each pose
    for k in range(2 + len(tail)):
        est.predict(0.05, np.zeros(3), measured=True)
        est.correct(t, (0.030, 0.026)[k] if k < 2 else tail[k - 2] * sd(), 0.0, 0.0)
        t += 0.05
    moved = abs(est.pose[0])
    if release:
        assert moved < 1e-4 and est.n_gated == 2 + len(tail)
    else:
        assert moved > 1e-3 and est.n_gated == 2
    est.correct(t, est.pose[0] + 0.5 * sd(), 0.0, 0.0)       # back near the estimate
    assert est.n_gated == (2 + len(tail) if release else 2)  # fused, hysteresis released
    assert not est._jump_run
