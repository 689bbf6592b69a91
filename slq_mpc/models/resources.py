"""Robot description files (ROS-free): where ``config/robots/`` is, how ``package://`` and
relative URIs resolve, and a URDF copy a physics engine can load (meshes it cannot read
removed).

``package://NAME/rest`` resolves, in this order, against the directories of the environment
variable ``SLQ_MPC_PACKAGE_PATH`` (``os.pathsep``-separated, each holding package
directories), the ament index (a sourced ROS 2 install: ``share/NAME``) and pip packages
installed with a cmeel prefix (``site-packages/cmeel.prefix/share/NAME``, e.g.
``example-robot-data``).
"""
from __future__ import annotations

import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from slq_mpc.config import config_dir
from slq_mpc.errors import ConfigError

ROBOTS_DIR = 'robots'
#: mesh formats PyBullet's URDF importer reads
PYBULLET_MESHES = ('.stl', '.obj')
#: pip packages that provide URDF packages, for the install hint
PIP_HINT = {'example-robot-data': "pip install 'slq_mpc[robots]' (example-robot-data)"}


def robots_dir() -> Path:
    """``config/robots`` of the installed or source package."""
    return config_dir() / ROBOTS_DIR


def robot_yaml_path(name_or_path: str | Path) -> Path:
    """The YAML of a robot: a name in ``config/robots/`` or a path; ConfigError if absent."""
    s = str(name_or_path)
    if s.endswith(('.yaml', '.yml')) or os.sep in s or '/' in s:
        path = Path(s).expanduser()
    else:
        path = robots_dir() / f'{s}.yaml'
    if not path.is_file():
        known = sorted(p.stem for p in robots_dir().glob('*.yaml'))
        raise ConfigError(f'robot {s!r}: no file {path} (robots in {robots_dir()}: '
                          f'{", ".join(known)})')
    return path


def _ament_share(package: str) -> list[Path]:
    try:   # optional: only with a sourced ROS 2 install
        from ament_index_python.packages import get_package_share_directory
        return [Path(get_package_share_directory(package))]
    except Exception:  # noqa: BLE001 - not installed or package not registered
        return []


def package_roots(package: str) -> list[Path]:
    """Existing directories of ``package`` (see the module docstring for the order)."""
    roots = [Path(d) / package for d in os.environ.get('SLQ_MPC_PACKAGE_PATH', '').split(
        os.pathsep) if d]
    roots += _ament_share(package)
    roots += [Path(e) / 'cmeel.prefix' / 'share' / package for e in sys.path if e]
    return [r for r in roots if r.is_dir()]


def resolve_uri(uri: str, base_dir: Path, where: str) -> Path:
    """The file of ``uri`` (``package://``, ``file://``, absolute or relative to
    ``base_dir``); ConfigError naming ``where`` if a package is not installed."""
    if uri.startswith('package://'):
        package, _, rest = uri[len('package://'):].partition('/')
        roots = package_roots(package)
        for root in roots:
            if (root / rest).exists():
                return root / rest
        hint = PIP_HINT.get(package, 'install it or add its parent directory to '
                            'SLQ_MPC_PACKAGE_PATH')
        found = f'found {", ".join(map(str, roots))} without it' if roots else 'not found'
        raise ConfigError(f'{where}: {uri}: package {package!r} {found}; {hint}')
    if uri.startswith('file://'):
        uri = uri[len('file://'):]
    path = Path(uri).expanduser()
    return path if path.is_absolute() else Path(base_dir) / path


def urdf_for_pybullet(text: str, base_dir: Path) -> tuple[str, list[str]]:
    """A copy of URDF ``text`` for PyBullet: mesh URIs made absolute, visual and collision
    elements whose mesh is missing or not STL/OBJ removed. Returns (text, removed URIs)."""
    root = ET.fromstring(text)
    removed = []
    for link in root.iter('link'):
        for tag in ('visual', 'collision'):
            for el in list(link.findall(tag)):
                mesh = el.find('geometry/mesh')
                if mesh is None:
                    continue
                uri = mesh.get('filename', '')
                try:
                    path = resolve_uri(uri, base_dir, 'mesh')
                except ConfigError:
                    path = None
                if path is None or not path.is_file() or \
                        path.suffix.lower() not in PYBULLET_MESHES:
                    link.remove(el)
                    removed.append(uri)
                else:
                    mesh.set('filename', str(path))
    return ET.tostring(root, encoding='unicode'), removed
