"""Outer-loop planner node: base estimate + joint states + goal -> Constrained SLQ plans.

Node ``planner``; parameters in ``config/planner.yaml`` (see ``SPECS``); the
planning logic is :class:`slq_mpc.planning.Planner`.

Subscriptions:
  ``odom_topic`` (/slq_mpc/base_estimate, nav_msgs/Odometry, sensor-data QoS): base pose,
  world frame; by default the controller's filtered estimate (measurements -> estimate ->
  planner), so that the plan starts where the controller believes the robot is and the
  end-effector hold point is not set from one noisy fiducial pose; ``/odom`` works too
  ``joint_states_topic`` (/joint_states, sensor_msgs/JointState, sensor-data QoS),
  mapped by ``joint_names``
  ``goal_pose_topic`` (/goal_pose, geometry_msgs/PoseStamped, volatile reliable)
  ``goal_path_topic`` (/goal_path, nav_msgs/Path, volatile reliable)
  Goals and odometry in a frame not in ``accepted_frames`` are rejected with a logged reason.
Publishers:
  ``plan_topic`` (/slq_mpc/plan, std_msgs/Float64MultiArray, reliable + transient local,
  depth 1): the plan, layout in docs/ros_interface.md
  ``planned_path_topic`` (/slq_mpc/planned_path, nav_msgs/Path): nominal base path
  /diagnostics (diagnostic_msgs/DiagnosticArray): solve statistics at ``diagnostics_rate_hz``

The solves run on a worker thread, back to back but at most ``replan_rate_hz``
(wall-clock rate limit); plans are stamped with the node clock (``use_sim_time``
aware). A state older than ``state_timeout_s`` (node clock, at receipt) stops replanning.
"""
from __future__ import annotations

import collections
import math
import re
import sys
import threading
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slq_mpc.control import ClockWatch, InputGate
from slq_mpc.env import apply_ros_env_defaults
from slq_mpc.models.if1 import If1Params
from slq_mpc.planning import Planner, PlannerSettings
from slq_mpc.ros import conversions as cv
from slq_mpc.ros.controller_node import GATE_SPECS, gate_settings
from slq_mpc.ros.params import (EXECUTORS, ParamSpec, declare_all, help_text, ros_args,
                                run_node, store_params, validator)

NODE_NAME = 'planner'
DEFAULT_JOINTS = [f'joint_{i}' for i in range(1, 7)]

PLAN_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
GOAL_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


GIL_SWITCH_INTERVAL_S = 5e-4   #: sys.setswitchinterval of the planner process [s]


def _specs(model: If1Params) -> tuple[ParamSpec, ...]:
    """Parameter specs; weight defaults come from config/if1.yaml (paper Sec. IV-C)."""
    return (
        ParamSpec('replan_rate_hz', 100.0, 'upper bound of the replanning rate [Hz]',
                  0.1, 1000.0),
        ParamSpec('horizon_s', float(model.horizon_s), 'fixed horizon length [s]', 0.5, 120.0),
        ParamSpec('ee_mode', 'hold', "end effector: 'hold' (keep its position at goal "
                  "arrival) or 'free'", choices=('hold', 'free')),
        ParamSpec('ee_form', 'velocity', 'end-effector constraint form',
                  choices=('velocity', 'position')),
        ParamSpec('R_diag', [float(a) for a in model.R_diag], 'input weights of eq. (5), '
                  '(9,) [xdot, ydot, thetadot, qdot1..6]', 1e-6, 1e6, length=9),
        ParamSpec('Qf_diag', [float(a) for a in model.Qf_diag], 'terminal weights of eq. (5), '
                  '(9,) [x, y, theta, q1..6]', 0.0, 1e6, length=9),
        ParamSpec('ee_hold_gain', float(model.k_ee), 'end-effector hold gain k_ee [1/s]',
                  0.0, 100.0),
        ParamSpec('docking_weight', float(model.docking_weight), 'weight of the terminal '
                  'docking term w (sqrt(|e|^2 + eps^2) - eps) on the final base position '
                  'error [1/m]; 0 = the paper\'s quadratic terminal cost', 0.0, 1e4),
        ParamSpec('docking_tolerance_m', 0.005, 'once the base is this close to the final '
                  'waypoint (and within docking_yaw_tolerance_rad) the docking term is off '
                  'until the next goal [m]', 0.0, 10.0),
        ParamSpec('docking_yaw_tolerance_rad', 0.01, 'heading tolerance of that test [rad]',
                  0.0, 3.2),
        ParamSpec('max_iterations_initial', 8, 'SLQ iterations after a new goal', 1, 100),
        ParamSpec('max_iterations_warm', 3, 'SLQ iterations when warm-started', 1, 100),
        ParamSpec('waypoint_tolerance_m', 0.15, 'goal path: advance when the base is this '
                  'close to the active waypoint [m]', 0.001, 10.0),
        ParamSpec('state_timeout_s', 0.5, 'no replanning with an older state [s]', 0.01, 10.0),
        ParamSpec('max_goal_distance_m', 20.0, 'goals farther than this from the base are '
                  'rejected; no plan while the active waypoint is farther [m]', 0.01, 1e4),
        ParamSpec('solver_section', 'receding_horizon', 'section of config/solver.yaml with '
                  'the SLQ settings'),
        ParamSpec('accepted_frames', ['world', 'odom', 'map'], 'frames accepted for goals '
                  'and odometry', read_only=True),
        ParamSpec('plan_frame', 'world', 'frame id of the planned path', read_only=True),
        ParamSpec('joint_names', DEFAULT_JOINTS, 'names of arm joints 1-6 in /joint_states',
                  length=6, read_only=True),
        ParamSpec('odom_topic', '/slq_mpc/base_estimate', 'base pose input (nav_msgs/Odometry; '
                  "the controller's estimate by default)", read_only=True),
        ParamSpec('joint_states_topic', '/joint_states', 'joint state input', read_only=True),
        ParamSpec('goal_pose_topic', '/goal_pose', 'goal pose input', read_only=True),
        ParamSpec('goal_path_topic', '/goal_path', 'goal path input', read_only=True),
        ParamSpec('plan_topic', '/slq_mpc/plan', 'plan output', read_only=True),
        ParamSpec('planned_path_topic', '/slq_mpc/planned_path', 'planned base path output',
                  read_only=True),
        ParamSpec('planned_path_max_poses', 200, 'poses in the planned path', 2, 100000),
        ParamSpec('diagnostics_rate_hz', 2.0, 'rate of /diagnostics [Hz]', 0.1, 100.0),
        ParamSpec('executor', 'events', 'executor used by main(): events (EventsExecutor) or '
                  'single (SingleThreadedExecutor)', read_only=True,
                  choices=EXECUTORS),
    ) + GATE_SPECS


SOLVER_PARAMS = ('horizon_s', 'ee_mode', 'ee_form', 'R_diag', 'Qf_diag', 'ee_hold_gain',
                 'docking_weight', 'docking_tolerance_m', 'docking_yaw_tolerance_rad',
                 'max_iterations_initial', 'max_iterations_warm', 'waypoint_tolerance_m',
                 'state_timeout_s', 'solver_section', 'max_goal_distance_m')


class PlannerNode(Node):
    """Runs :class:`slq_mpc.planning.Planner` on a worker thread (parameters: ``_specs``)."""

    def __init__(self, model: If1Params | None = None, start_worker: bool = True, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.model = model or If1Params.from_config()
        self.specs = _specs(self.model)
        self._v = declare_all(self, self.specs)
        v = self._v
        self.planner = Planner(self.model, PlannerSettings.from_params(v))
        self.add_on_set_parameters_callback(validator(self.specs))
        self.add_post_set_parameters_callback(self._on_params_set)

        self._lock = threading.Lock()
        self._pose = None            # (t, BasePose)
        self._q = None               # (t, (6,))
        self._goal = None            # (t, Goal) not yet handed to the planner
        self._settings_dirty = False
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.seq = 0
        self.stats = {}
        self._solve_ends = collections.deque(maxlen=200)
        self._odom_gate = InputGate(gate_settings(v))
        self._js_gate = InputGate(gate_settings(v))
        self._clock_watch = ClockWatch()
        self._time_reset = False     # set on a backwards clock jump; the worker resets
        self.rejected_inputs = 0
        self.rejected_goals = 0
        self._reject_log: dict = {}
        self.rejected_solves = 0
        self.overruns = 0

        self.plan_pub = self.create_publisher(Float64MultiArray, v['plan_topic'], PLAN_QOS)
        self.path_pub = self.create_publisher(Path, v['planned_path_topic'], PLAN_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(Odometry, v['odom_topic'], self._on_odom,
                                 qos_profile_sensor_data)
        self.create_subscription(JointState, v['joint_states_topic'], self._on_joints,
                                 qos_profile_sensor_data)
        self.create_subscription(PoseStamped, v['goal_pose_topic'], self._on_goal_pose,
                                 GOAL_QOS)
        self.create_subscription(Path, v['goal_path_topic'], self._on_goal_path, GOAL_QOS)
        self._diag_timer = self.create_timer(1.0 / v['diagnostics_rate_hz'],
                                             self._publish_diagnostics)
        self._worker = threading.Thread(target=self._run, name='slq_planner', daemon=True)
        if start_worker:
            self._worker.start()
        self.get_logger().info(
            f'planner ready: horizon {v["horizon_s"]} s, ee_mode {v["ee_mode"]}, '
            f'up to {v["replan_rate_hz"]} Hz, plan on {v["plan_topic"]}')

    def now_s(self) -> float:
        """Node clock time [s] (sim time when ``use_sim_time``)."""
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ parameters
    def _on_params_set(self, params) -> None:
        with self._lock:
            store_params(self._v, params)
            if any(p.name in SOLVER_PARAMS for p in params):
                self._settings_dirty = True
            if any(s.name == p.name for s in GATE_SPECS for p in params):
                self._odom_gate.settings = gate_settings(self._v)
                self._js_gate.settings = gate_settings(self._v)
        if any(p.name == 'diagnostics_rate_hz' for p in params):
            self.destroy_timer(self._diag_timer)
            self._diag_timer = self.create_timer(1.0 / self._v['diagnostics_rate_hz'],
                                                 self._publish_diagnostics)
        self._wake.set()

    # ------------------------------------------------------------------ callbacks
    def _frame_ok(self, frame: str, what: str) -> bool:
        if frame in self._v['accepted_frames']:
            return True
        self.get_logger().error(f'rejected {what}: frame {frame!r} is not one of '
                                f'{self._v["accepted_frames"]}', throttle_duration_sec=1.0)
        return False

    def _clock_now(self) -> float:
        """Node clock [s]; on a backwards jump, forget the inputs and flag a planner reset.

        Call under ``self._lock`` (so that two threads never see the clock out of order).
        """
        t = self.now_s()
        jump = self._clock_watch.update(t)
        if jump > 0.0:
            self._odom_gate.reset()
            self._js_gate.reset()
            self._pose = self._q = None
            self._time_reset = True
            self.get_logger().error(
                f'clock jumped backwards by {jump:.3f} s (now {t:.3f} s): state, plan and '
                'warm start discarded; replanning from fresh inputs')
        return t

    def _reject_input(self, what: str, why: str) -> None:
        self.rejected_inputs += 1
        # throttled per kind of reason (numbers stripped), so that one fault cannot hide
        # the log of another
        key = (what, re.sub(r'[-+.\de]+', '#', why))
        now = time.monotonic()
        if now - self._reject_log.get(key, -math.inf) >= 1.0:
            self._reject_log[key] = now
            self.get_logger().warning(f'rejected {what}: {why}')

    def _on_odom(self, msg: Odometry) -> None:
        try:
            pose = cv.odometry_from_msg(msg)
        except ValueError as e:
            self._reject_input('odometry', str(e))
            return
        if not self._frame_ok(pose.frame_id, 'odometry'):
            self.rejected_inputs += 1
            return
        with self._lock:
            t = self._clock_now()
            why = self._odom_gate.check(t, pose.t, (pose.x, pose.y, pose.yaw))
            if not why:
                self._pose = (t, pose)
            note = self._odom_gate.note
        if why:
            self._reject_input('odometry', why)
            return
        if note:
            self.get_logger().warning(f'odometry: {note}')
        self._wake.set()

    def _on_joints(self, msg: JointState) -> None:
        try:
            q = cv.joint_positions_from_msg(msg, self._v['joint_names'])
            stamp = cv.joint_state_stamp(msg)
        except ValueError as e:
            self._reject_input('joint state', str(e))
            return
        with self._lock:
            t = self._clock_now()
            why = self._js_gate.check(t, stamp)
            if not why:
                self._q = (t, q)
        if why:
            self._reject_input('joint state', why)
            return
        self._wake.set()

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        try:
            goal = cv.goal_pose_from_msg(msg)
        except ValueError as e:
            self.get_logger().error(f'rejected goal pose: {e}')
            return
        self._accept_goal(goal, 'goal pose')

    def _on_goal_path(self, msg: Path) -> None:
        try:
            goal = cv.goal_path_from_msg(msg)
        except ValueError as e:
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
            self._goal = (self._clock_now(), goal)
        self.get_logger().info(f'new {what} in {goal.frame_id!r}: '
                               f'{np.array2string(goal.waypoints, precision=3)}')
        self._wake.set()

    # ------------------------------------------------------------------ worker
    def _sync_inputs(self) -> None:
        """Hand the latest inputs to the planner (worker thread, under the lock)."""
        with self._lock:
            pose, q, goal = self._pose, self._q, self._goal
            self._goal = None
            dirty, self._settings_dirty = self._settings_dirty, False
            reset, self._time_reset = self._time_reset, False
            v = dict(self._v)
        if reset:
            self.planner.reset_time()
        if dirty:
            t0 = time.perf_counter()
            self.planner.update_settings(PlannerSettings.from_params(v))
            self.get_logger().info(f'planner settings updated ({time.perf_counter() - t0:.2f} s)')
        if pose is not None and q is not None:
            t = min(pose[0], q[0])      # the state is as old as its older part
            self.planner.set_state(t, np.concatenate([[pose[1].x, pose[1].y, pose[1].yaw],
                                                      q[1]]))
        if goal is not None:
            try:
                self.planner.set_goal_path(goal[0], goal[1].waypoints)
            except ValueError as e:
                self.rejected_goals += 1
                self.get_logger().error(f'{e}; the previous goal stays')

    def _run(self) -> None:
        last_start = -1e9
        while not self._stop.is_set():
            period = 1.0 / self._v['replan_rate_hz']
            wait = last_start + period - time.monotonic()
            if wait > 0:
                self._stop.wait(wait)
                continue
            try:
                self._sync_inputs()
                if self.planner.waypoints is None or self.planner.state is None:
                    self._wake.wait(0.1)
                    self._wake.clear()
                    continue
                last_start = time.monotonic()
                with self._lock:
                    t_solve = self._clock_now()
                    reset, self._time_reset = self._time_reset, False
                if reset:
                    self.planner.reset_time()
                res = self.planner.replan(t_solve)
            except Exception as e:  # noqa: BLE001 - keep the worker alive, report it
                self.rejected_solves += 1
                self.get_logger().error(f'replanning failed: {type(e).__name__}: {e}',
                                        throttle_duration_sec=1.0)
                self._stop.wait(0.1)
                continue
            if res is None:
                self.get_logger().warning(f'not replanning: {self.planner.skip_reason}',
                                          throttle_duration_sec=1.0)
                self._wake.wait(0.1)
                self._wake.clear()
                continue
            try:
                self._publish_result(res)
            except Exception:  # noqa: BLE001 - shut down (SIGINT) while publishing: stop
                if not self.context.ok():
                    break
                raise

    def _publish_result(self, res) -> None:
        """Publish an accepted plan and its path; update the counters and statistics."""
        self._solve_ends.append(time.monotonic())
        # overrun: the solve took longer than one replanning period (wall clock)
        self.overruns += res.wall_time_s > 1.0 / self._v['replan_rate_hz']
        accepted = self.planner.plan is res.policy
        if accepted:
            self.seq += 1
            self.plan_pub.publish(cv.plan_to_msg(res.policy, self.seq))
            self.path_pub.publish(cv.planned_path_to_msg(
                res.policy, self._v['plan_frame'], self._v['planned_path_max_poses']))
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
        s = DiagnosticStatus(name='slq_mpc/planner', hardware_id='slq_mpc')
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
        if self._worker.is_alive():
            self._worker.join(timeout=5.0)
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    """Run the planner node; ``argv`` without the program name (ROS args allowed)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ('-h', '--help'):
        print(help_text('slq-mpc planner', __doc__.splitlines()[0],
                        _specs(If1Params.from_config())))
        return 0
    apply_ros_env_defaults()
    # The solve thread drops the GIL in every call into the compiled kernels; with the
    # default 5 ms switch interval it then waits behind the executor thread's callbacks
    # (/clock, joint states) for up to 5 ms per call. 0.5 ms keeps solves near their
    # isolated time when the inputs are busy (docs/ros_interface.md).
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    args, params_file = ros_args(argv, 'planner', 'slq_mpc_planner')
    rclpy.init(args=args)
    return run_node(PlannerNode, params_file)


if __name__ == '__main__':
    sys.exit(main())
