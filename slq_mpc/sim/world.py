"""PyBullet world of the IF1 (ROS-free): kinematic slipping base, servoed arm, sensors.

* :class:`If1World` owns one PyBullet client (DIRECT by default, GUI optional) with a flat
  ground and the IF1 URDF of :func:`slq_mpc.models.if1_urdf.write_if1_urdf`. Sim time ``t``
  [s] advances only through :meth:`If1World.step` (no clock is read). Each physics step

  1. applies the command timeout (commands older than ``command_timeout_s`` become zero),
  2. moves the base kinematically: belt speeds (first-order lag ``track.time_constant_s``,
     clipped at ``track.max_speed_m_s``) -> :class:`slq_mpc.sim.slip.TrackSlip` body twist ->
     exact SE(2) step -> ``resetBasePositionAndOrientation``,
  3. drives the arm with the *limited-gain servo* the paper's controller did not model: the
     joint velocity follows the command with a first-order lag ``arm.time_constant_s`` and an
     acceleration limit ``arm.max_accel_rad_s2``, clipped at the joint speed limits; the
     resulting joint reference is tracked by PyBullet position motors (torque
     ``arm.max_torque_nm``), so gravity and torque saturation act on the arm,
  4. calls ``stepSimulation``.

The sensors (noisy 20 Hz pose estimate, joint encoders, ground truth) are added by
:class:`slq_mpc.sim.simulation.Simulation`.

State layout ``x`` (9,) is the planner's (:mod:`slq_mpc.models.if1`): ``[x_c, y_c, theta,
q1..q6]`` [m, m, rad, rad x6], base_link = base reference point, world frame.
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as pb

from slq_mpc.models.if1 import If1Params
from slq_mpc.models.if1_urdf import (PYBULLET_LINK_INDEX, base_inertial_offset,
                                     write_if1_urdf)
from slq_mpc.sim.config import SimConfig
from slq_mpc.sim.errors import SimConfigError
from slq_mpc.sim.slip import BodyTwist, TrackSlip, se2_step

ARM_JOINTS = tuple(PYBULLET_LINK_INDEX[f'link_{i}'] for i in range(1, 7))  # joint idx 1..6
TOOL0 = PYBULLET_LINK_INDEX['tool0']


# ----------------------------------------------------------------------------- world
@dataclass(frozen=True)
class TruthState:
    """Ground truth at sim time t [s].

    x: (9,) planner state [m, m, rad, rad x6]; qd: (6,) joint velocities [rad/s]
    twist: body twist of base_link; ee: (3,) tool0 origin, world frame [m]
    belt: (2,) effective (left, right) belt speeds after slip [m/s]; x_icr: ICR x [m]
    """

    t: float
    x: np.ndarray
    qd: np.ndarray
    twist: BodyTwist
    ee: np.ndarray
    belt: tuple
    x_icr: float


class If1World:
    """The PyBullet IF1 world; see the module docstring for one step.

    params: IF1 model (b, d, arm, URDF geometry); config: simulator settings;
    rng: the Generator for slip sticking; urdf_path: where to write the URDF (temp if None).
    """

    def __init__(self, params: If1Params, config: SimConfig, rng: np.random.Generator,
                 urdf_path: str | Path | None = None):
        self._pb = pb
        self.params, self.config = params, config
        self.dt = config.dt
        self._step = 0
        self._tmp = None
        if urdf_path is None:
            self._tmp = tempfile.TemporaryDirectory(prefix='slq_mpc_sim_')
            urdf_path = Path(self._tmp.name) / 'if1.urdf'
        self.urdf_path = write_if1_urdf(urdf_path, params)
        self._cid = pb.connect(pb.GUI if config.gui else pb.DIRECT)
        if self._cid < 0:
            raise RuntimeError('could not connect to PyBullet')
        c = self._cid
        pb.setGravity(0.0, 0.0, -9.81, physicsClientId=c)
        pb.setTimeStep(self.dt, physicsClientId=c)
        self._plane = pb.createMultiBody(
            0.0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c),
            pb.createVisualShape(pb.GEOM_BOX, halfExtents=(50.0, 50.0, 0.001),
                                 visualFramePosition=(0.0, 0.0, -0.001),
                                 rgbaColor=(0.8, 0.8, 0.8, 1.0), physicsClientId=c),
            physicsClientId=c)
        self.robot = pb.loadURDF(str(self.urdf_path), useFixedBase=True,
                                 flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        names = [pb.getJointInfo(self.robot, j, physicsClientId=c)[1].decode()
                 for j in ARM_JOINTS]
        if tuple(names) != tuple(params.arm.names):
            raise SimConfigError(f'URDF joint order {names} != config {params.arm.names}')
        # no collisions between the robot and the ground / itself (kinematic base)
        pb.setCollisionFilterPair(self.robot, self._plane, -1, -1, 0, physicsClientId=c)
        for j in range(-1, pb.getNumJoints(self.robot, physicsClientId=c)):
            pb.setCollisionFilterPair(self.robot, self._plane, j, -1, 0, physicsClientId=c)
        self._com_offset = base_inertial_offset(params)
        self._masses = np.array([pb.getDynamicsInfo(self.robot, j, physicsClientId=c)[0]
                                 for j in range(-1, pb.getNumJoints(self.robot,
                                                                    physicsClientId=c))])
        # a fixed base reports mass 0 in PyBullet: take the URDF's base mass
        self._masses[0] = float(params.base_geometry.get('mass_kg', 1060.0))
        self._q_lo, self._q_hi = params.arm.q_lower, params.arm.q_upper
        self._qd_max = params.arm.qd_max
        self._forces = [config.arm.max_torque_nm] * 6
        self._gains = [1.0] * 6
        x0 = np.asarray(config.initial_state, float)
        self.pose = x0[:3].copy()
        self.q_ref = np.clip(x0[3:], self._q_lo, self._q_hi)
        self.qd_ref = np.zeros(6)
        for j, q in zip(ARM_JOINTS, self.q_ref):
            pb.resetJointState(self.robot, j, float(q), 0.0, physicsClientId=c)
        self._place_base()
        self.belt_cmd = np.zeros(2)       # latest command [m/s]
        self.belt = np.zeros(2)           # belt speeds after lag/clip [m/s]
        self.belt_travel = np.zeros(2)    # integrated belt speeds (track encoders) [m]
        self.qd_cmd = np.zeros(6)
        self._t_track_cmd = -math.inf
        self._t_arm_cmd = -math.inf
        self.slip = TrackSlip(params.b, params.d, config.slip, rng, x_com_ref=0.0)
        self._need_com = config.slip.cor_gain != 0.0
        self.slip.x_com_ref = self.com_body_x() if self._need_com else 0.0
        self.twist = BodyTwist(0.0, 0.0, 0.0)
        self._belt_eff = (0.0, 0.0)

    # --- time and commands
    @property
    def t(self) -> float:
        """Sim time [s] (step count times dt)."""
        return self._step * self.dt

    @property
    def step_count(self) -> int:
        return self._step

    def set_track_command(self, v_left: float, v_right: float) -> None:
        """Belt speed command [m/s], stamped with the current sim time."""
        v = np.array([v_left, v_right], float)
        if v.shape != (2,) or not np.all(np.isfinite(v)):
            raise SimConfigError('track command must be 2 finite speeds [m/s]')
        self.belt_cmd = v
        self._t_track_cmd = self.t

    def set_arm_command(self, qd) -> None:
        """Joint velocity command (6,) [rad/s], stamped with the current sim time."""
        qd = np.asarray(qd, float).reshape(-1)
        if qd.shape != (6,) or not np.all(np.isfinite(qd)):
            raise SimConfigError('arm command must be 6 finite joint velocities [rad/s]')
        self.qd_cmd = qd
        self._t_arm_cmd = self.t

    def commands_active(self) -> tuple[bool, bool]:
        """Whether the (track, arm) commands are fresher than command_timeout_s."""
        to = self.config.command_timeout_s
        return (self.t - self._t_track_cmd <= to + 1e-12,
                self.t - self._t_arm_cmd <= to + 1e-12)

    # --- stepping
    def step(self, n: int = 1) -> float:
        """Advance ``n`` physics steps; returns the new sim time [s]."""
        pb, c, dt, cfg = self._pb, self._cid, self.dt, self.config
        for _ in range(n):
            t = self.t
            track_on, arm_on = self.commands_active()
            # tracks -> base pose
            target = np.clip(self.belt_cmd if track_on else np.zeros(2),
                             -cfg.track.max_speed_m_s, cfg.track.max_speed_m_s)
            tau = cfg.track.time_constant_s
            self.belt = target if tau <= 0.0 else self.belt + (target - self.belt) * (
                -math.expm1(-dt / tau))
            self.belt_travel = self.belt_travel + self.belt * dt
            self.slip.advance(t)
            x_com = self.com_body_x() if self._need_com else 0.0
            self._belt_eff = self.slip.effective_speeds(self.belt[0], self.belt[1], t)
            self.twist = self.slip.twist(self.belt[0], self.belt[1], t, x_com)
            self.pose = se2_step(self.pose, self.twist, dt)
            self._place_base()
            # arm servo -> joint reference tracked by position motors
            qd_target = np.clip(self.qd_cmd if arm_on else np.zeros(6),
                                -self._qd_max, self._qd_max)
            tau = cfg.arm.time_constant_s
            dqd = qd_target - self.qd_ref
            if tau > 0.0:
                dqd = dqd * (-math.expm1(-dt / tau))
            if cfg.arm.max_accel_rad_s2 > 0.0:
                lim = cfg.arm.max_accel_rad_s2 * dt
                dqd = np.clip(dqd, -lim, lim)
            q_next = np.clip(self.q_ref + (self.qd_ref + dqd) * dt, self._q_lo, self._q_hi)
            qd_new = (q_next - self.q_ref) / dt     # zero into a joint limit
            pb.setJointMotorControlArray(
                self.robot, ARM_JOINTS, pb.POSITION_CONTROL,
                targetPositions=self.q_ref.tolist(), targetVelocities=qd_new.tolist(),
                forces=self._forces, positionGains=self._gains, velocityGains=self._gains,
                physicsClientId=c)
            self.qd_ref, self.q_ref = qd_new, q_next
            pb.stepSimulation(physicsClientId=c)
            self._step += 1
        return self.t

    def _place_base(self) -> None:
        x, y, th = self.pose
        c, s = math.cos(th), math.sin(th)
        off = self._com_offset
        pos = (x + c * off[0] - s * off[1], y + s * off[0] + c * off[1], off[2])
        self._pb.resetBasePositionAndOrientation(
            self.robot, pos, (0.0, 0.0, math.sin(th / 2), math.cos(th / 2)),
            physicsClientId=self._cid)

    # --- read-outs
    def joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Encoder positions (6,) [rad] and velocities (6,) [rad/s] of joint_1..joint_6."""
        js = self._pb.getJointStates(self.robot, ARM_JOINTS, physicsClientId=self._cid)
        return np.array([s[0] for s in js]), np.array([s[1] for s in js])

    def track_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Track encoders (left, right): belt travel (2,) [m] and belt speed (2,) [m/s].

        They measure the belts, not the ground: slip does not show in them, the lag and the
        clip of the drives (and a command that arrived late) do.
        """
        return self.belt_travel.copy(), self.belt.copy()

    def state_vector(self) -> np.ndarray:
        """Planner state x (9,) [m, m, rad, rad x6] of the simulated robot."""
        q, _ = self.joint_states()
        return np.concatenate([self.pose, q])

    def ee_position(self) -> np.ndarray:
        """World-frame tool0 origin (3,) [m], from PyBullet's forward kinematics."""
        ls = self._pb.getLinkState(self.robot, TOOL0, computeForwardKinematics=True,
                                   physicsClientId=self._cid)
        return np.array(ls[4])

    def com_world(self) -> np.ndarray:
        """Whole-robot centre of mass (3,) [m], world frame."""
        pb, c = self._pb, self._cid
        n = pb.getNumJoints(self.robot, physicsClientId=c)
        pts = [pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)[0]]
        pts += [s[0] for s in pb.getLinkStates(self.robot, list(range(n)),
                                               computeForwardKinematics=True,
                                               physicsClientId=c)]
        return (self._masses[:, None] * np.array(pts)).sum(0) / self._masses.sum()

    def com_body_x(self) -> float:
        """Centre of mass along base_link x [m] (drives the CoR shift)."""
        com = self.com_world()
        x, y, th = self.pose
        return float(math.cos(th) * (com[0] - x) + math.sin(th) * (com[1] - y))

    def tipping_margin(self) -> float:
        """Static tipping margin [m]: distance of the CoM ground projection inside the track
        footprint (track length x (2b + shoe width)); negative = outside (tipping)."""
        g = self.params.base_geometry
        hl = 0.5 * float(g.get('track_length', 1.35))
        hw = self.params.b + 0.5 * float(g.get('track_width', 0.25))
        com = self.com_world()
        x, y, th = self.pose
        c, s = math.cos(th), math.sin(th)
        bx = c * (com[0] - x) + s * (com[1] - y)
        by = -s * (com[0] - x) + c * (com[1] - y)
        return float(min(hl - abs(bx), hw - abs(by)))

    def truth(self) -> TruthState:
        """Ground truth now (a Total Station's view plus internals)."""
        q, qd = self.joint_states()
        return TruthState(self.t, np.concatenate([self.pose, q]), qd, self.twist,
                          self.ee_position(), self._belt_eff,
                          self.slip.x_icr(self.com_body_x() if self._need_com else 0.0))

    def close(self) -> None:
        """Disconnect PyBullet and remove the temporary URDF."""
        if self._cid is not None and self._cid >= 0:
            try:
                self._pb.disconnect(physicsClientId=self._cid)
            except Exception:  # noqa: BLE001 - already disconnected
                pass
            self._cid = -1
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> 'If1World':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
