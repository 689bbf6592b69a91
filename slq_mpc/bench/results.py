"""Where published results live: ``docs/results/<name>.json`` of the source tree.

Every benchmark and ``slq-mpc demo`` writes its JSON (with a ``meta`` block:
:func:`slq_mpc.bench.common.run_metadata`) there unless ``--json PATH`` says otherwise;
``slq-mpc report`` renders the tables of README.md and docs/*.md from those files
(:mod:`slq_mpc.bench.report`).
"""
from __future__ import annotations

import os
from pathlib import Path

#: environment variable that overrides the results directory
RESULTS_ENV = 'SLQ_MPC_RESULTS'


def source_root() -> Path | None:
    """The source tree this package runs from (the directory holding README.md, docs/ and
    slq_mpc/), or None for an installed copy."""
    root = Path(__file__).resolve().parents[2]
    if (root / 'README.md').is_file() and (root / 'docs').is_dir():
        return root
    return None


def results_dir() -> Path:
    """``$SLQ_MPC_RESULTS`` if set, else ``docs/results`` of the source tree, else
    ``docs/results`` under the current directory."""
    env = os.environ.get(RESULTS_ENV)
    if env:
        return Path(env)
    root = source_root()
    return (root if root is not None else Path.cwd()) / 'docs' / 'results'


def json_path(given: Path | None, name: str) -> Path:
    """The JSON a command writes: ``given`` (its ``--json``) or ``results_dir()/<name>.json``."""
    return Path(given) if given is not None else results_dir() / f'{name}.json'


def json_help(name: str) -> str:
    """The ``--json`` option's help text of a command whose default is ``<name>.json``."""
    return f'output JSON path (default: docs/results/{name}.json)'
