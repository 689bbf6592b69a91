"""Where the node processes spend their CPU: py-spy sampling profiles of running processes.

:class:`ProcessProfiles` attaches ``py-spy record`` (the ``profile`` extra; non-blocking,
only samples where a thread is on the CPU) to each process for a fixed wall time and reduces
the collapsed stacks to the functions that take the most CPU: by *self* time (the innermost
frame) and by *inclusive* time of this
package's functions.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

PACKAGE_MARK = 'slq_mpc/'


@dataclass(frozen=True)
class ProfileSummary:
    """One process's profile: samples on the CPU, the top functions by self and by
    inclusive share of those samples [0, 1]."""

    samples: int
    top_self: list
    top_inclusive: list

    def as_dict(self) -> dict:
        return {'samples': self.samples, 'top_self': self.top_self,
                'top_inclusive': self.top_inclusive}


def py_spy() -> str | None:
    """The py-spy executable (on PATH or beside this Python), or None when not installed."""
    return shutil.which('py-spy') or shutil.which('py-spy', path=str(Path(sys.executable).parent))


def _frame(frame: str) -> tuple[str, bool]:
    """'func (path/to/file.py:12)' -> ('func (file.py)', whether it is this package's);
    native frames unchanged."""
    name, _, where = frame.partition(' (')
    if not where:
        return name, False
    path = where.rstrip(')').rsplit(':', 1)[0]
    if PACKAGE_MARK in path:
        return f'{name} (slq_mpc/{path.split(PACKAGE_MARK, 1)[1]})', True
    return f'{name} ({Path(path).name})', False


def summarize_collapsed(text: str, top: int = 12) -> ProfileSummary:
    """Reduce py-spy's collapsed stacks (``frame;frame;... count`` per line, outermost
    first) to the top functions by self and by inclusive share of the samples (inclusive:
    this package's functions only)."""
    self_t, incl, total = Counter(), Counter(), 0
    for line in text.splitlines():
        stack, _, count = line.rpartition(' ')
        if not stack or not count.isdigit():
            continue
        n = int(count)
        frames = [_frame(f) for f in stack.split(';') if f]
        total += n
        self_t[frames[-1][0]] += n
        for name in {f for f, ours in frames if ours}:
            incl[name] += n

    def share(c: Counter) -> list:
        return [[k, v / total] for k, v in c.most_common(top)] if total else []

    return ProfileSummary(total, share(self_t), share(incl))


class ProcessProfiles:
    """``py-spy record`` attached to processes ({name: pid}) for ``duration_s`` of wall
    time, writing ``<out_dir>/<name>.txt``; :meth:`collect` waits and summarises."""

    def __init__(self, pids: dict, duration_s: float, out_dir: Path, rate_hz: int = 200):
        exe = py_spy()
        if exe is None:
            raise FileNotFoundError("py-spy is not installed (pip install -e '.[profile]')")
        out_dir.mkdir(parents=True, exist_ok=True)
        self._procs = {}
        for name, pid in pids.items():
            path = out_dir / f'{name}.txt'
            cmd = [exe, 'record', '--pid', str(pid), '--duration', str(int(duration_s)),
                   '--rate', str(rate_hz), '--format', 'raw', '--nonblocking',
                   '--output', str(path)]
            self._procs[name] = (subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                                                  stderr=subprocess.PIPE, text=True), path)

    def collect(self, timeout_s: float = 60.0) -> dict:
        """{name: ProfileSummary as dict, or {'error': ...}} once every recorder ended."""
        out = {}
        for name, (proc, path) in self._procs.items():
            try:
                _, err = proc.communicate(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                _, err = proc.communicate()
            if path.exists() and path.stat().st_size:
                out[name] = summarize_collapsed(path.read_text()).as_dict()
            else:
                out[name] = {'error': (err or '').strip().splitlines()[-1:] or ['no samples']}
        return out
