"""Simulator settings (ROS-free): physics and sensor rates, drives, slip and pose noise.

Every field is a node parameter of the simulator under its dotted name (``slip.chi``,
``noise.jump_rate_hz``, ...); the defaults are the IF1 proposal (docs/simulator.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slq_mpc.settings import section, setting, validate
from slq_mpc.sim.errors import SimConfigError
from slq_mpc.sim.noise import PoseNoiseParams
from slq_mpc.sim.slip import SlipParams

#: entries of the base pose at the start of the state
BASE_POSE = 3
RATES = ('clock_rate_hz', 'pose_rate_hz', 'odom_rate_hz', 'joint_state_rate_hz',
         'ground_truth_rate_hz')


@dataclass(frozen=True)
class TrackParams:
    """Track belt drives."""

    time_constant_s: float = setting(0.05, 'first-order lag of the belt speed behind the '
                                     'command (0 = none)', 's', 0.0, 10.0)
    max_speed_m_s: float = setting(0.6, 'belt speed clip', 'm/s', 0.0, 10.0)

    def __post_init__(self):
        validate(self, SimConfigError)

    @staticmethod
    def ideal() -> 'TrackParams':
        """No lag, a clip far above any command."""
        return TrackParams(time_constant_s=0.0, max_speed_m_s=1.0)


@dataclass(frozen=True)
class ArmServoParams:
    """Limited-gain arm joint servo (the safety-limited gain of the paper, Sec. V)."""

    time_constant_s: float = setting(0.1, 'first-order lag of joint velocity behind the '
                                     'command (0 = perfect)', 's', 0.0, 10.0)
    max_accel_rad_s2: float = setting(2.0, 'joint acceleration limit (0 = unlimited)',
                                      'rad/s^2', 0.0, 1e4)
    max_torque_nm: float = setting(10000.0, 'torque limit of the PyBullet position motors',
                                   'N m', 0.0, 1e7)

    def __post_init__(self):
        validate(self, SimConfigError)

    @staticmethod
    def ideal() -> 'ArmServoParams':
        """The joint velocity follows the command at once, without an acceleration limit."""
        return ArmServoParams(time_constant_s=0.0, max_accel_rad_s2=0.0)


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulator needs; the sensor rates must divide ``physics_rate_hz``."""

    seed: int = setting(0, 'seed of the one numpy Generator (slip sticking, pose noise)', '',
                        0, 2 ** 31 - 1)
    gui: bool = setting(False, 'PyBullet GUI instead of headless DIRECT', read_only=True)
    physics_rate_hz: float = setting(500.0, 'physics step rate', 'Hz', 1.0, 10000.0)
    clock_rate_hz: float = setting(250.0, '/clock rate (>= the fastest sim-time timer, the '
                                   "controller's 250 Hz; like gazebo_ros' pub_clock_frequency)",
                                   'Hz', 1.0, 10000.0)
    real_time_factor: float = setting(1.0, 'sim seconds per wall second (<= 0: as fast as '
                                      'possible)', '', -1.0, 1000.0)
    max_catch_up_s: float = setting(
        0.004, 'how far behind its wall-clock schedule the stepping thread may fall and still '
        'catch up without sleeping; further behind, sim time slows down (no burst of steps '
        'in which no command can arrive)', 's', 0.0, 10.0)
    command_timeout_s: float = setting(0.5, 'commands older than this are replaced by zero',
                                       's', 0.0, 60.0, lo_open=True)
    command_rate_hz: float = setting(250.0, "the controller's rate: track-command gaps longer "
                                     'than 2 of its periods count as missed deadlines', 'Hz',
                                     0.0, 10000.0, lo_open=True)
    initial_state: tuple = setting((0.0, 0.0, 0.0), 'initial robot state [x_c, y_c, theta, '
                                   "q_1..q_n]; the base pose alone: the arm at the robot's "
                                   'home posture', '[m, m, rad, rad...]', kind='floats')
    pose_rate_hz: float = setting(20.0, 'fiducial pose estimate rate (RCARS-like, map frame)',
                                  'Hz', 0.0, 10000.0, lo_open=True)
    odom_rate_hz: float = setting(50.0, 'wheel odometry rate (the drive encoders integrated, '
                                  'odom frame)', 'Hz', 0.0, 10000.0, lo_open=True)
    joint_state_rate_hz: float = setting(250.0, 'joint encoder rate', 'Hz', 0.0, 10000.0,
                                         lo_open=True)
    ground_truth_rate_hz: float = setting(50.0, 'ground-truth (Total-Station-like) rate (a '
                                          'divisor of clock_rate_hz adds no /clock messages)',
                                          'Hz', 0.0, 10000.0, lo_open=True)
    noise_enabled: bool = setting(True, 'add the pose-estimate errors of noise.* (false: the '
                                  'exact pose, no dropouts)')
    track: TrackParams = section(TrackParams, 'track belt drives')
    arm: ArmServoParams = section(ArmServoParams, 'arm joint servos')
    slip: SlipParams = section(SlipParams, 'track slip')
    noise: PoseNoiseParams = section(PoseNoiseParams, 'pose-estimate errors')

    def __post_init__(self):
        validate(self, SimConfigError)
        x0 = np.asarray(self.initial_state, float)
        if x0.size < BASE_POSE:
            raise SimConfigError(f'initial_state needs the base pose ({BASE_POSE} values) and '
                                 f'optionally every arm joint, got {x0.size} values')
        for name in RATES:
            self.decimation(name)

    @staticmethod
    def ideal(**kw) -> 'SimConfig':
        """No slip, no drive lags, no pose noise (the planner's exact model), plus ``kw``."""
        base = dict(noise_enabled=False, noise=PoseNoiseParams.off(), slip=SlipParams.off(),
                    track=TrackParams.ideal(), arm=ArmServoParams.ideal())
        base.update(kw)
        return SimConfig(**base)

    @property
    def dt(self) -> float:
        """Physics step [s]."""
        return 1.0 / self.physics_rate_hz

    def decimation(self, rate_name: str) -> int:
        """Physics steps per sample of the sensor ``rate_name`` (e.g. 'pose_rate_hz')."""
        rate = float(getattr(self, rate_name))
        n = self.physics_rate_hz / rate if rate > 0 else 0.0
        if rate <= 0 or n < 1.0 - 1e-9 or abs(n - round(n)) > 1e-6:
            raise SimConfigError(f'{rate_name}={rate} must be > 0 and divide '
                                 f'physics_rate_hz={self.physics_rate_hz}')
        return int(round(n))
