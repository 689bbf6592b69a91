"""``main()`` plumbing shared by the nodes, after the ros2/examples pattern: init, spin inside
try, Ctrl-C and external shutdown are a clean exit, a bad parameter is one line and exit
status 2, and finally the node is destroyed and rclpy shut down."""
from __future__ import annotations

import signal
import sys
import threading
import time
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from slq_mpc.env import apply_ros_env_defaults
from slq_mpc.errors import ConfigError
from slq_mpc.mpc.scheduling import make_realtime
from slq_mpc.ros.params import help_text
from slq_mpc.settings import setting

EXECUTORS = ('events', 'single')   #: values of the nodes' ``executor`` parameter


def executor_for(kind: str, logger=None):
    """``'single'``: rclpy's SingleThreadedExecutor; ``'events'``: rclpy.experimental.
    EventsExecutor (less CPU per message and timer; ROS-time timers follow /clock), or
    SingleThreadedExecutor with a warning where rclpy has none."""
    if kind not in EXECUTORS:
        raise ConfigError(f'executor must be one of {EXECUTORS}, got {kind!r}')
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor   # rclpy >= 7.1.4
        except ImportError:
            if logger is not None:
                logger.warning('this rclpy has no EventsExecutor; using SingleThreadedExecutor')
            return SingleThreadedExecutor()
        return EventsExecutor()
    return SingleThreadedExecutor()


def spin_for(executor, duration_s: float) -> None:
    """Run ``executor``'s callbacks for ``duration_s`` of wall time (a monitor loop then
    does its checks once per slice, not once per message)."""
    t_end = time.monotonic() + duration_s
    while (left := t_end - time.monotonic()) > 0.0:
        executor.spin_once(timeout_sec=left)


def _stop_on_signals() -> threading.Event:
    """SIGINT and SIGTERM set the returned event (the spin loop then ends between two
    callbacks, so no callback runs on a context that is being shut down)."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def executor_priority_setting(default: int):
    """The ``executor_priority`` parameter of a node with a real-time thread (one
    definition): SCHED_FIFO priority of the thread that spins the node's executor."""
    return setting(default, 'SCHED_FIFO priority of the executor thread (the callbacks that '
                   "feed the node's real-time thread; below realtime_priority, so a callback "
                   'holding the GIL is not preempted by other processes; 0: normal '
                   'scheduling); refused without an rtprio limit, with a warning', '', 0, 99,
                   read_only=True)


def check_executor_priority(executor_priority: int, realtime_priority: int,
                            error: type[Exception]) -> None:
    """``error`` unless the executor runs below the node's real-time thread (either 0:
    normal scheduling, no order to keep)."""
    if realtime_priority and executor_priority >= realtime_priority:
        raise error(f'executor_priority={executor_priority} must be below '
                    f'realtime_priority={realtime_priority} (the real-time thread preempts '
                    'the executor)')


def _executor_priority(node) -> None:
    """SCHED_FIFO for the spinning thread at the node's ``executor_priority`` parameter (a
    callback holding the GIL is then not preempted by other processes while the node's
    real-time thread waits for it); refused: a warning, normal priority."""
    prio = (node.get_parameter('executor_priority').value
            if node.has_parameter('executor_priority') else 0)
    if prio:
        rt = make_realtime(int(prio))
        if rt.ok:
            node.get_logger().info(f'executor on SCHED_FIFO priority {rt.priority}')
        else:
            node.get_logger().warning(f'executor: {rt.message}')


def run_node(make_node: Callable, prog: str = 'node',
             stop: threading.Event | None = None) -> int:
    """Create a node with ``make_node()`` (after ``rclpy.init``), spin it until ``stop`` is
    set (Ctrl-C, SIGTERM) or the context shuts down, then destroy it and shut rclpy down.
    Returns the exit code: 0; 1 when the node sets ``failed`` (it shut the context down
    itself); 2 for a ConfigError (a bad parameter, printed as ``prog: message``, no
    traceback).

    The executor is the node's ``executor`` parameter (SingleThreadedExecutor for a node
    without one), spinning in this thread at the node's ``executor_priority`` (SCHED_FIFO;
    0 or none: normal). Spins in 0.1 s slices, checking ``stop`` in between.
    """
    stop = stop or threading.Event()
    node = None
    try:
        node = make_node()
        kind = (node.get_parameter('executor').value if node.has_parameter('executor')
                else 'single')
        executor = executor_for(kind, node.get_logger())
        executor.add_node(node)
        _executor_priority(node)
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as exc:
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


def node_main(argv: Sequence[str] | None, prog: str, summary: str, settings_cls: type,
              make_node: Callable, help_defaults: Callable[[], dict] | None = None) -> int:
    """The whole ``main()`` of a node: ``--help`` (every parameter of ``settings_cls``),
    DDS on loopback unless the user chose, ``rclpy.init`` with the user's ROS arguments
    (a params file that cannot be read is exit status 2), then :func:`run_node`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ('-h', '--help'):
        print(help_text(prog, summary, settings_cls,
                        help_defaults() if help_defaults else None))
        return 0
    apply_ros_env_defaults()
    try:
        rclpy.init(args=[prog, *argv], signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl reports a bad params file as RCLError
        print(f'{prog}: cannot start: {exc}'.splitlines()[0], file=sys.stderr)
        return 2
    return run_node(make_node, prog, _stop_on_signals())
