"""ICR track-slip kinematics (slq_mpc.sim.slip): oracle tests against the two-wheel model,
closed-form circular arcs and renewal statistics of the sticking process."""
import math

import numpy as np
import pytest

from dataclasses import replace

from slq_mpc.models.base import DifferentialBase
from slq_mpc.models.if1 import If1Params
from slq_mpc.sim.errors import SimConfigError
from slq_mpc.sim.slip import BodyTwist, SlipParams, TrackSlip, icr_twist, se2_step


def _slip(**kw) -> SlipParams:
    """Slip only where ``kw`` says."""
    return replace(SlipParams.off(), **kw)


@pytest.fixture(scope='module')
def if1():
    return If1Params.from_config()


@pytest.mark.parametrize('d', [0.0, 0.12, -0.07])
def test_sim_slip_no_slip_equals_two_wheel_model(if1, d):
    """All slip off: the ICR twist is the planner's eq. (10) inverse, for any d."""
    slip = TrackSlip(if1.b, d, SlipParams.off(), np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for _ in range(20):
        vl, vr = rng.uniform(-0.5, 0.5, 2)
        th = rng.uniform(-np.pi, np.pi)
        tw = slip.twist(vl, vr, 0.0)
        c, s = math.cos(th), math.sin(th)
        world = np.array([c * tw.v_x - s * tw.v_y, s * tw.v_x + c * tw.v_y, tw.omega])
        model = DifferentialBase(if1.b, d).base_velocity(th, vl, vr)
        np.testing.assert_allclose(world, model, atol=1e-12)


def test_sim_slip_icr_positions_have_zero_lateral_velocity():
    """The body point at x = x_ICR has no lateral velocity; track ICR points have zero
    longitudinal velocity relative to their belt speed (Martinez et al. definition)."""
    y_l, y_r, x_icr = 0.7, -0.6, 0.08
    vl, vr = 0.13, 0.41
    tw = icr_twist(vl, vr, y_l, y_r, x_icr)
    # velocity of body point (px, py): (v_x - omega py, v_y + omega px)
    assert tw.v_y + tw.omega * x_icr == pytest.approx(0.0, abs=1e-15)
    assert tw.v_x - tw.omega * y_l == pytest.approx(vl, abs=1e-15)
    assert tw.v_x - tw.omega * y_r == pytest.approx(vr, abs=1e-15)


def test_sim_slip_chi_longitudinal_and_skid():
    """Expansion chi slows turning by 1/chi, slip s scales speeds, skid acts outwards."""
    b = 0.475
    base = TrackSlip(b, 0.0, SlipParams.off(), np.random.default_rng(0)).twist(0.1, 0.3, 0.0)
    p = _slip(chi=1.4, longitudinal=0.1, lateral_skid_s=0.2)
    tw = TrackSlip(b, 0.0, p, np.random.default_rng(0)).twist(0.1, 0.3, 0.0)
    assert tw.omega == pytest.approx(base.omega * 0.9 / 1.4, rel=1e-12)
    assert tw.v_x == pytest.approx(base.v_x * 0.9, rel=1e-12)
    assert tw.v_y == pytest.approx(-0.2 * tw.v_x * tw.omega, rel=1e-12)
    assert tw.v_y < 0.0  # turning left while driving forward skids to the right


def test_sim_slip_cor_shift_clipped():
    p = _slip(cor_offset_m=0.02, cor_gain=0.5, cor_shift_max_m=0.05)
    s = TrackSlip(0.475, 0.1, p, np.random.default_rng(0), x_com_ref=0.2)
    assert s.x_icr(0.2) == pytest.approx(-0.1 + 0.02)
    assert s.x_icr(0.26) == pytest.approx(-0.1 + 0.02 + 0.03)
    assert s.x_icr(1.0) == pytest.approx(-0.1 + 0.02 + 0.05)
    assert s.x_icr(-1.0) == pytest.approx(-0.1 + 0.02 - 0.05)


@pytest.mark.parametrize('tw', [BodyTwist(0.2, 0.0, 0.3), BodyTwist(0.15, -0.04, -0.5),
                                BodyTwist(0.1, 0.02, 0.0)])
def test_sim_slip_se2_steps_follow_circle(tw):
    """Many small exact SE(2) steps land on the circle about the fixed rotation centre."""
    pose0 = np.array([1.0, -2.0, 0.7])
    pose = pose0.copy()
    dt, n = 0.002, 2500
    for _ in range(n):
        pose = se2_step(pose, tw, dt)
    T = n * dt
    R0 = np.array([[math.cos(pose0[2]), -math.sin(pose0[2])],
                   [math.sin(pose0[2]), math.cos(pose0[2])]])
    if tw.omega == 0.0:
        expect = pose0[:2] + R0 @ np.array([tw.v_x, tw.v_y]) * T
    else:
        centre = pose0[:2] + R0 @ np.array([-tw.v_y, tw.v_x]) / tw.omega
        a = tw.omega * T
        Ra = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        expect = centre + Ra @ (pose0[:2] - centre)
    np.testing.assert_allclose(pose[:2], expect, atol=1e-10)
    assert pose[2] == pytest.approx(pose0[2] + tw.omega * T, abs=1e-12)


def test_sim_slip_sticking_renewal_fraction():
    """Fraction of time stuck = mean duration / (1/rate + mean duration) (renewal process),
    and a stuck track loses stick_fraction of its speed."""
    rate, dur, frac = 0.5, 1.0, 0.4
    p = _slip(stick_rate_hz=rate, stick_duration_s=dur, stick_fraction=frac)
    s = TrackSlip(0.475, 0.0, p, np.random.default_rng(7))
    dt, n = 0.01, 300_000
    stuck = np.zeros((n, 2), bool)
    for k in range(n):
        s.advance(k * dt)
        stuck[k] = s.stuck(k * dt)
        if k == n - 1 or k % 50_000:
            continue
        vl, vr = s.effective_speeds(0.2, 0.2, k * dt)
        assert vl == pytest.approx(0.2 * (1 - frac) if stuck[k, 0] else 0.2)
    expect = dur / (1.0 / rate + dur)
    # ~1000 cycles per track: std of the fraction ~ 0.015; 4 sigma
    np.testing.assert_allclose(stuck.mean(0), expect, atol=0.06)
    onsets = (np.diff(stuck.astype(int), axis=0) == 1).sum(0)
    n_expect = n * dt / (1.0 / rate + dur)
    assert np.all(np.abs(onsets - n_expect) < 4 * math.sqrt(n_expect))
    # the two tracks stick independently
    assert abs(np.corrcoef(stuck[:, 0], stuck[:, 1])[0, 1]) < 0.1


@pytest.mark.parametrize('kw', [{'chi': 0.9}, {'longitudinal': 1.0}, {'stick_fraction': 1.5},
                                {'stick_duration_s': 0.0}, {'lateral_skid_s': -1.0}])
def test_sim_slip_rejects_bad_params(kw):
    with pytest.raises(SimConfigError, match=next(iter(kw))):
        SlipParams(**kw)
