"""
Executor loop and ``main`` of the node executables: every way out ends in ``halt``.

A node executable checks its ``--ros-args`` (params files and ``-p``) by the package's own
rules before rclpy starts, so a bad argument is one ``error:`` line and exit 1. rclpy's own
signal handlers are not installed: they shut the context down at once, after which the
node could not publish its final zero twist. Instead SIGINT and SIGTERM ask the loop to
stop; the loop then calls the node's ``halt(reason)`` while the context is still alive,
and so does an exception raised in any callback (then the exit status is 1).
"""
from __future__ import annotations

import gc
import signal
import sys
import traceback
from types import FrameType
from typing import Callable, Sequence

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from circumnav_ros.config import ConfigError, node_arguments, NODES
from circumnav_ros.process.interrupts import stop_with_parent

SPIN_TIMEOUT = 0.1  # s: the longest a stop request waits for the executor


def spin_nodes(nodes: Sequence[Node], until: Callable[[], bool] | None = None,
               timeout_sec: float = SPIN_TIMEOUT, events: bool = False) -> None:
    """
    Spin ``nodes`` until their context shuts down (or ``until()`` is true).

    The default (wait-set) executor takes whatever is waiting, so no message is ever left
    behind. ``events=True`` spins ``rclpy.experimental.EventsExecutor`` instead: several
    times faster in these wheels when driven by ``spin_once`` (its ``spin()`` delivers
    nothing), but its events are edge-triggered, and a missed one leaves a message waiting
    until the next arrives on its topic. An exception raised in a callback propagates.
    """
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor

    context = nodes[0].context
    executor = (EventsExecutor if events else SingleThreadedExecutor)(context=context)
    for node in nodes:
        executor.add_node(node)
    try:
        while context.ok() and not (until is not None and until()):
            executor.spin_once(timeout_sec=timeout_sec)
    finally:
        executor.shutdown()


class StopRequest:
    """SIGINT and SIGTERM as a request to stop (``reason``), while installed."""

    def __init__(self) -> None:
        self.reason = ''
        self._previous: dict[int, object] = {}

    def __enter__(self) -> 'StopRequest':
        """Install the handlers."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.reason = self.reason or f'{signal.Signals(signum).name} received'

    def __exit__(self, *exc: object) -> None:
        """Restore the previous handlers."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]

    def __bool__(self) -> bool:
        """Tell whether a stop was requested."""
        return bool(self.reason)


def one_line(exc: BaseException) -> str:
    """Return the first line of an exception's message."""
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]


def run(node_class: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """
    Run one node as an executable; return the exit status.

    0 after SIGINT, SIGTERM or an external shutdown; 1 with one ``error:`` line for
    arguments or parameters that do not validate, and 1 after an exception in a callback
    (its traceback follows the line: it is a bug). The node's ``halt(reason)``, if it has
    one, runs before the node is destroyed in every case but the first. A node class with
    ``EVENTS_EXECUTOR = True`` is spun by the EventsExecutor (speed over the guarantee
    that no message waits: the simulator, whose lockstep recovers a late message).
    """
    argv = list(sys.argv if args is None else args)
    name = getattr(node_class, 'NAME', '')
    try:
        if name in NODES:
            node_arguments(name, argv)
    except ConfigError as exc:
        print(f'error: {one_line(exc)}', file=sys.stderr, flush=True)
        return 1
    status, reason = 0, ''
    node = None
    with StopRequest() as stop:
        stop_with_parent()
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = node_class()
        except (ValueError, ParameterException) as exc:
            # an invalid parameter set at start-up: say why and exit non-zero
            print(f'error: {one_line(exc)}', file=sys.stderr, flush=True)
            rclpy.try_shutdown()
            return 1
        try:
            gc.collect()
            gc.freeze()  # start-up objects out of the collector's way: fewer pauses
            spin_nodes([node], until=lambda: bool(stop),
                       events=getattr(node_class, 'EVENTS_EXECUTOR', False))
            reason = stop.reason or 'context shut down'
        except (KeyboardInterrupt, ExternalShutdownException):
            reason = stop.reason or 'interrupted'
        except Exception as exc:  # noqa: BLE001 - a callback failed: stop the robot first
            status = 1
            reason = f'exception in a callback: {type(exc).__name__}: {one_line(exc)}'
            print(f'error: {reason}', file=sys.stderr, flush=True)
            traceback.print_exc()
        finally:
            halt = getattr(node, 'halt', None)
            if halt is not None:
                halt(reason or 'stopped')
            node.destroy_node()
            rclpy.try_shutdown()
    return status
