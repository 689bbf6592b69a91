"""One robot of the simulator node: its simulation, sensor publishers, command
subscriptions and command statistics, under a robot namespace (``''``: the node's own).

The simulator node hosts one or several of these in one simulated time (one /clock), as
Gazebo hosts several robots in one world.
"""
from __future__ import annotations

from dataclasses import replace

from geometry_msgs.msg import TwistStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, String

from slq_mpc.models.robot import MobileManipulator
from slq_mpc.ros import conversions as cv
from slq_mpc.ros import markers as mk
from slq_mpc.ros.robot_identity import RobotIdentity
from slq_mpc.ros.sim_sensors import SensorPublishers, robot_topic
from slq_mpc.sim.config import SimConfig
from slq_mpc.sim.errors import SimConfigError
from slq_mpc.sim.simulation import Simulation


def command_qos(lockstep: bool) -> QoSProfile:
    """Commands: best effort, depth 1 (the newest counts); lockstep counts every one."""
    return QoSProfile(depth=100 if lockstep else 1, reliability=(
        ReliabilityPolicy.RELIABLE if lockstep else ReliabilityPolicy.BEST_EFFORT))


class SimulatedRobot:
    """The simulation of one robot on ``node`` (topics under ``prefix``); ``on_command``
    is called after every accepted command (the lockstep wait wakes on it); the robot with
    ``clock`` publishes /clock for all."""

    def __init__(self, node, robot: MobileManipulator, cfg: SimConfig, prefix: str = '',
                 lockstep: bool = False, on_command=lambda: None, clock: bool = True):
        self.node, self.robot, self.prefix = node, robot, prefix
        self.cfg = cfg
        self.sim = Simulation(robot, cfg)
        self.sensors = SensorPublishers(node, self.sim,
                                        list(robot.joint_names) + list(robot.drive_joints),
                                        prefix, clock)
        self._base = robot.base
        self._on_command = on_command
        qos = command_qos(lockstep)
        node.create_subscription(Float64MultiArray, self.topic('track_controller/commands'),
                                 self._on_track_cmd, qos)
        node.create_subscription(TwistStamped, self.topic('cmd_vel'), self._on_cmd_vel, qos)
        node.create_subscription(Float64MultiArray, self.topic('arm_controller/commands'),
                                 self._on_arm_cmd, qos)
        self.pub_description = node.create_publisher(
            String, self.topic(mk.ROBOT_DESCRIPTION_TOPIC), mk.ROBOT_DESCRIPTION_QOS)
        self.pub_description.publish(mk.robot_description_msg(robot))
        self.identity = RobotIdentity(node, robot, self.topic('robot_identity'))
        self.cmd_stats = {'track_commands': 0, 'arm_commands': 0, 'command_gaps': 0,
                          'max_command_gap_s': 0.0, 'control_steps': 0, 'fresh_steps': 0,
                          'lockstep_timeouts': 0}
        self._last_cmd_t: float | None = None
        self._counted_at_step = 0
        self._n_control = cfg.decimation('command_rate_hz')

    def topic(self, name: str) -> str:
        return robot_topic(self.prefix, name)

    def _warn(self, text: str) -> None:
        self.node.get_logger().warning(f'{self.prefix + ": " if self.prefix else ""}{text}',
                                       throttle_duration_sec=5.0)

    # --- commands (executor thread); no lock: the world swaps in new command arrays
    # (atomic under the GIL), so the executor never waits for a physics step
    def _on_track_cmd(self, msg: Float64MultiArray) -> None:
        if self._refused('track_controller/commands'):
            return
        if len(msg.data) != 2:
            self._warn(f'track_controller/commands needs 2 values, got {len(msg.data)}')
            return
        try:
            self.sim.world.set_track_command(msg.data[0], msg.data[1])
            self._count_command(self.sim.world.t)
        except SimConfigError as exc:
            self._warn(str(exc))

    def _on_cmd_vel(self, msg: TwistStamped) -> None:
        """A body twist (v_x, v_y, omega) for the base: the drive command of an
        omnidirectional base; converted to track speeds with eq. (10) for a differential one,
        as a diff_drive_controller would."""
        if self._refused('cmd_vel'):
            return
        try:
            _, twist = cv.twist_from_msg(msg)
            self.sim.world.set_base_command(self._base.command(0.0, twist))  # body = world
            self._count_command(self.sim.world.t)
        except (cv.MessageError, SimConfigError) as exc:
            self._warn(f'cmd_vel dropped: {exc}')

    def _on_arm_cmd(self, msg: Float64MultiArray) -> None:
        if self._refused('arm_controller/commands'):
            return
        n = self.sim.world.robot.n_arm
        if len(msg.data) != n:
            self._warn(f'arm_controller/commands needs {n} values, got {len(msg.data)}')
            return
        try:
            self.sim.world.set_arm_command(msg.data)
            self.cmd_stats['arm_commands'] += 1
            self._on_command()
        except SimConfigError as exc:
            self._warn(str(exc))

    def _refused(self, topic: str) -> bool:
        """Commands from a system whose robot differs are dropped (the robot stays still:
        its commands time out)."""
        if self.identity.conflict:
            self._warn(f'{topic} dropped: {self.identity.conflict}')
            return True
        return False

    def _count_command(self, t: float) -> None:
        st = self.cmd_stats
        st['track_commands'] += 1
        if self._last_cmd_t is not None and t > self._last_cmd_t:
            gap = t - self._last_cmd_t
            # beyond 2 controller periods (sim time): a deadline missed as the robot sees it
            st['command_gaps'] += gap > 2.0 / self.cfg.command_rate_hz + 1e-9
            st['max_command_gap_s'] = max(st['max_command_gap_s'], gap)
        self._last_cmd_t = t
        self._on_command()

    # --- stepping thread
    def step(self) -> tuple:
        """One physics step and its sensor messages (no /clock); (events, the sensor
        messages published as ``'<topic>@<stamp ns>'``)."""
        ev = self.sim.step()
        out = self.sensors.publish(ev, clock=False)
        if self.sim.world.step_count % self._n_control == 0:
            self._count_step()
        return ev, out

    def _count_step(self) -> None:
        """A control step ended: was there a new track command during it?"""
        st = self.cmd_stats
        st['control_steps'] += 1
        st['fresh_steps'] += st['track_commands'] > self._counted_at_step
        self._counted_at_step = st['track_commands']

    def close(self) -> None:
        self.sim.close()


def robot_configs(cfg: SimConfig, prefixes: tuple, start_poses: tuple) -> list[SimConfig]:
    """The simulation settings of each hosted robot: seed + index, and its start pose
    (x, y, yaw) from ``start_poses`` (3 values per robot) when given; SimConfigError for a
    ``start_poses`` of the wrong length."""
    n = max(1, len(prefixes))
    if start_poses and len(start_poses) != 3 * n:
        raise SimConfigError(f'robot_start_poses needs 3 values (x, y, yaw) per robot: '
                             f'{3 * n} for {n} robots, got {len(start_poses)}')
    out = []
    for i in range(n):
        c = replace(cfg, seed=cfg.seed + i)
        if start_poses:
            c = replace(c, initial_state=tuple(start_poses[3 * i:3 * i + 3])
                        + tuple(cfg.initial_state[3:]))
        out.append(c)
    return out
