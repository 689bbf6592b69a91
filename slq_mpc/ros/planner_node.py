"""Outer-loop planner node: base estimate + joint states + goal -> Constrained SLQ plans.

Node ``planner``; parameters: :class:`PlannerNodeSettings` (``slq-mpc planner --help``,
docs/parameters.md); the planning logic is :class:`slq_mpc.mpc.planning.Planner` for the
``robot`` parameter's robot. Topic names are relative: ``-r __ns:=/robot1`` moves them.

Subscriptions:
  ``base_estimate`` (nav_msgs/Odometry, sensor-data QoS): base pose, world frame; the
  controller's filtered estimate (measurements -> estimate -> planner), so that the plan
  starts where the controller believes the robot is (remap it to ``pose`` for raw poses)
  ``joint_states`` (sensor_msgs/JointState, sensor-data QoS), by the robot's joint names
  ``goal_pose`` (geometry_msgs/PoseStamped, volatile reliable)
  ``goal_path`` (nav_msgs/Path, volatile reliable)
  Goals and estimates in another frame than ``map_frame`` are rejected with the reason (the
  planner has no transform to relate them: REP-105 goals are in map).
  ``robot_identity`` (std_msgs/String): the peers' robots (:mod:`slq_mpc.ros.robot_identity`;
  a different robot: no plans)
Publishers:
  ``plan`` (std_msgs/Float64MultiArray, reliable + transient local, depth 1): the plan,
  layout in docs/ros_interface.md
  ``planned_path`` (nav_msgs/Path): nominal base path
  ``plan_markers`` (visualization_msgs/MarkerArray, latched): planned end-effector path,
  base footprint, end-effector hold point, at most ``markers_rate_hz``
  ``goal_markers`` (visualization_msgs/MarkerArray, latched): one arrow per goal waypoint
  ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): solve statistics at
  ``diagnostics_rate_hz``

The solves run on a worker thread, back to back but at most ``replan_rate_hz``
(wall-clock rate limit); plans are stamped with the node clock (``use_sim_time``
aware). A state older than ``state_timeout_s`` (node clock, at receipt) stops replanning.
"""
from __future__ import annotations

import collections
import math
import sys
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header
from visualization_msgs.msg import MarkerArray

from slq_mpc.models.if1 import if1_robot
from slq_mpc.mpc.gates import ClockWatch, InputGate
from slq_mpc.mpc.planning import GoalError, Planner, robot_defaults
from slq_mpc.ros import conversions as cv
from slq_mpc.ros import markers as mk
from slq_mpc.ros.node_main import node_main
from slq_mpc.ros.params import (current_values, declare_robot, declare_settings,
                                settings_validator)
from slq_mpc.ros import lockstep as ls
from slq_mpc.ros.plan_message import plan_to_msg
from slq_mpc.ros.planner_lockstep import PlannerLockstep
from slq_mpc.ros.planner_settings import PlannerNodeSettings
from slq_mpc.ros.polled_topic import PolledTopic, input_node
from slq_mpc.ros.reject_log import RejectLog, gate_passed
from slq_mpc.ros.robot_identity import RobotIdentity
from slq_mpc.ros.qos import GOAL_QOS, PLAN_QOS, SENSOR_QOS
from slq_mpc.settings import from_flat

__all__ = ['PlannerNode', 'PlannerNodeSettings', 'main']

NODE_NAME = 'planner'
GIL_SWITCH_INTERVAL_S = 5e-4   #: sys.setswitchinterval of the planner process [s]


class PlannerNode(PlannerLockstep, Node):
    """Runs :class:`slq_mpc.mpc.planning.Planner` on a worker thread."""

    def __init__(self, start_worker: bool = True, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.robot = declare_robot(self, PlannerNodeSettings)
        self.cfg: PlannerNodeSettings = declare_settings(self, PlannerNodeSettings,
                                                         robot_defaults(self.robot))
        cfg = self.cfg
        self.joint_names = list(self.robot.joint_names)
        self.planner = Planner(self.robot, cfg.planner)
        self.add_on_set_parameters_callback(settings_validator(
            PlannerNodeSettings, lambda: current_values(self, PlannerNodeSettings),
            lambda settings: settings.planner.check_sizes(self.robot)))
        self.add_post_set_parameters_callback(self._on_params_set)

        self._lock = threading.Lock()
        self._pose = None            # (t, BasePose)
        self._q = None               # (t received, (n,) positions, stamp)
        self._goal = None            # (t, Goal) not yet handed to the planner
        self._settings_dirty = False
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.seq = 0
        self.stats = {}
        self._solve_ends = collections.deque(maxlen=200)
        self._pose_gate = InputGate(cfg.gates)
        self._js_gate = InputGate(cfg.gates)
        self._clock_watch = ClockWatch()
        self._time_reset = False     # set on a backwards clock jump; the worker resets
        self.rejected_inputs = 0
        self.rejected_goals = 0
        self._reject_log = RejectLog(self.get_logger())
        self.rejected_solves = 0
        self.overruns = 0

        self._make_interfaces()
        self._diag_timer = self.create_timer(1.0 / cfg.diagnostics_rate_hz,
                                             self._publish_diagnostics)
        self._worker = threading.Thread(target=self._run, name='slq_planner', daemon=True)
        if start_worker:
            self._worker.start()
        self.get_logger().info(f'robot {self.robot.name!r} from {self.robot.source} '
                               f'({self.robot.base.kind} base, {self.robot.n_arm} joints)')
        self.get_logger().info(
            f'planner ready: horizon {cfg.planner.horizon_s} s, ee_mode '
            f'{cfg.planner.ee_mode}, up to {cfg.replan_rate_hz} Hz, plan on '
            f'{self.resolve_topic_name("plan")}')

    def _make_interfaces(self) -> None:
        """Publishers and subscriptions (topic names relative)."""
        cfg = self.cfg
        self.plan_pub = self.create_publisher(Float64MultiArray, 'plan', PLAN_QOS)
        self.path_pub = self.create_publisher(Path, 'planned_path', PLAN_QOS)
        self.plan_markers_pub = self.create_publisher(MarkerArray, mk.PLAN_MARKERS_TOPIC,
                                                      mk.MARKER_QOS)
        self.goal_markers_pub = self.create_publisher(MarkerArray, mk.GOAL_MARKERS_TOPIC,
                                                      mk.MARKER_QOS)
        self.identity = RobotIdentity(self, self.robot)
        self._markers_wall = self._path_wall = -math.inf
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(Odometry, 'base_estimate', self._on_pose,
                                 SENSOR_QOS)
        # joint states arrive at the control rate: read on demand, one sample per solve
        self._inputs = input_node(self)
        self._joint_states = PolledTopic(self._inputs, JointState, 'joint_states',
                                         depth=64 if cfg.sync.lockstep else 1,
                                         reliable=cfg.sync.lockstep)
        self._controller_answers = ls.Answers()
        if cfg.sync.lockstep:
            self.answer_pub = self.create_publisher(Header, ls.PLANNER_TOPIC, ls.LOCKSTEP_QOS)
            self.create_subscription(Header, ls.CONTROLLER_TOPIC,
                                     self._controller_answers.on_message, ls.LOCKSTEP_QOS)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal_pose, GOAL_QOS)
        self.create_subscription(Path, 'goal_path', self._on_goal_path, GOAL_QOS)

    def now_s(self) -> float:
        """Node clock time [s] (sim time when ``use_sim_time``)."""
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ parameters
    def _on_params_set(self, params) -> None:
        with self._lock:
            old = self.cfg
            self.cfg = from_flat(PlannerNodeSettings, current_values(self, PlannerNodeSettings))
            if self.cfg.planner != old.planner:
                self._settings_dirty = True
            self._pose_gate.settings = self._js_gate.settings = self.cfg.gates
        if self.cfg.diagnostics_rate_hz != old.diagnostics_rate_hz:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = self.create_timer(1.0 / self.cfg.diagnostics_rate_hz,
                                                 self._publish_diagnostics)
        self._wake.set()

    # ------------------------------------------------------------------ callbacks
    def _frame_ok(self, frame: str, what: str) -> bool:
        if frame == self.cfg.map_frame:
            return True
        self.get_logger().error(f'rejected {what}: frame {frame!r} cannot be related to the map '
                                f'frame {self.cfg.map_frame!r} (no transform here; send it in '
                                f'{self.cfg.map_frame!r})', throttle_duration_sec=1.0)
        return False

    def _clock_now(self) -> float:
        """Node clock [s]; on a backwards jump, forget the inputs and flag a planner reset.

        Call under ``self._lock`` (so that two threads never see the clock out of order).
        """
        t = self.now_s()
        jump = self._clock_watch.update(t)
        if jump > 0.0:
            self._pose_gate.reset()
            self._js_gate.reset()
            self._pose = self._q = None
            self._time_reset = True
            self.get_logger().error(
                f'clock jumped backwards by {jump:.3f} s (now {t:.3f} s): state, plan and '
                'warm start discarded; replanning from fresh inputs')
        return t

    def _reject_input(self, what: str, why: str) -> None:
        self.rejected_inputs += 1
        self._reject_log.warn(what, why)

    def _on_pose(self, msg: Odometry) -> None:
        pose = cv.base_pose_or_reject(msg, self._reject_input)
        if pose is None:
            return
        if not self._frame_ok(pose.frame_id, 'base pose'):
            self.rejected_inputs += 1
            return
        with self._lock:
            t = self._clock_now()
            why = self._pose_gate.check(t, pose.t, (pose.x, pose.y, pose.yaw))
            if not why:
                # lockstep: inputs count at their stamps (the run does not depend on arrival)
                self._pose = (pose.t if self.cfg.sync.lockstep else t, pose)
            note = self._pose_gate.note
        if gate_passed('base pose', why, note, self._reject_input, self.get_logger()):
            self._wake.set()

    def _poll_joints(self, at: float | None = None) -> None:
        """Take the newest joint state (or, in lockstep, the one stamped ``at``) and gate it
        (worker thread)."""
        msg = self._joint_states.newest() if at is None else self._joint_states.at(at)
        if msg is None:
            return
        joints = cv.joint_state_or_reject(msg, self.joint_names, self._reject_input)
        if joints is None:
            return
        q, stamp = joints
        with self._lock:
            if self._q is not None and stamp == self._q[2]:
                return                          # the same sample as last time
            t = self._clock_now()
            why = self._js_gate.check(t, stamp)
            if not why:
                self._q = (stamp if self.cfg.sync.lockstep else t, q, stamp)
        if why:
            self._reject_input('joint state', why)

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        try:
            goal = cv.goal_pose_from_msg(msg)
        except cv.MessageError as e:
            self.get_logger().error(f'rejected goal pose: {e}')
            return
        self._accept_goal(goal, 'goal pose')

    def _on_goal_path(self, msg: Path) -> None:
        try:
            goal = cv.goal_path_from_msg(msg)
        except cv.MessageError as e:
            self.get_logger().error(f'rejected goal path: {e}')
            return
        self._accept_goal(goal, 'goal path')

    def _accept_goal(self, goal: cv.Goal, what: str) -> None:
        if not self._frame_ok(goal.frame_id, what):
            self.rejected_goals += 1
            return
        with self._lock:
            pose = self._pose
        base = None if pose is None else np.array([pose[1].x, pose[1].y])
        why = self.planner.check_goal(goal.waypoints, base)
        if why:
            self.rejected_goals += 1
            self.get_logger().error(f'rejected {what}: {why}; the previous goal stays')
            return
        with self._lock:
            # lockstep: a goal counts from its stamp (the first replanning instant at or after
            # it), so that when it arrived does not change the run
            self._goal = (goal.t if self.cfg.sync.lockstep else self._clock_now(), goal)
        self.get_logger().info(f'new {what} in {goal.frame_id!r}: '
                               f'{np.array2string(goal.waypoints, precision=3)}')
        self.goal_markers_pub.publish(mk.goal_markers(goal.waypoints, goal.frame_id, goal.t))
        self._wake.set()

    # ------------------------------------------------------------------ worker
    def _sync_inputs(self, at: float | None = None) -> None:
        """Hand the latest inputs to the planner (worker thread)."""
        self._poll_joints(at)
        with self._lock:
            pose, q, goal = self._pose, self._q, self._goal
            if goal is not None and (at is None or goal[0] <= at + ls.STAMP_EPS_S):
                self._goal = None
            else:
                goal = None
            dirty, self._settings_dirty = self._settings_dirty, False
            reset, self._time_reset = self._time_reset, False
        if reset:
            self.planner.reset_time()
        if dirty:
            t0 = time.perf_counter()
            self.planner.update_settings(self.cfg.planner)
            self.get_logger().info(f'planner settings updated ({time.perf_counter() - t0:.2f} s)')
        if pose is not None and q is not None:
            t = min(pose[0], q[0])      # the state is as old as its older part
            self.planner.set_state(t, np.concatenate([[pose[1].x, pose[1].y, pose[1].yaw],
                                                      q[1]]))
        if goal is not None:
            try:
                self.planner.set_goal_path(goal[0] if at is None else at, goal[1].waypoints)
            except GoalError as e:
                self.rejected_goals += 1
                self.get_logger().error(f'{e}; the previous goal stays')

    def _run(self) -> None:
        try:
            if self.cfg.sync.lockstep:
                self._run_lockstep()
            else:
                self._run_realtime()
        except Exception:  # noqa: BLE001 - shut down (SIGINT) while publishing: stop
            if self.context.ok():
                raise

    def _solve(self, t_solve: float | None = None):
        """One replan from the latest inputs: the result, or None (reason logged)."""
        try:
            self._sync_inputs(t_solve)
            if self.planner.waypoints is None or self.planner.state is None:
                return None
            if self.identity.conflict:
                self.get_logger().error(f'not replanning: {self.identity.conflict}',
                                        throttle_duration_sec=1.0)
                return None
            with self._lock:
                t = self._clock_now() if t_solve is None else t_solve
                reset, self._time_reset = self._time_reset, False
            if reset:
                self.planner.reset_time()
            res = self.planner.replan(t)
        except Exception as e:  # noqa: BLE001 - keep the worker alive, report it
            self.rejected_solves += 1
            self.get_logger().error(f'replanning failed: {type(e).__name__}: {e}',
                                    throttle_duration_sec=1.0)
            return None
        if res is None:
            self.get_logger().warning(f'not replanning: {self.planner.skip_reason}',
                                      throttle_duration_sec=1.0)
        return res

    def _run_realtime(self) -> None:
        """Solve back to back, at most ``replan_rate_hz`` (wall clock)."""
        last_start = -1e9
        while not self._stop.is_set():
            wait = last_start + 1.0 / self.cfg.replan_rate_hz - time.monotonic()
            if wait > 0:
                self._stop.wait(wait)
                continue
            last_start = time.monotonic()
            res = self._solve()
            if res is None:
                self._wake.wait(0.1 if self.planner.waypoints is None else 0.01)
                self._wake.clear()
                continue
            self._publish_result(res)

    def _publish_result(self, res) -> None:
        """Publish an accepted plan and its path; update the counters and statistics."""
        self._solve_ends.append(time.monotonic())
        # overrun: the solve took longer than one replanning period (wall clock)
        self.overruns += res.wall_time_s > 1.0 / self.cfg.replan_rate_hz
        accepted = self.planner.plan is res.policy
        if accepted:
            self.seq += 1
            self.plan_pub.publish(plan_to_msg(res.policy, self.seq, self.cfg.plan_window_s))
            self._publish_path(res.policy)
            self._publish_plan_markers(res.policy)
        else:
            self.rejected_solves += 1
            self.get_logger().error(f'{self.planner.skip_reason}; keeping the last good '
                                    f'plan (seq {self.seq})', throttle_duration_sec=1.0)
        self.stats = dict(
            status=res.status.value, reason=res.reason, iterations=res.n_iterations,
            lq_iterations=res.lq_iterations,
            solve_time_ms=1e3 * res.wall_time_s, ise_g1=res.ise_g1, ise_g2=res.ise_g2,
            cost=res.cost, nodes=len(res.policy.times), seq=self.seq, accepted=accepted,
            waypoint=self.planner.active, solves=self.planner.n_solves,
            overruns=self.overruns, rejected_solves=self.rejected_solves,
            rejected_inputs=self.rejected_inputs, rejected_goals=self.rejected_goals,
            clock_resets=self._clock_watch.jumps)

    def _publish_path(self, policy) -> None:
        """The nominal base path, at most ``planned_path_rate_hz`` (building its poses costs
        more than the plan message itself)."""
        rate, now = self.cfg.planned_path_rate_hz, time.monotonic()
        if rate > 0.0 and now - self._path_wall < 1.0 / rate:
            return
        self._path_wall = now
        self.path_pub.publish(cv.planned_path_to_msg(policy, self.cfg.map_frame,
                                                     self.cfg.planned_path_max_poses))

    def _publish_plan_markers(self, policy) -> None:
        """The plan's markers, at most ``markers_rate_hz`` (their forward kinematics cost
        a few ms: not with every plan)."""
        rate = self.cfg.markers_rate_hz
        now = time.monotonic()
        if rate <= 0.0 or now - self._markers_wall < 1.0 / rate:
            return
        self._markers_wall = now
        self.plan_markers_pub.publish(mk.plan_markers(policy, self.robot, self.cfg.map_frame,
                                                      self.planner.ee_hold))

    def replan_rate(self) -> float:
        """Measured replanning rate over the last second of solves [Hz]."""
        ends = list(self._solve_ends)
        if len(ends) < 2:
            return 0.0
        now = time.monotonic()
        recent = [e for e in ends if now - e <= 1.0]
        if len(recent) < 2:
            return 0.0
        return (len(recent) - 1) / (recent[-1] - recent[0])

    def _publish_diagnostics(self) -> None:
        st = dict(self.stats)
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        s = DiagnosticStatus(name=self.get_fully_qualified_name(), hardware_id='slq_mpc')
        if not st:
            why = ('no state' if self.planner.state is None else
                   'no goal' if self.planner.waypoints is None else self.planner.skip_reason)
            s.level, s.message = DiagnosticStatus.WARN, f'no plan yet: {why}'
        else:
            ok = st['accepted'] and st['status'] == 'converged'
            s.level = DiagnosticStatus.OK if ok else (
                DiagnosticStatus.WARN if st['accepted'] else DiagnosticStatus.ERROR)
            s.message = f'{st["status"]}: {st["reason"]}'
            st['replan_rate_hz'] = self.replan_rate()
            s.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                        for k, v in st.items() if k != 'reason']
        msg.status = [s]
        self.diag_pub.publish(msg)

    def destroy_node(self) -> None:
        """Stop the worker thread, then destroy the node."""
        self._stop.set()
        self._wake.set()
        self._controller_answers.notify()
        if self._worker.is_alive():
            self._worker.join(timeout=5.0)
        self._inputs.destroy_node()
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    """Run the planner node; ``argv`` without the program name (ROS args allowed)."""
    # The solve thread drops the GIL in every call into the compiled kernels; with the
    # default 5 ms switch interval it then waits behind the executor thread's callbacks
    # (/clock, joint states) for up to 5 ms per call. 0.5 ms keeps solves near their
    # isolated time when the inputs are busy (docs/ros_interface.md).
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    return node_main(argv, 'slq-mpc planner', __doc__.splitlines()[0], PlannerNodeSettings,
                     PlannerNode, lambda: robot_defaults(if1_robot()))


if __name__ == '__main__':
    sys.exit(main())
