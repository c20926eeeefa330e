"""
Helpers for the node tests: a private rclpy Context (``Ros``), a range peer, ``connect``.

Also a lifecycle manager (``Manager``: the ``controller/change_state`` and ``get_state``
services over DDS) and a node executable in its own process (``start_process``).
"""
from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import textwrap
import time
from typing import Any, Callable, Mapping

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from rclpy.node import Node
from sensor_msgs.msg import Range

DOMAIN_ID = os.getpid() % 100 + 100
ZERO = (0.0, 0.0)


class NoCheck:
    """
    Run no preflight check: take the jobs, give no result (``ros.preflight_monitor``).

    The inline runner checks inside the range callback; on a loaded machine that blocks the
    executor for seconds, and the wall-clock watchdog then rightly stops the robot. Tests of
    something else (a DDS loop equal to the offline one) use this instead.
    """

    submitted = 0
    busy = False

    def submit(self, params: Any, rate: float) -> None:
        """Take the job, run nothing."""
        self.submitted += 1

    def poll(self) -> None:
        """Return no result, ever."""

    def close(self) -> None:
        """Nothing to stop."""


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


def sections(path: Any) -> dict[str, dict[str, Any]]:
    """Return the ``ros__parameters`` of each node of a params file."""
    from circumnav_ros import config
    return config.read_sections(path)


class Peer:
    """A node that publishes Range and records cmd_vel and the controller's diagnostics."""

    def __init__(self, ros) -> None:
        self.node = ros.add(Node, node_name='peer')
        self.pub = self.node.create_publisher(Range, 'range', 100)
        self.twists: list[tuple[float, float]] = []
        self.levels: list[tuple[bytes, str]] = []
        self.values: dict[str, str] = {}  # the last diagnostics' key/values
        self.node.create_subscription(Twist, 'cmd_vel', self.on_twist, 1000)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, 100)

    def on_twist(self, msg: Twist) -> None:
        self.twists.append((msg.linear.x, msg.angular.z))

    def on_diag(self, msg: DiagnosticArray) -> None:
        self.levels.extend((s.level, s.message) for s in msg.status)
        for status in msg.status:
            self.values.update({kv.key: kv.value for kv in status.values})

    def send(self, r: float, sec: int = 0, nanosec: int = 0, **fields) -> None:
        msg = Range(range=r, **fields)
        msg.header.stamp.sec = sec
        msg.header.stamp.nanosec = nanosec
        self.pub.publish(msg)


def connect(ros: Ros, **overrides: Any):
    """Start a controller with ``overrides`` and a ``Peer``; return both, connected."""
    from circumnav_ros.nodes.controller import Controller
    ctrl = ros.add(Controller, overrides)
    peer = Peer(ros)
    assert ros.spin_until(lambda: peer.pub.get_subscription_count() > 0
                          and ctrl.cmd_pub.get_subscription_count() > 0)
    return ctrl, peer


class Probe:
    """Hears the peer's ranges: a range it heard has reached the controller's host too."""

    def __init__(self, ros, peer: Peer) -> None:
        self.ros, self.peer = ros, peer
        self.heard: list[Range] = []
        self.node = ros.add(Node, node_name='probe')
        self.node.create_subscription(Range, 'range', self.heard.append, 100)

    def send(self, count: int = 5) -> None:
        """Send ``count`` ranges, one at a time, each heard; then let the controller spin."""
        assert self.ros.spin_until(lambda: self.peer.pub.get_subscription_count() >= 1
                                   and self.node.count_publishers('range') >= 1)
        for _ in range(count):
            done = len(self.heard) + 1
            self.peer.send(0.9)
            assert self.ros.spin_until(lambda: len(self.heard) >= done)
            self.ros.spin_for(20)


def drive_until_moving(ros, peer: Peer) -> None:
    """Send ranges (one per spin) until the controller answers with motion."""
    def moving() -> bool:
        peer.send(0.9)
        return bool(peer.twists) and peer.twists[-1][0] > 0.0
    assert ros.spin_until(moving)


def said(ros, peer: Peer, key: str, value: str) -> bool:
    """Spin until the controller's diagnostics give ``key`` = ``value``."""
    return ros.spin_until(lambda: peer.values.get(key) == value)


class Manager:
    """
    A lifecycle manager over DDS: the node's ``change_state`` and ``get_state`` services.

    A service can be ready (its request matched) before its response can reach us: each
    route is first proved by requests without effect (``get_state``, a transition label
    that does not exist), sent again until one is answered.
    """

    WARM_UP = 'no_such_transition'

    def __init__(self, ros: Ros, node: str = 'controller', timeout: float = 30.0) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState

        self.ros = ros
        self.node = ros.add(Node, node_name='lifecycle_manager')
        self.change = self.node.create_client(ChangeState, f'{node}/change_state')
        self.get = self.node.create_client(GetState, f'{node}/get_state')
        assert ros.spin_until(lambda: self.change.service_is_ready()
                              and self.get.service_is_ready(), timeout=timeout)
        deadline = time.monotonic() + timeout
        for client, request in ((self.get, GetState.Request()),
                                (self.change, self._request(self.WARM_UP))):
            while not ros.spin_until(client.call_async(request).done, timeout=1.0):
                assert time.monotonic() < deadline, f'no answer from {client.srv_name}'

    def _request(self, label: str):
        request = self.change.srv_type.Request()
        request.transition.label = label
        return request

    def _call(self, client, request):
        future = client.call_async(request)
        assert self.ros.spin_until(future.done), 'no answer from the lifecycle service'
        return future.result()

    def transition(self, label: str) -> bool:
        """Ask for the transition ``label`` (configure, activate, ...); return its success."""
        return self._call(self.change, self._request(label)).success

    def state(self) -> str:
        """Return the node's lifecycle state label."""
        return self._call(self.get, self.get.srv_type.Request()).current_state.label


def start_process(code: str, tmp_path: Path, root: Path) -> subprocess.Popen:
    """Start ``code`` (a node executable) in its own process, on this test's domain."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(DOMAIN_ID), PYTHONUNBUFFERED='1')
    script = tmp_path / 'node.py'
    script.write_text(textwrap.dedent(code))
    return subprocess.Popen([sys.executable, str(script)], cwd=root, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
