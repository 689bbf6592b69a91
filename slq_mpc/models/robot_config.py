"""The robot YAML (``config/robots/<name>.yaml``, ROS-free): its fields, their checks and
the :class:`RobotSpec` they describe. Fields and a worked example: docs/robots.md.

Every error is a :class:`slq_mpc.errors.ConfigError` naming the field and the file.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import yaml

from slq_mpc.errors import ConfigError
from slq_mpc.models.base import BASE_KINDS, DifferentialBase, OmniBase
from slq_mpc.settings import from_flat, section, setting, validate

JOINT_KEYS = ('lower', 'upper', 'velocity')
#: sections read apart from :class:`RobotFile`
SECTIONS = ('base', 'joints', 'home')


@dataclass(frozen=True)
class PlannerDefaults:
    """The planner's defaults for this robot (the planner node may override them)."""

    R_base: tuple = setting((1.0, 1.0, 1.0), 'input weights of xdot, ydot, thetadot in eq. (5)',
                            lo=1e-9, hi=1e9, length=3)
    R_joints: tuple = setting((0.1,), 'input weights of the joint speeds: one for all joints '
                              'or one per joint', lo=1e-9, hi=1e9)
    Qf_base: tuple = setting((3.0, 3.0, 3.0), 'terminal weights of x, y, theta', lo=0.0,
                             hi=1e9, length=3)
    Qf_joints: tuple = setting((0.0,), 'terminal weights of the joints: one for all or one '
                               'per joint', lo=0.0, hi=1e9)
    ee_hold_gain: float = setting(2.0, 'end-effector hold gain k_ee', '1/s', 0.0, 100.0)
    limit_weight: float = setting(100.0, 'soft joint and speed limit penalty weight', '',
                                  0.0, 1e9)
    horizon_s: float = setting(15.0, 'receding horizon length', 's', 0.1, 600.0)
    docking_weight: float = setting(3.0, 'weight w of the terminal docking term', '1/m', 0.0,
                                    1e4)
    docking_eps_m: float = setting(0.01, 'scale eps of the docking term', 'm', 0.0, 10.0,
                                   lo_open=True)

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class RobotFile:
    """The top level of a robot YAML (``base``, ``joints`` and ``home`` are read apart)."""

    name: str = setting('', 'robot name (default: the file name)')
    description: str = setting('', 'one line for people')
    urdf: str = setting('', 'URDF: path relative to this file, absolute, or package://')
    base_link: str = setting('', 'planar base frame: on the ground, x forward, z up')
    ee_link: str = setting('', 'end-effector link (the chain ends here)')
    planner: PlannerDefaults = section(PlannerDefaults, 'planner defaults')

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class BaseCommon:
    """Base fields of every kind (``type`` selects the kind)."""

    max_speed_mps: float = setting(0.5, 'soft bound on |xdot| and |ydot| (world frame)',
                                   'm/s', 0.0, 100.0, lo_open=True)
    max_yaw_rate_rad_s: float = setting(0.6, 'soft bound on |thetadot|', 'rad/s', 0.0, 100.0,
                                        lo_open=True)
    height_m: float = setting(0.0, 'height of base_link above the ground', 'm', -10.0, 10.0)
    footprint_m: tuple = setting((0.0, 0.0), 'support polygon length, width (0: no tipping '
                                 'margin)', 'm', 0.0, 100.0, length=2)


@dataclass(frozen=True)
class DifferentialFields(BaseCommon):
    """``type: differential`` (tracked or wheeled)."""

    half_gauge_m: float = setting(0.5, 'half the wheel (track) gauge b', 'm', 0.0, 100.0,
                                  lo_open=True)
    cor_offset_m: float = setting(0.0, 'CoR -> base_link offset d, + forward', 'm', -100.0,
                                  100.0)
    max_wheel_speed_mps: float = setting(0.5, 'wheel (track) speed limit of eq. (10)', 'm/s',
                                         0.0, 100.0, lo_open=True)
    drive_joints: tuple = setting(('wheel_left', 'wheel_right'), 'names of the (left, right) '
                                  'drive encoders in joint_states (velocity = belt or wheel '
                                  'surface speed [m/s])', kind='strs', length=2)

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class OmniFields(BaseCommon):
    """``type: omnidirectional`` (mecanum or omni wheels)."""

    def __post_init__(self):
        validate(self)


BASE_FIELDS = {DifferentialBase.kind: DifferentialFields, OmniBase.kind: OmniFields}
REQUIRED = {DifferentialBase.kind: ('half_gauge_m', 'max_wheel_speed_mps', 'max_speed_mps',
                                    'max_yaw_rate_rad_s'),
            OmniBase.kind: ('max_speed_mps', 'max_yaw_rate_rad_s')}


@dataclass(frozen=True)
class RobotSpec:
    """A validated robot description before its URDF is reduced to a chain.

    urdf_text: the URDF; urdf_path: its file (None if generated); where: the YAML file (or
    another origin) for messages; base: the base model; base_fields: its YAML fields;
    joints: limit overrides ``{joint: {'lower', 'upper', 'velocity'}}`` [rad, m, /s];
    home: ``{joint: value}`` start posture (others 0, clipped into their limits).
    """

    name: str
    description: str
    urdf_text: str
    urdf_path: Path | None
    base_link: str
    ee_link: str
    base: DifferentialBase | OmniBase
    base_fields: BaseCommon
    planner: PlannerDefaults
    joints: dict = field(default_factory=dict)
    home: dict = field(default_factory=dict)
    where: str = ''


def _mapping(value, what: str, where: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f'{what} must be a mapping, got {type(value).__name__} in {where}')
    return value


def _number(value, what: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise ConfigError(f'{what}={value!r}: expected a number in {where}')
    return float(value)


def parse_joints(raw, where: str) -> dict:
    """The ``joints:`` overrides, each value a number; ConfigError names the bad entry."""
    out = {}
    for name, lim in _mapping(raw, 'joints', where).items():
        lim = _mapping(lim, f'joints.{name}', where)
        bad = sorted(set(lim) - set(JOINT_KEYS))
        if bad:
            raise ConfigError(f'joints.{name}: unknown keys {bad} (allowed: '
                              f'{", ".join(JOINT_KEYS)}) in {where}')
        out[str(name)] = {k: _number(v, f'joints.{name}.{k}', where) for k, v in lim.items()}
    return out


def parse_home(raw, where: str) -> dict:
    """The ``home:`` posture ``{joint: value}`` [rad or m]."""
    return {str(k): _number(v, f'home.{k}', where)
            for k, v in _mapping(raw, 'home', where).items()}


def parse_base(raw, where: str) -> tuple[DifferentialBase | OmniBase, BaseCommon]:
    """The ``base:`` section: its kind, fields and base model."""
    raw = dict(_mapping(raw, 'base', where))
    kind = raw.pop('type', None)
    if kind not in BASE_KINDS:
        raise ConfigError(f'base.type={kind!r} must be one of {", ".join(BASE_KINDS)} in '
                          f'{where}')
    missing = [k for k in REQUIRED[kind] if k not in raw]
    if missing:
        raise ConfigError(f'base: a {kind} base needs {", ".join(missing)} in {where}')
    cls = BASE_FIELDS[kind]
    try:
        f = from_flat(cls, raw, where=where)
    except ConfigError as exc:
        text = str(exc)
        raise ConfigError(f'base: {text}' if text.startswith('unknown') else f'base.{text}'
                          ) from None
    kw = {k.name: getattr(f, k.name) for k in fields(BASE_KINDS[kind])
          if hasattr(f, k.name)}
    return BASE_KINDS[kind](**kw), f


def read_yaml(path: Path) -> dict:
    """The parsed robot YAML; ConfigError if it is unreadable, not YAML or not a mapping."""
    try:
        with open(path, encoding='utf-8') as fh:
            data = yaml.safe_load(fh)
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f'{path}: cannot read the robot YAML: {exc}') from None
    return _mapping(data, 'the robot YAML', str(path))


def parse_robot_file(data: dict, where: str) -> tuple[RobotFile, dict]:
    """Top-level fields (checked) and the separately read sections ``base``, ``joints``,
    ``home``."""
    data = dict(data)
    known = [f.name for f in fields(RobotFile)] + list(SECTIONS)
    bad = sorted(str(k) for k in data if k not in known)
    if bad:
        raise ConfigError(f'unknown field{"s" if len(bad) > 1 else ""} {", ".join(bad)} '
                          f'(known: {", ".join(known)}) in {where}')
    rest = {k: data.pop(k, None) for k in SECTIONS}
    top = from_flat(RobotFile, data, where=where)
    for name in ('urdf', 'base_link', 'ee_link'):
        if not getattr(top, name):
            raise ConfigError(f'{name} is required in {where}')
    return top, rest
