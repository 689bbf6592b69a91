"""Fault injection with the real planner and controller nodes running.

Both nodes run in this process with ``use_sim_time`` (the planner killed mid-run is a child
process); a harness node plays the robot: it drives /clock, integrates the track and arm
commands kinematically (eq. (10) inverted, b from config/if1.yaml), and publishes /odom
(~20 Hz) and /joint_states (250 Hz) stamped with sim time, into which the faults are
injected. Logs are read from /rosout. Domains 85-90.
"""
from __future__ import annotations

import contextlib
import copy
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rcl_interfaces.msg import Log  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy)  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from ros_support import Spinner, ros_context  # noqa: E402
from slq_mpc.config import config_path  # noqa: E402
from slq_mpc.core.errors import PolicyError, RankDeficiencyError  # noqa: E402
from slq_mpc.core.policy import Policy  # noqa: E402
from slq_mpc.env import apply_ros_env_defaults  # noqa: E402
from slq_mpc.models.planar import wrap_angle  # noqa: E402
from slq_mpc.ros import conversions as cv  # noqa: E402
from slq_mpc.ros import plan_message as pmsg  # noqa: E402
from slq_mpc.ros.controller_node import ControllerNode  # noqa: E402
from slq_mpc.ros.qos import GOAL_QOS, PLAN_QOS  # noqa: E402
from slq_mpc.ros.planner_node import PlannerNode  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
JOINTS = [f'joint_{i}' for i in range(1, 7)]
Q0 = np.array([0.0, 0.3, -0.3, 0.0, 0.8, 0.0])
T0 = 100.0
DT = 0.004               # sim step of the harness = one control period [s]
ODOM_EVERY = 12          # ~20.8 Hz
# wall time spun per sim step: sim time runs at real time, so the planner's wall-clock solve
# times relate to sim time as on the robot (faster pacing made the tests CPU-speed dependent)
WALL_PER_STEP_S = DT
B = 0.475                # config/if1.yaml base.half_gauge_b
GOAL = (1.0, 0.3, 0.0)
ARGS = ['test', '--ros-args', '--params-file', str(config_path('slq_mpc')),
        '--params-file', str(config_path('slq_mpc'))]


class Robot(Node):
    """Kinematic IF1 stand-in driving /clock, /odom and /joint_states; records everything."""

    def __init__(self, ctx):
        super().__init__('reliability_robot', context=ctx)
        self.clock_pub = self.create_publisher(Clock, '/clock', 10)
        self.odom_pub = self.create_publisher(PoseWithCovarianceStamped, '/pose', 10)
        # the planner's input (the controller's estimate): faults are injected here too
        self.est_pub = self.create_publisher(Odometry, '/base_estimate', 10)
        self.js_pub = self.create_publisher(JointState, '/joint_states', 10)
        self.goal_pub = self.create_publisher(PoseStamped, '/goal_pose', GOAL_QOS)
        self.plan_pub = self.create_publisher(Float64MultiArray, '/plan', PLAN_QOS)
        self.x = np.concatenate([[0.0, 0.0, 0.0], Q0])
        self.t = T0
        self.k = 0
        self.tracks, self.arm = np.zeros(2), np.zeros(6)
        self.cmds = []           # (t, tracks)
        self.plans = []          # (t received, PlanMessage, truth pose at receipt)
        self.logs = []           # (node name, level, text)
        self.last_odom_stamp = None
        q = QoSProfile(depth=10)
        self.create_subscription(Float64MultiArray, '/track_controller/commands',
                                 self._on_tracks, q)
        self.create_subscription(Float64MultiArray, '/arm_controller/commands',
                                 lambda m: setattr(self, 'arm', np.array(m.data)), q)
        self.create_subscription(Float64MultiArray, '/plan', self._on_plan, PLAN_QOS)
        self.create_subscription(Log, '/rosout', lambda m: self.logs.append(
            (m.name, m.level, m.msg)), QoSProfile(
                depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def _on_tracks(self, m):
        self.tracks = np.array(m.data)
        self.cmds.append((self.t, self.tracks.copy()))

    def _on_plan(self, m):
        with contextlib.suppress(PolicyError):
            self.plans.append((self.t, pmsg.plan_from_msg(m), self.x[:3].copy()))

    def pose_msg(self, stamp=None, pose=None, frame='map') -> PoseWithCovarianceStamped:
        return cv.pose_with_covariance_to_msg(cv.BasePose(
            self.t if stamp is None else stamp, frame, *(self.x[:3] if pose is None else pose)))

    def step(self, odom=True, odom_msg=None):
        """Integrate the last commands over DT, publish /clock and the sensors."""
        vl, vr = self.tracks
        v, w = 0.5 * (vl + vr), (vr - vl) / (2 * B)
        th = self.x[2]
        self.x[:3] += DT * np.array([v * math.cos(th), v * math.sin(th), w])
        self.x[3:] += DT * self.arm
        self.t += DT
        self.k += 1
        self.clock_pub.publish(Clock(clock=cv.sec_to_time(self.t)))
        if odom and self.k % ODOM_EVERY == 0:
            self.odom_pub.publish(odom_msg or self.pose_msg())
            if odom_msg is None:
                self.last_odom_stamp = self.t
            else:
                # between two estimates (stamped on the controller's ticks), so that a fault
                # with the current stamp is judged on its content, not as a duplicate stamp
                # the same fault in the planner's input (its estimate is an Odometry)
                m = Odometry(header=copy.deepcopy(odom_msg.header),
                             pose=copy.deepcopy(odom_msg.pose), child_frame_id='base_link')
                if abs(cv.time_to_sec(m.header.stamp) - (self.t - 0.5 * DT)) < 0.6 * DT:
                    m.header.stamp = cv.sec_to_time(self.t + 0.5 * DT)
                self.est_pub.publish(m)
        self.js_pub.publish(cv.joint_state_to_msg(self.t, JOINTS, self.x[3:]))

    def text(self, node: str, level: int = 30) -> str:
        return '\n'.join(t for n, lv, t in self.logs if n == node and lv >= level)

    def wait_logs(self, sp, node: str, wants, level: int = 30, timeout_s: float = 10.0) -> str:
        """The node's log once every text of ``wants`` is in it (or after ``timeout_s``):
        /rosout arrives on its own, later than the commands on a loaded machine."""
        sp.until(lambda: all(w in self.text(node, level) for w in wants), timeout_s)
        return self.text(node, level)


def _run(sp, robot, duration_s, **kw):
    for _ in range(int(round(duration_s / DT))):
        robot.step(**kw)
        sp.for_(WALL_PER_STEP_S, step_s=0.0005)


def _inject_odom(sp, robot, msg, settle_s=0.3):
    """Publish one faulty odometry message (instead of the next good one) on /odom and on
    the planner's input, then run."""
    while (robot.k + 1) % ODOM_EVERY:
        robot.step()
        sp.for_(WALL_PER_STEP_S, step_s=0.0005)
    robot.step(odom_msg=msg() if callable(msg) else msg)
    _run(sp, robot, settle_s)


@contextlib.contextmanager
def closed_loop(domain, planner=True, **ctrl_params):
    with ros_context(domain, ARGS) as ctx:
        sim = [Parameter('use_sim_time', value=True)]
        ctrl = ControllerNode(context=ctx, parameter_overrides=sim + [
            Parameter(k, value=v) for k, v in ctrl_params.items()])
        plan = PlannerNode(context=ctx, parameter_overrides=sim) if planner else None
        robot = Robot(ctx)
        _record_steps(ctrl)
        nodes = [n for n in (ctrl, plan, robot) if n is not None]
        sp = Spinner(ctx, *nodes)
        try:
            assert sp.until(lambda: robot.odom_pub.get_subscription_count() >= 1
                            and (plan is None or ctrl.estimate_pub.get_subscription_count() > 0)
                            and robot.clock_pub.get_subscription_count() >= len(nodes) - 1
                            and ctrl.track_pub.get_subscription_count() > 0
                            and (plan is None or robot.goal_pub.get_subscription_count() > 0),
                            10.0)
            robot.clock_pub.publish(Clock(clock=cv.sec_to_time(T0)))
            sp.for_(0.1)
            yield ctrl, plan, robot, sp
        finally:
            sp.shutdown()
            for n in nodes:
                n.destroy_node()


def _record_steps(ctrl) -> None:
    """Keep (t, period, ok) of every controller step in ``ctrl.steps`` (its own clock)."""
    orig, ctrl.steps = ctrl.controller.step, []

    def step(t, period_s=0.0):
        cmd = orig(t, period_s)
        ctrl.steps.append((t, period_s, cmd.ok))
        return cmd

    ctrl.controller.step = step


def _assert_stops_at_the_timeout(ctrl, robot, plan_start: float, timeout_s: float = 1.0):
    """No command valid past plan start + timeout in the controller's own clock (a command
    holds until the next step), and none reaching the robot later than that plus the
    delivery of the last one (two simulated steps)."""
    ok_steps = [(t, p) for t, p, ok in ctrl.steps if ok]
    assert ok_steps, 'the controller never commanded'
    t, p = ok_steps[-1]
    assert p > 0 and t + p <= plan_start + timeout_s + 1e-9, 'moved on a stale plan'
    moving = [t for t, c in robot.cmds if np.any(c)]
    assert moving[-1] <= plan_start + timeout_s + 2 * DT + 1e-9, 'moved on a stale plan'


def _commanding(robot, n=5) -> bool:
    """The last ``n`` commands the robot received are non-zero."""
    return len(robot.cmds) >= n and all(np.any(c != 0) for _, c in robot.cmds[-n:])


def _start_goal(sp, robot, run_s=1.5, timeout_s=10.0):
    """Send the goal and run ``run_s``, then on until the robot is being commanded (a
    loaded machine can delay the first plan), at most ``timeout_s`` more."""
    _run(sp, robot, 0.2)
    robot.goal_pub.publish(cv.goal_pose_to_msg(robot.t, 'map', *GOAL))
    _run(sp, robot, run_s)
    waited = 0.0
    while not (robot.plans and _commanding(robot)) and waited < timeout_s:
        _run(sp, robot, 0.1)
        waited += 0.1
    assert robot.plans, 'no plan within the start-up time'
    assert _commanding(robot), 'the robot is not being commanded after the start-up time'


def _gap(robot) -> float:
    return float(np.hypot(robot.x[0] - GOAL[0], robot.x[1] - GOAL[1]))


def test_reliability_bad_odometry_and_goals_are_rejected():
    with closed_loop(85) as (ctrl, plan, robot, sp):
        _start_goal(sp, robot)
        gap0 = _gap(robot)
        n_ok = sum(1 for _, c in robot.cmds if np.any(c != 0))
        assert n_ok > 50, 'the robot is not moving before the faults'
        # goals: unknown frame, 1 km away, NaN -> rejected, the goal stays
        wps = plan.planner.waypoints.copy()
        for frame, g in (('odom', (0.5, 0.0, 0.0)), ('map', (1000.0, 0.0, 0.0)),
                         ('map', (math.nan, 0.0, 0.0))):
            robot.goal_pub.publish(cv.goal_pose_to_msg(robot.t, frame, *g))
            _run(sp, robot, 0.1)
        np.testing.assert_array_equal(plan.planner.waypoints, wps)
        assert plan.rejected_goals == 2       # the NaN goal fails in the decoder
        # odometry: NaN, Inf, a 50 m jump, a 5 rad heading jump, stale, out of order, future
        faults = []
        m = robot.pose_msg()
        m.pose.pose.position.x = math.nan
        faults.append(m)
        m = robot.pose_msg()
        m.pose.pose.orientation.w = math.inf
        faults.append(m)
        faults.append(lambda: robot.pose_msg(pose=robot.x[:3] + [50.0, 0.0, 0.0]))
        faults.append(lambda: robot.pose_msg(pose=robot.x[:3] + [0.0, 0.0, 2.5]))
        faults.append(lambda: robot.pose_msg(stamp=robot.t - 0.8))
        faults.append(lambda: robot.pose_msg(stamp=robot.last_odom_stamp - 0.01))
        faults.append(lambda: robot.pose_msg(stamp=robot.t + 5.0))
        n_plans = len(robot.plans)
        for f in faults:
            _inject_odom(sp, robot, f, settle_s=0.15)
        _run(sp, robot, 0.5)
        assert len(robot.plans) > n_plans + 5, 'planning stopped'
        # the nodes kept running and never planned from (or steered toward) a faulty pose
        for t, pm, truth in robot.plans:
            d = np.hypot(*(pm.policy.x_nom[0, :2] - truth[:2]))
            assert d < 0.1, f'plan at t={t:.3f} starts {d:.2f} m from the robot'
        est = ctrl.controller.estimator.pose
        assert np.hypot(*(est[:2] - robot.x[:2])) < 0.05
        assert abs(wrap_angle(est[2] - robot.x[2])) < 0.05
        speeds = np.array([np.max(np.abs(c)) for _, c in robot.cmds])
        assert speeds.max() <= 0.5 + 1e-9
        assert _gap(robot) < gap0 - 0.05, 'the robot did not carry on toward the goal'
        wants = ('NaN/Inf', 'implausible pose jump of 50', 'implausible heading jump',
                 's old (> stamp_timeout_s', 'out of order', 'in the future')
        for node in ('planner', 'controller'):
            log = robot.wait_logs(sp, node, wants)
            for want in wants:
                assert want in log, f'{node} did not log {want!r}:\n{log}'
        log = robot.wait_logs(sp, 'planner', ("frame 'odom' cannot be related",
                                              'max_goal_distance_m', 'NaN/Inf'), 40)
        assert "frame 'odom' cannot be related" in log and 'max_goal_distance_m' in log and \
            'NaN/Inf' in log


def test_reliability_odometry_dropout_stops_and_resumes():
    with closed_loop(86) as (ctrl, plan, robot, sp):
        _start_goal(sp, robot)
        # a 0.3 s dropout (< state_timeout_s = 0.5 s): the robot carries on
        t_short = robot.t
        _run(sp, robot, 0.3, odom=False)
        _run(sp, robot, 0.2)
        assert all(np.any(c != 0) for t, c in robot.cmds if t > t_short + 0.02)
        # a 1.5 s dropout: zero commands once the last pose is 0.5 s old, then resume
        t_last = robot.last_odom_stamp
        _run(sp, robot, 1.5, odom=False)
        t_back = robot.t
        _run(sp, robot, 0.6)
        zero = [t for t, c in robot.cmds if t > t_last and not np.any(c)]
        assert zero, 'no stop during the dropout'
        # (the node clock at receipt may lag the stamp by a few steps under load)
        assert 0.45 <= zero[0] - t_last <= 0.5 + 0.05, zero[0] - t_last
        assert all(not np.any(c) for t, c in robot.cmds if t_last + 0.56 < t < t_back)
        moving = [t for t, c in robot.cmds if t > t_back and np.any(c)]
        assert moving and moving[0] - t_back < 0.3, 'no resume after the dropout'
        log = robot.wait_logs(sp, 'controller', ('base pose is', 'state_timeout_s=0.5',
                                                 'commands resumed'), 20)
        assert 'base pose is' in log and 'state_timeout_s=0.5' in log
        assert 'commands resumed' in log
        assert 'not replanning: state is' in robot.wait_logs(sp, 'planner',
                                                             ('not replanning: state is',))


def _plan(t0, n=4, nx=9, nu=9, v=0.2) -> Policy:
    times = t0 + np.linspace(0.0, 3.0, n)
    x_nom = np.zeros((n, nx))
    u = np.zeros((n, nu))
    u[:, 0] = v
    return Policy(times, x_nom, u, u.copy(), np.zeros((n, nu, nx)))


def test_reliability_malformed_plans_keep_previous_then_stop():
    with closed_loop(87, planner=False) as (ctrl, _, robot, sp):
        _run(sp, robot, 0.1)
        good = _plan(robot.t)
        robot.plan_pub.publish(pmsg.plan_to_msg(good, seq=1))
        _run(sp, robot, 0.2)
        assert ctrl.plan_seq == 1 and ctrl.last_command.ok, ctrl.last_command.reason
        bad = []
        m = pmsg.plan_to_msg(_plan(robot.t), seq=2)
        m.data = list(m.data)[:-1]
        bad.append(('plan data has', m))              # wrong size
        m = pmsg.plan_to_msg(_plan(robot.t), seq=3)
        m.layout.dim[6].label = 'x_nominal'
        bad.append(('x_nominal', m))                  # wrong label
        m = pmsg.plan_to_msg(_plan(robot.t), seq=4)
        m.data[m.layout.dim[8].stride + 3] = math.nan
        bad.append(("'u_ff' contains NaN", m))        # NaN
        bad.append(('nx=3', pmsg.plan_to_msg(_plan(robot.t, nx=3, nu=3), seq=5)))
        bad.append(('out of order', pmsg.plan_to_msg(_plan(robot.t - 0.5), seq=6)))
        for why, m in bad:
            robot.plan_pub.publish(m)
            _run(sp, robot, 0.05)
            assert ctrl.plan_seq == 1, why
            np.testing.assert_array_equal(ctrl.controller.plan.times, good.times)
            assert ctrl.last_command.ok
        assert ctrl.rejected_plans == len(bad)
        # the previous plan goes stale: zero commands 1 s after its start
        _run(sp, robot, good.t_start + 1.05 - robot.t)
        assert not ctrl.last_command.ok and 'plan is' in ctrl.last_command.reason
        assert not np.any(robot.cmds[-1][1])
        _assert_stops_at_the_timeout(ctrl, robot, good.t_start)
        log = robot.wait_logs(sp, 'controller', [why for why, _ in bad]
                              + ['keeping the current plan'], 40)
        for why, _ in bad:
            assert why in log, f'no rejection log for {why!r}:\n{log}'
        assert 'keeping the current plan' in log


def _planner_process(domain: int, **popen) -> subprocess.Popen:
    """`slq-mpc planner` (use_sim_time) as a child process on ``domain``."""
    env = apply_ros_env_defaults(dict(os.environ))
    env['ROS_DOMAIN_ID'] = str(domain)
    env['PYTHONPATH'] = os.pathsep.join([str(ROOT), env.get('PYTHONPATH', '')])
    return subprocess.Popen([sys.executable, '-m', 'slq_mpc.cli', 'planner', '--ros-args',
                             '-p', 'use_sim_time:=true'], env=env, text=True, **popen)


def _drive_with_planner_process(proc, ctrl, robot, sp, plans: int) -> None:
    """Send a goal once the planner process listens; run until ``plans`` plans arrived and
    the controller commands."""
    deadline = time.monotonic() + 40.0
    while robot.goal_pub.get_subscription_count() == 0:
        assert time.monotonic() < deadline and proc.poll() is None
        _run(sp, robot, 0.05)
    _start_goal(sp, robot, run_s=0.5)
    while not (ctrl.plan_seq > plans and ctrl.last_command.ok):
        assert time.monotonic() < deadline, 'no plans from the planner process'
        _run(sp, robot, 0.05)


def test_reliability_planner_killed_controller_stops(capfd):
    """The controller's warning is read from its console output (written as it logs):
    /rosout from this process was seen to stay undelivered after a participant of the
    domain was killed."""
    proc = _planner_process(88, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with closed_loop(88, planner=False) as (ctrl, _, robot, sp):
            _drive_with_planner_process(proc, ctrl, robot, sp, 3)
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
            t_kill = robot.t
            _run(sp, robot, 1.5)
            last_start = ctrl.controller.plan.t_start
            assert last_start <= t_kill + 0.05
            _assert_stops_at_the_timeout(ctrl, robot, last_start)
            assert all(not np.any(c) for t, c in robot.cmds if t > last_start + 1.01)
            assert not ctrl.last_command.ok and 'plan is' in ctrl.last_command.reason
            log = capfd.readouterr().err
            assert '[controller]: zero commands: plan is' in log
            assert '(> plan_timeout_s=1.0)' in log
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)


def test_reliability_planner_sigint_while_replanning_exits_cleanly():
    """Ctrl-C while the worker thread solves and publishes back to back: exit code 0 and
    no traceback (the worker used to die on 'publisher's context is invalid')."""
    proc = _planner_process(87, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        with closed_loop(87, planner=False) as (ctrl, _, robot, sp):
            _drive_with_planner_process(proc, ctrl, robot, sp, 10)
            proc.send_signal(signal.SIGINT)
            out, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)
    assert proc.returncode == 0, out
    assert 'Traceback' not in out and 'context is invalid' not in out, out


def test_reliability_solver_divergence_keeps_last_good_plan():
    with closed_loop(89) as (ctrl, plan, robot, sp):
        _start_goal(sp, robot)
        solver = plan.planner._solver
        real = solver.solve

        def diverging(x0, t0, horizon_s, p=None, init_policy=None):
            pol = init_policy or plan.planner.plan.shifted(t0, t0 + horizon_s)
            bad = Policy(pol.times, pol.x_nom, pol.u_nom, pol.u_ff + 1e200, pol.K + 1e300)
            return real(x0, t0, horizon_s, p=p, init_policy=bad)

        def raising(*a, **k):
            raise RankDeficiencyError('forced by the test')

        solver.solve = diverging
        # A solve that was already running may still publish. The worker solves one at a time,
        # so once a diverging solve has been rejected no good one is left in flight.
        rejected0 = plan.rejected_solves
        for _ in range(40):
            _run(sp, robot, 0.05)
            if plan.rejected_solves > rejected0:
                break
        seq = plan.seq
        _run(sp, robot, 0.5)
        assert plan.seq == seq and plan.rejected_solves > 0   # nothing published
        assert ctrl.plan_seq == seq and ctrl.last_command.ok  # the last good plan is used
        solver.solve = raising
        _run(sp, robot, 0.8)
        assert plan._worker.is_alive()
        # the last good plan went stale (> 1 s): stopped
        assert not ctrl.last_command.ok and 'plan is' in ctrl.last_command.reason
        solver.solve = real
        _run(sp, robot, 0.6)
        assert plan.seq > seq and ctrl.last_command.ok, ctrl.last_command.reason
        log = robot.wait_logs(sp, 'planner', (
            'solve rejected: numerical_error', 'keeping the last good plan',
            'replanning failed: RankDeficiencyError: forced by the test'), 40)
        assert 'solve rejected: numerical_error' in log and 'keeping the last good plan' in log
        assert 'replanning failed: RankDeficiencyError: forced by the test' in log


def test_reliability_clock_jump_backwards_resets_both_nodes():
    with closed_loop(90) as (ctrl, plan, robot, sp):
        steps = []
        orig = ctrl.controller.step

        def step(t, period_s=0.0):
            p = ctrl.controller.plan
            cmd = orig(t, period_s)
            steps.append((t, cmd.ok, None if p is None else p.t_start))
            return cmd

        ctrl.controller.step = step
        _start_goal(sp, robot)
        assert ctrl.last_command.ok
        robot.t = 50.0                  # the simulator restarted: /clock jumps back 51.6 s
        _run(sp, robot, 2.0)
        assert ctrl.controller.clock_resets >= 1 and plan._clock_watch.jumps >= 1
        after = [s for s in steps if s[0] < 60.0]
        # no command from a plan of the "future" (the old timeline), commands resumed
        assert all(p is None or p <= t + 0.5 for t, ok, p in after if ok)
        assert any(ok for _, ok, _ in after[-50:]), 'commands did not resume'
        assert ctrl.controller.plan.t_start < 60.0
        assert plan._worker.is_alive() and plan.planner.plan.t_start < 60.0
        for node in ('planner', 'controller'):
            assert 'clock jumped backwards by 51.' in robot.wait_logs(
                sp, node, ('clock jumped backwards by 51.',), 40), node
