"""ROS-free inner-loop controller core (slq_mpc.mpc.control)."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from robot_support import make_controller

from slq_mpc.core.errors import PolicyError
from slq_mpc.core.policy import Policy
from slq_mpc.errors import ConfigError
from slq_mpc.models.if1 import If1Params
from slq_mpc.mpc.control import ControllerSettings
from slq_mpc.mpc.estimation import BaseEstimator, EstimatorSettings


def _const_plan(t0, t1, u_ff, K=None, theta_nom=0.0):
    u_ff = np.asarray(u_ff, float)
    x_nom = np.zeros((2, 9))
    x_nom[:, 2] = theta_nom
    K = np.zeros((2, 9, 9)) if K is None else np.asarray(K, float)
    return Policy(np.array([t0, t1]), x_nom, np.tile(u_ff, (2, 1)), np.tile(u_ff, (2, 1)), K)


def _ready(ctrl, t, pose=(0.0, 0.0, 0.0), q=np.zeros(6)):
    ctrl.on_base_pose(t, *pose)
    ctrl.on_joints(t, q)


def test_control_limits_scale_the_whole_input():
    params = If1Params.from_config()
    ctrl = make_controller(max_track_speed=0.2, cor_offset_m=0.0)
    th = 0.7
    # a constraint-compliant base velocity (d = 0): 0.6 m/s forward, 0.3 rad/s
    u_raw = np.zeros(9)
    u_raw[:3] = [0.6 * math.cos(th), 0.6 * math.sin(th), 0.3]
    u_raw[3:] = 0.1
    ctrl.set_plan(_const_plan(0.0, 10.0, u_raw, theta_nom=th))
    _ready(ctrl, 1.0, (0.0, 0.0, th))
    cmd = ctrl.step(1.0)
    assert cmd.ok
    # hand: v_r = 0.6 + 0.475 * 0.3 = 0.7425 is the largest speed -> scale 0.2 / 0.7425
    scale = 0.2 / (0.6 + params.b * 0.3)
    assert cmd.scale == pytest.approx(scale, rel=1e-12)
    np.testing.assert_allclose(cmd.wheels, [scale * (0.6 - params.b * 0.3), 0.2], atol=1e-12)
    np.testing.assert_allclose(cmd.joints, scale * 0.1, atol=1e-12)
    assert abs(ctrl.base.constraint_residual(cmd.x[2], cmd.u)) < 1e-12


def test_control_safety_reasons():
    ctrl = make_controller(ControllerSettings(plan_timeout_s=1.0, state_timeout_s=0.5))
    assert ctrl.step(0.0).reason == 'no base pose received'
    ctrl.on_base_pose(0.0, 0.0, 0.0, 0.0)
    assert ctrl.step(0.0).reason == 'no joint state received'
    ctrl.on_joints(0.0, np.zeros(6))
    assert ctrl.step(0.0).reason == 'no plan received'
    ctrl.set_plan(_const_plan(5.0, 8.0, np.full(9, 0.01)))
    c = ctrl.step(0.1)
    assert not c.ok and 'future' in c.reason
    ctrl.set_plan(_const_plan(0.0, 0.2, np.full(9, 0.01)))
    assert ctrl.step(0.1).ok
    c = ctrl.step(0.3)
    assert not c.ok and 'horizon' in c.reason
    ctrl.set_plan(_const_plan(0.0, 10.0, np.full(9, 0.01)))
    _ready(ctrl, 1.2)
    c = ctrl.step(1.2)
    assert not c.ok and 'plan is 1.200 s old' in c.reason
    assert np.all(c.wheels == 0) and np.all(c.joints == 0) and np.all(c.u == 0)
    # non-finite inputs are rejected and leave the last good values in place
    assert not ctrl.on_joints(1.2, [0, 0, np.nan, 0, 0, 0])
    assert not ctrl.on_base_pose(1.2, np.inf, 0.0, 0.0)
    assert ctrl.rejected_inputs == 2
    assert np.all(np.isfinite(ctrl.estimator.pose))
    assert not ctrl.step(float('nan')).ok


def test_control_heading_is_unwrapped_to_the_plan_branch():
    K = np.zeros((2, 9, 9))
    K[:, 2, 2] = -1.0
    u_ff = np.zeros(9)
    u_ff[2] = 3.1                    # u_theta = 3.1 - theta: zero at the nominal heading
    ctrl = make_controller()
    ctrl.set_plan(_const_plan(0.0, 10.0, u_ff, K, theta_nom=3.1))
    _ready(ctrl, 0.5, (0.0, 0.0, -3.1))     # the same heading as 2 pi - 3.1 = 3.1832
    c = ctrl.step(0.5)
    assert c.ok
    assert c.x[2] == pytest.approx(2 * math.pi - 3.1, abs=1e-12)
    assert c.u[2] == pytest.approx(3.1 - (2 * math.pi - 3.1), abs=1e-12)


def test_control_estimator_fuses_noisy_pose_with_dead_reckoning():
    rng = np.random.default_rng(7)
    sigma = 0.003
    est = BaseEstimator(EstimatorSettings(pos_meas_noise=sigma ** 2))
    v = np.array([0.15, -0.05, 0.1])          # true world-frame velocity
    cmd = v * 1.1                              # dead reckoning is 10 % off
    dt, t = 1.0 / 250.0, 0.0
    errs, raw = [], []
    for k in range(250 * 20):
        t = k * dt
        truth = v * t
        if k:
            est.predict(dt, cmd)
        if k % 12 == 0:                        # ~20 Hz
            z = truth + rng.normal(0, [sigma, sigma, 0.003])
            est.correct(t, *z)
            if t > 2.0:
                raw.append(z[:2] - truth[:2])
        if t > 2.0:
            errs.append(est.pose[:2] - truth[:2])
    rms_est = np.sqrt(np.mean(np.square(errs)))
    rms_raw = np.sqrt(np.mean(np.square(raw)))
    assert rms_raw == pytest.approx(sigma, rel=0.15)
    assert rms_est < 0.8 * rms_raw, (rms_est, rms_raw)


def _stalled_drive(stamped: bool, settings: EstimatorSettings, order: str,
                   v_after: float = 0.05, seed: int = 0):
    """Straight drive at 0.11 m/s (track encoders at the true speed, 20 Hz poses with 2.5 mm
    noise). From t = 4 s the controller is stalled for 0.5 s (no callbacks) while the base
    slows to ``v_after``; then the queued poses and the newest encoder speed are delivered at
    the resume time, before (``'poses_first'``) or after (``'step_first'``) the first step.
    Returns (t, |x error|) [s, m] from the resume on."""
    rng = np.random.default_rng(seed)
    dt, t0, stall = 1.0 / 250.0, 4.0, 0.5
    c = make_controller(ControllerSettings(estimator=settings))
    speed = lambda t: 0.11 if t < t0 + 0.1 else v_after                         # noqa: E731
    x, queued, out = 0.0, [], []

    def pose(now, ts, z):
        if stamped:
            c.on_base_pose(now, z, 0.0, 0.0, stamp=ts)
        else:       # the former rule: fused as if measured now, against the estimate as is
            c.estimator.correct(now, z, 0.0, 0.0)

    for k in range(int(7.0 / dt)):
        t = k * dt
        x += speed(t) * dt
        meas = (t, x + rng.normal(0.0, 0.0025)) if k % 12 == 0 else None
        if t0 <= t < t0 + stall:
            if meas:
                queued.append(meas)
            continue
        c.on_drive_speeds(t, (speed(t), speed(t)))
        if order == 'poses_first':
            for m in queued:
                pose(t, *m)
        c.step(t)
        if order == 'step_first':
            for m in queued:
                pose(t, *m)
        queued = []
        if meas:
            pose(t, *meas)
        if t >= t0 + stall:
            out.append((t, abs(float(c.estimator.pose[0]) - x)))
    return np.array(out)


def _err_at(run, dts):
    return np.interp(4.5 + np.asarray(dts), run[:, 0], run[:, 1])


@pytest.mark.parametrize('order', ['poses_first', 'step_first'])
def test_control_stall_poses_fused_at_their_stamps_and_gap_uncertainty(order):
    """A 0.5-s stall of the controller while the base changes speed (a closed-loop run
    showed a 517-ms timer gap, then a 3-s estimator lockout). Dead reckoning held the last
    encoder speed over the gap, so the estimate is ~10 mm off at the resume. With the
    defaults (queued poses fused at their header stamps; position variance
    accel_std^2 dt^3/3 over the gap) the poses pull it back within 0.5 s. The former rule
    (poses fused as if measured at their receipt, against the estimate as it is; no gap
    variance) keeps the offset for 1-2 s or more; with the gap variance but that rule, the
    stale poses drag the estimate 19-28 mm off when they arrive after the first step."""
    base = EstimatorSettings()
    old = replace(base, accel_std=0.0, yaw_accel_std=0.0)
    for seed in range(3):
        for v_after in (0.2, 0.0):
            new = _stalled_drive(True, base, order, v_after=v_after, seed=seed)
            assert _err_at(new, [0.5, 1.0, 2.0]).max() < 0.003, (seed, v_after)
            was = _stalled_drive(False, old, order, v_after=v_after, seed=seed)
            assert _err_at(was, [0.1, 0.3, 0.5]).min() > 0.004, (seed, v_after)
        if order == 'step_first':
            receipt = _stalled_drive(False, base, order, v_after=0.2, seed=seed)
            assert _err_at(receipt, [0.5, 1.0]).min() > 0.012, seed


def test_control_policy_form_is_a_setting():
    """Between the nodes the controller evaluates the plan in ``policy_form``; both forms
    agree at the nodes; an unknown form is rejected."""
    ts = np.array([0.0, 1.0, 2.0])
    x_nom = np.zeros((3, 9))
    x_nom[:, 0] = [0.0, 0.1, 0.4]                 # curved nominal x(t)
    K = np.zeros((3, 9, 9))
    K[:, 0, 0] = -2.0
    u_ff = -np.einsum('kij,kj->ki', K, x_nom)     # u = K (x - x_nom) at the nodes
    pol = Policy(ts, x_nom, np.zeros((3, 9)), u_ff, K)
    u = {}
    for form in ('tracking', 'affine'):
        ctrl = make_controller(ControllerSettings(policy_form=form))
        ctrl.set_plan(pol)
        _ready(ctrl, 0.5, (0.05, 0.0, 0.0))
        c = ctrl.step(0.5)
        assert c.ok, c.reason
        u[form] = c.u[0]
    assert u['tracking'] == pytest.approx(pol.tracking(0.5, c.x)[0], abs=1e-12)
    assert u['affine'] == pytest.approx(pol(0.5, c.x)[0], abs=1e-12)
    assert u['tracking'] != pytest.approx(u['affine'], abs=1e-6)   # spline vs straight line
    with pytest.raises(ConfigError, match='policy_form'):
        ControllerSettings(policy_form='cubic')


def test_control_stale_joint_state_alone_gives_zero():
    """Base pose and plan fresh, joint states stopped at t = 0: commands until the joint
    state is older than state_timeout_s (0.5 s), then zero commands saying so."""
    ctrl = make_controller(ControllerSettings(plan_timeout_s=5.0, state_timeout_s=0.5))
    ctrl.set_plan(_const_plan(0.0, 10.0, np.full(9, 0.01)))
    _ready(ctrl, 0.0)
    for t in np.arange(0.02, 0.8, 0.02):
        ctrl.on_base_pose(t, *ctrl.estimator.pose)
        c = ctrl.step(t)
        if t <= 0.5:
            assert c.ok, (t, c.reason)
            continue
        assert not c.ok and c.reason.startswith('joint state is'), (t, c.reason)
        assert 'state_timeout_s=0.5' in c.reason
        assert not np.any(c.wheels) and not np.any(c.joints) and not np.any(c.u)
        assert not np.any(c.twist)


def _encoder_drive(t_lost: float, t_end: float, v_enc: float = 0.3, v_cmd: float = 0.1):
    """Straight drive commanded at ``v_cmd`` [m/s] while the encoders read ``v_enc`` [m/s]
    until ``t_lost`` [s], then nothing; one pose at t = 0, 250-Hz steps to ``t_end``.
    Returns the controller and the (t, x estimate, command) of each step."""
    est = EstimatorSettings(command_lag_s=0.0)
    ctrl = make_controller(ControllerSettings(plan_timeout_s=5.0, estimator=est))
    u_ff = np.zeros(9)
    u_ff[0] = v_cmd
    ctrl.set_plan(_const_plan(0.0, 10.0, u_ff))
    _ready(ctrl, 0.0)
    ctrl.step(0.0)
    out = []
    for k in range(1, int(round(t_end * 250)) + 1):
        t = k / 250.0
        if t <= t_lost + 1e-9:
            ctrl.on_drive_speeds(t, (v_enc, v_enc))
        c = ctrl.step(t)
        out.append((t, float(ctrl.estimator.pose[0]), c))
    return ctrl, out


def test_control_lost_encoders_fall_back_to_the_last_command():
    """Encoder speeds drive the dead reckoning while fresh; once older than
    encoder_timeout_s (0.05 s) the last command does (the stale speed is not held), and the
    commands go on."""
    ctrl, out = _encoder_drive(t_lost=0.1, t_end=0.448)
    x = {round(t, 3): xe for t, xe, _ in out}
    assert x[0.1] == pytest.approx(0.3 * 0.1, abs=1e-9)                # encoders
    assert x[0.148] - x[0.1] == pytest.approx(0.3 * 0.048, abs=1e-9)   # within the timeout
    assert x[0.448] - x[0.2] == pytest.approx(0.1 * 0.248, abs=1e-9)   # the last command
    assert ctrl.encoder_steps == 37 and ctrl.command_steps == len(out) - 37
    assert all(c.ok for _, _, c in out)


def _overflowing_plan(theta: float, u_ff, K) -> Policy:
    """A plan with finite but huge gains, nominal at (2, 2, theta) and zero joints."""
    x_nom = np.zeros((2, 9))
    x_nom[:, :3] = 2.0, 2.0, theta
    return Policy(np.array([0.0, 10.0]), x_nom, np.zeros((2, 9)), np.tile(u_ff, (2, 1)),
                  np.tile(K, (2, 1, 1)))


def _huge_step(form: str, theta: float, u_ff, K=np.zeros((9, 9))):
    """One step at the nominal of :func:`_overflowing_plan` in ``form``."""
    ctrl = make_controller(ControllerSettings(policy_form=form))
    ctrl.set_plan(_overflowing_plan(theta, np.asarray(u_ff, float), K))
    _ready(ctrl, 0.0, (2.0, 2.0, theta))
    with np.errstate(over='ignore', invalid='ignore'):
        return ctrl, ctrl.step(0.0)


def _assert_zero(ctrl, c, reason):
    assert not c.ok and c.reason == reason
    for a in (c.wheels, c.twist, c.joints, c.u):
        assert np.all(a == 0.0), (reason, a)
    assert not np.any(ctrl._u_last)              # no NaN left for the dead reckoning


@pytest.mark.parametrize('form', ['affine', 'tracking'])
def test_control_non_finite_policy_output_gives_zero(form):
    """u_ff + K x overflowing to NaN (inf - inf) or inf: zero commands, none non-finite
    (a plan with NaN/Inf in u_ff or K is refused before it reaches the controller)."""
    big = 1.7e308
    with pytest.raises(PolicyError, match='u_ff contains NaN'):
        _overflowing_plan(0.0, np.full(9, np.nan), np.zeros((9, 9)))
    with pytest.raises(PolicyError, match='K contains NaN'):
        _overflowing_plan(0.0, np.zeros(9), np.full((9, 9), np.inf))
    K = np.zeros((9, 9))
    K[0, 0], K[0, 1] = big, -big           # K x = 2 big - 2 big: inf - inf = NaN
    K[3, 0] = big                          # a joint: 2 big = inf
    ctrl, c = _huge_step(form, 0.0, np.zeros(9), K)
    _assert_zero(ctrl, c, 'non-finite policy output')


def test_control_non_finite_command_gives_zero():
    """A finite u whose wheel speeds overflow (limit scale 0, inf * 0 = NaN): zero
    commands."""
    big = 1.7e308
    ctrl, c = _huge_step('affine', math.pi / 4, [big, big] + [0.0] * 7)
    _assert_zero(ctrl, c, 'non-finite command')
