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

* :class:`Simulation` adds the sensors (noisy 20 Hz pose estimate, joint encoders, ground
  truth) on integer step decimations, with all randomness from one ``numpy`` Generator.

State layout ``x`` (9,) is the planner's (:mod:`slq_mpc.models.if1`): ``[x_c, y_c, theta,
q1..q6]`` [m, m, rad, rad x6], base_link = base reference point, world frame.
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path

import numpy as np

from slq_mpc.sim.errors import SimConfigError
from slq_mpc.models.if1 import NX, If1Params
from slq_mpc.models.if1_urdf import (PYBULLET_LINK_INDEX, base_inertial_offset,
                                     write_if1_urdf)
from slq_mpc.sim.noise import FiducialPoseNoise, PoseNoiseParams
from slq_mpc.sim.slip import BodyTwist, SlipParams, TrackSlip, se2_step

ARM_JOINTS = tuple(PYBULLET_LINK_INDEX[f'link_{i}'] for i in range(1, 7))  # joint idx 1..6
TOOL0 = PYBULLET_LINK_INDEX['tool0']


# ----------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class TrackParams:
    """Track belt drives.

    time_constant_s: first-order lag of the belt speed behind the command [s] (0 = none)
    max_speed_m_s: belt speed clip [m/s]
    """

    time_constant_s: float = 0.0
    max_speed_m_s: float = 1.0


@dataclass(frozen=True)
class ArmServoParams:
    """Limited-gain arm joint servo (the safety-limited gain of the paper, Sec. V).

    time_constant_s: first-order lag of joint velocity behind the command [s] (0 = perfect)
    max_accel_rad_s2: joint acceleration limit [rad/s^2] (0 = unlimited)
    max_torque_nm: motor torque limit of the PyBullet position motors [N m]
    """

    time_constant_s: float = 0.0
    max_accel_rad_s2: float = 0.0
    max_torque_nm: float = 10000.0


#: parameters of the simulator node in config/simulator.yaml that are not physics settings
NODE_PARAMETERS = ('use_sim_time', 'executor')


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulator needs (config/simulator.yaml; dotted names are sections).

    seed: seed of the single numpy Generator (slip sticking, pose noise)
    gui: PyBullet GUI instead of DIRECT
    physics_rate_hz: physics step rate [Hz]
    clock_rate_hz: /clock publishing rate [Hz] (must divide physics_rate_hz; >= the fastest
        sim-time timer, the controller's 250 Hz; like gazebo_ros' pub_clock_frequency)
    real_time_factor: sim seconds per wall second (1 = real time; <= 0 = as fast as possible)
    max_catch_up_s: how far behind its wall-clock schedule the stepping thread may fall and
        still catch up by stepping without sleeping [s, wall]; further behind, sim time is
        re-anchored (it slows down instead of running a burst of steps in which no command
        can arrive, like Gazebo under load)
    command_timeout_s: commands older than this are replaced by zero [s]
    command_rate_hz: the rate the controller commands at [Hz]; a track-command gap longer
        than 2 of its periods (sim time) counts as a missed deadline (diagnostics only)
    initial_state: (9,) [x_c, y_c, theta, q1..q6] [m, m, rad, rad x6]
    odom_rate_hz, joint_state_rate_hz, ground_truth_rate_hz: sensor rates [Hz], each must
        divide physics_rate_hz
    noise_enabled: add the pose-estimate errors of ``noise`` (False = exact pose, no dropouts)
    """

    seed: int = 0
    gui: bool = False
    physics_rate_hz: float = 500.0
    clock_rate_hz: float = 500.0
    real_time_factor: float = 1.0
    max_catch_up_s: float = 0.004
    command_timeout_s: float = 0.5
    command_rate_hz: float = 250.0
    initial_state: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    odom_rate_hz: float = 20.0
    joint_state_rate_hz: float = 250.0
    ground_truth_rate_hz: float = 100.0
    noise_enabled: bool = True
    track: TrackParams = field(default_factory=TrackParams)
    arm: ArmServoParams = field(default_factory=ArmServoParams)
    slip: SlipParams = field(default_factory=SlipParams)
    noise: PoseNoiseParams = field(default_factory=PoseNoiseParams)

    def __post_init__(self):
        x0 = np.asarray(self.initial_state, float)
        if x0.shape != (NX,) or not np.all(np.isfinite(x0)):
            raise SimConfigError(f'initial_state must be 9 finite numbers, got {x0.shape}')
        object.__setattr__(self, 'initial_state', tuple(float(v) for v in x0))
        if not self.physics_rate_hz > 0.0:
            raise SimConfigError('physics_rate_hz must be > 0')
        if not self.command_timeout_s > 0.0:
            raise SimConfigError('command_timeout_s must be > 0')
        if not (math.isfinite(self.command_rate_hz) and self.command_rate_hz > 0.0):
            raise SimConfigError('command_rate_hz must be finite and > 0')
        if not 0.0 <= self.max_catch_up_s <= 10.0:
            raise SimConfigError('max_catch_up_s must be in [0, 10] s')
        for name in ('clock_rate_hz', 'odom_rate_hz', 'joint_state_rate_hz',
                     'ground_truth_rate_hz'):
            self.decimation(name)
        for name, v in (('track.time_constant_s', self.track.time_constant_s),
                        ('track.max_speed_m_s', self.track.max_speed_m_s),
                        ('arm.time_constant_s', self.arm.time_constant_s),
                        ('arm.max_accel_rad_s2', self.arm.max_accel_rad_s2),
                        ('arm.max_torque_nm', self.arm.max_torque_nm)):
            if not (math.isfinite(v) and v >= 0.0):
                raise SimConfigError(f'{name} must be finite and >= 0, got {v!r}')

    @property
    def dt(self) -> float:
        """Physics step [s]."""
        return 1.0 / self.physics_rate_hz

    def decimation(self, rate_name: str) -> int:
        """Physics steps per sample of the sensor ``rate_name`` (e.g. 'odom_rate_hz')."""
        rate = float(getattr(self, rate_name))
        n = self.physics_rate_hz / rate if rate > 0 else 0.0
        if rate <= 0 or n < 1.0 - 1e-9 or abs(n - round(n)) > 1e-6:
            raise SimConfigError(f'{rate_name}={rate} must be > 0 and divide '
                                 f'physics_rate_hz={self.physics_rate_hz}')
        return int(round(n))

    # --- flat dotted parameters (ROS parameters) <-> config
    def to_flat(self) -> dict:
        """Flat ``{'slip.chi': 1.0, ...}`` dict of every setting (ROS parameter names)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if is_dataclass(v):
                out.update({f'{f.name}.{g.name}': getattr(v, g.name) for g in fields(v)})
            else:
                out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    @staticmethod
    def from_flat(flat: dict, base: 'SimConfig | None' = None) -> 'SimConfig':
        """Build from flat dotted names (or a nested YAML dict); unknown names are errors."""
        flat = _flatten(flat)
        base = base or SimConfig()
        top, sub = {}, {}
        names = {f.name: f for f in fields(base)}
        for key, v in flat.items():
            head, _, tail = key.partition('.')
            if head not in names:
                raise SimConfigError(f'unknown simulator parameter {key!r}')
            if tail:
                sub.setdefault(head, {})[tail] = v
            else:
                top[head] = v
        try:
            for head, kv in sub.items():
                section = getattr(base, head)
                if not is_dataclass(section):
                    raise SimConfigError(f'unknown simulator parameter {head}.{next(iter(kv))}')
                known = {g.name: g for g in fields(section)}
                for k in kv:
                    if k not in known:
                        raise SimConfigError(f'unknown simulator parameter {head}.{k}')
                top[head] = replace(section, **{k: _cast(getattr(section, k), v)
                                                for k, v in kv.items()})
            for k, v in list(top.items()):
                if not is_dataclass(v):
                    top[k] = _cast(getattr(base, k), v)
            return replace(base, **top)
        except (TypeError, ValueError) as exc:
            if isinstance(exc, SimConfigError):
                raise
            raise SimConfigError(f'bad simulator parameter: {exc}') from exc

    @staticmethod
    def from_config(name: str = 'simulator', node: str = 'simulator') -> 'SimConfig':
        """Load the ``ros__parameters`` of ``node`` in ``config/<name>.yaml``."""
        from slq_mpc.config import node_params
        params = node_params(name, node)
        for key in NODE_PARAMETERS:
            params.pop(key, None)
        return SimConfig.from_flat(params)


def _flatten(d: dict, prefix: str = '') -> dict:
    out = {}
    for k, v in d.items():
        key = f'{prefix}{k}'
        if isinstance(v, dict):
            out.update(_flatten(v, key + '.'))
        else:
            out[key] = v
    return out


def _cast(default, v):
    if isinstance(default, bool):
        if not isinstance(v, (bool, np.bool_)):
            raise SimConfigError(f'expected a bool, got {v!r}')
        return bool(v)
    if isinstance(default, int):
        return int(v)
    if isinstance(default, float):
        return float(v)
    if isinstance(default, tuple):
        return tuple(float(a) for a in v)
    return v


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
        import pybullet as pb  # local: keep `import slq_mpc.sim` light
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


# ----------------------------------------------------------------------------- simulation
@dataclass(frozen=True)
class StepEvents:
    """Which sensor samples are due after a step (the node publishes these)."""

    odom: bool
    joint_states: bool
    ground_truth: bool
    clock: bool = True


class Simulation:
    """World + sensors on fixed step decimations; one seed drives every random draw.

    The seed's Generator spawns two independent child streams (slip, pose noise), so turning
    one component on or off does not change the other's sequence.
    """

    def __init__(self, params: If1Params, config: SimConfig,
                 urdf_path: str | Path | None = None):
        self.config = config
        rng = np.random.default_rng(config.seed)
        rng_slip, rng_noise = rng.spawn(2)
        self.world = If1World(params, config, rng_slip, urdf_path)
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
