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
from slq_mpc.sim.world import If1World, RobotWorld


@dataclass(frozen=True)
class StepEvents:
    """Which sensor samples are due after a step (the node publishes these)."""

    odom: bool
    joint_states: bool
    ground_truth: bool
    clock: bool = True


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
        self.n_odom = config.decimation('odom_rate_hz')
        self.n_joints = config.decimation('joint_state_rate_hz')
        self.n_truth = config.decimation('ground_truth_rate_hz')
        self.n_clock = config.decimation('clock_rate_hz')
        self.last_estimate: np.ndarray | None = None

    @property
    def t(self) -> float:
        return self.world.t

    def step(self) -> StepEvents:
        """One physics step; draws the pose estimate when it is due (``last_estimate``,
        None during a dropout)."""
        self.world.step()
        k = self.world.step_count
        odom = k % self.n_odom == 0
        if odom:
            self.last_estimate = self.noise.measure(self.world.t, self.world.pose)
            odom = self.last_estimate is not None
        joints, truth = k % self.n_joints == 0, k % self.n_truth == 0
        # /clock also goes out with every sensor sample (never behind a message's stamp)
        due = k % self.n_clock == 0 or joints or truth or k % self.n_odom == 0
        return StepEvents(odom, joints, truth, due)

    def run(self, duration_s: float) -> list[tuple[float, np.ndarray]]:
        """Step for ``duration_s`` [s]; returns the pose estimates ``(t, (3,))`` produced."""
        out = []
        for _ in range(int(round(duration_s / self.world.dt))):
            if self.step().odom:
                out.append((self.world.t, self.last_estimate))
        return out

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> 'Simulation':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
