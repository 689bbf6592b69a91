"""Inner-loop controller node (250 Hz): plan + base pose + joint states -> velocity commands.

Node ``controller``; parameters: :class:`ControllerNodeSettings` (``slq-mpc controller
--help``, docs/parameters.md). Topic names are relative: ``-r __ns:=/robot1`` moves them.

The control loop runs in a thread of its own (:mod:`slq_mpc.ros.control_loop`), on
``SCHED_FIFO`` at ``realtime_priority`` where the OS permits it, and does only the tick's
work: advance the estimate, evaluate the plan, limit, convert, publish. Plans are decoded
and checked, poses fused and diagnostics assembled by the executor thread; the two meet
under one short lock.

Subscriptions:
  ``plan`` (std_msgs/Float64MultiArray, reliable + transient local, depth 1): the plan
  ``pose`` (geometry_msgs/PoseWithCovarianceStamped, sensor-data QoS): absolute base
  pose in ``map_frame`` (REP-105: a fiducial or localisation fix, may jump)
  ``odom`` (nav_msgs/Odometry, sensor-data QoS), with ``use_odometry``: wheel odometry in
  the odom frame; its body twist drives the dead reckoning
  ``joint_states`` (sensor_msgs/JointState, sensor-data QoS): arm joints by the robot's joint
  names; with ``use_track_encoders``, the track encoders (``track_joint_names``, default the
  robot's ``drive_joints``, belt speed [m/s] as velocity) drive the estimator's dead
  reckoning instead of the commands
  ``robot_identity`` (std_msgs/String): the peers' robots (:mod:`slq_mpc.ros.robot_identity`;
  a different robot: zero commands)
Publishers (depth 1, reliable):
  ``track_controller/commands`` (Float64MultiArray): track speeds [m/s], ``track_order``
  (``base_output`` track_commands or both)
  ``cmd_vel`` (geometry_msgs/TwistStamped): the body twist (v_x, v_y, omega) in
  ``base_frame``, stamped with the tick's time (``base_output`` cmd_vel or both)
  ``arm_controller/commands`` (Float64MultiArray): joint speeds [rad/s], robot joint order
  ``base_estimate`` (nav_msgs/Odometry, depth 10, ``map_frame`` -> ``base_frame``): the
  filtered base pose, the estimated body twist and both covariances at ``estimate_rate_hz``,
  while the last accepted pose is younger than ``state_timeout_s`` (the planner plans from
  it)
  ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): timing and safety counters, 1 Hz
Services:
  ``~/reset_statistics`` (std_srvs/Trigger): the tick statistics start again at the next tick

The control law, estimator and safety rules are in :mod:`slq_mpc.mpc.control`.
Measurements are time-stamped with the node clock at receipt (``use_sim_time`` aware).
"""
from __future__ import annotations

import math
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header
from std_srvs.srv import Trigger

from slq_mpc.core.errors import PolicyError
from slq_mpc.mpc.control import Controller
from slq_mpc.mpc.gates import ClockWatch, InputGate
from slq_mpc.mpc.scheduling import make_realtime
from slq_mpc.ros import conversions as cv
from slq_mpc.ros import lockstep as ls
from slq_mpc.ros.control_loop import Tick, TickClock
from slq_mpc.ros.controller_lockstep import ControllerLockstep
from slq_mpc.ros.controller_settings import ESTIMATE_TWIST_VARIANCE, ControllerNodeSettings
from slq_mpc.ros.node_main import node_main
from slq_mpc.ros.params import current_values, declare_robot, declare_settings, settings_validator
from slq_mpc.ros.plan_message import plan_from_msg
from slq_mpc.ros.reject_log import RejectLog, gate_passed
from slq_mpc.ros.robot_identity import RobotIdentity
from slq_mpc.ros.qos import COMMAND_QOS, PLAN_QOS, SENSOR_QOS
from slq_mpc.ros.tick_stats import TickStats

__all__ = ['ControllerNode', 'ControllerNodeSettings', 'main']
from slq_mpc.settings import from_flat

NODE_NAME = 'controller'
SWITCH_INTERVAL_S = 1e-4   #: sys.setswitchinterval: the control thread gets the GIL fast


class ControllerNode(ControllerLockstep, LifecycleNode):
    """Runs :class:`slq_mpc.mpc.control.Controller` in a real-time control thread; a
    managed (lifecycle) node: it commands only while active, zero otherwise."""

    def __init__(self, start_loop: bool = True, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.robot = declare_robot(self, ControllerNodeSettings)
        self.cfg: ControllerNodeSettings = declare_settings(self, ControllerNodeSettings)
        cfg = self.cfg
        self.base_output = cfg.resolved_base_output(self.robot.base.kind)
        self.drive_joints = cfg.track_joint_names or self.robot.drive_joints
        self.controller = Controller(self.robot.base, self.robot.qd_max, cfg.controller)
        self._lock = threading.Lock()          # the controller core, shared by the threads
        self.joint_names = list(self.robot.joint_names)
        self._pose_gate = InputGate(cfg.gates)
        self._js_gate = InputGate(cfg.gates)
        self._clock_watch = ClockWatch()
        self._track_perm = [0 if s == 'left' else 1 for s in cfg.track_order]
        self.add_on_set_parameters_callback(settings_validator(
            ControllerNodeSettings, lambda: current_values(self, ControllerNodeSettings)))
        self.add_post_set_parameters_callback(self._on_params_set)
        self._make_interfaces()
        self.plan_seq = -1
        self.rejected_plans = 0
        self._reject_log = RejectLog(self.get_logger())
        self.last_command = None
        self.stats = TickStats()
        self._reset_stats = threading.Event()   # set by ~/reset_statistics, read by a tick
        self._pending_plans: list = []          # lockstep: plans not yet active
        self._newest_seq = -1                   # lockstep: newest plan received
        # newest stamps [s] of the inputs lockstep waits for (odom only when it is used)
        self._received = dict.fromkeys(('joint_states', 'pose')
                                       + (('odom',) if cfg.use_odometry else ()), -1.0)
        self._inputs = threading.Condition()
        self._stop = threading.Event()
        self._ticks = TickClock(self, 1.0 / cfg.control_rate_hz)
        self._thread = threading.Thread(target=self._loop, name='control_loop', daemon=True)
        self.identity = RobotIdentity(self, self.robot)
        self.get_logger().info(f'robot {self.robot.name!r} from {self.robot.source} '
                               f'({self.robot.base.kind} base, {self.robot.n_arm} joints)')
        self.get_logger().info(f'controller at {cfg.control_rate_hz} Hz, plan on '
                               f'{self.resolve_topic_name("plan")}, base output '
                               f'{self.base_output}, sync {cfg.sync.mode}')
        self._active = False
        if start_loop:
            self._thread.start()
        if cfg.autostart:
            self.trigger_configure()
            self.trigger_activate()

    def _make_interfaces(self) -> None:
        cfg = self.cfg
        self.track_pub = self.cmd_vel_pub = None
        if self.base_output in ('track_commands', 'both'):
            self.track_pub = self.create_publisher(Float64MultiArray,
                                                   'track_controller/commands', COMMAND_QOS)
        if self.base_output in ('cmd_vel', 'both'):
            self.cmd_vel_pub = self.create_publisher(TwistStamped, 'cmd_vel', COMMAND_QOS)
        self._twist_msg = TwistStamped()
        self.arm_pub = self.create_publisher(Float64MultiArray, 'arm_controller/commands',
                                             COMMAND_QOS)
        self._track_msg = cv.commands_to_msg([0.0, 0.0], list(cfg.track_order))
        self._arm_msg = cv.commands_to_msg([0.0] * len(self.joint_names), self.joint_names)
        self.create_subscription(Float64MultiArray, 'plan', self._on_plan, PLAN_QOS)
        self.create_subscription(PoseWithCovarianceStamped, 'pose', self._on_pose, SENSOR_QOS)
        if cfg.use_odometry:
            self.create_subscription(Odometry, 'odom', self._on_odometry, SENSOR_QOS)
        self.create_subscription(JointState, 'joint_states', self._on_joints, SENSOR_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.estimate_pub = self.create_publisher(Odometry, 'base_estimate', 10)
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_service(Trigger, '~/reset_statistics', self._on_reset_statistics)
        self._step_answers = ls.Answers()
        self._planner_answers = ls.Answers()
        if cfg.sync.lockstep:
            self.create_subscription(Header, ls.STEP_TOPIC, self._step_answers.on_message,
                                     ls.LOCKSTEP_QOS)
            self.create_subscription(Header, ls.PLANNER_TOPIC, self._planner_answers.on_message,
                                     ls.LOCKSTEP_QOS)
            self.answer_pub = self.create_publisher(Header, ls.CONTROLLER_TOPIC,
                                                    ls.LOCKSTEP_QOS)

    # ------------------------------------------------------------------ lifecycle
    def _state_label(self) -> str:
        """'inactive' / 'unconfigured' / ... (the lifecycle state, for zero-command reasons)."""
        return self._state_machine.current_state[1]

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Configured: a fresh estimate and no plan (inputs arrive from now on)."""
        with self._lock:
            self.controller.reset()
        self.get_logger().info('configured')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Active: the control loop commands from the next tick on."""
        self._active = True
        self.get_logger().info('active: commanding')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Inactive: zero commands from the next tick on (the loop keeps ticking)."""
        self._active = False
        self.get_logger().info('inactive: zero commands')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._lock:
            self.controller.reset()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        return TransitionCallbackReturn.SUCCESS

    # ------------------------------------------------------------------ internals
    def now_s(self) -> float:
        """Node clock time [s] (sim time when ``use_sim_time``)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_params_set(self, params) -> None:
        self.cfg = from_flat(ControllerNodeSettings,
                             current_values(self, ControllerNodeSettings))
        with self._lock:
            self.controller.update_settings(self.cfg.controller)
        self._pose_gate.settings = self._js_gate.settings = self.cfg.gates

    def _clock_now(self) -> float:
        """Node clock [s]; a backwards jump resets the controller and the input gates."""
        t = self.now_s()
        jump = self._clock_watch.update(t)
        if jump > 0.0:
            with self._lock:
                self.controller.reset()
                self.controller.clock_resets += 1
            self._pose_gate.reset()
            self._js_gate.reset()
            self.get_logger().error(
                f'clock jumped backwards by {jump:.3f} s (now {t:.3f} s): plan, base estimate '
                'and joint state discarded; zero commands until fresh inputs arrive')
        return t

    def _reject_input(self, what: str, why: str) -> None:
        with self._lock:
            self.controller.rejected_inputs += 1
        self._reject_log.warn(what, why)

    def _mark_received(self, topic: str, stamp: float) -> None:
        with self._inputs:
            self._received[topic] = max(self._received[topic], stamp)
            self._inputs.notify_all()

    # ------------------------------------------------------------------ callbacks
    def _on_plan(self, msg: Float64MultiArray) -> None:
        self._clock_now()
        try:
            pm = plan_from_msg(msg)          # decoded and checked off the control thread
            if self.cfg.sync.lockstep:
                with self._lock:
                    self._pending_plans.append(pm)
                with self._inputs:
                    self._newest_seq = max(self._newest_seq, pm.seq)
                    self._inputs.notify_all()
                return
            with self._lock:
                self.controller.set_plan(pm.policy)   # one reference swap
        except PolicyError as e:
            self.rejected_plans += 1
            self.get_logger().error(f'rejected plan: {e}; '
                                    + ('keeping the current plan' if self.controller.plan
                                       is not None else 'no plan'))
            return
        self.plan_seq = pm.seq

    def _on_pose(self, msg: PoseWithCovarianceStamped) -> None:
        pose = cv.base_pose_or_reject(msg, self._reject_input)
        if pose is None:
            return
        self._mark_received('pose', pose.t)
        if pose.frame_id != self.cfg.map_frame:
            self._reject_input('base pose', f'frame {pose.frame_id!r} is not the map frame '
                               f'{self.cfg.map_frame!r} (the absolute pose, REP-105)')
            return
        t = self._clock_now()
        why = self._pose_gate.check(t, pose.t, (pose.x, pose.y, pose.yaw))
        if not gate_passed('base pose', why, self._pose_gate.note, self._reject_input,
                           self.get_logger()):
            return
        with self._lock:
            self.controller.on_base_pose(self._input_time(t, pose.t), pose.x, pose.y, pose.yaw,
                                         stamp=pose.t)

    def _input_time(self, t_receipt: float, stamp: float) -> float:
        """When an input counts for the controller [s]: its receipt on the node clock; in
        lockstep its stamp (the step's sim time), so that when it arrived within the step
        does not change the run."""
        return stamp if self.cfg.sync.lockstep else t_receipt

    def _on_joints(self, msg: JointState) -> None:
        joints = cv.joint_state_or_reject(msg, self.joint_names, self._reject_input)
        if joints is None:
            return
        q, stamp = joints
        t = self._clock_now()
        why = self._js_gate.check(t, stamp)
        if why:
            self._reject_input('joint state', why)
        else:
            t_in = self._input_time(t, stamp)
            with self._lock:
                self.controller.on_joints(t_in, q)
            self._on_track_encoders(t_in, msg)
        self._mark_received('joint_states', stamp)

    def _on_odometry(self, msg: Odometry) -> None:
        """Wheel odometry (``use_odometry``): its body twist as the dead-reckoning input."""
        try:
            stamp = cv.time_to_sec(msg.header.stamp)
            tw = msg.twist.twist
            v = (float(tw.linear.x), float(tw.linear.y), float(tw.angular.z))
            if not all(map(math.isfinite, v)):
                raise cv.MessageError('odometry twist contains NaN/Inf')
        except cv.MessageError as e:
            self._reject_input('odometry', str(e))
            return
        speeds = self.robot.base.drive_from_body_twist(*v)
        t_in = self._input_time(self._clock_now(), stamp)
        with self._lock:
            self.controller.on_drive_speeds(t_in, speeds)
        self._mark_received('odom', stamp)

    def _on_track_encoders(self, t: float, msg: JointState) -> None:
        """The belt speeds in a joint state (when it has them and they are used)."""
        if not self.cfg.use_track_encoders or self.cfg.use_odometry or not self.drive_joints:
            return
        try:
            vt = cv.joint_velocities_from_msg(msg, list(self.drive_joints))
        except cv.MessageError as e:
            self._reject_input('track encoders', str(e))
            return
        if vt is not None:
            with self._lock:
                self.controller.on_drive_speeds(t, vt)

    # ------------------------------------------------------------------ control loop
    def _loop(self) -> None:
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        cfg = self.cfg
        rt = make_realtime(cfg.realtime_priority, tuple(cfg.cpu_affinity), cfg.lock_memory)
        if not rt.ok:
            self.get_logger().warning(f'control loop: {rt.message}')
        else:
            self.get_logger().info(f'control loop on SCHED_FIFO priority {rt.priority}'
                                   + (f', CPUs {list(rt.cpus)}' if rt.cpus else ''))
        period = 1.0 / cfg.control_rate_hz
        while not self._stop.is_set():
            tick = self._ticks.wait(self._stop)
            if tick is None:
                return
            if cfg.sync.lockstep and not self._lockstep_inputs(tick.t):
                self.stats.lockstep_timeouts += 1
            try:
                self._tick(tick, period)
            except Exception as exc:  # noqa: BLE001 - a shut-down context ends the loop
                if not self.context.ok():
                    return
                self.get_logger().error(f'control tick failed: {exc!r}',
                                        throttle_duration_sec=1.0)

    def _tick(self, tick: Tick, period: float) -> None:
        w0 = time.monotonic()
        if self._reset_stats.is_set():
            self._reset_stats.clear()
            self.stats = TickStats()
        st = self.stats
        st.add_tick(tick.lateness_s, tick.skipped)
        t = tick.t
        with self._lock:
            if self.cfg.sync.lockstep:
                self._activate_plans(t)
            conflict = self.identity.conflict
            if conflict or not self._active:
                cmd = self.controller.hold(t, conflict or f'controller is {self._state_label()}')
            else:
                cmd = self.controller.step(t, period)
            plan = self.controller.plan
        if cmd.ok and plan is not None:
            st.plan_age.add(t - plan.t_start)
        self._publish_commands(t, cmd)
        self.last_command = cmd
        published = self._publish_estimate(t) if self._estimate_due(t) else ''
        if self.cfg.sync.lockstep:
            self.answer_pub.publish(ls.header(t, published))
        st.duration.add(time.monotonic() - w0)
        self._log_state(t, cmd)

    def _publish_commands(self, t: float, cmd) -> None:
        """The tick's base command(s) (``base_output``) and arm command, reusing the
        messages (no allocation per tick)."""
        if self.track_pub is not None:
            self._track_msg.data[0] = float(cmd.wheels[self._track_perm[0]])
            self._track_msg.data[1] = float(cmd.wheels[self._track_perm[1]])
            self.track_pub.publish(self._track_msg)
        if self.cmd_vel_pub is not None:
            self.cmd_vel_pub.publish(cv.twist_to_msg(t, self.cfg.base_frame, cmd.twist,
                                                     self._twist_msg))
        for k in range(len(self.joint_names)):
            self._arm_msg.data[k] = float(cmd.joints[k])
        self.arm_pub.publish(self._arm_msg)

    # ------------------------------------------------------------------ lockstep
    def _estimate_due(self, t: float) -> bool:
        """At ``estimate_rate_hz``; in lockstep at every replanning instant of the planner."""
        cfg = self.cfg
        if cfg.sync.lockstep:
            p = cfg.sync.replan_period_s
            return abs(ls.latest_instant(t, p) - t) < ls.STAMP_EPS_S
        if cfg.estimate_rate_hz <= 0.0:
            return False
        return self.stats.ticks % max(1, round(cfg.control_rate_hz / cfg.estimate_rate_hz)) == 0

    def _on_reset_statistics(self, request, response):
        """``~/reset_statistics``: the timing histograms and counters start again at the
        next tick (a benchmark measures from its own start)."""
        self._reset_stats.set()
        response.success, response.message = True, 'tick statistics reset at the next tick'
        return response

    # ------------------------------------------------------------------ outputs
    def _publish_diagnostics(self) -> None:
        cmd = self.last_command
        st = DiagnosticStatus(name=self.get_fully_qualified_name(), hardware_id='slq_mpc')
        ok = cmd is not None and cmd.ok
        st.level = DiagnosticStatus.OK if ok else DiagnosticStatus.WARN
        st.message = 'ok' if ok else f'zero commands: {cmd.reason if cmd else "not started"}'
        c = self.controller
        values = dict(self.stats.values(), plan_seq=self.plan_seq,
                      rejected_inputs=c.rejected_inputs,
                      limit_scale=cmd.scale if cmd else 0.0,
                      rejected_plans=self.rejected_plans, clock_resets=c.clock_resets,
                      dead_reckoning_encoder_steps=c.encoder_steps,
                      dead_reckoning_command_steps=c.command_steps)
        st.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                     for k, v in values.items()]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    def _publish_estimate(self, t: float) -> str:
        """Publish the estimate at ``t``; ``'base_estimate@<ns>'``, or '' without a fresh
        one (the planner then sees the dropout)."""
        with self._lock:
            est, s = self.controller.estimator, self.controller.settings
            if est.pose is None or not t - est.t_meas <= s.state_timeout_s:
                return ''
            x, y, yaw = (float(a) for a in est.pose)
            v = list(est.rate)      # estimated world velocity (slip included)
            var = est.var
        c, sn = math.cos(yaw), math.sin(yaw)
        msg = cv.odometry_to_msg(cv.BasePose(t, self.cfg.map_frame, x, y, yaw),
                                 self.cfg.base_frame,
                                 twist=(c * v[0] + sn * v[1], -sn * v[0] + c * v[1], v[2]))
        msg.pose.covariance = cv.planar_pose_covariance(*var)
        msg.twist.covariance = cv.planar_pose_covariance(*ESTIMATE_TWIST_VARIANCE)
        self.estimate_pub.publish(msg)
        return f'base_estimate@{round(t * 1e9)}'

    def _log_state(self, t: float, cmd) -> None:
        was = getattr(self, '_was_ok', None)
        if not cmd.ok:
            last = getattr(self, '_last_log', -math.inf)
            if was is not False or t - last >= self.cfg.log_throttle_s or t < last:
                self.get_logger().warning(f'zero commands: {cmd.reason}')
                self._last_log = t
        elif was is False:
            self.get_logger().info('commands resumed')
        self._was_ok = cmd.ok

    def destroy_node(self) -> None:
        """Stop the control loop, then destroy the node."""
        self._stop.set()
        self._ticks.close()
        self._step_answers.notify()
        self._planner_answers.notify()
        with self._inputs:
            self._inputs.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    """Run the controller node; ``argv`` without the program name (ROS args allowed)."""
    return node_main(argv, 'slq-mpc controller', __doc__.splitlines()[0],
                     ControllerNodeSettings, ControllerNode)


if __name__ == '__main__':
    sys.exit(main())
