"""
The controller node under 1 kHz Range input from another process: loss and latency.

Range -> cmd_vel (TwistStamped carries the range stamp back) is timed in the sending
process; the baseline is a trivial echo node (Range in, Range out, default executor and
QoS, ``rclpy.spin``) in another process, measured in the same run.
Run the echo alone with ``python -m circumnav_ros.bench.node_latency echo``.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from typing import Any

from circumnav_ros.bench import Row

RATE_HZ = 1000.0
COLD_RATE_HZ = 100.0
COLD_SECONDS = 3.0


def echo_main() -> None:
    """Run the trivial echo node: range -> echo, the default executor."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from sensor_msgs.msg import Range

    rclpy.init()
    node = Node('echo')
    pub = node.create_publisher(Range, 'echo', 10)
    node.create_subscription(Range, 'range', pub.publish, 10)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _measure(target: list[str], reply_topic: str, reply_type: Any, seconds: float,
             env: dict[str, str], domain: int, rate_hz: float = RATE_HZ,
             warm_up: float = 0.5) -> tuple[float, float, float, float]:
    """
    Send Range at ``rate_hz`` to a node process; return (lost %, unanswered %, p50, p99 ms).

    The node process is started here; ranges start as soon as it is connected, after
    ``warm_up`` s of unmeasured ranges (0: the cold start is measured).

    Unanswered: ranges without a reply of their own. Lost: ranges the node never handled,
    from the ``accepted`` count of its /diagnostics when it has one (the controller answers
    ranges that waited together with one command, from the newest), else the unanswered.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    import numpy as np
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Range

    proc = subprocess.Popen(target, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node('latency_probe', context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    clock = node.get_clock()
    latencies: list[float] = []
    counting = [False]

    def on_reply(msg: Any) -> None:
        if counting[0]:
            stamp = msg.header.stamp
            sent = stamp.sec * 1_000_000_000 + stamp.nanosec
            latencies.append((clock.now().nanoseconds - sent) * 1e-6)

    accepted = [-1]

    def on_diagnostics(msg: Any) -> None:
        for status in msg.status:
            for kv in status.values:
                if kv.key == 'accepted':
                    accepted[0] = int(kv.value)

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 100)
    pub = node.create_publisher(Range, 'range', QoSProfile(
        depth=100, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(reply_type, reply_topic, on_reply, 1000)
    msg = Range(range=0.8)

    def send() -> None:
        msg.header.stamp = clock.now().to_msg()
        pub.publish(msg)

    def spin_until(deadline: float) -> None:
        while time.perf_counter() < deadline:
            executor.spin_once(timeout_sec=max(0.0, deadline - time.perf_counter()))

    try:
        start = time.perf_counter()
        while not (pub.get_subscription_count() and node.count_publishers(reply_topic)):
            spin_until(time.perf_counter() + 0.05)
            if time.perf_counter() - start > 30.0:
                raise RuntimeError(f'{target[2]} did not connect')
        if warm_up:
            spin_until(time.perf_counter() + 0.5)
        period = 1.0 / rate_hz
        n = int(seconds * rate_hz)
        warm = int(warm_up * rate_hz)
        for phase in (False, True):  # 0.5 s warm-up, then the measured run
            counting[0] = phase
            count = n if phase else warm
            t0 = time.perf_counter()
            for k in range(count):
                spin_until(t0 + k * period)
                send()
            spin_until(time.perf_counter() + 1.0)
        end = time.perf_counter() + 3.0  # diagnostics come once a second
        accepted[0] = -1
        while accepted[0] < 0 and time.perf_counter() < end:
            spin_until(time.perf_counter() + 0.05)
        lat = np.array(latencies)
        unanswered = 100.0 * (1.0 - min(len(lat), n) / n)
        lost = unanswered if accepted[0] < 0 else \
            100.0 * (1.0 - min(accepted[0], warm + n) / (warm + n))
        return lost, unanswered, float(np.percentile(lat, 50)), float(np.percentile(lat, 99))
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
        proc.terminate()
        proc.wait(timeout=10)


def rows(quick: bool) -> list[Row]:
    """Measure the controller and the echo at 1 kHz, each in its own process."""
    from geometry_msgs.msg import TwistStamped
    from sensor_msgs.msg import Range

    domain = os.getpid() % 100 + 100
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain))
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    seconds = 2.0 if quick else 10.0
    echo_cmd = [sys.executable, '-m', 'circumnav_ros.bench.node_latency', 'echo']
    ctrl_cmd = [sys.executable, '-m', 'circumnav_ros.nodes.controller', '--ros-args',
                '-p', 'cmd_vel_stamped:=true', '-p', 'range_timeout:=5.0']
    echo = _measure(echo_cmd, 'echo', Range, seconds, env, domain)
    ctrl = _measure(ctrl_cmd, 'cmd_vel', TwistStamped, seconds, env, domain)
    base = f'trivial echo node, default executor ({RATE_HZ:g} Hz, same run)'
    # cold start (issue 9): the first 3 s of 100 Hz ranges after the node connects, while
    # its background preflight check runs; three alternating runs each, the median p99
    cold_echo, cold_ctrl = [], []
    for _ in range(1 if quick else 3):
        cold_echo.append(_measure(echo_cmd, 'echo', Range, COLD_SECONDS, env, domain,
                                  COLD_RATE_HZ, warm_up=0.0)[3])
        cold_ctrl.append(_measure(ctrl_cmd, 'cmd_vel', TwistStamped, COLD_SECONDS, env,
                                  domain, COLD_RATE_HZ, warm_up=0.0)[3])
    echo_p99, ctrl_p99 = sorted(cold_echo)[len(cold_echo) // 2], \
        sorted(cold_ctrl)[len(cold_ctrl) // 2]
    cold_goal = 1.5 * echo_p99 + 1.0
    return [
        Row(f'controller node: cold start p99, first {COLD_SECONDS:g} s at '
            f'{COLD_RATE_HZ:g} Hz (preflight running)', ctrl_p99, 'ms', echo_p99,
            f'trivial echo node, cold start the same way (median of {len(cold_echo)})',
            '<= 1.5 x echo + 1 ms', ctrl_p99 <= cold_goal),
        Row('controller node: ranges not answered at 1 kHz (skipped for a newer one, or '
            'lost)', ctrl[1], '%', echo[1], base, '<= echo + 1 %', ctrl[1] <= echo[1] + 1.0),
        Row('controller node: range->cmd_vel p50', ctrl[2], 'ms', echo[2], base, '-', True),
        Row('controller node: range->cmd_vel p99', ctrl[3], 'ms', echo[3], base, '<= 1 ms',
            ctrl[3] <= 1.0),
    ]


if __name__ == '__main__':
    if sys.argv[1:] == ['echo']:
        echo_main()
