"""PyBullet world (slq_mpc.sim.world), ROS-free: closed-form base motion with slip,
agreement with the planner's model (IF1, TIAGo, omni_panda), command timeouts, arm servo,
seeds, config, unreadable meshes."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dataclasses import replace

from slq_mpc.errors import ConfigError
from slq_mpc.models.if1 import If1Params, ee_position
from slq_mpc.models.resources import robots_dir
from slq_mpc.models.robot import load_robot
from slq_mpc.settings import from_flat, to_flat
from slq_mpc.sim.config import ArmServoParams, SimConfig, TrackParams
from slq_mpc.sim.errors import SimConfigError
from slq_mpc.sim.noise import PoseNoiseParams
from slq_mpc.sim.simulation import Simulation
from slq_mpc.sim.slip import SlipParams
from slq_mpc.sim.world import If1World, RobotWorld

X0 = (0.3, -0.2, 0.4, 0.1, 0.3, -0.3, 0.2, 0.8, -0.1)
ROBOTS_DIR = robots_dir()


@pytest.fixture(scope='module')
def if1():
    return If1Params.from_config()


def _exact_cfg(**kw) -> SimConfig:
    """No slip, no noise, no lags: the planner's model."""
    return SimConfig.ideal(**dict(dict(initial_state=X0, command_timeout_s=10.0), **kw))


def _slip(**kw) -> SlipParams:
    """Slip only where ``kw`` says."""
    return replace(SlipParams.off(), **kw)


def _drive(world: If1World, vl: float, vr: float, T: float, qd=None):
    for _ in range(int(round(T / world.dt))):
        world.set_track_command(vl, vr)
        if qd is not None:
            world.set_arm_command(qd)
        world.step()


@pytest.mark.parametrize('vl,vr', [(0.2, 0.2), (0.1, 0.3), (0.25, -0.15), (-0.1, 0.05)])
@pytest.mark.parametrize('slip', [SlipParams.off(),
                                  _slip(chi=1.4, longitudinal=0.05, cor_offset_m=0.06,
                                        lateral_skid_s=0.3)])
def test_sim_world_constant_commands_closed_form(if1, vl, vr, slip):
    """Constant belt speeds give a straight line or a circular arc about the fixed ICR whose
    geometry follows from the ICR formulas (Martinez et al.) evaluated here by hand."""
    params = if1.with_(d=0.08)
    T = 3.0
    with If1World(params, _exact_cfg(slip=slip), np.random.default_rng(0)) as w:
        _drive(w, vl, vr, T)
        pose = w.pose.copy()
    s, yb = slip.longitudinal, slip.chi * params.b
    Vl, Vr = (1 - s) * vl, (1 - s) * vr
    omega = (Vr - Vl) / (2 * yb)
    v_x = (Vr + Vl) / 2
    x_icr = -params.d + slip.cor_offset_m
    v_y = -x_icr * omega - slip.lateral_skid_s * v_x * omega
    x0, y0, th0 = X0[:3]
    R0 = np.array([[math.cos(th0), -math.sin(th0)], [math.sin(th0), math.cos(th0)]])
    if vl == vr:
        expect = np.array([x0, y0]) + R0 @ np.array([v_x, 0.0]) * T
    else:
        centre = np.array([x0, y0]) + R0 @ np.array([-v_y, v_x]) / omega
        a = omega * T
        Ra = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        expect = centre + Ra @ (np.array([x0, y0]) - centre)
    np.testing.assert_allclose(pose[:2], expect, atol=5e-13)     # achieved 6.7e-14
    assert pose[2] == pytest.approx(th0 + omega * T, abs=5e-13)  # achieved 6.1e-14


@pytest.mark.parametrize('d', [0.0, 0.15])
def test_sim_world_matches_planner_model(if1, d):
    """Slip and noise off: the PyBullet end effector equals ee_position() of the planner's
    two-wheel model integrated with the same track speeds and joint velocities."""
    params = if1.with_(d=d)
    base = params.base_model()
    segments = [(0.5, (0.2, 0.2)), (1.0, (0.05, 0.3)), (1.0, (0.3, -0.1))]
    qd = np.array([0.2, -0.1, 0.15, 0.3, -0.2, 0.4])
    cfg = _exact_cfg()
    with If1World(params, cfg, np.random.default_rng(0)) as w:
        t_end, ee_sim, x_sim = [], [], []
        for dur, (vl, vr) in segments:
            _drive(w, vl, vr, dur, qd)
            t_end.append(w.t)
            ee_sim.append(w.ee_position())
            x_sim.append(w.state_vector())
    x = np.array(X0, float)
    t = 0.0
    for (dur, (vl, vr)), te, ee, xs in zip(segments, t_end, ee_sim, x_sim):
        def xdot(_t, z, vl=vl, vr=vr):
            return np.concatenate([base.base_velocity(z[2], vl, vr), qd])
        sol = solve_ivp(xdot, (t, te), x, rtol=1e-11, atol=1e-12)
        x, t = sol.y[:, -1], te
        u = xdot(t, x)
        # achieved 2.8e-17, 4.5e-13, 2.5e-6 (position-motor tracking), 6.3e-7
        np.testing.assert_allclose(base.wheel_speeds(x[2], u), (vl, vr), atol=1e-15)
        np.testing.assert_allclose(xs[:3], x[:3], atol=3e-12)
        np.testing.assert_allclose(xs[3:], x[3:], atol=2e-5)
        np.testing.assert_allclose(ee, ee_position(params, x), atol=5e-6)


def test_sim_world_commands_time_out(if1):
    """A single command acts for command_timeout_s, then belts and joints stop."""
    cfg = _exact_cfg(command_timeout_s=0.5)
    with If1World(if1, cfg, np.random.default_rng(0)) as w:
        w.set_track_command(0.2, 0.2)
        w.set_arm_command([0.1] * 6)
        w.step(int(1.0 / w.dt))
        p1, q1 = w.pose.copy(), w.joint_states()[0]
        assert w.commands_active() == (False, False)
        w.step(int(1.0 / w.dt))
        np.testing.assert_array_equal(w.pose, p1)
        np.testing.assert_allclose(w.joint_states()[0], q1, atol=1e-7)
    dist = math.hypot(p1[0] - X0[0], p1[1] - X0[1])
    assert 0.2 * 0.5 - 1e-12 <= dist <= 0.2 * (0.5 + 2 * w.dt)
    dq = q1 - np.array(X0[3:])
    assert np.all(dq >= 0.1 * 0.5 - 1e-5) and np.all(dq <= 0.1 * (0.5 + 2 * w.dt) + 1e-5)


def test_sim_world_track_encoders_measure_the_belts_not_the_ground(if1):
    """track_states: belt speed follows the command with the drive lag; the travel is its
    integral; with longitudinal slip the ground moves less than the belts."""
    cfg = _exact_cfg(track=replace(TrackParams.ideal(), time_constant_s=0.05),
                     slip=_slip(longitudinal=0.03))
    with If1World(if1, cfg, np.random.default_rng(0)) as w:
        travel, speed = w.track_states()
        np.testing.assert_array_equal(np.r_[travel, speed], np.zeros(4))
        _drive(w, 0.2, 0.2, 0.05)                    # one time constant
        np.testing.assert_allclose(w.track_states()[1], 0.2 * (1 - math.exp(-1)), rtol=0.02)
        _drive(w, 0.2, 0.2, 1.95)
        travel, speed = w.track_states()
        np.testing.assert_allclose(speed, 0.2, rtol=1e-9)
        np.testing.assert_allclose(travel, 0.2 * (2.0 - 0.05), rtol=2e-3)   # lag: -0.2 tau
        ground = math.hypot(w.pose[0] - X0[0], w.pose[1] - X0[1])
        assert ground == pytest.approx(0.97 * travel[0], rel=1e-6)


def test_sim_world_arm_servo_lag_and_accel_limit(if1):
    """Limited-gain servo: first-order velocity lag q(t) = q0 + c (t - tau (1 - e^-t/tau));
    with an acceleration limit a, q(t) = q0 + a t^2 / 2 until the speed is reached."""
    tau, c, T = 0.2, 0.3, 0.6
    with If1World(if1, _exact_cfg(arm=replace(ArmServoParams.ideal(), time_constant_s=tau)),
                  np.random.default_rng(0)) as w:
        _drive(w, 0.0, 0.0, T, [c] * 6)
        q = w.joint_states()[0]
    expect = np.array(X0[3:]) + c * (T - tau * (1 - math.exp(-T / tau)))
    np.testing.assert_allclose(q, expect, atol=c * w.dt + 1e-5)
    a = 1.0
    with If1World(if1, _exact_cfg(arm=replace(ArmServoParams.ideal(), max_accel_rad_s2=a)),
                  np.random.default_rng(0)) as w:
        _drive(w, 0.0, 0.0, 0.2, [c] * 6)       # reaches 0.2 rad/s < c: still ramping
        q, qd = w.joint_states()
    np.testing.assert_allclose(q, np.array(X0[3:]) + a * 0.2 ** 2 / 2, atol=a * 0.2 * w.dt)
    np.testing.assert_allclose(qd, a * 0.2, atol=1e-4)


def test_sim_world_joint_limits_hold(if1):
    x0 = list(X0)
    x0[4] = if1.arm.q_upper[1] - 0.01
    with If1World(if1, _exact_cfg(initial_state=tuple(x0)), np.random.default_rng(0)) as w:
        _drive(w, 0.0, 0.0, 0.5, [0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
        q = w.joint_states()[0]
    assert q[1] == pytest.approx(if1.arm.q_upper[1], abs=1e-4)


def test_sim_world_cor_follows_centre_of_mass(if1):
    """With cor_gain on, swinging the arm backwards moves the ICR back; the base's lateral
    velocity (finite-differenced pose) then equals -x_ICR * omega."""
    slip = _slip(cor_gain=0.5, cor_shift_max_m=1.0)
    with If1World(if1, _exact_cfg(slip=slip), np.random.default_rng(0)) as w:
        x_icr0 = w.truth().x_icr
        com0 = w.com_body_x()
        _drive(w, 0.0, 0.0, 1.0, [math.pi / 1.0 * 0.9, 0, 0, 0, 0, 0])   # q1 +~2.8 rad
        com1 = w.com_body_x()
        x_icr1 = w.truth().x_icr
        assert com1 < com0 - 0.1
        assert x_icr0 == pytest.approx(-if1.d, abs=1e-12)
        assert x_icr1 == pytest.approx(-if1.d + 0.5 * (com1 - com0), abs=1e-12)  # achieved 0
        p0 = w.pose.copy()
        w.set_track_command(-0.1, 0.1)
        w.step()
        p1 = w.pose.copy()
    omega = (p1[2] - p0[2]) / w.dt
    c, s = math.cos(p0[2]), math.sin(p0[2])
    v_lat = (-s * (p1[0] - p0[0]) + c * (p1[1] - p0[1])) / w.dt
    assert omega == pytest.approx(0.2 / (2 * if1.b), rel=3e-13)   # achieved 3.4e-14
    assert v_lat == pytest.approx(-x_icr1 * omega, rel=3e-7)      # achieved 3.0e-8


def _sticky_noisy(seed: int) -> SimConfig:
    return SimConfig(seed=seed, initial_state=X0, noise_enabled=True,
                     noise=PoseNoiseParams(jump_rate_hz=0.5, dropout_rate_hz=0.5),
                     slip=_slip(chi=1.3, stick_rate_hz=1.0, stick_duration_s=0.5),
                     command_timeout_s=10.0, physics_rate_hz=500.0)


def _run_traj(if1, cfg, T=4.0):
    with Simulation(if1, cfg) as sim:
        sim.world.set_track_command(0.2, 0.3)
        sim.world.set_arm_command([0.05] * 6)
        est = sim.run(T)
        return est, sim.world.state_vector()


def test_sim_world_seed_reproducible(if1):
    est_a, x_a = _run_traj(if1, _sticky_noisy(5))
    est_b, x_b = _run_traj(if1, _sticky_noisy(5))
    est_c, x_c = _run_traj(if1, _sticky_noisy(6))
    assert [t for t, _ in est_a] == [t for t, _ in est_b]
    np.testing.assert_array_equal(np.array([e for _, e in est_a]),
                                  np.array([e for _, e in est_b]))
    np.testing.assert_array_equal(x_a, x_b)
    assert np.abs(x_a[:3] - x_c[:3]).max() > 1e-3      # sticking differs -> trajectory
    # sticking is what differs: the same seed without sticking drives further
    free = _sticky_noisy(5)
    free = from_flat(SimConfig, {'slip.stick_rate_hz': 0.0}, base=free)
    _, x_free = _run_traj(if1, free)
    moved = np.hypot(*(x_a[:2] - np.array(X0[:2])))
    assert moved < np.hypot(*(x_free[:2] - np.array(X0[:2]))) - 0.02


def test_sim_world_sensor_rates(if1):
    cfg = SimConfig(initial_state=X0, noise_enabled=False, physics_rate_hz=500.0,
                    clock_rate_hz=250.0, pose_rate_hz=20.0, joint_state_rate_hz=250.0,
                    ground_truth_rate_hz=100.0)
    with Simulation(if1, cfg) as sim:
        ev = [sim.step() for _ in range(1000)]
    assert sum(e.pose for e in ev) == 40
    assert sum(e.joint_states for e in ev) == 500
    assert sum(e.ground_truth for e in ev) == 200
    assert sum(e.odom for e in ev) == 100           # wheel odometry, 50 Hz by default
    # /clock: every 2nd step plus the odd steps with a sample (truth k = 5, 15, ...: 100)
    assert sum(e.clock for e in ev) == 500 + 100
    # every sensor sample goes out with a /clock update at its own stamp
    assert all(e.clock for e in ev if e.joint_states or e.ground_truth or e.pose or e.odom)


def test_sim_wheel_odometry_follows_the_encoders_not_the_ground(if1):
    """Without slip the wheel odometry (odom frame, from the origin) is the true motion;
    with longitudinal slip it overshoots the ground truth by the slip."""
    travelled = {}
    for slip in (0.0, 0.2):
        cfg = SimConfig.ideal(initial_state=X0, **{'slip': SlipParams.off()})
        if slip:
            cfg = from_flat(SimConfig, {'slip.longitudinal': slip}, base=cfg)
        with Simulation(if1, cfg) as sim:
            for _ in range(500):                       # 1 s at 0.2 m/s, turning
                sim.world.set_track_command(0.15, 0.25)
                sim.step()
            truth = np.array(sim.world.pose) - np.array(X0[:3])
            travelled[slip] = (np.hypot(*sim.odom_pose[:2]), np.hypot(*truth[:2]))
            if not slip:
                np.testing.assert_allclose(sim.odom_pose[2], truth[2], atol=1e-9)
                np.testing.assert_allclose(travelled[slip][0], travelled[slip][1], rtol=1e-6)
    odom, ground = travelled[0.2]
    assert odom == pytest.approx(travelled[0.0][0], rel=1e-6)
    assert ground < 0.9 * odom


def test_sim_world_config_round_trip_and_validation():
    cfg = SimConfig()
    assert cfg.decimation('pose_rate_hz') * cfg.pose_rate_hz == pytest.approx(
        cfg.physics_rate_hz)
    assert from_flat(SimConfig, to_flat(cfg)) == cfg
    with pytest.raises(ConfigError, match='slip.nope'):
        from_flat(SimConfig, {'slip.nope': 1.0})
    with pytest.raises(SimConfigError, match='pose_rate_hz'):
        SimConfig(pose_rate_hz=30.0, physics_rate_hz=500.0)
    with pytest.raises(SimConfigError, match='clock_rate_hz'):
        SimConfig(clock_rate_hz=300.0, physics_rate_hz=500.0)
    with pytest.raises(SimConfigError, match='initial_state'):
        SimConfig(initial_state=(0.0, 0.0))
    with pytest.raises(SimConfigError, match='chi'):
        from_flat(SimConfig, {'slip': {'chi': 0.5}})


# ----------------------------------------------------------------------------- URDF robots
URDF_ROBOTS = ('tiago', 'omni_panda')


@pytest.fixture(scope='module', params=URDF_ROBOTS)
def urdf_robot(request):
    return load_robot(request.param)


def _base_command(robot, k):
    """Segment k of a test drive: belt speeds (differential) or body twist (omni)."""
    if robot.base.kind == 'differential':
        return [(0.2, 0.2), (0.05, 0.3), (0.3, -0.1)][k]
    return [(0.2, 0.1, 0.0), (0.1, -0.15, 0.3), (-0.1, 0.2, -0.2)][k]


def test_sim_world_urdf_robot_matches_its_planner_model(urdf_robot):
    """Slip, noise and lags off: base pose and end effector (the configured link, PyBullet's
    kinematics) equal the robot model integrated with the same commands (scipy ODE)."""
    robot = urdf_robot
    x0 = robot.home_state((0.3, -0.2), 0.4)
    qd = np.linspace(-0.04, 0.05, robot.n_arm)
    with RobotWorld(robot, _exact_cfg(initial_state=tuple(x0)), np.random.default_rng(0)) as w:
        assert w.arm_joints and len(w.arm_joints) == robot.n_arm
        np.testing.assert_allclose(w.state_vector(), x0, atol=1e-12)
        ends = []
        for k, dur in enumerate((0.5, 1.0, 1.0)):
            for _ in range(int(round(dur / w.dt))):
                w.set_base_command(_base_command(robot, k))
                w.set_arm_command(qd)
                w.step()
            ends.append((w.t, w.state_vector(), w.ee_position()))
    x, t = x0.copy(), 0.0
    for k, (te, xs, ee) in enumerate(ends):
        cmd = _base_command(robot, k)

        def xdot(_t, z, cmd=cmd):
            return np.concatenate([robot.base.base_velocity(z[2], *cmd), qd])
        x = solve_ivp(xdot, (t, te), x, rtol=1e-11, atol=1e-12).y[:, -1]
        t = te
        # achieved 4.3e-13, 1.4e-6 (position-motor tracking), 2.1e-7 (worst of both robots)
        np.testing.assert_allclose(xs[:3], x[:3], atol=3e-12)
        np.testing.assert_allclose(xs[3:], x[3:], atol=1e-5)
        np.testing.assert_allclose(ee, robot.ee_position(x), atol=1e-6)


def test_sim_world_omni_slip_closed_form():
    """Constant body twist with longitudinal slip s and lateral skid k: the base moves on
    the circle of the slipped twist ((1-s) v_x, (1-s) v_y - k (1-s)^2 v_x w, (1-s) w)."""
    robot = load_robot('omni_panda')
    s, k = 0.04, 0.2
    cmd, T = (0.2, 0.1, 0.3), 2.0
    x0 = robot.home_state((0.5, 0.2), -0.3)
    cfg = _exact_cfg(initial_state=tuple(x0), slip=_slip(longitudinal=s, lateral_skid_s=k))
    with RobotWorld(robot, cfg, np.random.default_rng(0)) as w:
        for _ in range(int(round(T / w.dt))):
            w.set_base_command(cmd)
            w.step()
        pose, truth = w.pose.copy(), w.truth()
        travel, speed = w.drive_states()
    vx, vy, om = (1 - s) * cmd[0], (1 - s) * cmd[1], (1 - s) * cmd[2]
    vy -= k * vx * om
    np.testing.assert_allclose(truth.belt, (vx, vy, om), atol=1e-12)
    np.testing.assert_allclose(speed, cmd, atol=1e-12)      # the drives, not the ground
    np.testing.assert_allclose(travel, np.array(cmd) * T, atol=5e-14)   # achieved 7.3e-15
    th0 = x0[2]
    R0 = np.array([[math.cos(th0), -math.sin(th0)], [math.sin(th0), math.cos(th0)]])
    centre = x0[:2] + R0 @ np.array([-vy, vx]) / om
    a = om * T
    Ra = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    np.testing.assert_allclose(pose[:2], centre + Ra @ (x0[:2] - centre), atol=2e-13)  # 2.5e-14
    assert pose[2] == pytest.approx(th0 + a, abs=2e-14)                # achieved 1.6e-15
    assert math.isnan(truth.x_icr)


def test_sim_world_unreadable_meshes_fall_back_to_no_visual(tmp_path):
    """TIAGo's COLLADA meshes (and any missing mesh) are left out; its STL meshes load."""
    tiago = load_robot('tiago')
    with RobotWorld(tiago, _exact_cfg(initial_state=(0.0, 0.0, 0.0)),
                    np.random.default_rng(0)) as w:
        assert w.removed_meshes and all(u.endswith('.dae') for u in w.removed_meshes)
        assert len(w._pb.getVisualShapeData(w.robot_id, physicsClientId=w._cid)) > 0
        np.testing.assert_allclose(w.state_vector()[3:], tiago.q_home, atol=1e-12)
    text = (ROBOTS_DIR / 'omni_panda.urdf').read_text().replace(
        '<sphere radius="0.07"/>', '<mesh filename="package://nowhere/m.stl"/>', 1).replace(
        '<sphere radius="0.07"/>', '<mesh filename="arm.dae"/>', 1)
    (tmp_path / 'omni.urdf').write_text(text)
    (tmp_path / 'omni.yaml').write_text((ROBOTS_DIR / 'omni_panda.yaml').read_text().replace(
        'urdf: omni_panda.urdf', 'urdf: omni.urdf'))
    robot = load_robot(tmp_path / 'omni.yaml')
    with RobotWorld(robot, _exact_cfg(initial_state=(0.0, 0.0, 0.0)),
                    np.random.default_rng(0)) as w:
        assert w.removed_meshes == ['package://nowhere/m.stl', 'arm.dae']
        w.set_arm_command(np.full(robot.n_arm, 0.1))
        w.step(10)


def test_sim_world_checks_the_robot_before_it_starts(urdf_robot):
    nine = (0.0,) * 9     # the IF1's state size
    with pytest.raises(SimConfigError, match=f'initial_state has 9 values.*{urdf_robot.nx}'):
        RobotWorld(urdf_robot, SimConfig.ideal(initial_state=nine), np.random.default_rng(0))
    with RobotWorld(urdf_robot, _exact_cfg(initial_state=(0.0, 0.0, 0.0)),
                    np.random.default_rng(0)) as w:
        with pytest.raises(SimConfigError, match=f'{urdf_robot.n_arm} finite'):
            w.set_arm_command([0.0] * 6)
        with pytest.raises(SimConfigError, match='base command'):
            w.set_base_command([0.0] * 4)
        assert w.tipping_margin() > 0.0


def test_sim_world_simulation_runs_a_urdf_robot():
    """Simulation with a MobileManipulator: pose estimates at the odometry rate (20 Hz);
    one command drives for command_timeout_s (0.5 s), less the lag and 3 % slip."""
    robot = load_robot('omni_panda')
    cfg = SimConfig(initial_state=(0.0, 0.0, 0.0), seed=3)
    with Simulation(robot, cfg) as sim:
        sim.world.set_base_command((0.1, 0.0, 0.0))
        est = sim.run(1.0)
        assert len(est) == 20
        assert 0.1 * 0.5 * 0.97 * 0.8 < sim.world.pose[0] < 0.1 * 0.5


@pytest.mark.parametrize('name', ['if1', 'omni_panda'])
def test_sim_odometry_at_its_rate_equals_the_per_step_integration(name):
    """The wheel odometry integrated at the odometry rate equals the encoder twist
    integrated step by step (exact SE(2) step, twist held over each physics step) within
    1e-9, at every odometry sample of 4 s of a turning drive whose speeds change every
    step, and between samples."""
    from slq_mpc.sim.slip import BodyTwist, se2_step

    robot = load_robot(name)
    x0 = robot.home_state((0.3, -0.2), 0.4)
    with Simulation(robot, _exact_cfg(initial_state=tuple(x0))) as sim:
        ref, compared = np.zeros(3), 0
        dt = sim.world.dt
        for k in range(int(round(4.0 / dt))):
            t = k * dt
            if name == 'if1':
                sim.world.set_track_command(0.1 + 0.1 * math.sin(3 * t), 0.3)
            else:
                sim.world.set_base_command((0.2 * math.cos(t), 0.1 * math.sin(2 * t),
                                            0.3 + 0.2 * math.sin(1.5 * t)))
            ev = sim.step()
            v = robot.base.base_velocity(0.0, *sim.world.drive_states()[1])
            twist = BodyTwist(float(v[0]), float(v[1]), float(v[2]))
            ref = se2_step(ref, twist, dt)
            if ev.odom or k % 7 == 3:
                np.testing.assert_allclose(sim.odom_pose, ref, rtol=0, atol=1e-9)
                got = sim.odom_twist
                np.testing.assert_allclose((got.v_x, got.v_y, got.omega),
                                           (twist.v_x, twist.v_y, twist.omega), atol=1e-12)
                compared += 1
        assert compared > 200 and abs(ref[2]) > 0.5 and np.hypot(*ref[:2]) > 0.15
