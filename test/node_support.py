"""Helpers for the node tests: a private rclpy Context, an executor, ``spin_until``."""
from __future__ import annotations

import os
import time
from typing import Any, Callable, Iterator, Mapping

import pytest

DOMAIN_ID = os.getpid() % 100 + 100


class Ros:
    """A private rclpy Context with one executor (the nodes' own: the wait-set executor)."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Any] = []

    def add(self, node_class: Callable[..., Any], overrides: Mapping[str, Any] | None = None,
            **kwargs: Any) -> Any:
        """Create a node in this context with parameter overrides and add it to the executor."""
        from rclpy.parameter import Parameter

        params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
        if getattr(node_class, 'NAME', '') == 'controller':
            # the background preflight check runs synchronously in tests (deterministic)
            from circumnav_ros.ros.preflight_monitor import InlineRunner
            kwargs.setdefault('preflight_runner', InlineRunner())
        node = node_class(context=self.context, parameter_overrides=params, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 30.0) -> bool:
        """Spin until ``predicate()`` is true or ``timeout`` (wall s) passed; return it."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def spin_for(self, events: int) -> None:
        """Handle up to ``events`` events (bounded, no sleeping)."""
        for _ in range(events):
            self.executor.spin_once(timeout_sec=0.001)

    def close(self) -> None:
        """Destroy the nodes and shut the context down."""
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture(name='ros')
def ros_context() -> Iterator[Ros]:
    """Yield a private rclpy Context with an executor; shut down afterwards."""
    env = Ros()
    try:
        yield env
    finally:
        env.close()


def sections(path: Any) -> dict[str, dict[str, Any]]:
    """Return the ``ros__parameters`` of each node of a params file."""
    from circumnav_ros import config
    return config.read_sections(path)


ros = ros_context  # the same fixture under its own name, for ``from node_support import ros``
