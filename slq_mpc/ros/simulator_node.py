"""``simulator``: the PyBullet IF1 simulator as a ROS 2 node (thin layer over slq_mpc.sim).

The physics runs on a dedicated stepping thread, paced against the wall clock by
``real_time_factor``; ``/clock`` is published at ``clock_rate_hz`` so nodes with
``use_sim_time`` tick. Stamps are sim time. Parameters: :class:`SimulatorNodeSettings`
(every field of :class:`slq_mpc.sim.config.SimConfig` under its dotted name, ``slip.chi``,
``noise.jump_rate_hz``, ..., and ``executor``; ``slq-mpc simulator --help``). Topic names
other than /clock and /diagnostics are relative: ``-r __ns:=/robot1`` moves them.

Publishers (reliable, depth 10):
  /clock (rosgraph_msgs/Clock): at clock_rate_hz
  pose (nav_msgs/Odometry, world -> base_link): noisy fiducial-style pose at odom_rate_hz
      (nothing during dropouts); twist = true body twist of base_link [m/s, rad/s]
  joint_states (sensor_msgs/JointState): arm encoders [rad, rad/s] and track encoders
      track_left, track_right: belt travel [m] and belt speed [m/s] (the drives' lag and
      clip show, ground slip does not)
  ground_truth/odom (nav_msgs/Odometry): true base pose and body twist
  ground_truth/ee_point (geometry_msgs/PointStamped, world): true tool0 origin [m]
  /diagnostics (diagnostic_msgs/DiagnosticArray): once per wall second: sim_time_s,
      real_time_factor (last second), track_commands, command_gaps (track commands
      arriving more than 2 control periods of sim time after the previous one: missed
      controller deadlines as the robot sees them), max_command_gap_s

Subscriptions (best effort, depth 1; stale after command_timeout_s):
  track_controller/commands (std_msgs/Float64MultiArray): [v_left, v_right] [m/s]
  arm_controller/commands (std_msgs/Float64MultiArray): joint velocities [rad/s]
"""
from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slq_mpc.models.if1 import TRACK_JOINTS, If1Params
from slq_mpc.ros import conversions as cv
from slq_mpc.ros.node_main import EXECUTORS, node_main
from slq_mpc.ros.params import declare_settings
from slq_mpc.settings import section, setting, validate
from slq_mpc.sim.config import SimConfig
from slq_mpc.sim.errors import SimConfigError
from slq_mpc.sim.simulation import Simulation

WORLD_FRAME = 'world'
BASE_FRAME = 'base_link'


@dataclass(frozen=True)
class SimulatorNodeSettings:
    """Parameters of the simulator node: the executor and every simulator setting."""

    executor: str = setting('events', 'executor: events (EventsExecutor: less CPU per '
                            'command message) or single (SingleThreadedExecutor)',
                            choices=EXECUTORS, read_only=True)
    sim: SimConfig = section(SimConfig, prefix='')

    def __post_init__(self):
        validate(self, SimConfigError)


def _set_stamp(stamp, t_ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(t_ns, 1_000_000_000)


def _fill_odom(msg: Odometry, pose, twist) -> None:
    """Pose (3,) [m, m, rad] world frame and BodyTwist (base_link frame) into ``msg``."""
    p = msg.pose.pose
    p.position.x, p.position.y = float(pose[0]), float(pose[1])
    p.orientation.z, p.orientation.w = math.sin(pose[2] / 2.0), math.cos(pose[2] / 2.0)
    tw = msg.twist.twist
    tw.linear.x, tw.linear.y, tw.angular.z = float(twist.v_x), float(twist.v_y), \
        float(twist.omega)


class SimulatorNode(Node):
    """PyBullet IF1 simulator node; see the module docstring for topics and parameters."""

    def __init__(self, params: If1Params | None = None, **node_kwargs):
        super().__init__('simulator', **node_kwargs)
        self.cfg: SimConfig = declare_settings(self, SimulatorNodeSettings).sim
        self.model = params or If1Params.from_config()
        self.sim = Simulation(self.model, self.cfg)
        self._lock = threading.Lock()
        self._running = threading.Event()
        self.failed = False

        rel = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        cmd_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.pub_clock = self.create_publisher(Clock, '/clock', rel)
        self.pub_odom = self.create_publisher(Odometry, 'pose', rel)
        self.pub_joints = self.create_publisher(JointState, 'joint_states', rel)
        self.pub_gt_odom = self.create_publisher(Odometry, 'ground_truth/odom', rel)
        self.pub_gt_ee = self.create_publisher(PointStamped, 'ground_truth/ee_point', rel)
        self.create_subscription(Float64MultiArray, 'track_controller/commands',
                                 self._on_track_cmd, cmd_qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.cmd_stats = {'track_commands': 0, 'command_gaps': 0, 'max_command_gap_s': 0.0}
        self._last_cmd_t: float | None = None
        self._diag_prev = (time.monotonic(), 0.0)
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_subscription(Float64MultiArray, 'arm_controller/commands',
                                 self._on_arm_cmd, cmd_qos)

        # preallocated messages
        self._clock_msg = Clock()
        self._odom = Odometry()
        self._gt_odom = Odometry()
        for m in (self._odom, self._gt_odom):
            m.header.frame_id, m.child_frame_id = WORLD_FRAME, BASE_FRAME
        n = self.cfg.noise if self.cfg.noise_enabled else None
        sxy = (n.white_xy_std_m ** 2 + n.bias_clip_m ** 2) if n else 1e-9
        syaw = (n.white_yaw_std_rad ** 2 + n.bias_yaw_clip_rad ** 2) if n else 1e-9
        self._odom.pose.covariance = cv.planar_pose_covariance(sxy, sxy, syaw)
        self._joints = JointState()
        self._joints.name = list(self.model.arm.names) + list(TRACK_JOINTS)
        self._ee = PointStamped()
        self._ee.header.frame_id = WORLD_FRAME
        self._thread = threading.Thread(target=self._run, name='sim_step', daemon=True)
        self.get_logger().info(
            f'IF1 simulator: {self.cfg.physics_rate_hz:g} Hz physics, real_time_factor '
            f'{self.cfg.real_time_factor:g}, seed {self.cfg.seed}, noise '
            f'{"on" if self.cfg.noise_enabled else "off"}, slip chi {self.cfg.slip.chi:g}')

    # --- commands (executor thread)
    def _on_track_cmd(self, msg: Float64MultiArray) -> None:
        if len(msg.data) != 2:
            self.get_logger().warning(
                f'track_controller/commands needs 2 values, got {len(msg.data)}',
                throttle_duration_sec=5.0)
            return
        # no lock: set_track_command swaps in a new array (atomic under the GIL), so the
        # executor thread never waits for a physics step to finish
        try:
            self.sim.world.set_track_command(msg.data[0], msg.data[1])
            self._count_command(self.sim.world.t)
        except SimConfigError as exc:
            self.get_logger().warning(str(exc), throttle_duration_sec=5.0)

    def _count_command(self, t: float) -> None:
        st = self.cmd_stats
        st['track_commands'] += 1
        if self._last_cmd_t is not None and t > self._last_cmd_t:
            gap = t - self._last_cmd_t
            # beyond 2 controller periods (sim time): a deadline missed as the robot sees it
            st['command_gaps'] += gap > 2.0 / self.cfg.command_rate_hz + 1e-9
            st['max_command_gap_s'] = max(st['max_command_gap_s'], gap)
        self._last_cmd_t = t

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        with self._lock:
            t_sim = self.sim.world.t
            stats = dict(self.cmd_stats)
        w0, t0 = self._diag_prev
        self._diag_prev = (now, t_sim)
        st = DiagnosticStatus(name=self.get_fully_qualified_name(), hardware_id='pybullet',
                              level=DiagnosticStatus.OK, message='running')
        vals = dict(sim_time_s=t_sim, real_time_factor=(t_sim - t0) / max(1e-9, now - w0),
                    **stats)
        st.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                     for k, v in vals.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.pub_diag.publish(arr)

    def _on_arm_cmd(self, msg: Float64MultiArray) -> None:
        if len(msg.data) != 6:
            self.get_logger().warning(
                f'arm_controller/commands needs 6 values, got {len(msg.data)}',
                throttle_duration_sec=5.0)
            return
        try:
            self.sim.world.set_arm_command(msg.data)   # atomic swap, as the track command
        except SimConfigError as exc:
            self.get_logger().warning(str(exc), throttle_duration_sec=5.0)

    # --- stepping thread
    def start(self) -> None:
        """Start the stepping thread."""
        self._running.set()
        self._thread.start()

    def stop(self) -> None:
        """Stop the stepping thread (returns once it has finished its step)."""
        self._running.clear()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        try:
            self._loop()
        except Exception as exc:  # noqa: BLE001 - report, then stop the whole node
            self.failed = True
            self.get_logger().fatal(f'simulation step failed: {exc!r}')
            rclpy.try_shutdown(context=self.context)

    def _loop(self) -> None:
        rtf, max_catch_up = self.cfg.real_time_factor, self.cfg.max_catch_up_s
        sim, world = self.sim, self.sim.world
        wall0, t0 = time.monotonic(), world.t
        while self._running.is_set() and rclpy.ok(context=self.context):
            with self._lock:
                ev = sim.step()
                t_ns = round(world.t * 1e9)
                _set_stamp(self._clock_msg.clock, t_ns)
                try:
                    if ev.clock:
                        self.pub_clock.publish(self._clock_msg)
                    if ev.joint_states or ev.ground_truth:
                        q, qd = world.joint_states()
                    if ev.joint_states:
                        _set_stamp(self._joints.header.stamp, t_ns)
                        travel, belt = world.track_states()
                        self._joints.position = q.tolist() + travel.tolist()
                        self._joints.velocity = qd.tolist() + belt.tolist()
                        self.pub_joints.publish(self._joints)
                    if ev.odom:
                        _set_stamp(self._odom.header.stamp, t_ns)
                        _fill_odom(self._odom, sim.last_estimate, world.twist)
                        self.pub_odom.publish(self._odom)
                    if ev.ground_truth:
                        _set_stamp(self._gt_odom.header.stamp, t_ns)
                        _fill_odom(self._gt_odom, world.pose, world.twist)
                        self.pub_gt_odom.publish(self._gt_odom)
                        ee = world.ee_position()
                        _set_stamp(self._ee.header.stamp, t_ns)
                        self._ee.point.x, self._ee.point.y, self._ee.point.z = (
                            float(ee[0]), float(ee[1]), float(ee[2]))
                        self.pub_gt_ee.publish(self._ee)
                except Exception:  # noqa: BLE001 - context shut down under us
                    if not rclpy.ok(context=self.context):
                        break
                    raise
            if rtf > 0.0:
                lag = (world.t - t0) / rtf - (time.monotonic() - wall0)
                if lag > 0.0:
                    time.sleep(lag)
                elif lag < -max_catch_up:   # behind: slow sim time down, no burst
                    wall0, t0 = time.monotonic(), world.t

    def destroy_node(self) -> None:
        self.stop()
        self.sim.close()
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    """Run the simulator node; ``argv`` are extra ROS arguments (``--ros-args -p seed:=3``)."""
    def make_node() -> SimulatorNode:
        node = SimulatorNode()
        try:
            node.start()
        except BaseException:
            node.destroy_node()
            raise
        return node
    return node_main(argv, 'slq-mpc simulator', __doc__.splitlines()[0],
                     SimulatorNodeSettings, make_node)


if __name__ == '__main__':
    sys.exit(main())
