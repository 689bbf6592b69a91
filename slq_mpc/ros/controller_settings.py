"""Parameters of the controller node (:class:`ControllerNodeSettings`): its own, the
controller core's and the input gates'; the one source of its ROS parameters, ``--help``,
config/slq_mpc.yaml and docs/parameters.md."""
from __future__ import annotations

from dataclasses import dataclass

from slq_mpc.core.errors import PolicyError
from slq_mpc.errors import ConfigError
from slq_mpc.models.robot import robot_setting
from slq_mpc.mpc.control import ControllerSettings
from slq_mpc.mpc.gates import GateSettings
from slq_mpc.ros import lockstep as ls
from slq_mpc.ros.node_main import (EXECUTORS, check_executor_priority,
                                   executor_priority_setting)
from slq_mpc.settings import section, setting, validate

BASE_OUTPUTS = ('auto', 'track_commands', 'cmd_vel', 'both')
#: the estimate's body-twist variances (v_x, v_y, omega): the estimator tracks the pose,
#: its rate is the dead-reckoning input with the slip it estimates; this is the spread of
#: that input (a few percent of the speeds) [m^2/s^2, m^2/s^2, rad^2/s^2]
ESTIMATE_TWIST_VARIANCE = (0.01 ** 2, 0.01 ** 2, 0.02 ** 2)


@dataclass(frozen=True)
class ControllerNodeSettings:
    """Parameters of the controller node: its own, the controller's and the input gates'."""

    robot: str = robot_setting()
    control_rate_hz: float = setting(250.0, 'control loop rate', 'Hz', 1.0, 2000.0,
                                     read_only=True)
    realtime_priority: int = setting(80, 'SCHED_FIFO priority of the control loop thread '
                                     '(0: normal scheduling); refused without an rtprio '
                                     'limit, with a warning', '', 0, 99, read_only=True)
    executor_priority: int = executor_priority_setting(75)
    cpu_affinity: tuple = setting((), 'CPUs the control loop thread may run on (empty: all)',
                                  lo=0, hi=1023, kind='ints', read_only=True)
    lock_memory: bool = setting(False, 'mlockall the process (no page faults in the loop)',
                                read_only=True)
    estimate_rate_hz: float = setting(50.0, 'base estimate publication rate (a divisor of '
                                      'control_rate_hz is exact; 0 = off)', 'Hz', 0.0, 2000.0)
    log_throttle_s: float = setting(1.0, 'minimum period of repeated zero-command logs', 's',
                                    0.0, 60.0)
    map_frame: str = setting('map', 'frame of the absolute pose and of the estimate (REP-105: '
                             'poses in other frames are dropped with a logged reason)',
                             read_only=True)
    use_odometry: bool = setting(False, 'dead-reckon the base from the twist of the wheel '
                                 'odometry on odom (nav_msgs/Odometry, as diff_drive_controller '
                                 'publishes it) instead of the track encoders')
    use_track_encoders: bool = setting(True, 'dead-reckon the base from the track encoder '
                                       'speeds in joint_states (when present and fresh) '
                                       'instead of the commands')
    track_joint_names: tuple = setting((), 'names of the (left, right) track / wheel '
                                       'encoders in joint_states (velocity = belt speed '
                                       "[m/s]); empty: the robot's drive_joints", kind='strs',
                                       read_only=True)
    track_order: tuple = setting(('left', 'right'), 'order of the tracks in the track '
                                 'command', length=2, read_only=True)
    executor: str = setting('events', 'executor: events (EventsExecutor) or single '
                            '(SingleThreadedExecutor)', choices=EXECUTORS, read_only=True)
    autostart: bool = setting(True, 'configure and activate at start-up (false: wait for the '
                              'lifecycle services, as a lifecycle manager drives them; '
                              'zero commands until active)', read_only=True)
    base_output: str = setting('auto', 'base commands published: track_commands '
                               '(Float64MultiArray [v_left, v_right] on '
                               'track_controller/commands), cmd_vel (geometry_msgs/'
                               'TwistStamped, body frame, as diff_drive_controller takes), '
                               'both, or auto: track_commands for a differential base, '
                               'cmd_vel for an omnidirectional one', choices=BASE_OUTPUTS,
                               read_only=True)
    base_frame: str = setting('base_link', 'frame of the robot base (cmd_vel, estimate '
                              'child frame)', read_only=True)
    controller: ControllerSettings = section(ControllerSettings, prefix='')
    gates: GateSettings = section(GateSettings, 'input gates of the pose and joint streams')
    sync: ls.SyncSettings = section(ls.SyncSettings, 'real time or lockstep')

    def __post_init__(self):
        validate(self)
        if sorted(self.track_order) != ['left', 'right']:
            raise PolicyError("track_order must contain 'left' and 'right'")
        check_executor_priority(self.executor_priority, self.realtime_priority, ConfigError)
        if len(self.track_joint_names) not in (0, 2):
            raise ConfigError('track_joint_names needs 2 names (left, right) or none, got '
                              f'{len(self.track_joint_names)}')

    def resolved_base_output(self, base_kind: str) -> str:
        """``base_output`` for a base of ``base_kind`` (ConfigError if it has no tracks)."""
        if self.base_output == 'auto':
            return 'track_commands' if base_kind == 'differential' else 'cmd_vel'
        if base_kind != 'differential' and self.base_output != 'cmd_vel':
            raise ConfigError(f'base_output={self.base_output!r}: a {base_kind} base has no '
                              'tracks; use cmd_vel or auto')
        return self.base_output
