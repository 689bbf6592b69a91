"""Locate and load the YAML files in ``config/`` (installed to ``share/slq_mpc/config``)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import yaml

PACKAGE = 'slq_mpc'


def config_dir() -> Path:
    """The config directory: ament share dir, pip ``<prefix>/share``, or the source tree."""
    candidates = []
    if os.environ.get('SLQ_MPC_CONFIG_DIR'):
        candidates.append(Path(os.environ['SLQ_MPC_CONFIG_DIR']))
    candidates.append(Path(__file__).resolve().parent.parent / 'config')  # source / editable
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)) / 'config')
    except Exception:  # noqa: BLE001 - ament index absent or package not registered
        pass
    candidates.append(Path(sys.prefix) / 'share' / PACKAGE / 'config')
    for c in candidates:
        if c.is_dir():
            return c
    raise FileNotFoundError(f'slq_mpc config directory not found; looked in {candidates}')


def config_path(name: str) -> Path:
    """Path of ``config/<name>`` (``name`` with or without ``.yaml``)."""
    if not name.endswith('.yaml'):
        name += '.yaml'
    p = config_dir() / name
    if not p.is_file():
        raise FileNotFoundError(f'config file {p} not found')
    return p


def load_yaml(name: str) -> dict:
    """Load ``config/<name>.yaml`` as a dict."""
    with open(config_path(name), encoding='utf-8') as fh:
        return yaml.safe_load(fh) or {}


def node_params(name: str, node: str) -> dict:
    """The ``ros__parameters`` of ``node`` in a ROS-style params file (merged with ``/**``)."""
    data = load_yaml(name)
    out = dict((data.get('/**') or {}).get('ros__parameters', {}))
    out.update((data.get(node) or {}).get('ros__parameters', {}))
    return out
