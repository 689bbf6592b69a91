"""ROS interface lookup for bags: message classes, ``.msg`` definitions, REP-2011 type hashes.

Works from the PyPI wheels (which ship ``share/<pkg>/msg/*.msg`` and ``*.json`` next to the
Python packages) as well as from a sourced ROS install (``AMENT_PREFIX_PATH``). Only
:func:`message_class` imports message modules; nothing here imports rclpy.
"""
from __future__ import annotations

import copy
import functools
import hashlib
import importlib
import importlib.util
import json
import os
import re
import sys
from pathlib import Path

from slq_mpc.bags.errors import BagError

RIHS01_PREFIX = 'RIHS01_'
MSG_SEPARATOR = '=' * 80

# rosbag2_storage_mcap's definition search (message_definition_cache.cpp), same semantics.
_TYPENAME_RE = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
_MSG_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string'})


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``'nav_msgs/msg/Odometry'`` or ``'nav_msgs/Odometry'`` -> ``('nav_msgs', 'msg',
    'Odometry')``."""
    m = _TYPENAME_RE.match(type_name or '')
    if not m:
        raise BagError(f'message type name {type_name!r} is not of the form pkg/msg/Type')
    return m.group(1), (m.group(2) or 'msg/').rstrip('/'), m.group(3)


def _share_candidates(package: str) -> list[Path]:
    out: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory
        out.append(Path(get_package_share_directory(package)))
    except Exception:  # noqa: BLE001 - index absent or package not registered there
        pass
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            out.append(Path(prefix) / 'share' / package)
    # The rosidl Python package path: <prefix>/lib/pythonX.Y/site-packages/<pkg>/__init__.py.
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        site = Path(spec.origin).resolve().parent.parent
        out.append(site.parent.parent.parent / 'share' / package)
    out.append(Path(sys.prefix) / 'share' / package)
    return out


@functools.lru_cache(maxsize=None)
def share_dir(package: str) -> Path:
    """The ``share/<package>`` directory holding the package's interface files."""
    for c in _share_candidates(package):
        if c.is_dir():
            return c
    raise BagError(f'interface package {package!r} not found (no share/{package} directory)')


@functools.lru_cache(maxsize=None)
def _msg_text(package: str, kind: str, name: str) -> str:
    path = share_dir(package) / kind / f'{name}.msg'
    try:
        return path.read_text(encoding='utf-8')
    except OSError as exc:
        raise BagError(f'no message definition {package}/{kind}/{name}: {path} '
                       f'cannot be read ({exc})') from None


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _MSG_FIELD_TYPE_RE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if '/' in t else f'{package}/{t}')
    return sorted(deps)  # std::set order, as rosbag2


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """The rosbag2 ``ros2msg`` schema text of ``type_name``.

    The root ``.msg`` text, then every dependency once, depth first, each introduced by a
    line of 80 ``=`` and ``MSG: pkg/Type`` (as rosbag2_storage_mcap writes it).
    """
    seen: set[str] = set()

    def rec(tn: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f'message definition of {type_name} nests too deeply')
        pkg, kind, name = split_type_name(tn)
        text = _msg_text(pkg, kind, name)
        result = text
        for dep in _msg_dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                result += f'\n{MSG_SEPARATOR}\nMSG: {dep}\n' + rec(dep, depth - 1)
        return result

    return rec(type_name, 50)


@functools.lru_cache(maxsize=None)
def type_description(type_name: str) -> dict:
    """The shipped ``type_description_msg`` (TypeDescription as a dict) of ``type_name``."""
    pkg, kind, name = split_type_name(type_name)
    path = share_dir(pkg) / kind / f'{name}.json'
    try:
        with open(path, encoding='utf-8') as fh:
            return json.load(fh)
    except (OSError, ValueError) as exc:
        raise BagError(f'no type description for {type_name}: {path} ({exc})') from None


def compute_type_hash(description: dict) -> str:
    """REP-2011 RIHS01 hash of a TypeDescription dict (``type_description`` +
    ``referenced_type_descriptions``): SHA-256 of its JSON without ``default_value``.

    The JSON form is the one fixed by REP-2011: key order as in the message, ``', '`` and
    ``': '`` separators, ASCII only, references sorted by type name.
    """
    d = copy.deepcopy({'type_description': description['type_description'],
                       'referenced_type_descriptions': sorted(
                           description['referenced_type_descriptions'],
                           key=lambda r: r['type_name'])})
    for td in [d['type_description'], *d['referenced_type_descriptions']]:
        for field in td['fields']:
            field.pop('default_value', None)
    text = json.dumps(d, ensure_ascii=True, allow_nan=False, indent=None,
                      separators=(', ', ': '), sort_keys=False)
    return RIHS01_PREFIX + hashlib.sha256(text.encode('utf-8')).hexdigest()


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """RIHS01 type-description hash of ``type_name`` computed from its type description."""
    pkg, kind, name = split_type_name(type_name)
    return compute_type_hash(type_description(f'{pkg}/{kind}/{name}')['type_description_msg'])


@functools.lru_cache(maxsize=None)
def message_class(type_name: str) -> type:
    """The Python message class of ``type_name`` (``pkg/msg/Type``)."""
    pkg, kind, name = split_type_name(type_name)
    try:
        from rosidl_runtime_py.utilities import get_message  # type: ignore[import-not-found]
    except ImportError:
        get_message = None
    try:
        if get_message is not None and kind == 'msg':
            return get_message(f'{pkg}/{kind}/{name}')
        return getattr(importlib.import_module(f'{pkg}.{kind}'), name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise BagError(f'unknown message type {type_name}: {exc}') from None


def normalize_type_name(type_name: str) -> str:
    """``'pkg/Type'`` or ``'pkg/msg/Type'`` -> ``'pkg/msg/Type'``."""
    pkg, kind, name = split_type_name(type_name)
    return f'{pkg}/{kind}/{name}'
