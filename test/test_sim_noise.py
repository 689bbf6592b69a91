"""Fiducial-style pose-estimate noise (slq_mpc.sim.noise): measured statistics match the
configured values within sampling error."""
import math

import numpy as np
import pytest

from slq_mpc.sim.errors import SimConfigError
from slq_mpc.sim.noise import FiducialPoseNoise, PoseNoiseParams

DT = 0.05  # 20 Hz
POSE = np.array([1.5, -0.3, 0.4])


def _errors(params: PoseNoiseParams, n: int, seed: int = 0):
    """(n, 3) errors (NaN rows where dropped) of n samples at 20 Hz of a fixed pose."""
    gen = FiducialPoseNoise(params, np.random.default_rng(seed))
    out = np.full((n, 3), np.nan)
    for k in range(n):
        m = gen.measure(k * DT, POSE)
        if m is not None:
            out[k] = m - POSE
    return out, gen


def _only(**kw) -> PoseNoiseParams:
    d = {k: 0.0 for k in PoseNoiseParams.__dataclass_fields__}
    d.update(kw)
    return PoseNoiseParams(**d)


def test_sim_noise_off_is_exact():
    err, _ = _errors(PoseNoiseParams.off(), 200)
    assert np.array_equal(err, np.zeros((200, 3)))


def test_sim_noise_white_std():
    n = 20_000
    err, _ = _errors(_only(white_xy_std_m=0.0025, white_yaw_std_rad=0.0026), n)
    std = err.std(0)
    # relative std of a sample std ~ 1/sqrt(2n) = 0.5 %; allow 4 sigma
    np.testing.assert_allclose(std, [0.0025, 0.0025, 0.0026], rtol=4 / math.sqrt(2 * n))
    np.testing.assert_allclose(err.mean(0), 0.0, atol=4 * 0.0026 / math.sqrt(n))
    assert abs(np.corrcoef(err[:-1, 0], err[1:, 0])[0, 1]) < 4 / math.sqrt(n)  # white


def test_sim_noise_bias_random_walk_density_and_clip():
    n = 20_000
    err, _ = _errors(_only(bias_rw_m=0.001, bias_clip_m=10.0, bias_yaw_rw_rad=0.0002,
                           bias_yaw_clip_rad=10.0), n)
    inc = np.diff(err, axis=0)
    np.testing.assert_allclose(inc.std(0), np.array([0.001, 0.001, 0.0002]) * math.sqrt(DT),
                               rtol=4 / math.sqrt(2 * n))
    clipped, _ = _errors(_only(bias_rw_m=0.001, bias_clip_m=0.005), n)
    assert np.abs(clipped[:, :2]).max() <= 0.005 + 1e-15
    assert np.abs(clipped[:, :2]).max() > 0.0049   # the walk does reach the clip


def test_sim_noise_jump_rate_and_magnitude():
    """One-sample jumps (decay 0): Poisson count and magnitudes in the configured range."""
    n, rate = 40_000, 0.1    # 2000 s -> 200 expected jumps
    p = _only(jump_rate_hz=rate, jump_min_m=0.01, jump_max_m=0.03,
              jump_yaw_min_rad=0.0035, jump_yaw_max_rad=0.0087)
    err, gen = _errors(p, n)
    mag = np.hypot(err[:, 0], err[:, 1])
    hit = mag > 0.0
    lam = rate * n * DT
    assert abs(hit.sum() - lam) < 4 * math.sqrt(lam)
    assert gen.jump_count >= hit.sum()
    yaw = np.abs(err[hit, 2])
    inside = ((mag[hit] >= 0.01 - 1e-12) & (mag[hit] <= 0.03 + 1e-12)
              & (yaw >= 0.0035 - 1e-12) & (yaw <= 0.0087 + 1e-12))
    # two jumps in one 50 ms sample (expected ~0.5 times here) may leave the range
    assert (~inside).sum() <= gen.jump_count - hit.sum()
    # magnitudes uniform in [1, 3] cm: mean 2 cm, std 0.577 cm
    assert abs(mag[hit].mean() - 0.02) < 4 * 0.00577 / math.sqrt(hit.sum())
    # directions uniform: mean unit vector close to 0
    ang = np.arctan2(err[hit, 1], err[hit, 0])
    assert np.hypot(np.cos(ang).mean(), np.sin(ang).mean()) < 4 / math.sqrt(hit.sum())


def test_sim_noise_jump_decays_with_time_constant():
    p = _only(jump_rate_hz=0.02, jump_min_m=0.02, jump_max_m=0.02, jump_decay_s=0.8)
    err, _ = _errors(p, 4000, seed=3)
    mag = np.hypot(err[:, 0], err[:, 1])
    k = int(np.argmax(np.diff(mag) > 0.015)) + 1    # first onset
    assert mag[k] >= 0.02 - 1e-12
    ratio = mag[k + 1:k + 10] / mag[k:k + 9]
    np.testing.assert_allclose(ratio, math.exp(-DT / 0.8), rtol=1e-9)


def test_sim_noise_dropout_rate_and_gap_length():
    n, rate, dmin, dmax = 40_000, 0.5, 0.12, 0.48
    err, gen = _errors(_only(dropout_rate_hz=rate, dropout_min_s=dmin, dropout_max_s=dmax), n)
    lost = np.isnan(err[:, 0]).astype(int)
    starts = np.flatnonzero(np.diff(np.r_[0, lost]) == 1)
    ends = np.flatnonzero(np.diff(np.r_[lost, 0]) == -1)
    gaps = ends - starts + 1                       # samples per gap
    # a gap of duration D drops 1 + floor(D / DT) samples
    d = np.linspace(dmin, dmax, 200_001)
    mean_gap = 1.0 + np.floor(d / DT + 1e-9).mean()
    p = -math.expm1(-rate * DT)                   # onset probability per delivered sample
    n_expect = n / (1.0 / p + mean_gap)
    nd = gen.dropout_count
    assert abs(nd - n_expect) < 4 * math.sqrt(n_expect)
    # an onset on the first sample after a gap extends it: merges happen with probability p
    merges = nd - len(gaps)
    assert abs(merges - p * nd) < 4 * math.sqrt(p * nd) + 1
    assert gaps.min() >= 1 + math.floor(dmin / DT)
    single = gaps[gaps <= 1 + math.floor(dmax / DT)]
    assert len(single) >= len(gaps) - merges
    # lost samples: nd gaps of mean_gap samples (sd of one gap ~ 2.2 samples)
    assert abs(lost.sum() / nd - mean_gap) < 4 * 2.2 / math.sqrt(nd)
    assert np.all(err[lost == 0] == 0.0)


def test_sim_noise_seeded():
    p = PoseNoiseParams(jump_rate_hz=0.5, dropout_rate_hz=0.5)
    a, _ = _errors(p, 2000, seed=11)
    b, _ = _errors(p, 2000, seed=11)
    c, _ = _errors(p, 2000, seed=12)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(np.isnan(a), np.isnan(c)) or np.nanmax(np.abs(a - c)) > 1e-4


@pytest.mark.parametrize('kw', [{'white_xy_std_m': -1.0}, {'jump_min_m': 0.05},
                                {'dropout_min_s': 1.0}, {'bias_clip_m': float('nan')}])
def test_sim_noise_rejects_bad_params(kw):
    with pytest.raises(SimConfigError, match=next(iter(kw))):
        PoseNoiseParams(**kw)
