"""``slq-mpc live-view``: the running system in the Foxglove app, without a ROS install.

``slq-mpc live-view [--namespace NS] [--port 8765] [--frame map] [--robot if1]``

Joins the ROS graph like the demo's monitor (its own rclpy context, no /clock: "now" is the
newest ground-truth stamp) and serves what it sees over the Foxglove WebSocket protocol
(``foxglove-sdk``) on 127.0.0.1: open ``ws://127.0.0.1:PORT`` in the Foxglove app
("Open connection", "Foxglove WebSocket"). Channels and schemas: :data:`CHANNELS`,
docs/visualisation.md. One live view shows one robot: ``--namespace /robot1`` (topics
relative to it; /diagnostics filtered to its planner).
"""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from slq_mpc.env import apply_ros_env_defaults
from slq_mpc.errors import ConfigError, SlqError
from slq_mpc.experiments import live_metrics as lm
from slq_mpc.experiments.live_layout import write_layout
from slq_mpc.models.robot import load_robot
from slq_mpc.ros import conversions as cv
from slq_mpc.ros import foxglove_bridge as fb
from slq_mpc.ros import markers as mk
from slq_mpc.ros.observer import GraphObserver
from slq_mpc.ros.plan_message import plan_from_msg
from slq_mpc.ros.qos import GOAL_QOS, PLAN_QOS, SENSOR_QOS

HOST = '127.0.0.1'
DEFAULT_PORT = 8765

_NUM = {'type': ['number', 'null']}
_SERIES = {
    'tracking': ('t', 'base_to_goal_m', 'heading_to_goal_rad', 'base_to_plan_m',
                 'estimate_error_m'),
    'ee_deviation': ('t', 'deviation_mm', 'dx_mm', 'dy_mm', 'dz_mm'),
    'replanning': ('t', 'path_rate_hz', 'planner_rate_hz', 'solve_time_ms',
                   'lq_iterations', 'seq', 'paths'),
}
#: Foxglove channel (relative to the namespace) -> schema: Foxglove's well-known schemas
#: (protobuf), and JSON for the plotted series (``t``: sim time [s])
CHANNELS = {
    'tf': 'foxglove.FrameTransforms',
    'ground_truth/pose': 'foxglove.PoseInFrame',
    'base_estimate/pose': 'foxglove.PoseInFrame',
    'planned_path': 'foxglove.PosesInFrame',
    'planned_ee_path': 'foxglove.PosesInFrame',
    'goal': 'foxglove.PosesInFrame',
    'plan_markers': 'foxglove.SceneUpdate',
    'goal_markers': 'foxglove.SceneUpdate',
    'robot': 'foxglove.SceneUpdate',
    **{f'plots/{k}': 'JSON' for k in _SERIES},
}
ESTIMATE_FRAME = 'base_estimate'   #: child frame of the controller's estimate in ``tf``
NS_TRUTH_FOOTPRINT, NS_EE_POINT = 'truth_footprint', 'ee_point'
EE_POINT_RGBA = (1.0, 1.0, 1.0, 1.0)


def json_schema(title: str, keys) -> dict:
    """A JSON schema of a flat object of numbers (the Plot panel's message paths)."""
    return {'title': title, 'type': 'object', 'properties': {k: _NUM for k in keys}}


class Channels:
    """The Foxglove channels of one live view, in Foxglove context ``ctx``, topics
    ``<prefix>/<name>``."""

    def __init__(self, ctx, prefix: str):
        fg, fc = fb.require_foxglove(), fb.fc
        kinds = {'foxglove.FrameTransforms': fc.FrameTransformsChannel,
                 'foxglove.PoseInFrame': fc.PoseInFrameChannel,
                 'foxglove.PosesInFrame': fc.PosesInFrameChannel,
                 'foxglove.SceneUpdate': fc.SceneUpdateChannel}
        self.by_name = {}
        for name, schema in CHANNELS.items():
            topic = f'{prefix}/{name}'
            if schema == 'JSON':
                key = name.split('/')[-1]
                self.by_name[name] = fg.Channel(topic, schema=json_schema(key, _SERIES[key]),
                                                context=ctx)
            else:
                self.by_name[name] = kinds[schema](topic, context=ctx)

    def log(self, name: str, msg, t: float) -> None:
        """Log ``msg`` on channel ``name`` with log time ``t`` [s] (sim time)."""
        self.by_name[name].log(msg, log_time=int(round(max(0.0, t) * 1e9)))


@dataclass
class ViewState:
    """What the live view knows (sim times [s])."""

    now: float = 0.0
    truth: tuple | None = None          #: (x, y, yaw) ground truth
    estimate: tuple | None = None       #: (x, y, yaw) controller's estimate
    goal: cv.Goal | None = None
    ee_hold: np.ndarray | None = None   #: the planner's hold point (from the first plan)
    hold_after: float | None = None     #: set by a goal: the hold point is still to find
    path_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    path_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    planner: dict = field(default_factory=dict)   #: the planner's last diagnostics values


class LiveView:
    """A Foxglove WebSocket server on 127.0.0.1:``port`` (0: any free port) showing robot
    ``namespace`` of the graph on ``domain_id``; :meth:`spin`, then :meth:`close`."""

    def __init__(self, namespace: str = '', port: int = DEFAULT_PORT, frame_id: str = 'map',
                 robot='if1', domain_id: int | None = None, rate_hz: float = 20.0,
                 plan_rate_hz: float = 5.0):
        fg = fb.require_foxglove()
        if not (rate_hz > 0 and plan_rate_hz > 0):
            raise ConfigError(f'rates must be > 0, got {rate_hz} and {plan_rate_hz} Hz')
        self.namespace = '/' + namespace.strip('/') if namespace.strip('/') else ''
        self.frame_id = frame_id
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        self.state = ViewState()
        self.paths = lm.RateMeter(1.0)
        self._throttles = {k: lm.Throttle(rate_hz) for k in ('truth', 'estimate', 'ee')}
        self._latest = {'planned_path': None, 'plan': None}
        self.fox_ctx = fg.Context()
        self.channels = Channels(self.fox_ctx, self.namespace)
        try:
            self.server = fg.start_server(name=f'slq_mpc {self.namespace or "/"}', host=HOST,
                                          port=int(port), context=self.fox_ctx,
                                          capabilities=[fg.Capability.Time])
        except RuntimeError as exc:       # e.g. the port is taken
            raise ConfigError(f'cannot serve on {HOST}:{port}: {exc}') from None
        self.graph = GraphObserver('slq_mpc_live_view', domain_id, self.namespace)
        self.node = self.graph.node
        self._subscribe(plan_rate_hz)

    @property
    def port(self) -> int:
        return int(self.server.port)

    def _subscribe(self, plan_rate_hz: float) -> None:
        n = self.node
        n.create_subscription(Odometry, 'ground_truth/odom', self._on_truth, SENSOR_QOS)
        n.create_subscription(Odometry, 'base_estimate', self._on_estimate, SENSOR_QOS)
        n.create_subscription(PointStamped, 'ground_truth/ee_point', self._on_ee, SENSOR_QOS)
        n.create_subscription(PathMsg, 'planned_path', self._on_path, 10, raw=True)
        n.create_subscription(Float64MultiArray, 'plan', self._on_plan, PLAN_QOS, raw=True)
        n.create_subscription(PoseStamped, 'goal_pose', self._on_goal_pose, GOAL_QOS)
        n.create_subscription(PathMsg, 'goal_path', self._on_goal_path, GOAL_QOS)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        n.create_timer(1.0 / plan_rate_hz, self._tick)

    def close(self) -> None:
        """Leave the graph and stop the server (``contextlib.closing(LiveView(...))``)."""
        self.graph.close()
        self.server.stop()

    def spin(self, duration_s: float | None = None, stop=None) -> None:
        """Process messages for ``duration_s`` of wall time (None: until ``stop`` is set
        or KeyboardInterrupt)."""
        end = None if duration_s is None else time.monotonic() + duration_s
        while self.graph.ok() and (end is None or time.monotonic() < end):
            if stop is not None and stop.is_set():
                return
            self.graph.spin(0.05)

    # ------------------------------------------------------------------ logging, time
    def _log(self, name: str, msg) -> None:
        self.channels.log(name, msg, self.state.now)

    def _stamp(self, header) -> float:
        t = cv.time_to_sec(header.stamp)
        self.state.now = max(self.state.now, t)
        return t

    def _warn(self, text: str) -> None:
        self.node.get_logger().warning(text, throttle_duration_sec=5.0)

    # ------------------------------------------------------------------ callbacks
    def _odometry(self, m: Odometry, what: str) -> cv.BasePose | None:
        try:
            return cv.odometry_from_msg(m)
        except cv.MessageError as exc:
            self._warn(f'{what}: {exc}')
            return None

    def _on_truth(self, m: Odometry) -> None:
        pose = self._odometry(m, 'ground truth')
        if pose is None:
            return
        t = self._stamp(m.header)
        st = self.state
        st.truth = (pose.x, pose.y, pose.yaw)
        if not self._throttles['truth'].ready(t):
            return
        goal = None if st.goal is None else st.goal.waypoints[-1]
        self._log('ground_truth/pose', fb.odometry_pose(m))
        self._log('tf', fb.fm.FrameTransforms(transforms=[fb.odometry_transform(m)]))
        self._log('robot', fb.scene_update(MarkerArray(markers=[mk.footprint_marker(
            self.robot, st.truth, pose.frame_id, t, NS_TRUTH_FOOTPRINT)])))
        self._log('plots/tracking', lm.tracking_errors(t, st.truth, goal, st.path_t,
                                                       st.path_xy, st.estimate))

    def _on_estimate(self, m: Odometry) -> None:
        pose = self._odometry(m, 'base estimate')
        if pose is None:
            return
        self.state.estimate = (pose.x, pose.y, pose.yaw)
        if not self._throttles['estimate'].ready(pose.t):
            return
        self._log('base_estimate/pose', fb.odometry_pose(m))
        self._log('tf', fb.fm.FrameTransforms(
            transforms=[fb.odometry_transform(m, ESTIMATE_FRAME)]))

    def _on_ee(self, m: PointStamped) -> None:
        t = self._stamp(m.header)
        if not self._throttles['ee'].ready(t):
            return
        p = np.array([m.point.x, m.point.y, m.point.z])
        sphere = mk.sphere_marker(NS_EE_POINT, p, m.header.frame_id, t,
                                  0.5 * mk.EE_HOLD_DIAMETER_M, EE_POINT_RGBA)
        self._log('robot', fb.scene_update(MarkerArray(markers=[sphere])))
        if self.state.ee_hold is not None:
            self._log('plots/ee_deviation', lm.ee_deviation(t, p, self.state.ee_hold))

    def _on_path(self, data: bytes) -> None:
        # raw: every arrival counts for the replanning rate; decoded at plan_rate_hz (_tick)
        self.paths.add(time.monotonic())
        self._latest['planned_path'] = data

    def _on_plan(self, data: bytes) -> None:
        self._latest['plan'] = data
        if self.state.hold_after is not None:
            self._show_plan()            # the hold point comes from the first plan of a goal

    def _on_goal_pose(self, m: PoseStamped) -> None:
        self._on_goal(m, cv.goal_pose_from_msg)

    def _on_goal_path(self, m: PathMsg) -> None:
        self._on_goal(m, cv.goal_path_from_msg)

    def _on_goal(self, m, decode) -> None:
        try:
            goal = decode(m)
        except cv.MessageError as exc:
            self._warn(f'goal: {exc}')
            return
        st = self.state
        st.goal, st.ee_hold, st.hold_after = goal, None, goal.t
        self._log('goal', fb.waypoint_poses(goal.t, goal.frame_id, goal.waypoints))
        self._log('goal_markers', fb.scene_update(
            mk.goal_markers(goal.waypoints, goal.frame_id, goal.t)))

    def _on_diag(self, m: DiagnosticArray) -> None:
        want = f'{self.namespace}/planner'
        for s in m.status:
            if s.name.rstrip('/') == want:
                self.state.planner = {v.key: v.value for v in s.values}

    # ------------------------------------------------------------------ throttled work
    def _tick(self) -> None:
        self.server.broadcast_time(int(round(self.state.now * 1e9)))
        self._show_path()
        self._show_plan()
        kv = self.state.planner
        self._log('plots/replanning', {
            't': self.state.now, 'path_rate_hz': self.paths.rate(time.monotonic()),
            'planner_rate_hz': lm.number(kv.get('replan_rate_hz')),
            'solve_time_ms': lm.number(kv.get('solve_time_ms')),
            'lq_iterations': lm.number(kv.get('lq_iterations')),
            'seq': lm.number(kv.get('seq')), 'paths': self.paths.total})

    def _show_path(self) -> None:
        data, self._latest['planned_path'] = self._latest['planned_path'], None
        if data is None:
            return
        m = deserialize_message(data, PathMsg)
        st = self.state
        st.path_t = np.array([cv.time_to_sec(p.header.stamp) for p in m.poses])
        st.path_xy = np.array([(p.pose.position.x, p.pose.position.y) for p in m.poses])
        st.path_xy = st.path_xy.reshape(-1, 2)
        self._log('planned_path', fb.path_poses(m))

    def _show_plan(self) -> None:
        data, self._latest['plan'] = self._latest['plan'], None
        if data is None:
            return
        st = self.state
        try:
            policy = plan_from_msg(deserialize_message(data, Float64MultiArray)).policy
            if st.hold_after is not None and policy.t_start >= st.hold_after - 1e-6:
                st.ee_hold = self.robot.ee_positions(policy.x_nom[:1])[0]
                st.hold_after = None
            arr = mk.plan_markers(policy, self.robot, self.frame_id, st.ee_hold)
        except SlqError as exc:
            self._warn(f'plan not shown: {exc}')
            return
        self._log('plan_markers', fb.scene_update(arr))
        ee = [(p.x, p.y, p.z) for p in arr.markers[0].points]    # the ee_path marker's
        self._log('planned_ee_path', fb.points_poses(policy.t_start, self.frame_id, ee))


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='slq-mpc live-view', description=__doc__.split('\n')[0])
    ap.add_argument('--namespace', default='', help='the robot\'s namespace, e.g. /robot1')
    ap.add_argument('--port', type=int, default=DEFAULT_PORT,
                    help=f'WebSocket port on {HOST} (0: any free port)')
    ap.add_argument('--frame', default='map', help='frame id of the plan markers')
    ap.add_argument('--robot', default='if1', help='robot name or YAML (end-effector path)')
    ap.add_argument('--rate', type=float, default=20.0,
                    help='poses and plotted errors per second (sim time)')
    ap.add_argument('--plan-rate', type=float, default=5.0,
                    help='plans and planned paths decoded per second (wall time)')
    ap.add_argument('--domain-id', type=int,
                    default=int(os.environ.get('ROS_DOMAIN_ID', '0') or 0))
    ap.add_argument('--duration', type=float, default=None,
                    help='stop after this many seconds (default: Ctrl-C)')
    ap.add_argument('--layout', type=Path, default=None, metavar='FILE',
                    help='also write a Foxglove layout of these channels to FILE (import it '
                    'in the app: Layouts, Import from file)')
    return ap


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    try:
        fb.require_foxglove()
        if not 0 <= args.port <= 65535:
            raise ConfigError(f'--port must be in [0, 65535], got {args.port}')
        apply_ros_env_defaults()
        view = LiveView(args.namespace, args.port, args.frame, args.robot, args.domain_id,
                        args.rate, args.plan_rate)
    except SlqError as exc:
        print(f'slq-mpc live-view: {exc}', file=sys.stderr)
        return 2
    with contextlib.closing(view):
        print(f'live view of {view.namespace or "/"} (ROS domain {args.domain_id}): open '
              f'ws://{HOST}:{view.port} in the Foxglove app', flush=True)
        if args.layout is not None:
            print(f'Foxglove layout: {write_layout(args.layout, view.namespace, args.frame)}',
                  flush=True)
        try:
            view.spin(args.duration)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
