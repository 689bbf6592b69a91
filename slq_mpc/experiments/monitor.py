"""An observer of the running system (demo, soak, benchmarks): ground truth, the end
effector, planned paths and diagnostics; it also sends the goals.

It runs in its own rclpy context and never subscribes to /clock: "now" is the newest
ground-truth stamp (sim time), which spares it the /clock callbacks on a machine the nodes
already share.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray

from slq_mpc.ros import conversions as cv
from slq_mpc.ros.observer import GraphObserver
from slq_mpc.ros.qos import GOAL_QOS, PLAN_QOS


@dataclass
class SystemLog:
    """What the monitor collected (sim times in s, wall times from time.monotonic)."""

    truth_t: list = field(default_factory=list)
    truth_pose: list = field(default_factory=list)     # (x, y, yaw)
    truth_wall: list = field(default_factory=list)
    ee_t: list = field(default_factory=list)
    ee: list = field(default_factory=list)
    path_wall: list = field(default_factory=list)      # wall receive times of plans
    paths: list = field(default_factory=list)          # (sim t, (K, 2) xy), every Nth path
    iterations: list = field(default_factory=list)     # planner LQ iterations per report
    diagnostics: dict = field(default_factory=dict)    # node name -> last key/values
    status: dict = field(default_factory=dict)         # node name -> last status message
    reports: dict = field(default_factory=dict)        # node name -> [(sim t, key/values)]


def _node_key(status_name: str) -> str:
    """'/robot1/controller' -> 'controller' (the node's own name)."""
    return status_name.rstrip('/').split('/')[-1]


class SystemMonitor:
    """Subscribes to a robot's ``ground_truth/*``, ``planned_path`` and ``/diagnostics`` in
    ``namespace``; publishes ``goal_pose`` / ``goal_path``. Use as a context manager."""

    def __init__(self, domain_id: int, namespace: str = '', plot_every_path: int = 10,
                 ee: bool = True, paths: bool = True, name: str = 'slq_mpc_monitor'):
        self.log = SystemLog()
        self._plot_every = max(1, plot_every_path)
        # Ctrl-C raises KeyboardInterrupt in the caller (which stops the children)
        self._graph = GraphObserver(name, domain_id, namespace)
        self.ctx, self.node, self.executor = (self._graph.ctx, self._graph.node,
                                              self._graph.executor)
        n = self.node
        n.create_subscription(Odometry, 'ground_truth/odom', self._on_truth, 50)
        if ee:
            n.create_subscription(PointStamped, 'ground_truth/ee_point', self._on_ee, 50)
        # the plans' arrival times give the replanning rate the robot side sees (raw: no
        # message is built); the planned path, at the planner's path rate, the plots
        n.create_subscription(Float64MultiArray, 'plan', self._on_plan, PLAN_QOS, raw=True)
        if paths:
            n.create_subscription(PathMsg, 'planned_path', self._on_path, 10, raw=True)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50)
        self._goal_pose = n.create_publisher(PoseStamped, 'goal_pose', GOAL_QOS)
        self._goal_path = n.create_publisher(PathMsg, 'goal_path', GOAL_QOS)
        self._now = 0.0
        self._n_paths = 0

    def __enter__(self) -> 'SystemMonitor':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._graph.close()

    # ------------------------------------------------------------------ time and spin
    def now(self) -> float:
        """Sim time [s]: the newest ground-truth stamp seen."""
        return self._now

    def spin(self, duration_s: float) -> None:
        """Process messages for ``duration_s`` of wall time."""
        self._graph.spin(duration_s)

    def _stamp(self, m) -> float:
        self._now = max(self._now, cv.time_to_sec(m.header.stamp))
        return self._now

    # ------------------------------------------------------------------ callbacks
    def _on_truth(self, m: Odometry) -> None:
        log = self.log
        log.truth_t.append(self._stamp(m))
        log.truth_wall.append(time.monotonic())
        log.truth_pose.append((m.pose.pose.position.x, m.pose.pose.position.y,
                               cv.quaternion_to_yaw(m.pose.pose.orientation)))

    def _on_ee(self, m: PointStamped) -> None:
        self.log.ee_t.append(self._stamp(m))
        self.log.ee.append((m.point.x, m.point.y, m.point.z))

    def _on_plan(self, data: bytes) -> None:
        self.log.path_wall.append(time.monotonic())

    def _on_path(self, data: bytes) -> None:
        # raw: only every Nth path is deserialised (for the overhead plot)
        log = self.log
        self._n_paths += 1
        if self._n_paths % self._plot_every == 1 or self._plot_every == 1:
            m = deserialize_message(data, PathMsg)
            xy = np.array([(p.pose.position.x, p.pose.position.y) for p in m.poses])
            log.paths.append((self._now, xy))

    def _on_diag(self, m: DiagnosticArray) -> None:
        log = self.log
        for st in m.status:
            key = _node_key(st.name)
            kv = {v.key: v.value for v in st.values}
            log.status[key] = st.message
            if not kv:
                continue
            log.diagnostics[key] = kv
            log.reports.setdefault(key, []).append((self._now, kv))
            if key == 'planner' and 'lq_iterations' in kv:
                log.iterations.append(float(kv['lq_iterations']))

    # ------------------------------------------------------------------ goals and graph
    def send_goal(self, waypoints: np.ndarray, frame: str = 'map',
                  stamp: float | None = None) -> float:
        """``goal_pose`` for one waypoint (x, y, yaw), ``goal_path`` for several, stamped
        ``stamp`` (default: now; in lockstep the planner takes a goal from its stamp on);
        returns the stamp."""
        t = self._now if stamp is None else float(stamp)
        wps = np.asarray(waypoints, float).reshape(-1, 3)
        if len(wps) == 1:
            self._goal_pose.publish(cv.goal_pose_to_msg(t, frame, *map(float, wps[0])))
        else:
            self._goal_path.publish(cv.goal_path_to_msg(t, frame, wps))
        return t

    def call_service(self, srv_type, name: str, request, timeout_s: float = 10.0):
        """Call service ``name`` (relative to the namespace) and spin until it answers; the
        response, or None when it is not there or does not answer within ``timeout_s``."""
        client = self.node.create_client(srv_type, name)
        try:
            end = time.monotonic() + timeout_s
            while not client.service_is_ready():
                if time.monotonic() > end:
                    return None
                self.spin(0.05)
            future = client.call_async(request)
            while not future.done() and time.monotonic() < end:
                self.spin(0.02)
            return future.result() if future.done() else None
        finally:
            self.node.destroy_client(client)

    def activate_controller(self, node: str = 'controller', timeout_s: float = 10.0) -> None:
        """Configure and activate the lifecycle controller ``node`` (its standard
        ``change_state`` service); :class:`RuntimeError` when a transition fails."""
        for tid, label in ((Transition.TRANSITION_CONFIGURE, 'configure'),
                           (Transition.TRANSITION_ACTIVATE, 'activate')):
            res = self.call_service(ChangeState, f'{node}/change_state',
                                    ChangeState.Request(transition=Transition(id=tid)),
                                    timeout_s)
            if res is None or not res.success:
                raise RuntimeError(f'could not {label} the {node} (lifecycle change_state '
                                   f'{"did not answer" if res is None else "refused"})')

    def goal_listeners(self) -> int:
        """Subscribers of ``goal_pose`` (the planner, and a recorder if one runs)."""
        return self._goal_pose.get_subscription_count()

    def count_subscribers(self, topic: str) -> int:
        return self.node.count_subscribers(self.node.resolve_topic_name(topic))

    def count_publishers(self, topic: str) -> int:
        return self.node.count_publishers(self.node.resolve_topic_name(topic))


def wait_ready(mon: SystemMonitor, kids, checks, timeout_s: float, settle_s: float,
               label: str = 'waiting', report_every_s: float = 5.0) -> None:
    """Spin ``mon`` until every value of ``checks()`` ({what: bool}) is true, then
    ``settle_s`` [s] more; meanwhile print ``<label>: what value, ...`` every
    ``report_every_s`` [s]. RuntimeError if a node of ``kids`` (:class:`NodeProcesses
    <slq_mpc.experiments.launcher.NodeProcesses>`) exits or after ``timeout_s`` [s]."""
    t_end, last = time.monotonic() + timeout_s, 0.0
    while time.monotonic() < t_end:
        mon.spin(0.05)
        dead = kids.dead()
        if dead:
            raise RuntimeError(f'{dead[0]} exited during start-up:\n{kids.log_tail(dead[0])}')
        state = checks()
        if all(state.values()):
            mon.spin(settle_s)
            return
        if time.monotonic() - last > report_every_s:
            print(f'  {label}: ' + ', '.join(f'{k} {v}' for k, v in state.items()), flush=True)
            last = time.monotonic()
    raise RuntimeError(f'nodes not ready after {timeout_s:.0f} s; logs in {kids.run_dir}')
