"""Shared helpers for the slq_mpc nodes: parameter specs, validation and ``main`` plumbing."""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.parameter import Parameter

from slq_mpc.config import config_path


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    ``lo``/``hi`` bound a number or every element of a number array (inclusive);
    ``length`` fixes the length of an array; ``read_only`` parameters can only be
    set at start-up (params file or ``-p``).
    """

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    length: int | None = None
    read_only: bool = False
    choices: tuple[str, ...] | None = None

    def descriptor(self) -> ParameterDescriptor:
        """The ROS descriptor (description, range, read-only)."""
        d = ParameterDescriptor(name=self.name, description=self.description,
                                read_only=self.read_only)
        extra = []
        if self.length is not None:
            extra.append(f'length {self.length}')
        if self.choices:
            extra.append('one of ' + ', '.join(self.choices))
        if isinstance(self.default, float) and self.lo is not None and self.hi is not None:
            d.floating_point_range = [FloatingPointRange(from_value=float(self.lo),
                                                         to_value=float(self.hi), step=0.0)]
        elif (isinstance(self.default, int) and not isinstance(self.default, bool)
              and self.lo is not None and self.hi is not None):
            d.integer_range = [IntegerRange(from_value=int(self.lo), to_value=int(self.hi),
                                            step=0)]
        elif self.lo is not None or self.hi is not None:
            extra.append(f'each element in [{self.lo}, {self.hi}]')
        d.additional_constraints = '; '.join(extra)
        return d

    def check(self, value: Any) -> str:
        """'' if ``value`` is acceptable, else the reason."""
        vals = value if isinstance(value, (list, tuple)) or hasattr(value, '__len__') and \
            not isinstance(value, str) else None
        if vals is not None:
            if self.length is not None and len(vals) != self.length:
                return f'{self.name} needs {self.length} values, got {len(vals)}'
            items = list(vals)
        else:
            items = [value]
        for v in items:
            if isinstance(v, float) and not math.isfinite(v):
                return f'{self.name} must be finite, got {v}'
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                if self.lo is not None and v < self.lo:
                    return f'{self.name}={v} is below {self.lo}'
                if self.hi is not None and v > self.hi:
                    return f'{self.name}={v} is above {self.hi}'
            if self.choices and v not in self.choices:
                return f'{self.name}={v!r} is not one of {self.choices}'
        return ''


def declare_all(node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on ``node``; return the current values; raise ValueError if invalid."""
    out = {}
    for s in specs:
        p = node.declare_parameter(s.name, s.default, s.descriptor())
        v = p.value
        if isinstance(v, (list, tuple)) or (hasattr(v, 'tolist') and not isinstance(v, str)):
            v = list(v)
        why = s.check(v)
        if why:
            raise ValueError(f'parameter {why}')
        out[s.name] = v
    return out


def validator(specs: Sequence[ParamSpec],
              extra: Callable[[dict[str, Any]], str] | None = None
              ) -> Callable[[list[Parameter]], SetParametersResult]:
    """An ``add_on_set_parameters_callback`` that checks ranges/lengths (and ``extra``)."""
    by_name = {s.name: s for s in specs}

    def _cb(params: list[Parameter]) -> SetParametersResult:
        changes = {}
        for p in params:
            s = by_name.get(p.name)
            if s is None:
                continue
            v = list(p.value) if isinstance(p.value, (list, tuple)) or \
                hasattr(p.value, 'tolist') else p.value
            why = s.check(v)
            if why:
                return SetParametersResult(successful=False, reason=why)
            changes[p.name] = v
        if extra is not None:
            why = extra(changes)
            if why:
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    return _cb


def ros_args(argv: Sequence[str] | None, config_name: str, prog: str) -> tuple[list[str], str]:
    """Full rclpy argv and the params file used.

    ``prog`` + default ``--params-file config/<config_name>.yaml`` + the user's args; the
    default file is prepended only when the user passes no ``--params-file`` of their own
    (then the second value is ``'(user --params-file)'``).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if '--params-file' in argv:
        return [prog] + argv, '(user --params-file)'
    path = str(config_path(config_name))
    return [prog, '--ros-args', '--params-file', path] + argv, path


def help_text(prog: str, summary: str, specs: Sequence[ParamSpec]) -> str:
    """A ``--help`` text listing every parameter with default and description."""
    lines = [f'usage: {prog} [--ros-args [-p name:=value] [--params-file FILE] ...]', '',
             summary, '', 'parameters (defaults from config/):']
    for s in specs:
        lines.append(f'  {s.name} (default {s.default!r}): {s.description}')
    return '\n'.join(lines)


EXECUTORS = ('events', 'single')   #: values of the nodes' ``executor`` parameter


def executor_for(kind: str, logger=None):
    """``'single'``: rclpy's SingleThreadedExecutor; ``'events'``: rclpy.experimental.
    EventsExecutor (less CPU per message and timer; ROS-time timers follow /clock, checked
    with rclpy 7.1.6), or SingleThreadedExecutor with a warning where rclpy has none."""
    from rclpy.executors import SingleThreadedExecutor
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            if logger is not None:
                logger.warning('this rclpy has no EventsExecutor; using SingleThreadedExecutor')
            return SingleThreadedExecutor()
        return EventsExecutor()
    if kind not in EXECUTORS:
        raise ValueError(f'executor must be one of {EXECUTORS}, got {kind!r}')
    return SingleThreadedExecutor()


def spin_for(executor, duration_s: float) -> None:
    """Run ``executor``'s callbacks for ``duration_s`` of wall time (a monitor loop then
    does its checks once per slice, not once per message)."""
    t_end = time.monotonic() + duration_s
    while (left := t_end - time.monotonic()) > 0.0:
        executor.spin_once(timeout_sec=left)


def run_node(make_node, params_file: str, make_executor=None,
             config_errors: tuple = (), prog: str = 'node') -> int:
    """Create a node with ``make_node()`` (after ``rclpy.init``), spin it until shutdown or
    Ctrl-C, then destroy it and shut rclpy down; returns the exit code: 0, 1 when the node
    sets ``failed`` (it shut the context down itself), 2 for one of ``config_errors``
    (printed as ``prog: message``, no traceback).

    ``make_executor(node)`` picks the executor (default: :func:`executor_for` the node's
    ``executor`` parameter; SingleThreadedExecutor for a node without one). Spins in
    0.1 s slices: EventsExecutor.spin() does not return after a signal-triggered shutdown
    (rclpy 7.1.x, seen here), spin_once does. An exception raised because a signal shut the
    context down during start-up is a clean exit, not an error.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    node = None
    try:
        node = make_node()
        node.get_logger().info(f'parameters from {params_file}')
        if make_executor is not None:
            executor = make_executor(node)
        else:
            kind = (node.get_parameter('executor').value if node.has_parameter('executor')
                    else 'single')
            executor = executor_for(kind, node.get_logger())
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except config_errors as exc:
        print(f'{prog}: {exc}', file=sys.stderr)
        return 2
    except Exception:  # noqa: BLE001 - a signal during start-up invalidates the context
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 1 if getattr(node, 'failed', False) else 0


def store_params(values: dict[str, Any], params) -> None:
    """Copy accepted parameter values into ``values`` (arrays as lists), by name."""
    for p in params:
        if p.name in values:
            val = p.value
            values[p.name] = val if isinstance(val, (str, float, int, bool)) else list(val)
