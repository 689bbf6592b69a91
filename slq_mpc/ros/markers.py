"""``visualization_msgs/MarkerArray`` builders for RViz and Foxglove, and the
``robot_description`` message (docs/visualisation.md).

Pure functions: no node, no clock. The caller gives the frame id; stamps come from the plan
(its start time) or the goal. Every marker has a fixed namespace and id, so a new one
replaces the last in the viewer; lifetime 0 (kept until replaced), ``frame_locked`` false,
a normalised orientation, colours with alpha 1.

Two arrays, meant for two topics (:data:`PLAN_MARKERS_TOPIC`, :data:`GOAL_MARKERS_TOPIC`):

* :func:`plan_markers`, once per plan: the planned end-effector path (``ee_path``), the base
  footprint at the plan's start (``footprint``) and the end-effector hold point
  (``ee_hold``, deleted when there is none);
* :func:`goal_markers`, once per accepted goal: DELETEALL first (RViz and Foxglove then
  drop every marker of that topic, so the arrows of a longer previous goal path go), then
  one arrow per waypoint (``goal``, ids 0 .. M-1).

``robot`` is anything with ``ee_positions(xs) -> (N, 3)`` and ``footprint_m`` (length,
width [m]; 0: unknown), e.g. :class:`slq_mpc.models.robot.MobileManipulator`
(``slq_mpc.models.if1.if1_robot(params)`` for the IF1 parameters of the nodes).
"""
from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from slq_mpc.core.policy import Policy
from slq_mpc.ros.conversions import MessageError, sec_to_time, yaw_to_quaternion
from slq_mpc.ros.qos import PLAN_QOS

PLAN_MARKERS_TOPIC = 'plan_markers'
GOAL_MARKERS_TOPIC = 'goal_markers'
ROBOT_DESCRIPTION_TOPIC = 'robot_description'
#: markers and the robot description are latched: reliable + transient local, depth 1 (a
#: viewer that starts later gets the newest; RViz's default volatile subscription matches)
MARKER_QOS = PLAN_QOS
ROBOT_DESCRIPTION_QOS = PLAN_QOS

NS_EE_PATH = 'ee_path'
NS_FOOTPRINT = 'footprint'
NS_EE_HOLD = 'ee_hold'
NS_GOAL = 'goal'

#: colours (r, g, b, a)
EE_PATH_RGBA = (1.0, 0.55, 0.0, 1.0)
FOOTPRINT_RGBA = (0.2, 0.5, 1.0, 1.0)
EE_HOLD_RGBA = (0.9, 0.1, 0.9, 1.0)
GOAL_RGBA = (0.1, 0.8, 0.2, 1.0)

LINE_WIDTH_M = 0.02           #: line strips: scale.x
EE_HOLD_DIAMETER_M = 0.08     #: hold-point sphere: scale.x = y = z
GOAL_ARROW_M = (0.5, 0.05, 0.1)   #: arrows: length, shaft and head diameter (scale x, y, z)
#: nodes of the end-effector path (forward kinematics per node is the builders' main cost:
#: about 0.05 ms a node with MobileManipulator.ee_positions)
EE_PATH_MAX_POINTS = 50


def _color(rgba) -> ColorRGBA:
    r, g, b, a = (float(c) for c in rgba)
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _point(p) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _finite(a: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(a, float)
    if not np.all(np.isfinite(a)):
        raise MessageError(f'{what} contains NaN/Inf')
    return a


def _marker(ns: str, kind: int, frame_id: str, t: float, mid: int = 0) -> Marker:
    """An ADD marker with the common fields set: identity pose, lifetime 0, not frame locked."""
    m = Marker()
    m.header.frame_id = frame_id
    m.header.stamp = sec_to_time(max(0.0, float(t)))
    m.ns, m.id, m.type, m.action = ns, int(mid), kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.lifetime = Duration(sec=0, nanosec=0)
    m.frame_locked = False
    return m


def line_strip_marker(ns: str, points: np.ndarray, frame_id: str, t: float, rgba,
                      width_m: float = LINE_WIDTH_M, mid: int = 0) -> Marker:
    """A LINE_STRIP through ``points`` (K >= 2, 3) [m] in ``frame_id``."""
    pts = _finite(points, f'{ns} points').reshape(-1, 3)
    if len(pts) < 2:
        raise MessageError(f'{ns} line strip needs at least 2 points, got {len(pts)}')
    m = _marker(ns, Marker.LINE_STRIP, frame_id, t, mid)
    m.scale.x = float(width_m)
    m.color = _color(rgba)
    m.points = [_point(p) for p in pts]
    return m


def delete_marker(ns: str, frame_id: str, t: float, mid: int = 0) -> Marker:
    """DELETE of marker ``ns``/``mid`` (e.g. the hold point when there is none)."""
    m = _marker(ns, Marker.SPHERE, frame_id, t, mid)
    m.action = Marker.DELETE
    return m


def strided_indices(n: int, max_points: int) -> np.ndarray:
    """At most ``max_points`` evenly strided indices of ``n`` (first and last included)."""
    return np.unique(np.linspace(0, n - 1, min(n, max(2, max_points))).round().astype(int))


def ee_path_marker(policy: Policy, robot, frame_id: str,
                   max_points: int = EE_PATH_MAX_POINTS) -> Marker:
    """The planned end-effector path, ``robot.ee_positions(policy.x_nom)`` (at most
    ``max_points`` nodes), stamped with the plan's start."""
    idx = strided_indices(len(policy.times), max_points)
    return line_strip_marker(NS_EE_PATH, robot.ee_positions(policy.x_nom[idx]), frame_id,
                             policy.t_start, EE_PATH_RGBA)


def footprint_outline(footprint_m, pose) -> np.ndarray | None:
    """The closed outline (5, 3) on the ground (z = 0) of a ``footprint_m`` = (length, width)
    rectangle centred on the base pose (x, y, yaw); None when the footprint is unknown."""
    length, width = (float(v) for v in np.asarray(footprint_m, float).reshape(2))
    if not (length > 0 and width > 0):
        return None
    x, y, yaw = (float(v) for v in _finite(pose, 'footprint pose')[:3])
    hl, hw = 0.5 * length, 0.5 * width
    body = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw], [hl, hw]])
    c, s = math.cos(yaw), math.sin(yaw)
    xy = body @ np.array([[c, s], [-s, c]]) + (x, y)
    return np.column_stack([xy, np.zeros(len(xy))])


def footprint_marker(robot, pose, frame_id: str, t: float, ns: str = NS_FOOTPRINT,
                     rgba=FOOTPRINT_RGBA) -> Marker:
    """The base outline (closed LINE_STRIP on the ground) at base pose (x, y, yaw); a DELETE
    of ``ns`` when the robot has no footprint."""
    outline = footprint_outline(robot.footprint_m, pose)
    if outline is None:
        return delete_marker(ns, frame_id, t)
    return line_strip_marker(ns, outline, frame_id, t, rgba)


def sphere_marker(ns: str, point, frame_id: str, t: float, diameter_m: float, rgba,
                  mid: int = 0) -> Marker:
    """A SPHERE of ``diameter_m`` centred at ``point`` (3,) [m]."""
    m = _marker(ns, Marker.SPHERE, frame_id, t, mid)
    m.pose.position = _point(_finite(point, f'{ns} point').reshape(3))
    m.scale.x = m.scale.y = m.scale.z = float(diameter_m)
    m.color = _color(rgba)
    return m


def ee_hold_marker(point, frame_id: str, t: float,
                   diameter_m: float = EE_HOLD_DIAMETER_M) -> Marker:
    """A SPHERE at the end-effector hold point (3,) [m]; a DELETE when ``point`` is None
    (``ee_mode: free``, or before the first solve after a goal)."""
    if point is None:
        return delete_marker(NS_EE_HOLD, frame_id, t)
    return sphere_marker(NS_EE_HOLD, point, frame_id, t, diameter_m, EE_HOLD_RGBA)


def plan_markers(policy: Policy, robot, frame_id: str, ee_hold=None,
                 max_points: int = EE_PATH_MAX_POINTS) -> MarkerArray:
    """The markers of one plan (publish on :data:`PLAN_MARKERS_TOPIC`): end-effector path,
    base footprint at ``policy.x_nom[0]``, hold point (or its DELETE), all stamped with the
    plan's start."""
    t = policy.t_start
    return MarkerArray(markers=[
        ee_path_marker(policy, robot, frame_id, max_points),
        footprint_marker(robot, policy.x_nom[0, :3], frame_id, t),
        ee_hold_marker(ee_hold, frame_id, t),
    ])


def goal_markers(waypoints, frame_id: str, t: float) -> MarkerArray:
    """A goal (publish on :data:`GOAL_MARKERS_TOPIC`): DELETEALL, then one ARROW per
    waypoint (M, 3) [x, y, yaw] on the ground, ns ``goal``, id = waypoint index, stamped
    ``t`` (the goal's stamp)."""
    wps = _finite(waypoints, 'goal waypoints').reshape(-1, 3)
    clear = _marker(NS_GOAL, Marker.ARROW, frame_id, t)
    clear.action = Marker.DELETEALL
    out = [clear]
    for i, (x, y, yaw) in enumerate(wps):
        m = _marker(NS_GOAL, Marker.ARROW, frame_id, t, i)
        m.pose.position = _point((x, y, 0.0))
        m.pose.orientation = yaw_to_quaternion(float(yaw))
        m.scale.x, m.scale.y, m.scale.z = (float(v) for v in GOAL_ARROW_M)
        m.color = _color(GOAL_RGBA)
        out.append(m)
    return MarkerArray(markers=out)


def robot_description_msg(robot) -> String:
    """``std_msgs/String`` with the robot's URDF text (publish on
    :data:`ROBOT_DESCRIPTION_TOPIC` with :data:`ROBOT_DESCRIPTION_QOS`, once)."""
    text = getattr(robot, 'urdf_text', '')
    if not text:
        raise MessageError(f'robot {getattr(robot, "name", "?")!r} has no URDF text')
    return String(data=text)
