"""Start, watch and stop the node processes of the running system (one module for the demo,
the soak, the benchmarks and the tests).

Each node runs as ``python -m slq_mpc.cli <node> --ros-args ...`` in a process of its own,
with DDS on loopback unless the caller's environment says otherwise, its own
``ROS_DOMAIN_ID`` and its log in ``<run_dir>/<name>.log``.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from slq_mpc.env import apply_ros_env_defaults

#: Scheduling: the recorder and the planner yield the CPU to the controller and the
#: simulator when the 2 cores are contended (raising niceness needs no privileges).
NICENESS = {'recorder': 10, 'planner': 5}


def system_env(domain_id: int, base: dict | None = None) -> dict:
    """The environment of the node processes: ``base`` (default: this process's) with DDS
    on loopback unless already chosen, ``ROS_DOMAIN_ID`` and unbuffered output."""
    env = apply_ros_env_defaults(dict(os.environ if base is None else base))
    env['ROS_DOMAIN_ID'] = str(int(domain_id))
    env['PYTHONUNBUFFERED'] = '1'
    return env


def ros_params(values: dict) -> list[str]:
    """``['-p', 'name:=value', ...]`` for ``values`` (floats kept floats, lists as YAML)."""
    out = []
    for k, v in values.items():
        if isinstance(v, bool):
            text = 'true' if v else 'false'
        elif isinstance(v, (list, tuple)):
            text = '[' + ','.join(repr(float(a)) if isinstance(a, (int, float)) else str(a)
                                  for a in v) + ']'
        elif isinstance(v, float):
            text = repr(v)
        else:
            text = str(v)
        out += ['-p', f'{k}:={text}']
    return out


def node_command(node: str, params: dict | None = None, namespace: str = '',
                 sim_time: bool = True) -> list[str]:
    """The ``slq-mpc`` arguments of one node: ROS parameters, sim time, namespace."""
    values = dict(params or {})
    if sim_time and node != 'simulator':
        values['use_sim_time'] = True
    args = [node, '--ros-args', *ros_params(values)]
    if namespace:
        args += ['-r', f'__ns:={namespace}']
    return args


@dataclass
class _Child:
    popen: subprocess.Popen
    log: object


class NodeProcesses:
    """The node processes of one run; logs go to ``<run_dir>/<name>.log``."""

    def __init__(self, run_dir: Path, env: dict):
        self.run_dir, self.env = Path(run_dir), env
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._children: dict[str, _Child] = {}

    def __enter__(self) -> 'NodeProcesses':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self, name: str, args: list[str], nice: int | None = None,
              prefix: list[str] | None = None, env: dict | None = None) -> None:
        """Start ``slq-mpc ARGS`` as ``name`` (niceness :data:`NICENESS` unless given).

        ``prefix``: a command that execs the node, e.g. ``['ip', 'netns', 'exec', NS]``
        (another network namespace, docs/two_hosts.md); ``env``: variables set on top of
        the run's environment for this process only.
        """
        inc = NICENESS.get(name.split('/')[-1], 0) if nice is None else nice
        log = open(self.run_dir / f'{name.replace("/", "_")}.log', 'w')
        popen = subprocess.Popen(
            [*(prefix or ()), sys.executable, '-u', '-m', 'slq_mpc.cli', *args],
            env=dict(self.env, **env) if env else self.env, stdout=log,
            stderr=subprocess.STDOUT, start_new_session=True,
            preexec_fn=(lambda: os.nice(inc)) if inc else None)
        self._children[name] = _Child(popen, log)

    @property
    def names(self) -> list[str]:
        return list(self._children)

    def pid(self, name: str) -> int:
        return self._children[name].popen.pid

    def dead(self) -> list[str]:
        """Names of the processes that have exited."""
        return [n for n, c in self._children.items() if c.popen.poll() is not None]

    def returncode(self, name: str) -> int | None:
        return self._children[name].popen.poll()

    def log_tail(self, name: str, lines: int = 15) -> str:
        path = self.run_dir / f'{name.replace("/", "_")}.log'
        return '\n'.join(path.read_text(errors='replace').splitlines()[-lines:])

    def rss_kib(self, name: str) -> int | None:
        """Resident set size of ``name`` [KiB], None if it is gone."""
        return rss_kib(self.pid(name))

    def stop(self, names: list[str] | None = None, timeout: float = 10.0) -> dict:
        """SIGINT, then SIGKILL after ``timeout``; returns the exit codes by name."""
        names = list(self._children) if names is None else names
        for n in names:
            c = self._children.get(n)
            if c is not None and c.popen.poll() is None:
                c.popen.send_signal(signal.SIGINT)
        codes = {}
        for n in names:
            c = self._children.pop(n, None)
            if c is None:
                continue
            try:
                codes[n] = c.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                c.popen.kill()
                codes[n] = c.popen.wait(5)
            c.log.close()
        return codes


def rss_kib(pid: int) -> int | None:
    """Resident set size of process ``pid`` [KiB] (VmRSS of /proc/PID/status), None if gone."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None
