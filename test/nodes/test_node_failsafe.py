"""
Fail safe (issue 9): the robot stops when the controller stops, loses its clock or its input.

Real processes for the signals and for a callback that raises (the executable's ``main``),
in-process nodes for the clock, the range rate and a second range source.
"""
from __future__ import annotations

from pathlib import Path
import signal
import subprocess

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import Float64, Float64MultiArray

from circumnav_ros.nodes.controller import Controller
from conftest import ROOT
from node_support import connect, start_process


class Watcher:
    """A peer that sends ranges and records every controller output and status."""

    def __init__(self, ros) -> None:
        self.node = ros.add(Node, node_name='watcher')
        self.pub = self.node.create_publisher(Range, 'range', 100)
        self.twists: list[tuple[float, float]] = []
        self.wheels: list[list[float]] = []
        self.joints: list[list[float]] = []
        self.status: list[tuple[bytes, str]] = []
        self.node.create_subscription(Twist, 'cmd_vel',
                                      lambda m: self.twists.append((m.linear.x, m.angular.z)),
                                      1000)
        self.node.create_subscription(Float64MultiArray, 'wheel_speeds',
                                      lambda m: self.wheels.append(list(m.data)), 1000)
        self.node.create_subscription(JointState, 'wheel_velocities',
                                      lambda m: self.joints.append(list(m.velocity)), 1000)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, 100)
        self.k = 0

    def on_diag(self, msg: DiagnosticArray) -> None:
        self.status.extend((s.level, s.message) for s in msg.status)

    def send(self, r: float = 0.9, frame_id: str = 'base_link') -> None:
        self.k += 1
        msg = Range(range=r)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(self.k * 10_000_000, 10 ** 9)
        msg.header.frame_id = frame_id
        self.pub.publish(msg)


def _process(code: str, tmp_path: Path) -> subprocess.Popen:
    """Start ``code`` (a controller executable) in its own process on this test's domain."""
    return start_process(code, tmp_path, ROOT)


def _drive_until_moving(ros, w: Watcher, proc: subprocess.Popen) -> None:
    """Send ranges (one per spin) until the controller process answers with motion."""
    assert ros.spin_until(lambda: w.pub.get_subscription_count() > 0
                          and w.node.count_publishers('cmd_vel') > 0, timeout=60.0)

    def moving() -> bool:
        w.send()
        return proc.poll() is not None or bool(w.twists and w.twists[-1][0] > 0.0)
    assert ros.spin_until(moving, timeout=60.0)
    assert proc.poll() is None


def _run_to_exit(ros, w: Watcher, proc: subprocess.Popen, signum: int | None = None) -> str:
    """Drive ``proc`` until it moves, signal it (if ``signum``), feed ranges until it exits."""
    try:
        _drive_until_moving(ros, w, proc)
        if signum is not None:
            proc.send_signal(signum)

        def ended() -> bool:
            w.send()  # ranges keep flowing at the rate of the spin
            return proc.poll() is not None
        assert ros.spin_until(ended, timeout=60.0)
        ros.spin_until(lambda: any('halted' in m for _, m in w.status), timeout=5.0)
        return proc.communicate(timeout=30)[1]
    finally:
        if proc.poll() is None:
            proc.kill()


PLAIN = '''
    import sys
    from circumnav_ros.nodes.controller import main
    sys.exit(main(['controller', '--ros-args', '-p', 'range_timeout:=30.0']))
'''


@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_ranges_flow_ends_in_a_zero_twist(ros, tmp_path, signum):
    """The issue's first failure: the node exited 0 and left v = 0.5, omega = 0.74 standing."""
    w = Watcher(ros)
    proc = _process(PLAIN, tmp_path)
    err = _run_to_exit(ros, w, proc, signum)
    assert proc.returncode == 0, err
    assert w.twists[-1] == (0.0, 0.0)
    assert w.wheels[-1] == [0.0, 0.0] and w.joints[-1] == [0.0, 0.0]
    name = signal.Signals(signum).name
    assert any(lv == DiagnosticStatus.ERROR and f'halted: {name} received' in m
               for lv, m in w.status)
    assert 'Traceback' not in err


def test_an_exception_in_a_callback_ends_in_a_zero_twist_and_exit_1(ros, tmp_path):
    """A bug in a callback: the robot is stopped first, then the traceback, exit status 1."""
    w = Watcher(ros)
    proc = _process('''
        import sys
        from circumnav_ros.nodes.controller import Controller
        from circumnav_ros.ros.executor import run

        class Faulty(Controller):
            def on_range(self, msg):
                if self.supervisor.accepted >= 5:
                    raise ZeroDivisionError('injected fault')
                return super().on_range(msg)

        sys.exit(run(Faulty, ['controller', '--ros-args', '-p', 'range_timeout:=30.0']))
    ''', tmp_path)
    err = _run_to_exit(ros, w, proc)
    assert proc.returncode == 1
    assert w.twists[-1] == (0.0, 0.0) and w.wheels[-1] == [0.0, 0.0]
    assert any('halted: exception in a callback: ZeroDivisionError: injected fault' in m
               for _, m in w.status)
    assert any(line.startswith('error: exception in a callback: ZeroDivisionError')
               for line in err.splitlines())
    assert 'Traceback' in err  # a bug: its traceback follows the one line


def test_the_watchdog_works_when_the_clock_stops(ros):
    """use_sim_time with no /clock: the node clock stands still, the wall clock backstop fires."""
    ctrl = ros.add(Controller, {'use_sim_time': True, 'range_timeout': 0.2})
    w = Watcher(ros)
    assert ros.spin_until(lambda: w.pub.get_subscription_count() > 0
                          and ctrl.cmd_pub.get_subscription_count() > 0)
    w.send()
    assert ros.spin_until(lambda: w.twists and w.twists[-1][0] > 0.0)
    assert ctrl.get_clock().now().nanoseconds == 0  # no /clock: the node clock is frozen
    assert ros.spin_until(lambda: ctrl.supervisor.timeouts == 1 and w.twists[-1] == (0.0, 0.0))
    assert ros.spin_until(lambda: any(lv == DiagnosticStatus.ERROR and 'no usable range' in m
                                      for lv, m in w.status))
    # diagnostics keep coming at least once a wall second although the node clock stands
    count = len(w.status)
    assert ros.spin_until(lambda: len(w.status) >= count + 2, timeout=10.0)


def test_a_range_rate_older_than_the_timeout_is_not_used(ros):
    ctrl = ros.add(Controller, {'law': 'range_rate', 'range_timeout': 0.2})
    w = Watcher(ros)
    rate = w.node.create_publisher(Float64, 'range_rate', 10)
    assert ros.spin_until(lambda: rate.get_subscription_count() > 0
                          and w.pub.get_subscription_count() > 0)
    rate.publish(Float64(data=0.1))
    assert ros.spin_until(lambda: ctrl.supervisor.range_rate[0] == 0.1)
    w.send()
    assert ros.spin_until(lambda: ctrl.supervisor.accepted == 1)
    # the range_rate publisher dies: once its last value is older than range_timeout ...
    clock = ctrl.get_clock()
    arrived = ctrl.supervisor.range_rate[1]
    assert ros.spin_until(lambda: clock.now().nanoseconds * 1e-9 - arrived > 0.2)
    w.send()
    assert ros.spin_until(lambda: ctrl.supervisor.rejected['no_range_rate'] == 1)
    assert ctrl.supervisor.accepted == 1
    assert ros.spin_until(lambda: any('no usable range' in m and 'no_range_rate' in m
                                      for _, m in w.status))


def test_a_second_source_on_the_range_topic_is_refused_and_named(ros):
    """Two robots' ranges interleaved on one topic: omega swung between -2 and +2 rad/s."""
    ctrl, _ = connect(ros, range_timeout=60.0)
    w = Watcher(ros)
    assert ros.spin_until(lambda: w.pub.get_subscription_count() > 0)
    sup = ctrl.supervisor
    for k in range(20):
        for r, frame, done in ((0.9, 'robot1', 2 * k + 1), (0.6, 'robot2', 2 * k + 2)):
            w.send(r, frame)  # one at a time: the controller keeps only the newest range
            assert ros.spin_until(lambda: sup.accepted + sup.rejected['foreign_source']
                                  == done)
    assert ctrl.supervisor.accepted == 20 and ctrl.supervisor.rejected['foreign_source'] == 20
    assert ctrl.core.source == 'robot1' and ctrl.supervisor.last.range == pytest.approx(0.9)
    ctrl.publish_diagnostics()
    assert ros.spin_until(lambda: any(
        lv == DiagnosticStatus.WARN and "second source (frame_id 'robot2')" in m
        for lv, m in w.status))


def test_halt_publishes_zero_and_nothing_after(ros):
    ctrl, _ = connect(ros, range_timeout=60.0)
    w = Watcher(ros)
    assert ros.spin_until(lambda: w.pub.get_subscription_count() > 0
                          and ctrl.cmd_pub.get_subscription_count() >= 2)
    w.send()
    assert ros.spin_until(lambda: w.twists and w.twists[-1][0] > 0.0)
    ctrl.halt('test')
    assert ros.spin_until(lambda: w.twists[-1] == (0.0, 0.0))
    count = len(w.twists)
    heard = []
    probe = ros.add(Node, node_name='probe')
    probe.create_subscription(Range, 'range', heard.append, 10)
    assert ros.spin_until(lambda: w.pub.get_subscription_count() >= 2)
    w.send()
    w.send()
    assert ros.spin_until(lambda: len(heard) == 2)
    ros.spin_for(50)  # let the controller take them too
    assert len(w.twists) == count and ctrl.supervisor.accepted == 1
