"""The simulator node's sensor publishers: one preallocated message per topic, filled from
the simulation after a step (sim-time stamps). Topic names relative, /clock global.

Frames after REP-105: the fiducial pose and ground truth in ``map`` (absolute, may jump),
the wheel odometry in ``odom`` (continuous, drifts), both of ``base_link``.
"""
from __future__ import annotations

import math

import numpy as np

from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from slq_mpc.ros import conversions as cv
from slq_mpc.sim.simulation import Simulation, StepEvents

MAP_FRAME = 'map'
ODOM_FRAME = 'odom'
BASE_FRAME = 'base_link'
#: wheel odometry twist variances (v_x, v_y, omega) [m^2/s^2, m^2/s^2, rad^2/s^2]: a few
#: percent of the robot's speeds, the spread of track slip
ODOM_TWIST_VARIANCE = (0.01 ** 2, 0.01 ** 2, 0.02 ** 2)


def robot_topic(prefix: str, name: str) -> str:
    """``name`` under the robot namespace ``prefix`` (relative; '' leaves it as it is)."""
    return f'{prefix.strip("/")}/{name}' if prefix.strip('/') else name


def set_stamp(stamp, t_ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(t_ns, 1_000_000_000)


def fill_pose(p, pose) -> None:
    """Planar pose (3,) [m, m, rad] into the geometry_msgs/Pose ``p``."""
    p.position.x, p.position.y = float(pose[0]), float(pose[1])
    p.orientation.z, p.orientation.w = math.sin(pose[2] / 2.0), math.cos(pose[2] / 2.0)


def fill_odom(msg: Odometry, pose, twist) -> None:
    """Pose (3,) [m, m, rad] in the header's frame and BodyTwist (base_link frame) into
    ``msg``."""
    fill_pose(msg.pose.pose, pose)
    tw = msg.twist.twist
    tw.linear.x, tw.linear.y, tw.angular.z = float(twist.v_x), float(twist.v_y), \
        float(twist.omega)


class SensorPublishers:
    """Publishers of /clock, ``pose``, ``odom``, ``joint_states``, ``ground_truth/odom`` and
    ``ground_truth/ee_point`` on ``node``, for the robot of ``sim``."""

    def __init__(self, node, sim: Simulation, joint_names: list[str], prefix: str = '',
                 clock: bool = True):
        self.sim = sim
        rel = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.clock = node.create_publisher(Clock, '/clock', rel) if clock else None
        self.pose = node.create_publisher(PoseWithCovarianceStamped, robot_topic(prefix, 'pose'),
                                          rel)
        self.odom = node.create_publisher(Odometry, robot_topic(prefix, 'odom'), rel)
        self.joints = node.create_publisher(JointState, robot_topic(prefix, 'joint_states'), rel)
        self.gt_odom = node.create_publisher(Odometry, robot_topic(prefix, 'ground_truth/odom'),
                                             rel)
        self.gt_ee = node.create_publisher(PointStamped,
                                           robot_topic(prefix, 'ground_truth/ee_point'), rel)
        self._clock_msg = Clock()
        self._pose, self._odom, self._gt_odom = (PoseWithCovarianceStamped(), Odometry(),
                                                 Odometry())
        self._pose.header.frame_id = MAP_FRAME
        self._odom.header.frame_id, self._odom.child_frame_id = ODOM_FRAME, BASE_FRAME
        self._gt_odom.header.frame_id, self._gt_odom.child_frame_id = MAP_FRAME, BASE_FRAME
        cfg = sim.config
        n = cfg.noise if cfg.noise_enabled else None
        sxy = (n.white_xy_std_m ** 2 + n.bias_clip_m ** 2) if n else 1e-9
        syaw = (n.white_yaw_std_rad ** 2 + n.bias_yaw_clip_rad ** 2) if n else 1e-9
        self._pose.pose.covariance = cv.planar_pose_covariance(sxy, sxy, syaw)
        # the odometry's pose uncertainty grows without bound: its pose covariance says
        # "unknown"; its twist (the encoders, not the ground) has the slip's spread
        self._odom.pose.covariance = cv.planar_pose_covariance(*[cv.UNOBSERVED_VARIANCE] * 3)
        self._odom.twist.covariance = cv.planar_pose_covariance(*ODOM_TWIST_VARIANCE)
        self._joints = JointState()
        self._joints.name = list(joint_names)
        self._ee = PointStamped()
        self._ee.header.frame_id = MAP_FRAME

    def publish(self, ev: StepEvents, clock: bool = True) -> list[str]:
        """Publish what ``ev`` says is due (and /clock unless ``clock`` is False); returns
        the sensor messages published as ``'<topic>@<stamp ns>'`` ('joint_states', 'pose',
        'odom')."""
        world, t_ns = self.sim.world, round(self.sim.world.t * 1e9)
        out = []
        if ev.joint_states or ev.ground_truth:
            q, qd = world.joint_states()
        if ev.joint_states:
            set_stamp(self._joints.header.stamp, t_ns)
            if world.robot.drive_joints:    # the drive encoders (left, right)
                travel, belt = world.drive_states()
                q, qd = np.concatenate([q, travel]), np.concatenate([qd, belt])
            self._joints.position = q.tolist()
            self._joints.velocity = qd.tolist()
            self.joints.publish(self._joints)
            out.append(f'joint_states@{t_ns}')
        if ev.pose:
            set_stamp(self._pose.header.stamp, t_ns)
            fill_pose(self._pose.pose.pose, self.sim.last_estimate)
            self.pose.publish(self._pose)
            out.append(f'pose@{t_ns}')
        if ev.odom:
            set_stamp(self._odom.header.stamp, t_ns)
            fill_odom(self._odom, self.sim.odom_pose, self.sim.odom_twist)
            self.odom.publish(self._odom)
            out.append(f'odom@{t_ns}')
        if ev.ground_truth:
            self._publish_truth(t_ns)
        if clock and ev.clock:
            self.publish_clock()
        return out

    def publish_clock(self) -> None:
        set_stamp(self._clock_msg.clock, round(self.sim.world.t * 1e9))
        self.clock.publish(self._clock_msg)

    def _publish_truth(self, t_ns: int) -> None:
        world = self.sim.world
        set_stamp(self._gt_odom.header.stamp, t_ns)
        fill_odom(self._gt_odom, world.pose, world.twist)
        self.gt_odom.publish(self._gt_odom)
        ee = world.ee_position()
        set_stamp(self._ee.header.stamp, t_ns)
        pt = self._ee.point
        pt.x, pt.y, pt.z = float(ee[0]), float(ee[1]), float(ee[2])
        self.gt_ee.publish(self._ee)
