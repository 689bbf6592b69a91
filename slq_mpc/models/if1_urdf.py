"""Generate a PyBullet-ready URDF of the IF1 from :class:`If1Params` (ROS-free).

Links: ``base_link`` (frame = base reference point on the ground, x forward, z up; hull and
two track boxes), ``arm_base_link`` (fixed at the arm mount pose), ``link_1`` .. ``link_6``
(six revolute joints ``joint_1`` .. ``joint_6`` with the config limits and speeds; link_6 is
the flange) and ``tool0`` (fixed, flange rotated by tool0_rpy). Every link has an inertial;
visuals and collisions are simple boxes and cylinders.

PyBullet note: ``resetBasePositionAndOrientation`` places the base *inertial* frame, which is
offset from ``base_link`` by :func:`base_inertial_offset`. Link indices in PyBullet follow the
joint order: 0 = arm_base_link, 1..6 = link_1..link_6, 7 = tool0 (:data:`PYBULLET_LINK_INDEX`).
"""
from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from slq_mpc.models.if1_params import If1Params

AXIS_XYZ = {0: '1 0 0', 1: '0 1 0', 2: '0 0 1'}
# per-link (mass [kg], cylinder radius [m]) for the arm; masses sum to the 440 kg [C] arm
_ARM_LINKS = [(40.0, 0.22), (120.0, 0.18), (90.0, 0.15), (60.0, 0.12), (80.0, 0.10),
              (40.0, 0.08), (10.0, 0.06)]
PYBULLET_LINK_INDEX = {'arm_base_link': 0, 'link_1': 1, 'link_2': 2, 'link_3': 3,
                       'link_4': 4, 'link_5': 5, 'link_6': 6, 'tool0': 7}


def _f(v) -> str:
    return ' '.join(repr(float(a)) for a in np.asarray(v, float).reshape(-1))


def _box_inertia(m: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    return (m * (sy ** 2 + sz ** 2) / 12, m * (sx ** 2 + sz ** 2) / 12,
            m * (sx ** 2 + sy ** 2) / 12)


def _inertial(m: float, xyz, diag) -> str:
    ixx, iyy, izz = (max(float(d), 1e-6) for d in diag)
    return (f'    <inertial><origin xyz="{_f(xyz)}" rpy="0 0 0"/><mass value="{m!r}"/>'
            f'<inertia ixx="{ixx!r}" ixy="0" ixz="0" iyy="{iyy!r}" iyz="0" izz="{izz!r}"/>'
            f'</inertial>\n')


def _shape(kind: str, geom: str, xyz, rpy=(0, 0, 0), color: str | None = None) -> str:
    mat = (f'<material name="{color}"/>' if color else '')
    body = f'<origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/><geometry>{geom}</geometry>'
    if kind == 'visual':
        return f'    <visual>{body}{mat}</visual>\n'
    return f'    <collision>{body}</collision>\n'


def _both(geom: str, xyz, rpy=(0, 0, 0), color: str | None = None) -> str:
    return _shape('visual', geom, xyz, rpy, color) + _shape('collision', geom, xyz, rpy)


def _segment(v: np.ndarray, radius: float, color: str) -> str:
    """Cylinder from the link origin to point v (axis-aligned segments), or a small sphere."""
    n = float(np.linalg.norm(v))
    if n < 1e-9:
        return _both(f'<sphere radius="{radius!r}"/>', (0, 0, 0), color=color)
    ax = int(np.argmax(np.abs(v)))
    rpy = {0: (0, np.pi / 2, 0), 1: (np.pi / 2, 0, 0), 2: (0, 0, 0)}[ax]
    return _both(f'<cylinder radius="{radius!r}" length="{n!r}"/>', v / 2, rpy, color)


def base_inertial_offset(params: If1Params) -> np.ndarray:
    """Base inertial origin in the ``base_link`` frame (3,) [m] (what PyBullet's base pose is)."""
    return np.asarray(params.base_geometry.get('com_xyz', [0.0, 0.0, 0.45]), float)


def urdf_string(params: If1Params, name: str = 'if1') -> str:
    """The URDF text of the IF1 for ``params``."""
    g = params.base_geometry
    deck = float(params.mount_xyz[2])
    length, width = float(g.get('length', 1.6)), float(g.get('width', 0.7))
    hull_h = float(g.get('hull_height', 0.5))
    tl, tw, th = (float(g.get(k, d)) for k, d in (
        ('track_length', 1.35), ('track_width', 0.25), ('track_height', 0.45)))
    m_base = float(g.get('mass_kg', 1060.0))
    out = [f'<?xml version="1.0"?>\n<robot name={quoteattr(name)}>\n',
           '  <material name="yellow"><color rgba="0.95 0.7 0.1 1"/></material>\n',
           '  <material name="grey"><color rgba="0.3 0.3 0.3 1"/></material>\n',
           '  <material name="orange"><color rgba="0.9 0.4 0.1 1"/></material>\n']
    # ---- base
    out.append('  <link name="base_link">\n')
    out.append(_inertial(m_base, base_inertial_offset(params),
                         _box_inertia(m_base, length, 2 * params.b + tw, deck)))
    out.append(_both(f'<box size="{_f([length, width, hull_h])}"/>',
                     (0, 0, deck - hull_h / 2), color='yellow'))
    for side in (1, -1):
        out.append(_both(f'<box size="{_f([tl, tw, th])}"/>', (0, side * params.b, th / 2),
                         color='grey'))
    out.append('  </link>\n')
    # ---- arm
    arm = params.arm
    link_names = ['arm_base_link'] + [f'link_{i + 1}' for i in range(6)]
    nexts = list(arm.origins) + [np.array([0.0, 0.0, 0.0])]
    for k, ln in enumerate(link_names):
        m, rad = _ARM_LINKS[k]
        seg = np.asarray(nexts[k], float)
        ext = np.abs(seg) + 2 * rad
        out.append(f'  <link name="{ln}">\n')
        out.append(_inertial(m, seg / 2, _box_inertia(m, *ext)))
        out.append(_segment(seg, rad, 'orange' if k else 'grey'))
        out.append('  </link>\n')
    out.append('  <link name="tool0">\n')
    out.append(_inertial(0.01, (0, 0, 0), (1e-5, 1e-5, 1e-5)))
    out.append(_both('<box size="0.02 0.02 0.02"/>', (0, 0, 0.01), color='grey'))
    out.append('  </link>\n')
    out.append('  <joint name="arm_mount" type="fixed"><parent link="base_link"/>'
               f'<child link="arm_base_link"/><origin xyz="{_f(params.mount_xyz)}" '
               f'rpy="{_f(params.mount_rpy)}"/></joint>\n')
    for i in range(6):
        out.append(
            f'  <joint name={quoteattr(arm.names[i])} type="revolute">'
            f'<parent link="{link_names[i]}"/><child link="{link_names[i + 1]}"/>'
            f'<origin xyz="{_f(arm.origins[i])}" rpy="0 0 0"/>'
            f'<axis xyz="{AXIS_XYZ[arm.axes[i]]}"/>'
            f'<limit lower="{float(arm.q_lower[i])!r}" upper="{float(arm.q_upper[i])!r}" '
            f'effort="10000" velocity="{float(arm.qd_max[i])!r}"/>'
            f'<dynamics damping="0.0" friction="0.0"/></joint>\n')
    out.append('  <joint name="joint_6-tool0" type="fixed"><parent link="link_6"/>'
               f'<child link="tool0"/><origin xyz="0 0 0" rpy="{_f(arm.tool0_rpy)}"/>'
               '</joint>\n')
    out.append('</robot>\n')
    return ''.join(out)


def write_if1_urdf(path, params: If1Params | None = None, name: str = 'if1') -> Path:
    """Write the IF1 URDF to ``path`` (parent dirs created) and return it as a Path."""
    params = params or If1Params.from_config()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(urdf_string(params, name), encoding='utf-8')
    return path
