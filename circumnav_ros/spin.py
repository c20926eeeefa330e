"""Executor loop shared by the node executables: EventsExecutor driven by ``spin_once``."""
from __future__ import annotations

import gc
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def spin_nodes(nodes: Sequence[Node], until: Callable[[], bool] | None = None,
               timeout_sec: float = 1.0, events: bool = True) -> None:
    """
    Spin ``nodes`` until their context shuts down (or ``until()`` is true).

    ``rclpy.experimental.EventsExecutor`` is several times faster than the default executor
    in these wheels, but only when driven by ``spin_once``: its ``spin()`` delivers nothing.
    Its events are edge-triggered: under load one can be missed, and that message is then
    taken only with the next one on its topic. ``events=False`` spins the default
    (wait-set) executor instead, which takes whatever is waiting: use it to drain the last
    messages of a run.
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


def run(node_class: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Run one node as an executable (the Jazzy ``main`` pattern); return the exit status."""
    rclpy.init(args=args)
    node = None
    status = 0
    try:
        node = node_class()
        gc.collect()
        gc.freeze()  # start-up objects out of the collector's way: fewer pauses per message
        spin_nodes([node])
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        # an invalid parameter set at start-up: say why and exit non-zero
        print(f'error: {exc}', flush=True)
        status = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status
