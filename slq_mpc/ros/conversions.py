"""Paired ROS message conversions (``*_to_msg`` / ``*_from_msg``) for slq_mpc.

Every decoder validates at the boundary and raises :class:`MessageError` naming the bad
field. The plan message has a module of its own (:mod:`slq_mpc.ros.plan_message`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import (Pose, PoseStamped, PoseWithCovarianceStamped, Quaternion,
                               TwistStamped)
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from slq_mpc.core.policy import Policy
from slq_mpc.errors import SlqError

MAX_ABS_POSITION_M = 1.0e6     #: |x|, |y| of odometry and goals beyond this are rejected [m]
MAX_ABS_JOINT_RAD = 1.0e3      #: |q| of a joint state beyond this is rejected [rad]


class MessageError(SlqError, ValueError):
    """A received message that cannot be used; the text names the field."""


# --------------------------------------------------------------------------- time

def time_to_sec(stamp: TimeMsg) -> float:
    """``builtin_interfaces/Time`` -> seconds (float); :class:`MessageError` if nanosec >= 1e9."""
    if not 0 <= stamp.nanosec < 1_000_000_000:
        raise MessageError(f'header.stamp.nanosec must be in [0, 1e9), got {stamp.nanosec}')
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def sec_to_time(t: float) -> TimeMsg:
    """Seconds (float, >= 0) -> ``builtin_interfaces/Time`` (nanoseconds rounded)."""
    if not math.isfinite(t) or t < 0:
        raise MessageError(f'time stamp must be finite and >= 0, got {t}')
    ns = int(round(t * 1e9))
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# --------------------------------------------------------------------------- yaw

def yaw_to_quaternion(yaw: float) -> Quaternion:
    """Rotation about z by ``yaw`` [rad] as a unit quaternion."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def quaternion_to_yaw(q: Quaternion) -> float:
    """Yaw [rad, (-pi, pi]] of a quaternion (roll and pitch ignored); rejects non-finite/zero."""
    v = (q.x, q.y, q.z, q.w)
    if not all(math.isfinite(c) for c in v):
        raise MessageError('orientation quaternion contains NaN/Inf')
    big = max(abs(c) for c in v)
    if big == 0.0 or sum((c / big) ** 2 for c in v) * big * big < 1e-12:
        raise MessageError('orientation quaternion has zero norm')
    x, y, z, w = (c / big for c in v)        # scaled: no overflow for huge components
    n2 = x * x + y * y + z * z + w * w
    num, den = 2.0 * (w * z + x * y), n2 - 2.0 * (y * y + z * z)
    if math.hypot(num, den) < 1e-3 * n2:
        raise MessageError('orientation quaternion points the x axis (nearly) vertically: '
                           'yaw is undefined')
    return math.atan2(num, den)


# --------------------------------------------------------------------------- odometry

@dataclass(frozen=True)
class BasePose:
    """A planar base pose: time [s], frame id, x, y [m], yaw [rad] (of ``child_frame_id``)."""

    t: float
    frame_id: str
    x: float
    y: float
    yaw: float


#: variance given to the pose components a planar estimate does not observe (z, roll, pitch)
UNOBSERVED_VARIANCE = 1e6


def planar_pose_covariance(var_x: float, var_y: float, var_yaw: float) -> list[float]:
    """Row-major 6x6 ``pose.covariance`` of a planar pose: x, y, yaw variances on the
    diagonal [m^2, m^2, rad^2], z, roll and pitch unobserved (:data:`UNOBSERVED_VARIANCE`)."""
    cov = [0.0] * 36
    cov[0], cov[7], cov[35] = float(var_x), float(var_y), float(var_yaw)
    cov[14] = cov[21] = cov[28] = UNOBSERVED_VARIANCE
    return cov


def odometry_to_msg(pose: BasePose, child_frame_id: str = 'base_link',
                    twist: tuple[float, float, float] | None = None) -> Odometry:
    """Planar pose (and optional body twist ``(vx, vy, wz)`` [m/s, rad/s] of
    ``child_frame_id``) -> Odometry (covariances left zero)."""
    msg = Odometry()
    msg.header.stamp = sec_to_time(pose.t)
    msg.header.frame_id = pose.frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(pose.x)
    msg.pose.pose.position.y = float(pose.y)
    msg.pose.pose.orientation = yaw_to_quaternion(pose.yaw)
    if twist is not None:
        msg.twist.twist.linear.x, msg.twist.twist.linear.y = float(twist[0]), float(twist[1])
        msg.twist.twist.angular.z = float(twist[2])
    return msg


def _planar_pose(pose: Pose, header, what: str) -> BasePose:
    """The planar part of a ``geometry_msgs/Pose`` under ``header``; :class:`MessageError`
    naming ``what`` on a non-finite or far-off position or a bad orientation or stamp."""
    p = pose.position
    if not (math.isfinite(p.x) and math.isfinite(p.y)):
        raise MessageError(f'{what} pose.position contains NaN/Inf')
    if max(abs(p.x), abs(p.y)) > MAX_ABS_POSITION_M:
        raise MessageError(f'{what} pose.position ({p.x:.6g}, {p.y:.6g}) is beyond '
                           f'{MAX_ABS_POSITION_M:g} m')
    try:
        yaw = quaternion_to_yaw(pose.orientation)
        t = time_to_sec(header.stamp)
    except MessageError as exc:
        raise MessageError(f'{what} {exc}') from None
    return BasePose(t=t, frame_id=header.frame_id, x=float(p.x), y=float(p.y), yaw=yaw)


def odometry_from_msg(msg: Odometry) -> BasePose:
    """Odometry -> :class:`BasePose`; :class:`MessageError` on a non-finite position or
    orientation."""
    return _planar_pose(msg.pose.pose, msg.header, 'odometry')


def pose_with_covariance_to_msg(pose: BasePose, var=(0.0, 0.0, 0.0),
                                msg: PoseWithCovarianceStamped | None = None
                                ) -> PoseWithCovarianceStamped:
    """Planar pose and its (x, y, yaw) variances [m^2, m^2, rad^2] ->
    ``PoseWithCovarianceStamped`` (into ``msg`` when given)."""
    msg = msg or PoseWithCovarianceStamped()
    msg.header.stamp = sec_to_time(pose.t)
    msg.header.frame_id = pose.frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pose.x), float(pose.y)
    msg.pose.pose.orientation = yaw_to_quaternion(pose.yaw)
    msg.pose.covariance = planar_pose_covariance(*var)
    return msg


def pose_with_covariance_from_msg(msg: PoseWithCovarianceStamped) -> BasePose:
    """``PoseWithCovarianceStamped`` -> :class:`BasePose` (the covariance is not used: the
    estimator has its own measurement model); :class:`MessageError` as for odometry."""
    return _planar_pose(msg.pose.pose, msg.header, 'pose')


def base_pose_or_reject(msg: Odometry | PoseWithCovarianceStamped, reject) -> BasePose | None:
    """The :class:`BasePose` of an ``Odometry`` or ``PoseWithCovarianceStamped``, or None
    after ``reject('base pose', reason)`` when it is not usable (:class:`MessageError`)."""
    decode = odometry_from_msg if isinstance(msg, Odometry) else pose_with_covariance_from_msg
    try:
        return decode(msg)
    except MessageError as e:
        reject('base pose', str(e))
        return None


# --------------------------------------------------------------------------- joints

def joint_state_to_msg(t: float, names: list[str], positions: np.ndarray,
                       velocities: np.ndarray | None = None) -> JointState:
    """Joint positions [rad] (and velocities [rad/s]) in ``names`` order -> JointState."""
    msg = JointState()
    msg.header.stamp = sec_to_time(t)
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    if velocities is not None:
        msg.velocity = [float(v) for v in velocities]
    return msg


def joint_positions_from_msg(msg: JointState, names: list[str]) -> np.ndarray:
    """Positions [rad] of ``names`` (in that order) from a JointState, mapped by name.

    :class:`MessageError` names a missing joint, a name/position length mismatch or a
    non-finite value.
    """
    if len(msg.position) != len(msg.name):
        raise MessageError(f'joint_states has {len(msg.name)} names but '
                           f'{len(msg.position)} positions')
    index = {n: i for i, n in enumerate(msg.name)}
    if len(index) != len(msg.name):
        raise MessageError('joint_states names contain duplicates')
    out = np.empty(len(names))
    for k, n in enumerate(names):
        if n not in index:
            raise MessageError(f'joint_states lacks joint {n!r}')
        v = float(msg.position[index[n]])
        if not math.isfinite(v):
            raise MessageError(f'joint_states position of {n!r} is NaN/Inf')
        if abs(v) > MAX_ABS_JOINT_RAD:
            raise MessageError(f'joint_states position of {n!r} is {v:.6g} rad, beyond '
                               f'{MAX_ABS_JOINT_RAD:g} rad')
        out[k] = v
    return out


def joint_velocities_from_msg(msg: JointState, names: list[str]) -> np.ndarray | None:
    """Velocities of ``names`` (in that order) from a JointState, mapped by name, or None if
    the message does not carry them all (an optional sensor, e.g. track encoders).

    :class:`MessageError` for a name/velocity length mismatch or a non-finite value.
    """
    if not msg.velocity or not all(n in msg.name for n in names):
        return None
    if len(msg.velocity) != len(msg.name):
        raise MessageError(f'joint_states has {len(msg.name)} names but '
                           f'{len(msg.velocity)} velocities')
    out = np.array([float(msg.velocity[list(msg.name).index(n)]) for n in names])
    if not np.all(np.isfinite(out)):
        bad = [n for n, v in zip(names, out) if not math.isfinite(v)]
        raise MessageError(f'joint_states velocity of {bad[0]!r} is NaN/Inf')
    return out


def joint_state_stamp(msg: JointState) -> float:
    """Header stamp of a JointState [s]; :class:`MessageError` naming the field if invalid."""
    try:
        return time_to_sec(msg.header.stamp)
    except MessageError as exc:
        raise MessageError(f'joint_states {exc}') from None


def joint_state_or_reject(msg: JointState, names: list[str], reject
                          ) -> tuple[np.ndarray, float] | None:
    """(positions (n,) [rad or m] of ``names``, header stamp [s]) of a JointState, or None
    after ``reject('joint state', reason)`` when it is not usable (:class:`MessageError`)."""
    try:
        return joint_positions_from_msg(msg, names), joint_state_stamp(msg)
    except MessageError as e:
        reject('joint state', str(e))
        return None


# --------------------------------------------------------------------------- goals

@dataclass(frozen=True)
class Goal:
    """A planar goal: frame id, waypoints (M, 3) of [x, y, yaw] [m, m, rad] and the header
    stamp [s] (when it was sent, on the sender's clock)."""

    frame_id: str
    waypoints: np.ndarray
    t: float = 0.0


def goal_pose_to_msg(t: float, frame_id: str, x: float, y: float, yaw: float) -> PoseStamped:
    """Planar goal -> PoseStamped."""
    msg = PoseStamped()
    msg.header.stamp = sec_to_time(t)
    msg.header.frame_id = frame_id
    msg.pose = _pose(x, y, yaw)
    return msg


def goal_pose_from_msg(msg: PoseStamped) -> Goal:
    """PoseStamped -> one-waypoint :class:`Goal`; :class:`MessageError` on non-finite values."""
    return Goal(frame_id=msg.header.frame_id, waypoints=_pose_xyyaw(msg.pose, 'goal_pose')[None],
                t=_goal_stamp(msg.header, 'goal_pose'))


def _pose(x: float, y: float, yaw: float) -> Pose:
    p = Pose()
    p.position.x, p.position.y = float(x), float(y)
    p.orientation = yaw_to_quaternion(yaw)
    return p


def _pose_xyyaw(pose: Pose, what: str) -> np.ndarray:
    if not (math.isfinite(pose.position.x) and math.isfinite(pose.position.y)):
        raise MessageError(f'{what} position contains NaN/Inf')
    if max(abs(pose.position.x), abs(pose.position.y)) > MAX_ABS_POSITION_M:
        raise MessageError(f'{what} position is beyond {MAX_ABS_POSITION_M:g} m')
    try:
        yaw = quaternion_to_yaw(pose.orientation)
    except MessageError as exc:
        raise MessageError(f'{what} {exc}') from None
    return np.array([pose.position.x, pose.position.y, yaw])


def goal_path_to_msg(t: float, frame_id: str, waypoints: np.ndarray) -> Path:
    """Waypoints (M, 3) [x, y, yaw] -> nav_msgs/Path (all poses stamped ``t``)."""
    msg = Path()
    msg.header.stamp = sec_to_time(t)
    msg.header.frame_id = frame_id
    for x, y, yaw in np.asarray(waypoints, float).reshape(-1, 3):
        ps = PoseStamped()
        ps.header.stamp = sec_to_time(t)
        ps.header.frame_id = frame_id
        ps.pose = _pose(x, y, yaw)
        msg.poses.append(ps)
    return msg


def goal_path_from_msg(msg: Path) -> Goal:
    """nav_msgs/Path -> :class:`Goal`; :class:`MessageError` if empty, non-finite, or mixed frames.

    A pose with an empty frame id inherits the path's frame.
    """
    if not msg.poses:
        raise MessageError('goal_path has no poses')
    frame = msg.header.frame_id
    for i, ps in enumerate(msg.poses):
        if ps.header.frame_id and ps.header.frame_id != frame:
            raise MessageError(f'goal_path pose {i} is in frame {ps.header.frame_id!r}, '
                               f'path in {frame!r}')
    wps = np.array([_pose_xyyaw(ps.pose, f'goal_path pose {i}')
                    for i, ps in enumerate(msg.poses)])
    return Goal(frame_id=frame, waypoints=wps, t=_goal_stamp(msg.header, 'goal_path'))


def _goal_stamp(header, what: str) -> float:
    try:
        return time_to_sec(header.stamp)
    except MessageError as exc:
        raise MessageError(f'{what} {exc}') from None


def planned_path_to_msg(policy: Policy, frame_id: str, max_poses: int = 200) -> Path:
    """The nominal base path (x, y, theta = x_nom[:, 0:3]) of a plan as nav_msgs/Path.

    Each pose is stamped with its absolute node time; at most ``max_poses``
    evenly strided nodes (first and last always included).
    """
    n = len(policy.times)
    idx = np.unique(np.linspace(0, n - 1, min(n, max(2, max_poses))).round().astype(int))
    msg = Path()
    msg.header.stamp = sec_to_time(max(0.0, policy.t_start))
    msg.header.frame_id = frame_id
    for i in idx:
        ps = PoseStamped()
        ps.header.stamp = sec_to_time(max(0.0, float(policy.times[i])))
        ps.header.frame_id = frame_id
        x, y, th = policy.x_nom[i, :3]
        ps.pose = _pose(x, y, th)
        msg.poses.append(ps)
    return msg


# --------------------------------------------------------------------------- commands

def commands_to_msg(values: np.ndarray, labels: list[str]) -> Float64MultiArray:
    """Command vector -> ``Float64MultiArray`` with one labelled dimension (ros2_control style)."""
    v = np.asarray(values, float).reshape(-1)
    if v.size != len(labels):
        raise MessageError(f'{v.size} command values for {len(labels)} labels')
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=','.join(labels), size=v.size, stride=v.size)]
    msg.data = v.tolist()
    return msg


def commands_from_msg(msg: Float64MultiArray, n: int) -> np.ndarray:
    """``Float64MultiArray`` -> (n,) command vector; :class:`MessageError` on size or NaN/Inf."""
    v = np.array(msg.data, dtype=float)
    if v.size != n:
        raise MessageError(f'command message has {v.size} values, expected {n}')
    if not np.all(np.isfinite(v)):
        raise MessageError('command message contains NaN/Inf')
    return v


def twist_to_msg(t: float, frame_id: str, twist, msg: TwistStamped | None = None) -> TwistStamped:
    """Body twist (v_x, v_y, omega) [m/s, m/s, rad/s] at ``t`` [s] -> ``TwistStamped`` in
    ``frame_id`` (into ``msg`` when given: no allocation per call)."""
    msg = msg or TwistStamped()
    ns = int(round(t * 1e9))
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    msg.header.frame_id = frame_id
    msg.twist.linear.x, msg.twist.linear.y = float(twist[0]), float(twist[1])
    msg.twist.angular.z = float(twist[2])
    return msg


def twist_from_msg(msg: TwistStamped) -> tuple[float, np.ndarray]:
    """``TwistStamped`` -> (stamp [s], body twist (v_x, v_y, omega)); :class:`MessageError`
    for a non-finite value or a twist with z, roll or pitch components (a planar base)."""
    tw = msg.twist
    v = np.array([tw.linear.x, tw.linear.y, tw.angular.z], float)
    rest = np.array([tw.linear.z, tw.angular.x, tw.angular.y], float)
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(rest))):
        raise MessageError('cmd_vel has a non-finite value')
    if np.any(rest != 0.0):
        raise MessageError('cmd_vel of a planar base: linear.z, angular.x and angular.y must '
                           'be 0')
    return time_to_sec(msg.header.stamp), v
