"""PyBullet world of a mobile manipulator (ROS-free): kinematic slipping base, servoed arm.

* :class:`RobotWorld` owns one PyBullet client (DIRECT by default, GUI optional) with a flat
  ground and the robot's URDF (:class:`slq_mpc.models.robot.MobileManipulator`; meshes
  PyBullet cannot read are left out, so they never stop a kinematic simulation). Sim time
  ``t`` [s] advances only through :meth:`RobotWorld.step` (no clock is read). Each physics
  step

  1. applies the command timeout (commands older than ``command_timeout_s`` become zero),
  2. moves the base kinematically with the model of its kind: ``differential``: belt (wheel)
     speeds (first-order lag ``track.time_constant_s``, clip ``track.max_speed_m_s``) ->
     :class:`slq_mpc.sim.slip.TrackSlip` body twist; ``omnidirectional``: the commanded body
     twist with the same lag and clip (planar speed), scaled by ``1 - slip.longitudinal`` and
     with the lateral skid ``slip.lateral_skid_s`` (the tracked-base terms chi, CoR and
     sticking do not apply); then the exact SE(2) step -> ``resetBasePositionAndOrientation``,
  3. drives the arm joints (any number) with the *limited-gain servo* the paper's controller
     did not model: the joint velocity follows the command with a first-order lag
     ``arm.time_constant_s`` and an acceleration limit ``arm.max_accel_rad_s2``, clipped at
     the joint speed limits; the resulting joint reference is tracked by PyBullet position
     motors (force ``arm.max_torque_nm``), so gravity and saturation act on the arm; every
     other movable joint of the URDF is held at its start value,
  4. calls ``stepSimulation``.

:class:`If1World` is the IF1 configuration (built from :class:`If1Params`). The sensors
(noisy pose estimate, joint encoders, ground truth) are added by
:class:`slq_mpc.sim.simulation.Simulation`.

State ``x`` (nx,) is the planner's: ``[x, y, theta, q_1..q_n]`` [m, m, rad, rad or m], base
pose of ``base_link`` in the world frame; ``initial_state`` may also give the base pose alone
(3 values: the arm starts at the robot's home posture).
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as pb

from slq_mpc.models.if1 import If1Params, if1_robot
from slq_mpc.models.resources import urdf_for_pybullet
from slq_mpc.models.robot import MobileManipulator
from slq_mpc.sim.config import BASE_POSE, SimConfig
from slq_mpc.models.spatial import quat_mul, quaternion_np
from slq_mpc.sim.drives import BeltDrive, OmniDrive
from slq_mpc.sim.errors import SimConfigError
from slq_mpc.sim.slip import BodyTwist, TrackSlip, se2_step


@dataclass(frozen=True)
class TruthState:
    """Ground truth at sim time t [s].

    x: (nx,) planner state; qd: (n,) joint velocities [rad/s or m/s]
    twist: body twist of base_link; ee: (3,) ee_link origin, world frame [m]
    belt: effective drive speeds after slip: (left, right) belts [m/s] (differential) or
    the body twist (v_x, v_y, omega) (omnidirectional); x_icr: ICR x [m] (nan if omni)
    """

    t: float
    x: np.ndarray
    qd: np.ndarray
    twist: BodyTwist
    ee: np.ndarray
    belt: tuple
    x_icr: float


class RobotWorld:
    """The PyBullet world of ``robot``; see the module docstring for one step.

    config: simulator settings; rng: the Generator for slip sticking; urdf_path: where to
    write the URDF PyBullet loads (a temporary file if None). The state and the URDF are
    checked before PyBullet is started.
    """

    def __init__(self, robot: MobileManipulator, config: SimConfig, rng: np.random.Generator,
                 urdf_path: str | Path | None = None):
        self._pb = pb
        self.robot, self.config = robot, config
        self.dt = config.dt
        self._step = 0
        self._cid = -1
        self._tmp = None
        x0 = self._initial_state(robot, config)
        text, self.removed_meshes = urdf_for_pybullet(
            robot.urdf_text, robot.urdf_path.parent if robot.urdf_path else Path.cwd())
        if urdf_path is None:
            self._tmp = tempfile.TemporaryDirectory(prefix='slq_mpc_sim_')
            urdf_path = Path(self._tmp.name) / f'{robot.name}.urdf'
        self.urdf_path = Path(urdf_path)
        self.urdf_path.parent.mkdir(parents=True, exist_ok=True)
        self.urdf_path.write_text(text, encoding='utf-8')
        self._connect()
        self._index_joints()
        self._q_lo, self._q_hi, self._qd_max = robot.q_lower, robot.q_upper, robot.qd_max
        n = robot.n_arm
        self._forces, self._gains = [config.arm.max_torque_nm] * n, [1.0] * n
        self.pose = x0[:3].copy()
        self.q_ref = np.clip(x0[3:], self._q_lo, self._q_hi)
        self.qd_ref = np.zeros(n)
        for j, q in zip(self.arm_joints, self.q_ref):
            pb.resetJointState(self.robot_id, j, float(q), 0.0, physicsClientId=self._cid)
        self._hold_other_joints()
        self._place_base()
        self.drive = (BeltDrive if robot.base.kind == 'differential' else OmniDrive)(
            robot, config, rng)
        self.base_cmd = np.zeros(self.drive.n_command)
        self.qd_cmd = np.zeros(n)
        self._t_base_cmd = -math.inf
        self._t_arm_cmd = -math.inf
        if self.drive.need_com:
            self.drive.slip.x_com_ref = self.com_body_x()
        self.twist = BodyTwist(0.0, 0.0, 0.0)

    @staticmethod
    def _initial_state(robot: MobileManipulator, config: SimConfig) -> np.ndarray:
        x0 = np.asarray(config.initial_state, float)
        if x0.size == BASE_POSE:
            return robot.home_state(x0[:2], x0[2])
        if x0.size != robot.nx:
            raise SimConfigError(f'initial_state has {x0.size} values; robot {robot.name} '
                                 f'needs {BASE_POSE} (base pose) or {robot.nx}')
        return x0

    def _connect(self) -> None:
        c = self._cid = pb.connect(pb.GUI if self.config.gui else pb.DIRECT)
        if c < 0:
            raise RuntimeError('could not connect to PyBullet')
        pb.setGravity(0.0, 0.0, -9.81, physicsClientId=c)
        pb.setTimeStep(self.dt, physicsClientId=c)
        self._plane = pb.createMultiBody(
            0.0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c),
            pb.createVisualShape(pb.GEOM_BOX, halfExtents=(50.0, 50.0, 0.001),
                                 visualFramePosition=(0.0, 0.0, -0.001),
                                 rgbaColor=(0.8, 0.8, 0.8, 1.0), physicsClientId=c),
            physicsClientId=c)
        self.robot_id = pb.loadURDF(str(self.urdf_path), useFixedBase=True,
                                    flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        # no collisions between the robot and the ground (kinematic base)
        for j in range(-1, pb.getNumJoints(self.robot_id, physicsClientId=c)):
            pb.setCollisionFilterPair(self.robot_id, self._plane, j, -1, 0, physicsClientId=c)

    def _index_joints(self) -> None:
        c, rid, robot = self._cid, self.robot_id, self.robot
        infos = [pb.getJointInfo(rid, j, physicsClientId=c)
                 for j in range(pb.getNumJoints(rid, physicsClientId=c))]
        joint = {i[1].decode(): i[0] for i in infos}
        link = {i[12].decode(): i[0] for i in infos}
        link[pb.getBodyInfo(rid, physicsClientId=c)[0].decode()] = -1
        missing = [n for n in robot.joint_names if n not in joint]
        if missing or robot.ee_link not in link:
            self.close()
            raise SimConfigError(f'PyBullet model of {robot.name} lacks joints {missing} or '
                                 f'link {robot.ee_link!r}')
        self.arm_joints = [joint[n] for n in robot.joint_names]
        self.ee_index = link[robot.ee_link]
        self._held = [i for i in infos if i[2] in (pb.JOINT_REVOLUTE, pb.JOINT_PRISMATIC)
                      and i[0] not in self.arm_joints]
        names = sorted(link, key=link.get)            # root (-1) first, then PyBullet order
        self._masses = np.array([robot.link_masses.get(n, 0.0) for n in names])
        inertial = pb.getDynamicsInfo(rid, -1, physicsClientId=c)
        root = robot.base_in_root
        # base_link -> PyBullet base (root inertial) frame, constant
        self._com_offset = root.rot.T @ (np.asarray(inertial[3]) - root.xyz)
        R_in = np.array(pb.getMatrixFromQuaternion(inertial[4])).reshape(3, 3)
        self._base_orn = None if np.array_equal(root.rot.T @ R_in, np.eye(3)) else \
            quaternion_np(root.rot.T @ R_in)

    def _hold_other_joints(self) -> None:
        for info in self._held:
            lo, hi = info[8], info[9]
            q = min(max(0.0, lo), hi) if lo <= hi else 0.0
            pb.resetJointState(self.robot_id, info[0], q, 0.0, physicsClientId=self._cid)
            pb.setJointMotorControl2(self.robot_id, info[0], pb.POSITION_CONTROL,
                                     targetPosition=q, force=self.config.arm.max_torque_nm,
                                     physicsClientId=self._cid)

    # --- time and commands
    @property
    def t(self) -> float:
        """Sim time [s] (step count times dt)."""
        return self._step * self.dt

    @property
    def step_count(self) -> int:
        return self._step

    def set_base_command(self, cmd) -> None:
        """Drive command, stamped with the current sim time: (v_left, v_right) belt speeds
        [m/s] (differential) or the body twist (v_x, v_y, omega) (omnidirectional)."""
        v = np.asarray(cmd, float).reshape(-1)
        if v.shape != (self.drive.n_command,) or not np.all(np.isfinite(v)):
            raise SimConfigError(f'base command must be {self.drive.n_command} finite values '
                                 f'({", ".join(self.robot.base.command_names)})')
        self.base_cmd = v
        self._t_base_cmd = self.t

    def set_track_command(self, v_left: float, v_right: float) -> None:
        """Belt speed command [m/s] of a differential base (see :meth:`set_base_command`)."""
        if self.drive.n_command != 2:
            raise SimConfigError(f'{self.robot.name} has no tracks: use set_base_command')
        self.set_base_command((v_left, v_right))

    def set_arm_command(self, qd) -> None:
        """Joint velocity command (n,) [rad/s or m/s], stamped with the current sim time."""
        qd = np.asarray(qd, float).reshape(-1)
        if qd.shape != (self.robot.n_arm,) or not np.all(np.isfinite(qd)):
            raise SimConfigError(f'arm command must be {self.robot.n_arm} finite joint '
                                 'velocities')
        self.qd_cmd = qd
        self._t_arm_cmd = self.t

    def commands_active(self) -> tuple[bool, bool]:
        """Whether the (base, arm) commands are fresher than command_timeout_s."""
        to = self.config.command_timeout_s
        return (self.t - self._t_base_cmd <= to + 1e-12,
                self.t - self._t_arm_cmd <= to + 1e-12)

    # --- stepping
    def step(self, n: int = 1) -> float:
        """Advance ``n`` physics steps; returns the new sim time [s]."""
        for _ in range(n):
            t = self.t
            base_on, arm_on = self.commands_active()
            cmd = self.base_cmd if base_on else np.zeros_like(self.base_cmd)
            x_com = self.com_body_x() if self.drive.need_com else 0.0
            self.twist = self.drive.step(cmd, t, self.dt, x_com)
            self.pose = se2_step(self.pose, self.twist, self.dt)
            self._place_base()
            self._servo_arm(self.qd_cmd if arm_on else np.zeros_like(self.qd_cmd))
            self._pb.stepSimulation(physicsClientId=self._cid)
            self._step += 1
        return self.t

    def _servo_arm(self, qd_cmd: np.ndarray) -> None:
        cfg, dt = self.config.arm, self.dt
        qd_target = np.clip(qd_cmd, -self._qd_max, self._qd_max)
        dqd = qd_target - self.qd_ref
        if cfg.time_constant_s > 0.0:
            dqd = dqd * (-math.expm1(-dt / cfg.time_constant_s))
        if cfg.max_accel_rad_s2 > 0.0:
            lim = cfg.max_accel_rad_s2 * dt
            dqd = np.clip(dqd, -lim, lim)
        q_next = np.clip(self.q_ref + (self.qd_ref + dqd) * dt, self._q_lo, self._q_hi)
        qd_new = (q_next - self.q_ref) / dt     # zero into a joint limit
        self._pb.setJointMotorControlArray(
            self.robot_id, self.arm_joints, pb.POSITION_CONTROL,
            targetPositions=self.q_ref.tolist(), targetVelocities=qd_new.tolist(),
            forces=self._forces, positionGains=self._gains, velocityGains=self._gains,
            physicsClientId=self._cid)
        self.qd_ref, self.q_ref = qd_new, q_next

    def _place_base(self) -> None:
        x, y, th = self.pose
        c, s = math.cos(th), math.sin(th)
        off = self._com_offset
        pos = (x + c * off[0] - s * off[1], y + s * off[0] + c * off[1],
               self.robot.base_height_m + off[2])
        yaw = (0.0, 0.0, math.sin(th / 2), math.cos(th / 2))
        orn = yaw if self._base_orn is None else quat_mul(yaw, self._base_orn)
        self._pb.resetBasePositionAndOrientation(self.robot_id, pos, orn,
                                                 physicsClientId=self._cid)

    # --- read-outs
    def joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Encoder positions (n,) and velocities (n,) of the arm joints, chain order."""
        js = self._pb.getJointStates(self.robot_id, self.arm_joints, physicsClientId=self._cid)
        return np.array([s[0] for s in js]), np.array([s[1] for s in js])

    def drive_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Drive encoders: travel and speed, (2,) belts [m, m/s] (differential) or (3,) the
        integrated body twist and the twist (omnidirectional). They measure the drives, not
        the ground: slip does not show in them, the lag and the clip do."""
        return self.drive.travel.copy(), self.drive.speed.copy()

    def track_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Track encoders (left, right): belt travel (2,) [m], belt speed (2,) [m/s]."""
        if self.drive.n_command != 2:
            raise SimConfigError(f'{self.robot.name} has no tracks: use drive_states')
        return self.drive_states()

    def state_vector(self) -> np.ndarray:
        """Planner state x (nx,) of the simulated robot."""
        return np.concatenate([self.pose, self.joint_states()[0]])

    def ee_position(self) -> np.ndarray:
        """World-frame ee_link origin (3,) [m], from PyBullet's forward kinematics."""
        if self.ee_index < 0:
            return np.array(self._pb.getBasePositionAndOrientation(
                self.robot_id, physicsClientId=self._cid)[0])
        ls = self._pb.getLinkState(self.robot_id, self.ee_index, computeForwardKinematics=True,
                                   physicsClientId=self._cid)
        return np.array(ls[4])

    def com_world(self) -> np.ndarray:
        """Whole-robot centre of mass (3,) [m], world frame (URDF masses)."""
        pb_, c, rid = self._pb, self._cid, self.robot_id
        n = pb_.getNumJoints(rid, physicsClientId=c)
        pts = [pb_.getBasePositionAndOrientation(rid, physicsClientId=c)[0]]
        pts += [s[0] for s in pb_.getLinkStates(rid, list(range(n)),
                                                computeForwardKinematics=True,
                                                physicsClientId=c)]
        return (self._masses[:, None] * np.array(pts)).sum(0) / self._masses.sum()

    def com_body_x(self) -> float:
        """Centre of mass along base_link x [m] (drives the CoR shift)."""
        com = self.com_world()
        x, y, th = self.pose
        return float(math.cos(th) * (com[0] - x) + math.sin(th) * (com[1] - y))

    def tipping_margin(self) -> float:
        """Static tipping margin [m]: distance of the CoM ground projection inside the
        footprint rectangle (``footprint_m`` of the robot); negative = outside (tipping);
        nan without a footprint."""
        hl, hw = 0.5 * self.robot.footprint_m
        if not (hl > 0 and hw > 0):
            return math.nan
        com = self.com_world()
        x, y, th = self.pose
        c, s = math.cos(th), math.sin(th)
        bx = c * (com[0] - x) + s * (com[1] - y)
        by = -s * (com[0] - x) + c * (com[1] - y)
        return float(min(hl - abs(bx), hw - abs(by)))

    def truth(self) -> TruthState:
        """Ground truth now (a Total Station's view plus internals)."""
        q, qd = self.joint_states()
        x_com = self.com_body_x() if self.drive.need_com else 0.0
        return TruthState(self.t, np.concatenate([self.pose, q]), qd, self.twist,
                          self.ee_position(), self.drive.effective, self.drive.x_icr(x_com))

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

    def __enter__(self) -> 'RobotWorld':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class If1World(RobotWorld):
    """The PyBullet IF1 world: :class:`RobotWorld` of the IF1 built from ``params`` (b, d,
    arm, URDF geometry of :func:`slq_mpc.models.if1_urdf.urdf_string`)."""

    def __init__(self, params: If1Params, config: SimConfig, rng: np.random.Generator,
                 urdf_path: str | Path | None = None):
        self.params = params
        super().__init__(if1_robot(params), config, rng, urdf_path)

    @property
    def slip(self) -> TrackSlip:
        """The track slip model."""
        return self.drive.slip
