"""Inner-loop controller node (250 Hz): plan + odometry + joint states -> velocity commands.

Node ``controller``; parameters in ``config/controller.yaml`` (see ``SPECS``).

Subscriptions:
  ``plan_topic`` (/slq_mpc/plan, std_msgs/Float64MultiArray, reliable + transient local, depth 1)
  ``odom_topic`` (/odom, nav_msgs/Odometry, sensor-data QoS): base pose, world frame
  ``joint_states_topic`` (/joint_states, sensor_msgs/JointState, sensor-data QoS): arm
  joints by ``joint_names``; if it also carries ``track_joint_names`` (track encoders: belt
  speed [m/s] as velocity) and ``use_track_encoders``, those drive the estimator's dead
  reckoning instead of the commands (a late or lost command then does not move the estimate)
Publishers (depth 1, reliable):
  ``track_command_topic`` (/track_controller/commands, Float64MultiArray): track speeds [m/s]
  in ``track_order`` (default [left, right])
  ``arm_command_topic`` (/arm_controller/commands, Float64MultiArray): joint speeds [rad/s]
  in ``arm_command_joints`` order
  ``estimate_topic`` (/slq_mpc/base_estimate, nav_msgs/Odometry, depth 10, reliable): the
  filtered base pose (world frame, continuous yaw wrapped into the quaternion), its
  covariance (x, y, yaw; z, roll, pitch unobserved) and the estimated body twist, at
  ``estimate_rate_hz``; published only while the last accepted pose is younger than
  ``state_timeout_s``. The planner plans from it (measurements -> estimate -> planner ->
  plan -> controller).

The control law, estimator and safety rules are in :mod:`slq_mpc.control`.
Measurements are time-stamped with the node clock at receipt (``use_sim_time``
aware), so staleness does not depend on the sender's stamps.
"""
from __future__ import annotations

import dataclasses
import math
import re
import sys
import time
from collections import deque

import numpy as np

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slq_mpc.control import (ClockWatch, Controller, ControllerSettings, EstimatorSettings,
                             GateSettings, InputGate)
from slq_mpc.core.errors import PolicyError
from slq_mpc.env import apply_ros_env_defaults
from slq_mpc.models.if1 import TRACK_JOINTS
from slq_mpc.ros import conversions as cv
from slq_mpc.ros.params import (EXECUTORS, ParamSpec, declare_all, help_text, ros_args,
                                run_node, store_params, validator)

NODE_NAME = 'controller'
DEFAULT_JOINTS = [f'joint_{i}' for i in range(1, 7)]

_EST = EstimatorSettings()
_EST_PARAMS = ('pos_process_noise', 'yaw_process_noise', 'pos_meas_noise', 'yaw_meas_noise',
               'scale_init_std', 'pos_scale_init_std', 'scale_process_noise', 'cor_init_std',
               'cor_process_noise', 'yaw_bias_process_noise', 'command_lag_s',
               'command_lag_delay_s', 'gate_sigma', 'huber_sigma', 'max_reject_s',
               'slip_hold_s', 'jump_release_sigma', 'pose_bias_std', 'pose_bias_yaw_std',
               'pose_bias_time_s', 'accel_std', 'yaw_accel_std')

SPECS = (
    ParamSpec('control_rate_hz', 250.0, 'control loop rate [Hz]', 1.0, 2000.0),
    ParamSpec('half_gauge_m', 0.0, 'half track gauge b of eq. (10) [m]; 0 -> from '
              'config/if1.yaml', 0.0, 5.0),
    ParamSpec('max_track_speed', 0.5, 'limit on |track speed| [m/s]', 0.01, 5.0),
    ParamSpec('max_joint_speeds', [3.054, 3.054, 3.054, 4.363, 4.363, 6.283],
              'limits on |qdot| of joints 1-6 [rad/s]', 0.01, 20.0, length=6),
    ParamSpec('plan_timeout_s', 1.0, 'plan older than this (from its start time) -> zero '
              'commands [s]', 0.01, 60.0),
    ParamSpec('state_timeout_s', 0.5, 'base pose / joint state older than this -> zero '
              'commands [s]', 0.01, 10.0),
    ParamSpec('policy_form', 'tracking', "control law between the plan's nodes: 'tracking' "
              "u_nom + K (x - x_nom) with x_nom a cubic spline, or 'affine' u_ff + K x",
              choices=('tracking', 'affine')),
    # estimator (docs/estimator.md); defaults are EstimatorSettings' (one truth)
    ParamSpec('pos_process_noise', _EST.pos_process_noise,
              'estimator: position random-walk density [m^2/s]', 1e-12, 10.0),
    ParamSpec('yaw_process_noise', _EST.yaw_process_noise,
              'estimator: yaw random-walk density [rad^2/s]', 1e-12, 10.0),
    ParamSpec('pos_meas_noise', _EST.pos_meas_noise,
              'estimator: position measurement variance [m^2]', 1e-12, 10.0),
    ParamSpec('yaw_meas_noise', _EST.yaw_meas_noise,
              'estimator: yaw measurement variance [rad^2]', 1e-12, 10.0),
    ParamSpec('scale_init_std', _EST.scale_init_std,
              'estimator: prior std of the yaw-rate scale error (slip) [-]', 0.0, 10.0),
    ParamSpec('pos_scale_init_std', _EST.pos_scale_init_std,
              'estimator: prior std of the x/y velocity scale error (slip) [-]', 0.0, 10.0),
    ParamSpec('scale_process_noise', _EST.scale_process_noise,
              'estimator: random-walk density of the velocity scale error [1/s]', 0.0, 10.0),
    ParamSpec('cor_init_std', _EST.cor_init_std,
              'estimator: prior std of the CoR offset (sideways m per rad turned) [m]',
              0.0, 10.0),
    ParamSpec('cor_process_noise', _EST.cor_process_noise,
              'estimator: random-walk density of the CoR offset [m^2/s]', 0.0, 10.0),
    ParamSpec('yaw_bias_process_noise', _EST.yaw_bias_process_noise,
              'estimator: random-walk density of the yaw-rate bias [rad^2/s^3]', 0.0, 10.0),
    ParamSpec('command_lag_s', _EST.command_lag_s,
              'estimator: lag of the actuated velocity behind the command [s]', 0.0, 10.0),
    ParamSpec('command_lag_delay_s', _EST.command_lag_delay_s,
              'estimator: a command may take effect up to this much later than modelled; '
              'the position variance grows at 2 W (u - u_W)^2, u_W the command lagged by '
              'W = this (0 = off) [s]', 0.0, 10.0),
    ParamSpec('gate_sigma', _EST.gate_sigma,
              'estimator: poses beyond this many sigma are rejected as jumps; 0 = off',
              0.0, 100.0),
    ParamSpec('huber_sigma', _EST.huber_sigma,
              'estimator: in-gate poses beyond this many sigma are down-weighted; 0 = off',
              0.0, 100.0),
    ParamSpec('max_reject_s', _EST.max_reject_s,
              'estimator: rejections longer than this -> the offset is absorbed [s]',
              0.0, 60.0),
    ParamSpec('slip_hold_s', _EST.slip_hold_s,
              'estimator: poses this soon after a rejected jump do not teach slip [s]',
              0.0, 60.0),
    ParamSpec('jump_release_sigma', _EST.jump_release_sigma,
              'estimator: after a rejected jump, poses stay rejected until back below this '
              'many sigma (0 = gate_sigma)', 0.0, 100.0),
    ParamSpec('pose_bias_std', _EST.pose_bias_std,
              "estimator: std of the pose source's slowly wandering x/y bias (0 = no bias "
              'state) [m]', 0.0, 1.0),
    ParamSpec('pose_bias_yaw_std', _EST.pose_bias_yaw_std,
              "estimator: std of the pose source's yaw bias [rad]", 0.0, 1.0),
    ParamSpec('pose_bias_time_s', _EST.pose_bias_time_s,
              'estimator: correlation time of the pose-source bias [s]', 0.01, 3600.0),
    ParamSpec('accel_std', _EST.accel_std, 'estimator: std of the unmodelled acceleration '
              'over a dead-reckoning step (variance accel_std^2 dt^3/3: grows over a stall) '
              '[m/s^2]', 0.0, 100.0),
    ParamSpec('yaw_accel_std', _EST.yaw_accel_std, 'estimator: the same for yaw [rad/s^2]',
              0.0, 100.0),
    ParamSpec('accepted_frames', ['world', 'odom', 'map'], 'odometry header frames accepted '
              '(others are dropped with a logged reason)', read_only=True),
    ParamSpec('joint_names', DEFAULT_JOINTS, 'names of arm joints 1-6 in /joint_states',
              length=6, read_only=True),
    ParamSpec('use_track_encoders', True, 'dead-reckon the base from the track encoder '
              'speeds in joint states (when present and fresh) instead of the commands'),
    ParamSpec('track_joint_names', list(TRACK_JOINTS), 'names of the (left, right) track '
              'encoders in /joint_states (velocity = belt speed [m/s])', length=2,
              read_only=True),
    ParamSpec('track_state_timeout_s', 0.05, 'track encoder speeds older than this are not '
              'used (dead reckoning falls back to the commands) [s]', 0.001, 10.0),
    ParamSpec('arm_command_joints', DEFAULT_JOINTS, 'order of joints in the arm command',
              length=6, read_only=True),
    ParamSpec('track_order', ['left', 'right'], 'order of tracks in the track command',
              length=2, read_only=True),
    ParamSpec('plan_topic', '/slq_mpc/plan', 'plan input topic', read_only=True),
    ParamSpec('odom_topic', '/odom', 'odometry input topic', read_only=True),
    ParamSpec('joint_states_topic', '/joint_states', 'joint state input topic',
              read_only=True),
    ParamSpec('track_command_topic', '/track_controller/commands', 'track command output',
              read_only=True),
    ParamSpec('arm_command_topic', '/arm_controller/commands', 'arm command output',
              read_only=True),
    ParamSpec('estimate_topic', '/slq_mpc/base_estimate', 'filtered base pose output '
              '(nav_msgs/Odometry)', read_only=True),
    ParamSpec('estimate_rate_hz', 50.0, 'base estimate publication rate [Hz] (a divisor of '
              'control_rate_hz is exact; 0 = off)', 0.0, 2000.0),
    ParamSpec('log_throttle_s', 1.0, 'minimum period of repeated zero-command logs [s]',
              0.0, 60.0),
    ParamSpec('executor', 'events', 'executor used by main(): events (EventsExecutor) or '
              'single (SingleThreadedExecutor)', read_only=True,
              choices=EXECUTORS),
)

PLAN_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMAND_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)


#: input gate parameters, shared with the planner node (see docs/safety.md)
GATE_SPECS = (
    ParamSpec('stamp_timeout_s', 0.5, 'odometry / joint states whose header stamp is older '
              'than this (node clock) are rejected [s]', 0.001, 60.0),
    ParamSpec('stamp_future_tolerance_s', 1.0, 'header stamps more than this ahead of the '
              'node clock are rejected [s]', 0.001, 60.0),
    ParamSpec('max_pose_speed_mps', 2.0, 'plausibility gate: largest base speed implied by '
              'two consecutive odometry poses [m/s]', 0.01, 100.0),
    ParamSpec('max_yaw_rate_rps', 3.0, 'plausibility gate: largest implied yaw rate [rad/s]',
              0.01, 100.0),
    ParamSpec('pose_jump_slack_m', 0.1, 'plausibility gate: allowance on top of speed * dt '
              '[m]', 0.0, 100.0),
    ParamSpec('pose_jump_slack_rad', 0.1, 'plausibility gate: heading allowance [rad]',
              0.0, 10.0),
    ParamSpec('pose_reinit_s', 2.0, 'accept a pose as a re-initialisation once no plausible '
              'pose came for this long [s]; 0 = never', 0.0, 3600.0),
)


def gate_settings(v: dict) -> GateSettings:
    """:class:`GateSettings` from the ``GATE_SPECS`` parameter values."""
    return GateSettings(
        stamp_timeout_s=float(v['stamp_timeout_s']),
        future_tolerance_s=float(v['stamp_future_tolerance_s']),
        max_speed_mps=float(v['max_pose_speed_mps']),
        max_yaw_rate_rps=float(v['max_yaw_rate_rps']),
        jump_slack_m=float(v['pose_jump_slack_m']),
        jump_slack_rad=float(v['pose_jump_slack_rad']),
        reinit_after_s=float(v['pose_reinit_s']))


#: safety parameters (docs/safety.md): the input gates and the tracking-error stop
SAFETY_SPECS = GATE_SPECS + (
    ParamSpec('max_tracking_error_m', 1.0, 'base estimate farther than this from the '
              "plan's nominal position -> zero commands [m]", 0.01, 100.0),
)
SPECS = SPECS + SAFETY_SPECS


def model_geometry() -> tuple[float, float]:
    """(b, d) [m]: half gauge and CoR offset from config/if1.yaml (IF1 model parameters)."""
    from slq_mpc.models.if1 import If1Params
    p = If1Params.from_config()
    return float(p.b), float(p.d)


def settings_from_params(v: dict, half_gauge: float, cor_offset: float) -> ControllerSettings:
    """Build :class:`ControllerSettings` from parameter values."""
    return ControllerSettings(
        half_gauge_m=half_gauge,
        cor_offset_m=cor_offset,
        track_state_timeout_s=float(v['track_state_timeout_s']),
        max_track_speed=float(v['max_track_speed']),
        max_joint_speeds=tuple(float(a) for a in v['max_joint_speeds']),
        plan_timeout_s=float(v['plan_timeout_s']),
        state_timeout_s=float(v['state_timeout_s']),
        policy_form=str(v['policy_form']),
        estimator=EstimatorSettings(**{k: float(v[k]) for k in _EST_PARAMS}))


class ControllerNode(Node):
    """Runs :class:`slq_mpc.control.Controller` on a timer (parameters: ``SPECS``)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._v = declare_all(self, SPECS)
        v = self._v
        if set(v['arm_command_joints']) != set(v['joint_names']):
            raise ValueError('arm_command_joints must be a permutation of joint_names')
        if sorted(v['track_order']) != ['left', 'right']:
            raise ValueError("track_order must contain 'left' and 'right'")
        b, self._d_model = model_geometry()
        self._b_model = v['half_gauge_m'] if v['half_gauge_m'] > 0 else b
        self.controller = Controller(self._safety(settings_from_params(v, self._b_model,
                                                                       self._d_model)))
        self._odom_gate = InputGate(gate_settings(v))
        self._js_gate = InputGate(gate_settings(v))
        self._clock_watch = ClockWatch()
        self._arm_perm = [v['joint_names'].index(n) for n in v['arm_command_joints']]
        self._track_perm = [0 if s == 'left' else 1 for s in v['track_order']]
        self.add_on_set_parameters_callback(validator(SPECS))
        self.add_post_set_parameters_callback(self._on_params_set)

        self.track_pub = self.create_publisher(Float64MultiArray, v['track_command_topic'],
                                               COMMAND_QOS)
        self.arm_pub = self.create_publisher(Float64MultiArray, v['arm_command_topic'],
                                             COMMAND_QOS)
        self._track_msg = cv.commands_to_msg([0.0, 0.0], list(v['track_order']))
        self._arm_msg = cv.commands_to_msg([0.0] * 6, list(v['arm_command_joints']))
        self.create_subscription(Float64MultiArray, v['plan_topic'], self._on_plan, PLAN_QOS)
        self.create_subscription(Odometry, v['odom_topic'], self._on_odom,
                                 qos_profile_sensor_data)
        self.create_subscription(JointState, v['joint_states_topic'], self._on_joints,
                                 qos_profile_sensor_data)
        self._timer = self.create_timer(1.0 / v['control_rate_hz'], self._on_timer)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.estimate_pub = self.create_publisher(Odometry, v['estimate_topic'], 10)
        self._odom_frame = 'world'
        self._periods = deque(maxlen=2500)   # wall-clock control periods [s], last ~10 s
        self._t_wall_last = None
        self._ticks = 0
        self._was_ok = None
        self._last_log = -math.inf
        self.plan_seq = -1
        self.rejected_plans = 0
        self._reject_log: dict = {}
        self.last_command = None
        self.get_logger().info(
            f'controller at {v["control_rate_hz"]} Hz, b={self._b_model} m, plan on '
            f'{v["plan_topic"]}')

    # ------------------------------------------------------------------ helpers
    def now_s(self) -> float:
        """Node clock time [s] (sim time when ``use_sim_time``)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_params_set(self, params) -> None:
        store_params(self._v, params)
        v = self._v
        b = v['half_gauge_m'] if v['half_gauge_m'] > 0 else self._b_model
        self.controller.update_settings(self._safety(settings_from_params(v, b, self._d_model)))
        self._odom_gate.settings = self._js_gate.settings = gate_settings(v)
        if any(p.name == 'control_rate_hz' for p in params):
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / v['control_rate_hz'], self._on_timer)

    def _safety(self, settings: ControllerSettings) -> ControllerSettings:
        """``settings`` with the safety parameters (``SAFETY_SPECS``) applied."""
        return dataclasses.replace(
            settings, max_tracking_error_m=float(self._v['max_tracking_error_m']))

    def _clock_now(self) -> float:
        """Node clock [s]; a backwards jump resets the controller and the input gates."""
        t = self.now_s()
        jump = self._clock_watch.update(t)
        if jump > 0.0:
            self.controller.reset()
            self.controller.clock_resets += 1
            self._odom_gate.reset()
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
            pm = cv.plan_from_msg(msg)
            self.controller.set_plan(pm.policy)   # one reference swap
        except (PolicyError, ValueError) as e:
            self.rejected_plans += 1
            self.get_logger().error(f'rejected plan: {e}; '
                                    + ('keeping the current plan' if self.controller.plan
                                       is not None else 'no plan'))
            return
        self.plan_seq = pm.seq

    def _on_odom(self, msg: Odometry) -> None:
        try:
            pose = cv.odometry_from_msg(msg)
        except ValueError as e:
            self._reject_input('odometry', str(e))
            return
        if pose.frame_id not in self._v['accepted_frames']:
            self._reject_input('odometry', f'frame {pose.frame_id!r} is not one of '
                               f'{self._v["accepted_frames"]}')
            return
        t = self._clock_now()
        why = self._odom_gate.check(t, pose.t, (pose.x, pose.y, pose.yaw))
        if why:
            self._reject_input('odometry', why)
            return
        if self._odom_gate.note:
            self.get_logger().warning(f'odometry: {self._odom_gate.note}')
        if self.controller.on_base_pose(t, pose.x, pose.y, pose.yaw, stamp=pose.t):
            self._odom_frame = pose.frame_id

    def _on_joints(self, msg: JointState) -> None:
        try:
            q = cv.joint_positions_from_msg(msg, self._v['joint_names'])
            stamp = cv.joint_state_stamp(msg)
        except ValueError as e:
            self._reject_input('joint state', str(e))
            return
        t = self._clock_now()
        why = self._js_gate.check(t, stamp)
        if why:
            self._reject_input('joint state', why)
            return
        self.controller.on_joints(t, q)
        if self._v['use_track_encoders']:
            try:
                vt = cv.joint_velocities_from_msg(msg, self._v['track_joint_names'])
            except ValueError as e:
                self._reject_input('track encoders', str(e))
                return
            if vt is not None:
                self.controller.on_tracks(t, vt[0], vt[1])

    def timing_stats(self) -> dict:
        """Wall-clock control period statistics over the last ~10 s [ms]."""
        if len(self._periods) < 2:
            return {}
        p = 1e3 * np.asarray(self._periods)
        nominal = 1e3 / self._v['control_rate_hz']
        return {'period_p50_ms': float(np.percentile(p, 50)),
                'period_p99_ms': float(np.percentile(p, 99)),
                'period_max_ms': float(p.max()),
                'missed_deadlines': int(np.sum(p > 2.0 * nominal)), 'samples': int(p.size)}

    def _publish_diagnostics(self, cmd) -> None:
        st = DiagnosticStatus(name='slq_mpc/controller', hardware_id='slq_mpc')
        st.level = DiagnosticStatus.OK if cmd.ok else DiagnosticStatus.WARN
        st.message = 'ok' if cmd.ok else f'zero commands: {cmd.reason}'
        values = dict(self.timing_stats(), plan_seq=self.plan_seq,
                      rejected_inputs=self.controller.rejected_inputs, limit_scale=cmd.scale,
                      rejected_plans=self.rejected_plans,
                      clock_resets=self.controller.clock_resets,
                      dead_reckoning_encoder_steps=self.controller.encoder_steps,
                      dead_reckoning_command_steps=self.controller.command_steps)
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
        msg = cv.odometry_to_msg(cv.BasePose(t, self._odom_frame, x, y, yaw),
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
        cmd = self.controller.step(t)
        rate = self._v['control_rate_hz']
        if self._ticks % max(1, int(rate)) == 0:
            self._publish_diagnostics(cmd)
        est_rate = self._v['estimate_rate_hz']
        if est_rate > 0.0 and self._ticks % max(1, round(rate / est_rate)) == 0:
            self._publish_estimate(t)
        self.last_command = cmd
        self._track_msg.data[0] = float(cmd.tracks[self._track_perm[0]])
        self._track_msg.data[1] = float(cmd.tracks[self._track_perm[1]])
        for k, i in enumerate(self._arm_perm):
            self._arm_msg.data[k] = float(cmd.joints[i])
        self.track_pub.publish(self._track_msg)
        self.arm_pub.publish(self._arm_msg)
        if not cmd.ok:
            throttle = self._v['log_throttle_s']
            if self._was_ok is not False or t - self._last_log >= throttle or t < self._last_log:
                self.get_logger().warning(f'zero commands: {cmd.reason}')
                self._last_log = t
        elif self._was_ok is False:
            self.get_logger().info('commands resumed')
        self._was_ok = cmd.ok


def main(argv: list[str] | None = None) -> int:
    """Run the controller node; ``argv`` without the program name (ROS args allowed)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ('-h', '--help'):
        print(help_text('slq-mpc controller', __doc__.splitlines()[0], SPECS))
        return 0
    apply_ros_env_defaults()
    args, params_file = ros_args(argv, 'controller', 'slq_mpc_controller')
    rclpy.init(args=args)
    return run_node(ControllerNode, params_file)


if __name__ == '__main__':
    sys.exit(main())
