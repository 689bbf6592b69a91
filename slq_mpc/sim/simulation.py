"""The simulated robot with its sensors (ROS-free): world + pose noise on step decimations.

One seed drives every random draw; time advances only through :meth:`Simulation.step`.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slq_mpc.models.if1 import If1Params
from slq_mpc.models.robot import MobileManipulator
from slq_mpc.sim.config import SimConfig
from slq_mpc.sim.noise import FiducialPoseNoise, PoseNoiseParams
from slq_mpc.sim.slip import BodyTwist, se2_steps
from slq_mpc.sim.world import If1World, RobotWorld


def encoder_twist_map(base, n_drive: int) -> np.ndarray:
    """(3, n_drive) matrix of the drive encoders' body twist [m/s, m/s, rad/s] per drive
    speed (``base.base_velocity`` at heading 0, linear in the speeds for every base)."""
    return np.column_stack([base.base_velocity(0.0, *row) for row in np.eye(n_drive)])


@dataclass(frozen=True)
class StepEvents:
    """Which sensor samples are due after a step (the node publishes these): the fiducial
    pose (map frame), the joint states, ground truth, /clock and the wheel odometry (odom
    frame)."""

    pose: bool
    joint_states: bool
    ground_truth: bool
    clock: bool = True
    odom: bool = False


class Simulation:
    """World + sensors on fixed step decimations; one seed drives every random draw.

    params: the robot (a MobileManipulator, e.g. ``load_robot('tiago')``, or the IF1's
    If1Params). The seed's Generator spawns two independent child streams (slip, pose
    noise), so turning one component on or off does not change the other's sequence.
    """

    def __init__(self, params: If1Params | MobileManipulator, config: SimConfig,
                 urdf_path: str | Path | None = None):
        self.config = config
        rng = np.random.default_rng(config.seed)
        rng_slip, rng_noise = rng.spawn(2)
        world = RobotWorld if isinstance(params, MobileManipulator) else If1World
        self.world = world(params, config, rng_slip, urdf_path)
        noise = config.noise if config.noise_enabled else PoseNoiseParams.off()
        self.noise = FiducialPoseNoise(noise, rng_noise)
        self.n_pose = config.decimation('pose_rate_hz')
        self.n_odom = config.decimation('odom_rate_hz')
        self.n_joints = config.decimation('joint_state_rate_hz')
        self.n_truth = config.decimation('ground_truth_rate_hz')
        self.n_clock = config.decimation('clock_rate_hz')
        self.last_estimate: np.ndarray | None = None
        base = params.base if isinstance(params, MobileManipulator) else params.base_model()
        self._encoder_map = encoder_twist_map(base, self.world.drive_states()[1].size)
        self._odom_pose = np.zeros(3)
        self._odom_twist = BodyTwist(0.0, 0.0, 0.0)
        # drive speeds of the steps not yet integrated into the odometry, one row a step
        self._speeds = np.zeros((self.n_odom, self._encoder_map.shape[1]))
        self._n_speeds = 0

    @property
    def t(self) -> float:
        return self.world.t

    def step(self) -> StepEvents:
        """One physics step; records the drive speeds (integrated into the wheel odometry
        when it is due or read) and draws the pose estimate when it is due
        (``last_estimate``, None during a dropout)."""
        self.world.step()
        self._record_drive_speeds()
        k = self.world.step_count
        pose = k % self.n_pose == 0
        if pose:
            self.last_estimate = self.noise.measure(self.world.t, self.world.pose)
            pose = self.last_estimate is not None
        joints, truth = k % self.n_joints == 0, k % self.n_truth == 0
        odom = k % self.n_odom == 0
        if odom:
            self._integrate_odometry()
        # /clock also goes out with every sensor sample (never behind a message's stamp)
        due = k % self.n_clock == 0 or joints or truth or odom or k % self.n_pose == 0
        return StepEvents(pose, joints, truth, due, odom)

    @property
    def odom_pose(self) -> np.ndarray:
        """Wheel odometry (3,) [x, y, yaw] [m, m, rad] in the odom frame, up to this step."""
        self._integrate_odometry()
        return self._odom_pose

    @property
    def odom_twist(self) -> BodyTwist:
        """Its body twist: the drive encoders' at the last step [m/s, m/s, rad/s]."""
        self._integrate_odometry()
        return self._odom_twist

    def _record_drive_speeds(self) -> None:
        if self._n_speeds == len(self._speeds):
            self._integrate_odometry()
        self._speeds[self._n_speeds] = self.world.drive_states()[1]
        self._n_speeds += 1

    def _integrate_odometry(self) -> None:
        """Dead-reckon the odom frame from the drive encoders over the steps since the last
        call (what the robot's own odometry would report: the drives' lag shows, ground
        slip does not): each step's encoder twist held over that step (exact SE(2) steps,
        :func:`slq_mpc.sim.slip.se2_steps`)."""
        n = self._n_speeds
        if n == 0:
            return
        twists = self._speeds[:n] @ self._encoder_map.T        # (n, 3) body twists
        self._odom_pose = se2_steps(self._odom_pose, twists, self.world.dt)
        self._odom_twist = BodyTwist(*(float(v) for v in twists[-1]))
        self._n_speeds = 0

    def run(self, duration_s: float) -> list[tuple[float, np.ndarray]]:
        """Step for ``duration_s`` [s]; returns the pose estimates ``(t, (3,))`` produced."""
        out = []
        for _ in range(int(round(duration_s / self.world.dt))):
            if self.step().pose:
                out.append((self.world.t, self.last_estimate))
        return out

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> 'Simulation':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
