"""Parameters of the planner node (:class:`PlannerNodeSettings`): its own, the planner
core's and the input gates'; the one source of its ROS parameters, ``--help``,
config/slq_mpc.yaml and docs/parameters.md."""
from __future__ import annotations

from dataclasses import dataclass

from slq_mpc.mpc.gates import GateSettings
from slq_mpc.mpc.planning import PlannerSettings
from slq_mpc.ros import lockstep as ls
from slq_mpc.ros.node_main import EXECUTORS
from slq_mpc.settings import section, setting, validate
from slq_mpc.models.robot import robot_setting


@dataclass(frozen=True)
class PlannerNodeSettings:
    """Parameters of the planner node: its own, the planner's and the input gates'."""

    robot: str = robot_setting()
    replan_rate_hz: float = setting(100.0, 'upper bound of the replanning rate (real time)',
                                    'Hz', 0.1, 1000.0)
    plan_window_s: float = setting(2.0, 'the published plan covers its first this many '
                                   "seconds (the controller's plan_timeout_s and some "
                                   'margin; the planner keeps the whole horizon for its warm '
                                   'start); 0: the whole horizon (e.g. to record plans for '
                                   '`slq-mpc regress`, which warm-starts from them)', 's',
                                   0.0, 1000.0)
    map_frame: str = setting('map', 'frame of goals, base estimates, the planned path and the '
                             'markers (REP-105)', read_only=True)
    planned_path_max_poses: int = setting(200, 'poses in the planned path', '', 2, 100000)
    planned_path_rate_hz: float = setting(10.0, 'planned_path at most this often, wall clock '
                                          '(0: with every plan); for viewers, the plan is the '
                                          "controller's input", 'Hz', 0.0, 1000.0)
    markers_rate_hz: float = setting(5.0, 'plan markers (end-effector path, footprint, hold '
                                     'point) on plan_markers at most this often, wall clock '
                                     '(0: off); goal markers with every accepted goal', 'Hz',
                                     0.0, 100.0)
    diagnostics_rate_hz: float = setting(2.0, 'rate of /diagnostics', 'Hz', 0.1, 100.0)
    executor: str = setting('events', 'executor: events (EventsExecutor) or single '
                            '(SingleThreadedExecutor)', choices=EXECUTORS, read_only=True)
    planner: PlannerSettings = section(PlannerSettings, prefix='')
    gates: GateSettings = section(GateSettings, 'input gates of the pose and joint streams')
    sync: ls.SyncSettings = section(ls.SyncSettings, 'real time or lockstep')

    def __post_init__(self):
        validate(self)
