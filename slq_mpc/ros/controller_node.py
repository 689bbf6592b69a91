"""Inner-loop controller node (250 Hz): plan + base pose + joint states -> velocity commands.

Node ``controller``; parameters: :class:`ControllerNodeSettings` (``slq-mpc controller
--help``, docs/parameters.md). Topic names are relative: ``-r __ns:=/robot1`` moves them.

Subscriptions:
  ``plan`` (std_msgs/Float64MultiArray, reliable + transient local, depth 1): the plan
  ``pose`` (nav_msgs/Odometry, sensor-data QoS): absolute base pose, world frame
  ``joint_states`` (sensor_msgs/JointState, sensor-data QoS): arm joints by the robot's joint
  names; with ``use_track_encoders``, the track encoders (``track_joint_names``, belt speed
  [m/s] as velocity) drive the estimator's dead reckoning instead of the commands
Publishers (depth 1, reliable):
  ``track_controller/commands`` (Float64MultiArray): track speeds [m/s], ``track_order``
  ``arm_controller/commands`` (Float64MultiArray): joint speeds [rad/s], robot joint order
  ``base_estimate`` (nav_msgs/Odometry, depth 10): the filtered base pose, its covariance and
  the estimated body twist at ``estimate_rate_hz``, while the last accepted pose is younger
  than ``state_timeout_s`` (the planner plans from it)
  ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): timing and safety counters, 1 Hz

The control law, estimator and safety rules are in :mod:`slq_mpc.mpc.control`.
Measurements are time-stamped with the node clock at receipt (``use_sim_time`` aware).
"""
from __future__ import annotations

import math
import re
import sys
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slq_mpc.config import config_path
from slq_mpc.core.errors import PolicyError
from slq_mpc.models.if1 import TRACK_JOINTS, If1Params
from slq_mpc.mpc.control import Controller, ControllerSettings
from slq_mpc.mpc.gates import ClockWatch, GateSettings, InputGate
from slq_mpc.ros import conversions as cv
from slq_mpc.ros.node_main import EXECUTORS, node_main
from slq_mpc.ros.params import current_values, declare_settings, settings_validator
from slq_mpc.ros.plan_message import plan_from_msg
from slq_mpc.ros.qos import COMMAND_QOS, PLAN_QOS, SENSOR_QOS
from slq_mpc.settings import from_flat, section, setting, validate

NODE_NAME = 'controller'


@dataclass(frozen=True)
class ControllerNodeSettings:
    """Parameters of the controller node: its own, the controller's and the input gates'."""

    control_rate_hz: float = setting(250.0, 'control loop rate', 'Hz', 1.0, 2000.0)
    estimate_rate_hz: float = setting(50.0, 'base estimate publication rate (a divisor of '
                                      'control_rate_hz is exact; 0 = off)', 'Hz', 0.0, 2000.0)
    log_throttle_s: float = setting(1.0, 'minimum period of repeated zero-command logs', 's',
                                    0.0, 60.0)
    accepted_frames: tuple = setting(('world', 'odom', 'map'), 'pose header frames accepted '
                                     '(others are dropped with a logged reason)',
                                     read_only=True)
    use_track_encoders: bool = setting(True, 'dead-reckon the base from the track encoder '
                                       'speeds in joint_states (when present and fresh) '
                                       'instead of the commands')
    track_joint_names: tuple = setting(TRACK_JOINTS, 'names of the (left, right) track '
                                       'encoders in joint_states (velocity = belt speed '
                                       '[m/s])', length=2, read_only=True)
    track_order: tuple = setting(('left', 'right'), 'order of the tracks in the track '
                                 'command', length=2, read_only=True)
    executor: str = setting('events', 'executor: events (EventsExecutor) or single '
                            '(SingleThreadedExecutor)', choices=EXECUTORS, read_only=True)
    controller: ControllerSettings = section(ControllerSettings, prefix='')
    gates: GateSettings = section(GateSettings, 'input gates of the pose and joint streams')

    def __post_init__(self):
        validate(self)
        if sorted(self.track_order) != ['left', 'right']:
            raise PolicyError("track_order must contain 'left' and 'right'")


class ControllerNode(Node):
    """Runs :class:`slq_mpc.mpc.control.Controller` on a timer."""

    def __init__(self, model: If1Params | None = None, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.model = model or If1Params.from_config()
        self.cfg: ControllerNodeSettings = declare_settings(self, ControllerNodeSettings)
        cfg = self.cfg
        self.controller = Controller(self.model.base_model(), self.model.arm.qd_max,
                                     cfg.controller)
        self.joint_names = list(self.model.arm.names)
        self._pose_gate = InputGate(cfg.gates)
        self._js_gate = InputGate(cfg.gates)
        self._clock_watch = ClockWatch()
        self._track_perm = [0 if s == 'left' else 1 for s in cfg.track_order]
        self.add_on_set_parameters_callback(settings_validator(
            ControllerNodeSettings, lambda: current_values(self, ControllerNodeSettings)))
        self.add_post_set_parameters_callback(self._on_params_set)

        self.track_pub = self.create_publisher(Float64MultiArray, 'track_controller/commands',
                                               COMMAND_QOS)
        self.arm_pub = self.create_publisher(Float64MultiArray, 'arm_controller/commands',
                                             COMMAND_QOS)
        self._track_msg = cv.commands_to_msg([0.0, 0.0], list(cfg.track_order))
        self._arm_msg = cv.commands_to_msg([0.0] * len(self.joint_names), self.joint_names)
        self.create_subscription(Float64MultiArray, 'plan', self._on_plan, PLAN_QOS)
        self.create_subscription(Odometry, 'pose', self._on_pose, SENSOR_QOS)
        self.create_subscription(JointState, 'joint_states', self._on_joints,
                                 SENSOR_QOS)
        self._timer = self.create_timer(1.0 / cfg.control_rate_hz, self._on_timer)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.estimate_pub = self.create_publisher(Odometry, 'base_estimate', 10)
        self._pose_frame = 'world'
        self._periods = deque(maxlen=2500)   # wall-clock control periods [s], last ~10 s
        self._t_wall_last = None
        self._ticks = 0
        self._was_ok = None
        self._last_log = -math.inf
        self.plan_seq = -1
        self.rejected_plans = 0
        self._reject_log: dict = {}
        self.last_command = None
        self.get_logger().info(f'robot from {config_path("if1")}')
        self.get_logger().info(f'controller at {cfg.control_rate_hz} Hz, '
                               f'b={self.model.b} m, plan on {self.resolve_topic_name("plan")}')

    # ------------------------------------------------------------------ helpers
    def now_s(self) -> float:
        """Node clock time [s] (sim time when ``use_sim_time``)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_params_set(self, params) -> None:
        old = self.cfg
        self.cfg = from_flat(ControllerNodeSettings,
                             current_values(self, ControllerNodeSettings))
        self.controller.update_settings(self.cfg.controller)
        self._pose_gate.settings = self._js_gate.settings = self.cfg.gates
        if self.cfg.control_rate_hz != old.control_rate_hz:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / self.cfg.control_rate_hz, self._on_timer)

    def _clock_now(self) -> float:
        """Node clock [s]; a backwards jump resets the controller and the input gates."""
        t = self.now_s()
        jump = self._clock_watch.update(t)
        if jump > 0.0:
            self.controller.reset()
            self.controller.clock_resets += 1
            self._pose_gate.reset()
            self._js_gate.reset()
            self.get_logger().error(
                f'clock jumped backwards by {jump:.3f} s (now {t:.3f} s): plan, base estimate '
                'and joint state discarded; zero commands until fresh inputs arrive')
        return t

    def _reject_input(self, what: str, why: str) -> None:
        self.controller.rejected_inputs += 1
        # throttled per kind of reason (numbers stripped), so that one fault cannot hide
        # the log of another
        key = (what, re.sub(r'[-+.\de]+', '#', why))
        now = time.monotonic()
        if now - self._reject_log.get(key, -math.inf) >= 1.0:
            self._reject_log[key] = now
            self.get_logger().warning(f'rejected {what}: {why}')

    # ------------------------------------------------------------------ callbacks
    def _on_plan(self, msg: Float64MultiArray) -> None:
        self._clock_now()
        try:
            pm = plan_from_msg(msg)
            self.controller.set_plan(pm.policy)   # one reference swap
        except PolicyError as e:
            self.rejected_plans += 1
            self.get_logger().error(f'rejected plan: {e}; '
                                    + ('keeping the current plan' if self.controller.plan
                                       is not None else 'no plan'))
            return
        self.plan_seq = pm.seq

    def _on_pose(self, msg: Odometry) -> None:
        try:
            pose = cv.odometry_from_msg(msg)
        except cv.MessageError as e:
            self._reject_input('base pose', str(e))
            return
        if pose.frame_id not in self.cfg.accepted_frames:
            self._reject_input('base pose', f'frame {pose.frame_id!r} is not one of '
                               f'{list(self.cfg.accepted_frames)}')
            return
        t = self._clock_now()
        why = self._pose_gate.check(t, pose.t, (pose.x, pose.y, pose.yaw))
        if why:
            self._reject_input('base pose', why)
            return
        if self._pose_gate.note:
            self.get_logger().warning(f'base pose: {self._pose_gate.note}')
        if self.controller.on_base_pose(t, pose.x, pose.y, pose.yaw, stamp=pose.t):
            self._pose_frame = pose.frame_id

    def _on_joints(self, msg: JointState) -> None:
        try:
            q = cv.joint_positions_from_msg(msg, self.joint_names)
            stamp = cv.joint_state_stamp(msg)
        except cv.MessageError as e:
            self._reject_input('joint state', str(e))
            return
        t = self._clock_now()
        why = self._js_gate.check(t, stamp)
        if why:
            self._reject_input('joint state', why)
            return
        self.controller.on_joints(t, q)
        if self.cfg.use_track_encoders:
            try:
                vt = cv.joint_velocities_from_msg(msg, list(self.cfg.track_joint_names))
            except cv.MessageError as e:
                self._reject_input('track encoders', str(e))
                return
            if vt is not None:
                self.controller.on_wheels(t, vt[0], vt[1])

    def timing_stats(self) -> dict:
        """Wall-clock control period statistics over the last ~10 s [ms]."""
        if len(self._periods) < 2:
            return {}
        p = 1e3 * np.asarray(self._periods)
        nominal = 1e3 / self.cfg.control_rate_hz
        return {'period_p50_ms': float(np.percentile(p, 50)),
                'period_p99_ms': float(np.percentile(p, 99)),
                'period_max_ms': float(p.max()),
                'missed_deadlines': int(np.sum(p > 2.0 * nominal)), 'samples': int(p.size)}

    def _publish_diagnostics(self, cmd) -> None:
        st = DiagnosticStatus(name=f'{self.get_fully_qualified_name()}', hardware_id='slq_mpc')
        st.level = DiagnosticStatus.OK if cmd.ok else DiagnosticStatus.WARN
        st.message = 'ok' if cmd.ok else f'zero commands: {cmd.reason}'
        c = self.controller
        values = dict(self.timing_stats(), plan_seq=self.plan_seq,
                      rejected_inputs=c.rejected_inputs, limit_scale=cmd.scale,
                      rejected_plans=self.rejected_plans, clock_resets=c.clock_resets,
                      dead_reckoning_encoder_steps=c.encoder_steps,
                      dead_reckoning_command_steps=c.command_steps)
        st.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                     for k, v in values.items()]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    def _publish_estimate(self, t: float) -> None:
        est, s = self.controller.estimator, self.controller.settings
        if est.pose is None or not t - est.t_meas <= s.state_timeout_s:
            return      # no (fresh) estimate: the planner sees the dropout
        x, y, yaw = (float(a) for a in est.pose)
        v = est.rate            # estimated world velocity [m/s, m/s, rad/s] (slip included)
        c, sn = math.cos(yaw), math.sin(yaw)
        msg = cv.odometry_to_msg(cv.BasePose(t, self._pose_frame, x, y, yaw),
                                 twist=(c * v[0] + sn * v[1], -sn * v[0] + c * v[1], v[2]))
        msg.pose.covariance = cv.planar_pose_covariance(*est.var)
        self.estimate_pub.publish(msg)

    def _on_timer(self) -> None:
        w = time.perf_counter()
        if self._t_wall_last is not None:
            self._periods.append(w - self._t_wall_last)
        self._t_wall_last = w
        self._ticks += 1
        t = self._clock_now()
        rate = self.cfg.control_rate_hz
        cmd = self.controller.step(t, 1.0 / rate)
        if self._ticks % max(1, int(rate)) == 0:
            self._publish_diagnostics(cmd)
        est_rate = self.cfg.estimate_rate_hz
        if est_rate > 0.0 and self._ticks % max(1, round(rate / est_rate)) == 0:
            self._publish_estimate(t)
        self.last_command = cmd
        self._track_msg.data[0] = float(cmd.wheels[self._track_perm[0]])
        self._track_msg.data[1] = float(cmd.wheels[self._track_perm[1]])
        for k in range(len(self.joint_names)):
            self._arm_msg.data[k] = float(cmd.joints[k])
        self.track_pub.publish(self._track_msg)
        self.arm_pub.publish(self._arm_msg)
        self._log_state(t, cmd)

    def _log_state(self, t: float, cmd) -> None:
        if not cmd.ok:
            throttle = self.cfg.log_throttle_s
            if self._was_ok is not False or t - self._last_log >= throttle or t < self._last_log:
                self.get_logger().warning(f'zero commands: {cmd.reason}')
                self._last_log = t
        elif self._was_ok is False:
            self.get_logger().info('commands resumed')
        self._was_ok = cmd.ok


def main(argv: list[str] | None = None) -> int:
    """Run the controller node; ``argv`` without the program name (ROS args allowed)."""
    return node_main(argv, 'slq-mpc controller', __doc__.splitlines()[0],
                     ControllerNodeSettings, ControllerNode)


if __name__ == '__main__':
    sys.exit(main())
