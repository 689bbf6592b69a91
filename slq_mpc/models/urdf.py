"""URDF robot descriptions (ROS-free): parsed with urdfdom-py (``urdf_parser_py``), checked,
and reduced to the serial chain between two links with its forward kinematics in CasADi SX
and numpy.

A :class:`Chain` goes from ``base_link`` to ``ee_link``. Its moving joints (revolute,
continuous, prismatic; URDF order from the base outwards) each carry their origin relative to
the child frame of the previous moving joint (fixed joints in between are folded into it);
``mount`` is the constant transform base_link -> parent frame of the first moving joint and
``tip`` the one from the child frame of the last moving joint to ``ee_link``. Following the
URDF convention, a joint's motion acts in its frame *after* the origin: a revolute joint
rotates by ``q`` [rad] about ``axis``, a prismatic one translates by ``q * axis`` [m].

Rotations about a coordinate axis use the elementary matrices (exact zeros and ones, so
axis-aligned chains such as the IF1 give the same expressions as a hand-written chain);
other axes use Rodrigues' formula.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
from urdf_parser_py import urdf as urdf_model
from urdf_parser_py.xml_reflection import core as xml_core

from slq_mpc.errors import ConfigError
from slq_mpc.models.spatial import axis_angle_np, axis_angle_sx, rot_np, rot_sx, rpy_np

MOVING = ('revolute', 'continuous', 'prismatic')


@dataclass(frozen=True)
class Transform:
    """A constant frame transform: origin ``xyz`` (3,) [m] and rotation ``rot`` (3, 3)."""

    xyz: np.ndarray
    rot: np.ndarray

    def then(self, other: 'Transform') -> 'Transform':
        """This transform followed by ``other`` (expressed in this one's child frame)."""
        return Transform(self.xyz + self.rot @ other.xyz, self.rot @ other.rot)

    @staticmethod
    def identity() -> 'Transform':
        return Transform(np.zeros(3), np.eye(3))


@dataclass(frozen=True)
class ChainJoint:
    """A moving joint of the chain.

    kind: 'revolute', 'continuous' or 'prismatic';  origin: from the previous moving joint's
    child frame;  rotated: False when the origin has no rotation;  axis: (3,) unit vector in
    the joint frame;  axis_index: 0/1/2 when ``axis`` is +-x/y/z (else -1), axis_sign +-1;
    lower, upper: position limits [rad or m] (+-inf for continuous);  velocity: speed limit
    [rad/s or m/s] (URDF values; the robot YAML may override them).
    """

    name: str
    kind: str
    origin: Transform
    rotated: bool
    axis: np.ndarray
    axis_index: int
    axis_sign: float
    lower: float
    upper: float
    velocity: float


@dataclass(frozen=True)
class Chain:
    """Serial chain base_link -> ee_link (see the module docstring)."""

    base_link: str
    ee_link: str
    mount: Transform
    joints: tuple[ChainJoint, ...]
    tip: Transform

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)


# ----------------------------------------------------------------------------- parsing
def parse_urdf(text: str, where: str) -> urdf_model.Robot:
    """Parse URDF ``text`` (``where``: its file, for messages); ConfigError if it does not
    parse or if its joints name links it does not have. Unknown tags are ignored."""
    notes: list[str] = []
    previous = xml_core.on_error
    xml_core.on_error = notes.append      # 'Unknown tag ...' warnings: not errors
    try:
        robot = urdf_model.URDF.from_xml_string(text.encode('utf-8'))
    except Exception as exc:  # noqa: BLE001 - lxml, reflection and assertion errors alike
        raise ConfigError(f'{where}: the URDF does not parse: {exc}') from None
    finally:
        xml_core.on_error = previous
    links = {ln.name for ln in robot.links}
    if not links:
        raise ConfigError(f'{where}: the URDF has no links')
    for j in robot.joints:
        for role, link in (('parent', j.parent), ('child', j.child)):
            if link not in links:
                raise ConfigError(f'{where}: joint {j.name!r} names {role} link {link!r}, '
                                  'which the URDF does not define')
        if j.type not in MOVING + ('fixed', 'floating', 'planar'):
            raise ConfigError(f'{where}: joint {j.name!r} has unknown type {j.type!r}')
    parents = [j.child for j in robot.joints]
    twice = sorted({c for c in parents if parents.count(c) > 1})
    if twice:
        raise ConfigError(f'{where}: links {twice} have more than one parent joint: the URDF '
                          'is not a tree')
    return robot


def _origin(j) -> Transform:
    o = j.origin
    xyz = np.asarray(o.xyz if o is not None and o.xyz is not None else [0.0] * 3, float)
    rpy = np.asarray(o.rpy if o is not None and o.rpy is not None else [0.0] * 3, float)
    return Transform(xyz, rpy_np(rpy))


def _path(robot, base_link: str, ee_link: str, where: str) -> list:
    """URDF joints from base_link to ee_link (base first); ConfigError if there is none."""
    links = {ln.name for ln in robot.links}
    for role, link in (('base_link', base_link), ('ee_link', ee_link)):
        if link not in links:
            raise ConfigError(f'{where}: {role} {link!r} is not a link of the URDF (links: '
                              f'{", ".join(sorted(links))})')
    parent = {j.child: j for j in robot.joints}
    path, link = [], ee_link
    while link != base_link:
        if link not in parent:
            raise ConfigError(f'{where}: no serial chain from base_link {base_link!r} to '
                              f'ee_link {ee_link!r}: {base_link!r} is not an ancestor of '
                              f'{ee_link!r} in the URDF tree')
        path.append(parent[link])
        link = parent[link].parent
    return path[::-1]


def _axis(j, where: str) -> tuple[np.ndarray, int, float]:
    a = np.asarray(j.axis if j.axis is not None else [1.0, 0.0, 0.0], float)
    n = float(np.linalg.norm(a))
    if not (np.all(np.isfinite(a)) and n > 1e-12):
        raise ConfigError(f'{where}: joint {j.name!r} has a zero or non-finite axis {list(a)}')
    a = a / n
    hits = np.flatnonzero(np.abs(a) == 1.0)
    if len(hits) == 1:
        return a, int(hits[0]), float(a[hits[0]])
    return a, -1, 1.0


def _limits(j, overrides: dict, where: str) -> tuple[float, float, float]:
    """(lower, upper, velocity) of joint ``j``: URDF values, replaced by ``overrides``."""
    lim = j.limit
    lo = hi = vel = None
    if j.type == 'continuous':
        lo, hi = -np.inf, np.inf
    elif lim is not None:
        lo, hi = lim.lower, lim.upper
    if lim is not None and lim.velocity is not None:
        vel = lim.velocity
    lo = overrides.get('lower', lo)
    hi = overrides.get('upper', hi)
    vel = overrides.get('velocity', vel)
    if lo is None or hi is None or vel is None:
        raise ConfigError(f'{where}: joint {j.name!r} has no <limit> '
                          f'{"velocity" if j.type == "continuous" else "lower/upper/velocity"}'
                          '; add it to the URDF or set joints.' + j.name + ' in the robot '
                          'YAML')
    lo, hi, vel = float(lo), float(hi), float(vel)
    if not (lo < hi and not np.isnan(lo) and not np.isnan(hi)):
        raise ConfigError(f'{where}: joint {j.name!r} limits need lower < upper, got '
                          f'[{lo}, {hi}]')
    if not (vel > 0 and np.isfinite(vel)):
        raise ConfigError(f'{where}: joint {j.name!r} velocity limit must be finite and > 0, '
                          f'got {vel}')
    return lo, hi, vel


def extract_chain(robot, base_link: str, ee_link: str, where: str,
                  overrides: dict | None = None) -> Chain:
    """The serial chain base_link -> ee_link of a parsed URDF (see :class:`Chain`).

    overrides: ``{joint name: {'lower', 'upper', 'velocity'}}`` replacing URDF limits.
    ConfigError names the element if a link is missing, the links are not on one branch,
    a chain joint is floating, planar or a mimic joint, or lacks limits.
    """
    overrides = dict(overrides or {})
    pending, mount, joints = Transform.identity(), None, []
    for j in _path(robot, base_link, ee_link, where):
        if j.type in ('floating', 'planar'):
            raise ConfigError(f'{where}: chain joint {j.name!r} is {j.type}: the arm chain '
                              'may hold revolute, continuous, prismatic and fixed joints only')
        if j.mimic is not None and j.type != 'fixed':
            raise ConfigError(f'{where}: chain joint {j.name!r} mimics {j.mimic.joint!r}: a '
                              'mimic joint cannot be a planning variable')
        if j.type == 'fixed':
            pending = pending.then(_origin(j))
            continue
        if mount is None:     # fixed joints before the first moving joint: the mount
            mount, origin = pending, _origin(j)
        else:
            origin = pending.then(_origin(j))
        axis, idx, sign = _axis(j, where)
        lo, hi, vel = _limits(j, overrides.pop(j.name, {}), where)
        joints.append(ChainJoint(j.name, j.type, origin,
                                 not np.array_equal(origin.rot, np.eye(3)), axis, idx, sign,
                                 lo, hi, vel))
        pending = Transform.identity()
    if not joints:
        raise ConfigError(f'{where}: the chain from {base_link!r} to {ee_link!r} has no '
                          'revolute, continuous or prismatic joint')
    if overrides:
        raise ConfigError(f'{where}: joints {sorted(overrides)} are not moving joints of the '
                          f'chain {base_link!r} -> {ee_link!r} (chain: '
                          f'{", ".join(j.name for j in joints)})')
    return Chain(base_link, ee_link, mount, tuple(joints), pending)


def transform_between(robot, from_link: str, to_link: str, where: str) -> Transform:
    """Constant transform ``from_link`` -> ``to_link`` along fixed joints only (e.g. the URDF
    root -> base_link); ConfigError if a moving joint lies between them."""
    T = Transform.identity()
    for j in _path(robot, from_link, to_link, where):
        if j.type != 'fixed':
            raise ConfigError(f'{where}: joint {j.name!r} between {from_link!r} and '
                              f'{to_link!r} is {j.type}; base_link must be rigidly attached '
                              'to the URDF root')
        T = T.then(_origin(j))
    return T


def read_urdf(path: Path) -> str:
    """The text of the URDF file ``path``; ConfigError if it cannot be read."""
    try:
        return Path(path).read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f'{path}: cannot read the URDF: {exc}') from None


# ----------------------------------------------------------------------------- kinematics
def _joint_rot_sx(j: ChainJoint, q) -> ca.SX:
    if j.axis_index >= 0:
        return rot_sx(j.axis_index, q if j.axis_sign > 0 else -q)
    return axis_angle_sx(j.axis, q)


def _joint_rot_np(j: ChainJoint, q: float) -> np.ndarray:
    if j.axis_index >= 0:
        return rot_np(j.axis_index, q if j.axis_sign > 0 else -q)
    return axis_angle_np(j.axis, q)


def fk_sx(chain: Chain, q: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Chain forward kinematics as SX: q (n, 1) -> ee_link origin (3, 1) [m] and rotation
    (3, 3), both in the base_link frame."""
    p = ca.SX.zeros(3, 1)
    R = ca.SX.eye(3)
    for i, j in enumerate(chain.joints):
        p = p + ca.mtimes(R, ca.DM(j.origin.xyz))
        if j.rotated:
            R = ca.mtimes(R, ca.DM(j.origin.rot))
        if j.kind == 'prismatic':
            p = p + ca.mtimes(R, ca.DM(j.axis)) * q[i]
        else:
            R = ca.mtimes(R, _joint_rot_sx(j, q[i]))
    if np.any(chain.tip.xyz != 0.0):
        p = p + ca.mtimes(R, ca.DM(chain.tip.xyz))
    R = ca.mtimes(R, ca.DM(chain.tip.rot))
    Rm = ca.DM(chain.mount.rot)
    return ca.DM(chain.mount.xyz) + ca.mtimes(Rm, p), ca.mtimes(Rm, R)


def fk_np(chain: Chain, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """numpy twin of :func:`fk_sx`: q (n,) -> position (3,) [m], rotation (3, 3)."""
    p = np.zeros(3)
    R = np.eye(3)
    for i, j in enumerate(chain.joints):
        p = p + R @ j.origin.xyz
        if j.rotated:
            R = R @ j.origin.rot
        if j.kind == 'prismatic':
            p = p + (R @ j.axis) * q[i]
        else:
            R = R @ _joint_rot_np(j, q[i])
    if np.any(chain.tip.xyz != 0.0):
        p = p + R @ chain.tip.xyz
    R = R @ chain.tip.rot
    return chain.mount.xyz + chain.mount.rot @ p, chain.mount.rot @ R


def fk_np_batch(chain: Chain, q: np.ndarray) -> np.ndarray:
    """ee_link origins for many configurations: q (N, n) -> (N, 3) [m], base_link frame."""
    q = np.atleast_2d(np.asarray(q, float))
    n = q.shape[0]
    p = np.zeros((n, 3))
    R = np.tile(np.eye(3), (n, 1, 1))
    for i, j in enumerate(chain.joints):
        p = p + R @ j.origin.xyz
        if j.rotated:
            R = R @ j.origin.rot
        if j.kind == 'prismatic':
            p = p + (R @ j.axis) * q[:, i:i + 1]
        else:
            R = R @ np.stack([_joint_rot_np(j, a) for a in q[:, i]])
    p = p + R @ chain.tip.xyz
    return chain.mount.xyz + p @ chain.mount.rot.T
