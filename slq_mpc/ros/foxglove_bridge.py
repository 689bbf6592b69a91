"""ROS messages -> Foxglove's well-known messages (``foxglove-sdk``), for the live view.

Optional at run time: without ``foxglove-sdk`` this module imports, and
:func:`require_foxglove` raises :class:`FoxgloveMissing` saying how to install it.

* poses and paths: ``foxglove.PoseInFrame``, ``foxglove.PosesInFrame``,
  ``foxglove.FrameTransform`` (of a ``nav_msgs/Odometry``, ``nav_msgs/Path`` or points);
* markers: a ``visualization_msgs/MarkerArray`` (:mod:`slq_mpc.ros.markers`) as one
  ``foxglove.SceneUpdate``: entity id ``<ns>/<id>``, LINE_STRIP -> line strip, ARROW ->
  arrow, SPHERE -> sphere, DELETE -> deletion of that id, DELETEALL -> deletion of all.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Pose
from visualization_msgs.msg import Marker, MarkerArray

from slq_mpc.errors import SlqError
from slq_mpc.ros.conversions import time_to_sec, yaw_to_quaternion

try:
    import foxglove
    from foxglove import channels as fc
    from foxglove import messages as fm
except ImportError:           # optional: see require_foxglove
    foxglove = fc = fm = None

INSTALL_HINT = ('the live view needs the foxglove-sdk package: pip install foxglove-sdk '
                "(or pip install 'slq_mpc[viz]')")

#: ROS ARROW marker: shaft and head share scale.x as 0.77 : 0.23 (RViz's proportions)
ARROW_HEAD_FRACTION = 0.23


class FoxgloveMissing(SlqError, ImportError):
    """``foxglove-sdk`` is not installed."""


def require_foxglove():
    """The ``foxglove`` module; :class:`FoxgloveMissing` with the install command if absent."""
    if foxglove is None:
        raise FoxgloveMissing(INSTALL_HINT)
    return foxglove


def timestamp(t: float):
    """``foxglove.Timestamp`` of ``t`` [s] (>= 0, nanoseconds rounded)."""
    ns = int(round(max(0.0, float(t)) * 1e9))
    return fm.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def _vec(v) -> 'fm.Vector3':
    return fm.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _quat(q) -> 'fm.Quaternion':
    return fm.Quaternion(x=float(q.x), y=float(q.y), z=float(q.z), w=float(q.w))


def fox_pose(pose: Pose) -> 'fm.Pose':
    """``geometry_msgs/Pose`` -> ``foxglove.Pose``."""
    p = pose.position
    return fm.Pose(position=_vec((p.x, p.y, p.z)), orientation=_quat(pose.orientation))


def point_pose(p) -> 'fm.Pose':
    """A position (3,) [m] with the identity orientation."""
    return fm.Pose(position=_vec(p), orientation=fm.Quaternion(w=1.0))


def pose_in_frame(t: float, frame_id: str, pose: Pose) -> 'fm.PoseInFrame':
    """One pose at ``t`` [s] in ``frame_id``."""
    return fm.PoseInFrame(timestamp=timestamp(t), frame_id=frame_id, pose=fox_pose(pose))


def odometry_pose(msg) -> 'fm.PoseInFrame':
    """``nav_msgs/Odometry`` -> its pose, stamp and frame."""
    return pose_in_frame(time_to_sec(msg.header.stamp), msg.header.frame_id, msg.pose.pose)


def odometry_transform(msg, child_frame_id: str | None = None) -> 'fm.FrameTransform':
    """``nav_msgs/Odometry`` -> ``foxglove.FrameTransform`` header frame -> child frame
    (``child_frame_id`` or the message's)."""
    p = msg.pose.pose.position
    return fm.FrameTransform(
        timestamp=timestamp(time_to_sec(msg.header.stamp)),
        parent_frame_id=msg.header.frame_id,
        child_frame_id=child_frame_id or msg.child_frame_id,
        translation=_vec((p.x, p.y, p.z)), rotation=_quat(msg.pose.pose.orientation))


def path_poses(msg) -> 'fm.PosesInFrame':
    """``nav_msgs/Path`` -> ``foxglove.PosesInFrame`` (the path's stamp and frame)."""
    return fm.PosesInFrame(timestamp=timestamp(time_to_sec(msg.header.stamp)),
                           frame_id=msg.header.frame_id,
                           poses=[fox_pose(ps.pose) for ps in msg.poses])


def points_poses(t: float, frame_id: str, points) -> 'fm.PosesInFrame':
    """Positions (K, 3) [m] as ``foxglove.PosesInFrame`` (identity orientations)."""
    pts = np.asarray(points, float).reshape(-1, 3)
    return fm.PosesInFrame(timestamp=timestamp(t), frame_id=frame_id,
                           poses=[point_pose(p) for p in pts])


def waypoint_poses(t: float, frame_id: str, waypoints) -> 'fm.PosesInFrame':
    """Planar waypoints (M, 3) [x, y, yaw] on the ground as ``foxglove.PosesInFrame``."""
    poses = [fm.Pose(position=_vec((x, y, 0.0)), orientation=_quat(yaw_to_quaternion(yaw)))
             for x, y, yaw in np.asarray(waypoints, float).reshape(-1, 3)]
    return fm.PosesInFrame(timestamp=timestamp(t), frame_id=frame_id, poses=poses)


def _color(c) -> 'fm.Color':
    return fm.Color(r=float(c.r), g=float(c.g), b=float(c.b), a=float(c.a))


def _primitives(m: Marker) -> dict:
    """The SceneEntity primitive lists of one ADD marker (unsupported types: none)."""
    color, pose = _color(m.color), fox_pose(m.pose)
    if m.type == Marker.LINE_STRIP:
        pts = [fm.Point3(x=float(p.x), y=float(p.y), z=float(p.z)) for p in m.points]
        return {'lines': [fm.LinePrimitive(
            type=fm.LinePrimitiveLineType.LineStrip, pose=pose, thickness=float(m.scale.x),
            scale_invariant=False, points=pts, color=color)]}
    if m.type == Marker.ARROW:
        head = ARROW_HEAD_FRACTION * float(m.scale.x)
        return {'arrows': [fm.ArrowPrimitive(
            pose=pose, shaft_length=float(m.scale.x) - head, shaft_diameter=float(m.scale.y),
            head_length=head, head_diameter=float(m.scale.z), color=color)]}
    if m.type == Marker.SPHERE:
        return {'spheres': [fm.SpherePrimitive(
            pose=pose, size=_vec((m.scale.x, m.scale.y, m.scale.z)), color=color)]}
    return {}


def _lifetime(m: Marker):
    ns = int(m.lifetime.sec) * 1_000_000_000 + int(m.lifetime.nanosec)
    return fm.Duration(ns // 1_000_000_000, ns % 1_000_000_000)


def scene_update(markers: MarkerArray) -> 'fm.SceneUpdate':
    """A MarkerArray as one ``foxglove.SceneUpdate`` (see the module doc); markers of other
    types than LINE_STRIP, ARROW and SPHERE are skipped."""
    entities, deletions = [], []
    for m in markers.markers:
        t = timestamp(time_to_sec(m.header.stamp))
        if m.action == Marker.DELETEALL:
            deletions.append(fm.SceneEntityDeletion(
                timestamp=t, type=fm.SceneEntityDeletionType.All))
            entities.clear()
            continue
        eid = f'{m.ns}/{m.id}'
        if m.action == Marker.DELETE:
            deletions.append(fm.SceneEntityDeletion(
                timestamp=t, type=fm.SceneEntityDeletionType.MatchingId, id=eid))
            continue
        prims = _primitives(m)
        if prims:
            entities.append(fm.SceneEntity(timestamp=t, frame_id=m.header.frame_id, id=eid,
                                           lifetime=_lifetime(m),
                                           frame_locked=bool(m.frame_locked), **prims))
    return fm.SceneUpdate(deletions=deletions, entities=entities)
