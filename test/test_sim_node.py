"""Simulator node over real DDS (own ROS_DOMAIN_ID, loopback): `slq-mpc simulator` in a child
process publishes /clock, /odom at 20 Hz of sim time, /joint_states and ground truth, obeys
track commands and times them out."""
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from slq_mpc.env import apply_ros_env_defaults
from slq_mpc.models.if1 import If1Params, ee_position
from slq_mpc.sim.config import SimConfig

rclpy = pytest.importorskip('rclpy')

DOMAIN = '47'
ROOT = Path(__file__).resolve().parents[1]


def _shut_down(executor, node, ctx, proc) -> str:
    """Close the probe's rclpy context, then stop the simulator (SIGINT, killed after 15 s);
    its output."""
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out


def _stamp(h) -> float:
    return h.stamp.sec + h.stamp.nanosec * 1e-9


@pytest.mark.ros
def test_sim_node_publishes_and_obeys_commands():
    from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    env = apply_ros_env_defaults(dict(os.environ))
    env['ROS_DOMAIN_ID'] = DOMAIN
    env['PYTHONPATH'] = os.pathsep.join([str(ROOT), env.get('PYTHONPATH', '')])
    apply_ros_env_defaults()
    proc = subprocess.Popen(
        [sys.executable, '-m', 'slq_mpc.cli', 'simulator', '--ros-args',
         '-p', 'noise_enabled:=false', '-p', 'slip.longitudinal:=0.1',
         '-p', 'track.time_constant_s:=0.0', '-p', 'command_timeout_s:=0.5',
         '-p', 'ground_truth_rate_hz:=100.0'],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(DOMAIN))
    node = rclpy.create_node('sim_probe', context=ctx)
    got = {'clock': [], 'odom': [], 'wheel': [], 'js': [], 'gt': [], 'ee': []}
    qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(Clock, '/clock', lambda m: got['clock'].append(
        m.clock.sec + m.clock.nanosec * 1e-9), qos)
    node.create_subscription(PoseWithCovarianceStamped, '/pose', lambda m: got['odom'].append(
        (_stamp(m.header), m.header.frame_id, 'base_link')), qos)
    node.create_subscription(Odometry, '/odom', lambda m: got['wheel'].append(
        (_stamp(m.header), m.header.frame_id, m.child_frame_id)), qos)
    node.create_subscription(JointState, '/joint_states', lambda m: got['js'].append(
        (_stamp(m.header), list(m.name), np.array(m.position), np.array(m.velocity))), qos)
    node.create_subscription(Odometry, '/ground_truth/odom', lambda m: got['gt'].append(
        (_stamp(m.header), m.pose.pose.position.x, m.pose.pose.position.y,
         2 * math.atan2(m.pose.pose.orientation.z, m.pose.pose.orientation.w),
         m.twist.twist.linear.x)), qos)
    node.create_subscription(
        PointStamped, '/ground_truth/ee_point', lambda m: got['ee'].append(
            (_stamp(m.header), m.header.frame_id, np.array([m.point.x, m.point.y, m.point.z]))),
        qos)
    pub = node.create_publisher(Float64MultiArray, '/track_controller/commands', 1)
    cmd = Float64MultiArray(data=[0.2, 0.2])
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 40.0
        t_cmd0 = t_cmd_stop = None
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.005)
            t_sim = got['clock'][-1] if got['clock'] else 0.0
            if got['clock'] and t_cmd_stop is None:
                if t_cmd0 is None:
                    t_cmd0, wall0 = t_sim, time.monotonic()
                pub.publish(cmd)
                if t_sim - t_cmd0 > 2.0:
                    t_cmd_stop = t_sim
            if t_cmd_stop is not None and t_sim > t_cmd_stop + 1.5:
                rtf = (t_sim - t_cmd0) / (time.monotonic() - wall0)
                break
            assert proc.poll() is None, proc.stdout.read()
        assert t_cmd_stop is not None, 'no /clock from the simulator'
    finally:
        out = _shut_down(executor, node, ctx, proc)
    assert proc.returncode == 0, out

    # real_time_factor 1 (config default) is a ceiling: never faster; slower on a loaded
    # machine (the achieved factor is a measurement of bench realtime, not a test)
    assert 0.05 < rtf < 1.2
    clock = np.array(got['clock'])
    assert np.all(np.diff(clock) > 0)
    span = clock[-1] - clock[0]
    # /clock at clock_rate_hz (config: 250 Hz of the 500 Hz physics) plus a tick with every
    # sensor sample in between; allow a few lost at startup
    cfg = SimConfig()
    period = 1.0 / cfg.clock_rate_hz
    assert len(clock) >= 0.95 * span / period
    assert np.diff(clock).max() <= period + 1e-9
    np.testing.assert_allclose(np.diff(clock).min(), 1.0 / cfg.physics_rate_hz, atol=1e-9)
    # the fiducial pose at 20 Hz of sim time in map (noise and dropouts off)
    t_odom = np.array([o[0] for o in got['odom']])
    assert {(o[1], o[2]) for o in got['odom']} == {('map', 'base_link')}
    # wheel odometry at 50 Hz in odom (REP-105)
    assert {(o[1], o[2]) for o in got['wheel']} == {('odom', 'base_link')}
    np.testing.assert_allclose(np.median(np.diff([o[0] for o in got['wheel']])), 0.02,
                               atol=1e-9)
    np.testing.assert_allclose(np.median(np.diff(t_odom)), 0.05, atol=1e-9)
    assert len(t_odom) >= 0.9 * (t_odom[-1] - t_odom[0]) / 0.05
    # /joint_states at 250 Hz, names joint_1..joint_6 and the track encoders
    t_js = np.array([j[0] for j in got['js']])
    names = [f'joint_{i}' for i in range(1, 7)] + ['track_left', 'track_right']
    assert got['js'][0][1] == names
    belt = np.array([j[3][6:] for j in got['js']])          # belt speeds [m/s]
    assert np.isclose(belt, 0.2, atol=1e-9).all(axis=1).sum() > 100   # no slip in them
    assert np.all(belt[t_js > t_cmd_stop + 0.5 + 0.5] == 0.0)       # timed out, stopped
    np.testing.assert_allclose(np.median(np.diff(t_js)), 0.004, atol=1e-9)
    # ground-truth end effector equals the planner's ee_position of truth pose + encoders
    params = If1Params.from_config()
    js_by_t = {round(j[0], 6): j[2][:6] for j in got['js']}
    gt_by_t = {round(g[0], 6): g for g in got['gt']}
    n_cmp = 0
    for t, frame, ee in got['ee']:
        key = round(t, 6)
        if key in js_by_t and key in gt_by_t:
            g = gt_by_t[key]
            x = np.concatenate([[g[1], g[2], g[3]], js_by_t[key]])
            np.testing.assert_allclose(ee, ee_position(params, x), atol=1e-4)
            assert frame == 'map'
            n_cmp += 1
    assert n_cmp > 20
    # commands move the base at (1 - longitudinal slip) * 0.2 m/s, then time out to zero
    v = np.array([g[4] for g in got['gt']])
    t_gt = np.array([g[0] for g in got['gt']])
    assert np.isclose(v, 0.9 * 0.2, atol=1e-9).sum() > 100
    after = t_gt > t_cmd_stop + 0.5 + 0.1
    assert after.sum() > 50 and np.all(v[after] == 0.0)


@pytest.mark.ros
def test_sim_node_counts_command_gaps_in_sim_time_and_reports_them():
    """Track commands arriving more than 2 controller periods (8 ms of sim time) apart are
    counted (missed deadlines as the robot sees them) and published on /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray
    from ros_support import Spinner, ros_context
    from slq_mpc.ros.simulator_node import SimulatorNode
    with ros_context(48, ['test', '--ros-args', '-p', 'noise_enabled:=false']) as ctx:
        node = SimulatorNode(context=ctx)
        probe = rclpy.create_node('diag_probe', context=ctx)
        got = []
        probe.create_subscription(DiagnosticArray, '/diagnostics', got.append, 10)
        sp = Spinner(ctx, node, probe)
        try:
            for t in (0.0, 0.004, 0.008, 0.030, 0.034):   # one gap of 22 ms
                node.robots[0]._count_command(t)
            assert node.cmd_stats['track_commands'] == 5
            assert node.cmd_stats['command_gaps'] == 1
            assert node.cmd_stats['max_command_gap_s'] == pytest.approx(0.022)
            assert sp.until(lambda: any(s.name == '/simulator'
                                        for m in got for s in m.status), 5.0)
        finally:
            sp.shutdown()
            node.destroy_node()
            probe.destroy_node()
    kv = {k.key: k.value for m in got for s in m.status if s.name == '/simulator'
          for k in s.values}
    assert kv['command_gaps'] == '1' and kv['track_commands'] == '5'


def test_sim_node_bad_config_exits_2_with_a_message():
    """A sensor rate that does not divide the physics rate: exit code 2 and a one-line
    message naming the parameter, no traceback."""
    env = apply_ros_env_defaults(dict(os.environ))
    env['ROS_DOMAIN_ID'] = '49'
    env['PYTHONPATH'] = os.pathsep.join([str(ROOT), env.get('PYTHONPATH', '')])
    res = subprocess.run([sys.executable, '-m', 'slq_mpc.cli', 'simulator', '--ros-args',
                          '-p', 'pose_rate_hz:=30.0'], env=env, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2, res.stdout + res.stderr
    assert 'simulator: pose_rate_hz=30.0 must be > 0 and divide' in res.stderr
    assert 'Traceback' not in res.stderr


@pytest.mark.ros
def test_sim_node_slows_down_after_a_stall_instead_of_bursting():
    """After a 150-ms stall of the stepping thread, sim time must not race ahead of the wall
    clock by more than max_catch_up_s: a burst of steps is sim time in which no command can
    arrive (with the old 0.25-s re-anchoring, 150 ms of sim time ran in a few ms)."""
    from ros_support import ros_context
    from slq_mpc.ros.simulator_node import SimulatorNode
    with ros_context(50, ['test', '--ros-args', '-p', 'noise_enabled:=false']) as ctx:
        node = SimulatorNode(context=ctx)
        assert node.cfg.max_catch_up_s == pytest.approx(0.004)
        world, step = node.sim.world, node.sim.step
        rec = []

        def stalling_step():
            if len(rec) == 100:
                time.sleep(0.15)
            ev = step()
            rec.append((time.monotonic(), world.t))
            return ev

        node.sim.step = stalling_step
        try:
            node.start()
            t_end = time.monotonic() + 5.0
            while len(rec) < 400 and time.monotonic() < t_end:
                time.sleep(0.01)
        finally:
            node.stop()
            node.destroy_node()
    wall, t_sim = np.array(rec).T
    assert len(rec) >= 400
    k = 100   # the first step after the stall
    within = wall <= wall[k] + 0.03
    # 30 ms of wall after the stall: at most 30 ms of sim time + the catch-up + 2 steps
    # (scheduling), not the 150 ms that the stall left behind
    assert t_sim[within][-1] - t_sim[k] <= 0.03 + 0.004 + 2 * world.dt + 0.01


@pytest.mark.ros
def test_sim_node_takes_cmd_vel_as_track_speeds():
    """A TwistStamped on cmd_vel drives the tracks at eq. (10)'s speeds (v -/+ b omega);
    the robot's URDF is on robot_description (latched)."""
    from geometry_msgs.msg import TwistStamped
    from std_msgs.msg import String

    from slq_mpc.ros.markers import ROBOT_DESCRIPTION_QOS
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    env = apply_ros_env_defaults(dict(os.environ))
    env['ROS_DOMAIN_ID'] = DOMAIN
    env['PYTHONPATH'] = os.pathsep.join([str(ROOT), env.get('PYTHONPATH', '')])
    proc = subprocess.Popen(
        [sys.executable, '-m', 'slq_mpc.cli', 'simulator', '--ros-args',
         '-p', 'noise_enabled:=false', '-p', 'track.time_constant_s:=0.0'],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(DOMAIN))
    node = rclpy.create_node('sim_cmd_vel_probe', context=ctx)
    belts = []
    node.create_subscription(JointState, '/joint_states', lambda m: belts.append(
        np.array(m.velocity[6:])), QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE))
    descriptions = []
    node.create_subscription(String, '/robot_description', descriptions.append,
                             ROBOT_DESCRIPTION_QOS)
    pub = node.create_publisher(TwistStamped, '/cmd_vel', 1)
    cmd = TwistStamped()
    cmd.header.frame_id = 'base_link'
    cmd.twist.linear.x, cmd.twist.angular.z = 0.1, 0.2
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    b = If1Params.from_config().b
    expect = [0.1 - b * 0.2, 0.1 + b * 0.2]
    try:
        deadline = time.monotonic() + 40.0
        hits = 0
        while time.monotonic() < deadline and hits < 50:
            executor.spin_once(timeout_sec=0.005)
            pub.publish(cmd)
            hits = sum(np.allclose(v, expect, atol=1e-9) for v in belts[-100:])
            assert proc.poll() is None, proc.stdout.read()
        assert hits >= 50, belts[-3:]
        assert len(descriptions) == 1 and '<robot' in descriptions[0].data
        assert 'joint_6' in descriptions[0].data
    finally:
        _shut_down(executor, node, ctx, proc)
