"""``simulator``: the PyBullet simulator of the ``robot`` as a ROS 2 node (over slq_mpc.sim).

The physics runs on a dedicated stepping thread, paced against the wall clock by
``real_time_factor``; ``/clock`` is published at ``clock_rate_hz`` so nodes with
``use_sim_time`` tick. Stamps are sim time. Parameters: :class:`SimulatorNodeSettings`
(every field of :class:`slq_mpc.sim.config.SimConfig` under its dotted name, ``slip.chi``,
``noise.jump_rate_hz``, ..., and ``executor``; ``slq-mpc simulator --help``). Topic names
other than /clock and /diagnostics are relative: ``-r __ns:=/robot1`` moves them. With
``robots: [robot1, robot2]`` one simulator hosts several robots in one simulated time (one
/clock), each with the topics below under its namespace (``robot1/pose``, ...), as Gazebo
hosts several robots in one world.

Publishers (reliable, depth 10):
  /clock (rosgraph_msgs/Clock): at clock_rate_hz
  pose (geometry_msgs/PoseWithCovarianceStamped, map): noisy fiducial-style pose of
      base_link at pose_rate_hz (nothing during dropouts)
  odom (nav_msgs/Odometry, odom -> base_link): wheel odometry at odom_rate_hz, the drive
      encoders integrated (the drives' lag shows, ground slip does not)
  joint_states (sensor_msgs/JointState): arm encoders [rad, rad/s] and, for a differential
      base, its drive encoders (the robot's drive_joints, e.g. track_left, track_right):
      belt travel [m] and belt speed [m/s] (the drives' lag and clip show, slip does not)
  ground_truth/odom (nav_msgs/Odometry): true base pose and body twist
  ground_truth/ee_point (geometry_msgs/PointStamped, map): true tool0 origin [m]
  /diagnostics (diagnostic_msgs/DiagnosticArray): once per wall second: sim_time_s,
      real_time_factor (last second), track_commands, command_gaps (track commands
      arriving more than 2 control periods of sim time after the previous one: missed
      controller deadlines as the robot sees them), max_command_gap_s, control_steps and
      fresh_steps (control steps during which a new track command arrived)
  lockstep/step (std_msgs/Header), with ``sync.mode: lockstep``: see slq_mpc.ros.lockstep
  robot_description (std_msgs/String, reliable + transient local): the robot's URDF, once
  robot_identity (std_msgs/String): the robot simulated (slq_mpc.ros.robot_identity);
      commands from a system with another robot are dropped

Subscriptions (best effort, depth 1; stale after command_timeout_s):
  track_controller/commands (std_msgs/Float64MultiArray): [v_left, v_right] [m/s]
  cmd_vel (geometry_msgs/TwistStamped): body twist (an omnidirectional base's command;
      converted to track speeds by eq. (10) for a differential base)
  arm_controller/commands (std_msgs/Float64MultiArray): joint velocities [rad/s]
"""
from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from std_msgs.msg import Header

from slq_mpc.models.robot import robot_setting
from slq_mpc.mpc.scheduling import make_realtime
from slq_mpc.ros import lockstep as ls
from slq_mpc.ros.node_main import (EXECUTORS, check_executor_priority,
                                   executor_priority_setting, node_main)
from slq_mpc.ros.params import declare_robot, declare_settings
from slq_mpc.ros.simulated_robot import SimulatedRobot, robot_configs
from slq_mpc.settings import section, setting, validate
from slq_mpc.sim.config import SimConfig
from slq_mpc.sim.errors import SimConfigError


@dataclass(frozen=True)
class SimulatorNodeSettings:
    """Parameters of the simulator node: the executor and every simulator setting."""

    robot: str = robot_setting()
    executor: str = setting('events', 'executor: events (EventsExecutor: less CPU per '
                            'command message) or single (SingleThreadedExecutor)',
                            choices=EXECUTORS, read_only=True)
    realtime_priority: int = setting(70, 'SCHED_FIFO priority of the stepping thread, below '
                                     "the controller's (0: normal scheduling); keeps its "
                                     'steps on the wall clock when the cores are busy, as a '
                                     "robot's drivers are; refused without an rtprio limit, "
                                     'with a warning', '', 0, 99, read_only=True)
    executor_priority: int = executor_priority_setting(65)
    robots: tuple = setting((), 'namespaces of the robots this simulator hosts in one world '
                            'and one /clock, e.g. [robot1, robot2] (their topics under '
                            '<ns>/...; empty: one robot, topics at the node namespace)',
                            kind='strs', read_only=True)
    robot_start_poses: tuple = setting((), 'start pose (x, y, yaw) of each hosted robot, '
                                       'flattened (empty: initial_state for all)',
                                       '[m, m, rad]', kind='floats', read_only=True)
    sim: SimConfig = section(SimConfig, prefix='')
    sync: ls.SyncSettings = section(ls.SyncSettings, 'real time or lockstep')

    def __post_init__(self):
        validate(self, SimConfigError)
        check_executor_priority(self.executor_priority, self.realtime_priority,
                                SimConfigError)
        if self.sync.lockstep and len(self.robots) > 1:
            raise SimConfigError('lockstep hosts one robot (robots has '
                                 f'{len(self.robots)}); run one simulator per robot')


class SimulatorNode(Node):
    """PyBullet simulator node of the ``robot``; see the module docstring."""

    def __init__(self, **node_kwargs):
        super().__init__('simulator', **node_kwargs)
        self.robot = declare_robot(self, SimulatorNodeSettings)
        node_cfg = declare_settings(self, SimulatorNodeSettings)
        self.cfg: SimConfig = node_cfg.sim
        self.sync: ls.SyncSettings = node_cfg.sync
        self._priority = node_cfg.realtime_priority
        self._lock = threading.Lock()
        self._running = threading.Event()
        self.failed = False
        self.controller_answers = ls.Answers()
        prefixes = tuple(node_cfg.robots) or ('',)
        configs = robot_configs(self.cfg, node_cfg.robots, tuple(node_cfg.robot_start_poses))
        self.robots = [SimulatedRobot(self, self.robot, c, prefix, self.sync.lockstep,
                                      self.controller_answers.notify, clock=i == 0)
                       for i, (prefix, c) in enumerate(zip(prefixes, configs))]
        self.sim = self.robots[0].sim                 # the clock's (and lockstep's) robot
        self.sensors = self.robots[0].sensors
        self.cmd_stats = self.robots[0].cmd_stats
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._diag_prev = (time.monotonic(), 0.0)
        self.create_timer(1.0, self._publish_diagnostics)
        if self.sync.lockstep:
            self.pub_step = self.create_publisher(Header, ls.STEP_TOPIC, ls.LOCKSTEP_QOS)
            self.create_subscription(Header, ls.CONTROLLER_TOPIC,
                                     self.controller_answers.on_message, ls.LOCKSTEP_QOS)
        self._thread = threading.Thread(target=self._run, name='sim_step', daemon=True)
        self.get_logger().info(
            f'{self.robot.name} simulator ({self.robot.source}): '
            f'{self.cfg.physics_rate_hz:g} Hz physics, real_time_factor '
            f'{self.cfg.real_time_factor:g}, seed {self.cfg.seed}, noise '
            f'{"on" if self.cfg.noise_enabled else "off"}, slip chi {self.cfg.slip.chi:g}, '
            f'sync {self.sync.mode}'
            + (f', robots {", ".join(node_cfg.robots)}' if node_cfg.robots else ''))

    def _publish_diagnostics(self) -> None:
        """Once per wall second: sim time, the achieved real-time factor and each robot's
        command statistics (one status per robot, named after the node and its namespace)."""
        now = time.monotonic()
        with self._lock:
            t_sim = self.sim.world.t
            stats = [dict(r.cmd_stats) for r in self.robots]
        w0, t0 = self._diag_prev
        self._diag_prev = (now, t_sim)
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        for robot, st in zip(self.robots, stats):
            name = self.get_fully_qualified_name() + (f'/{robot.prefix}' if robot.prefix
                                                      else '')
            status = DiagnosticStatus(name=name, hardware_id='pybullet',
                                      level=DiagnosticStatus.OK, message='running')
            vals = dict(sim_time_s=t_sim,
                        real_time_factor=(t_sim - t0) / max(1e-9, now - w0), **st)
            status.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float)
                                      else str(v)) for k, v in vals.items()]
            arr.status.append(status)
        self.pub_diag.publish(arr)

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
        rt = make_realtime(self._priority)
        if not rt.ok:
            self.get_logger().warning(f'stepping thread: {rt.message}')
        try:
            if self.sync.lockstep:
                self._loop_lockstep()
            else:
                self._loop_realtime()
        except Exception as exc:  # noqa: BLE001 - report, then stop the whole node
            if not rclpy.ok(context=self.context):
                return
            self.failed = True
            self.get_logger().fatal(f'simulation step failed: {exc!r}')
            rclpy.try_shutdown(context=self.context)

    def _alive(self) -> bool:
        return self._running.is_set() and rclpy.ok(context=self.context)

    def _step(self) -> list[str]:
        """One physics step of every robot, their sensor messages and /clock (one clock for
        all: they share the step schedule); the first robot's sensor messages published."""
        with self._lock:
            out = None
            for robot in self.robots:
                ev, published = robot.step()
                out = published if out is None else out
            if ev.clock:
                self.sensors.publish_clock()
            return out

    def _loop_realtime(self) -> None:
        rtf, max_catch_up = self.cfg.real_time_factor, self.cfg.max_catch_up_s
        world = self.sim.world
        wall0, t0 = time.monotonic(), world.t
        while self._alive():
            self._step()
            if rtf > 0.0:
                lag = (world.t - t0) / rtf - (time.monotonic() - wall0)
                if lag > 0.0:
                    time.sleep(lag)
                elif lag < -max_catch_up:   # behind: slow sim time down, no burst
                    wall0, t0 = time.monotonic(), world.t

    def _loop_lockstep(self) -> None:
        """Each control step: physics, sensors, the step's manifest and /clock, then wait
        for the controller's answer and both of its commands (slq_mpc.ros.lockstep)."""
        world, n = self.sim.world, self.cfg.decimation('command_rate_hz')
        self._wait_for_peers()
        while self._alive():
            published = []
            for _ in range(n):
                published += self._step()
            t = world.t
            st = self.cmd_stats
            tracks, arms = st['track_commands'], st['arm_commands']
            self.pub_step.publish(ls.header(t, ls.manifest(published)))
            self.sensors.publish_clock()
            if not self._wait_for_commands(t, tracks, arms):
                st['lockstep_timeouts'] += 1
                self.get_logger().error(
                    f'lockstep: no controller answer for t = {t:.3f} s within '
                    f'{self.sync.timeout_s} s; stepping on (the run is no longer '
                    'deterministic)', throttle_duration_sec=5.0)

    def _wait_for_peers(self) -> None:
        """Lockstep: hold at the first step until a controller subscribes to the steps and,
        with ``sync.with_planner``, a planner listens to the controller's answers (no peer
        timeout before the run starts: the nodes may take long to start)."""
        answers = self.resolve_topic_name(ls.CONTROLLER_TOPIC)
        logged = time.monotonic()
        while self._alive():
            controller = self.pub_step.get_subscription_count() >= 1
            planner = self.count_subscribers(answers) >= 2     # this node and the planner
            if controller and (planner or not self.sync.with_planner):
                return
            if time.monotonic() - logged > 10.0:
                self.get_logger().info('lockstep: waiting for the controller'
                                       + (' and the planner' if self.sync.with_planner else ''))
                logged = time.monotonic()
            time.sleep(0.01)

    def _wait_for_commands(self, t: float, tracks: int, arms: int) -> bool:
        st = self.cmd_stats
        answers = self.controller_answers
        end = time.monotonic() + self.sync.timeout_s
        while self._alive():
            done = (answers.stamp >= t - ls.STAMP_EPS_S and st['track_commands'] > tracks
                    and st['arm_commands'] > arms)
            if done:
                return True
            left = end - time.monotonic()
            if left <= 0.0:
                return False
            answers.wait_any(min(left, 0.05))     # woken by an answer or a command
        return False

    def destroy_node(self) -> None:
        self.stop()
        for robot in self.robots:
            robot.close()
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
