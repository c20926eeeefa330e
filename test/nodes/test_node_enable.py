"""``enable`` and ``emergency_stop`` over DDS: every stop is a zero twist, then only zeros."""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus
import pytest
from rclpy.node import Node
from std_msgs.msg import Bool

from circumnav_ros.nodes.controller import Controller
from circumnav_ros.ros.qos import LATCHED_QOS
from node_support import connect, drive_until_moving, Peer, Probe, said, ZERO


def only_zeros_while_held(ros, peer: Peer, probe: Probe) -> None:
    """Ranges keep coming while held: each is answered by a zero twist, nothing else."""
    count = len(peer.twists)
    probe.send()
    assert ros.spin_until(lambda: len(peer.twists) >= count + 5)
    assert set(peer.twists[count:]) == {ZERO}


def resumes_from_a_fresh_range(ros, ctrl: Controller, peer: Peer, probe: Probe) -> None:
    """Nothing before a range received after the release; it restarts z by the z_init rule."""
    count = len(peer.twists)
    ros.spin_for(50)
    assert len(peer.twists) == count
    probe.send(1)
    assert ros.spin_until(lambda: len(peer.twists) > count)
    assert peer.twists[-1][0] > 0.0
    last = ctrl.supervisor.last
    assert last.z == pytest.approx(ctrl.core.initial_z(last.range)) and last.beta == 0.0


def test_enable_false_stops_the_robot_until_true(ros):
    ctrl, peer = connect(ros, range_timeout=60.0)
    probe = Probe(ros, peer)
    enable = peer.node.create_publisher(Bool, 'enable', LATCHED_QOS)
    assert ros.spin_until(lambda: enable.get_subscription_count() > 0)
    drive_until_moving(ros, peer)
    enable.publish(Bool(data=False))
    assert ros.spin_until(lambda: peer.twists[-1] == ZERO)  # at once, without a range
    assert said(ros, peer, 'enabled', 'False')
    assert any(lv == DiagnosticStatus.WARN and 'disabled (enable false)' in m
               for lv, m in peer.levels)
    only_zeros_while_held(ros, peer, probe)
    enable.publish(Bool(data=True))
    assert said(ros, peer, 'enabled', 'True')
    resumes_from_a_fresh_range(ros, ctrl, peer, probe)


def test_the_emergency_stop_holds_until_released_and_a_fresh_range(ros):
    ctrl, peer = connect(ros, range_timeout=60.0)
    probe = Probe(ros, peer)
    estop = peer.node.create_publisher(Bool, 'emergency_stop', LATCHED_QOS)
    enable = peer.node.create_publisher(Bool, 'enable', LATCHED_QOS)
    assert ros.spin_until(lambda: estop.get_subscription_count() > 0
                          and enable.get_subscription_count() > 0)
    drive_until_moving(ros, peer)
    estop.publish(Bool(data=True))
    assert ros.spin_until(lambda: peer.twists[-1] == ZERO)
    assert said(ros, peer, 'emergency_stop', 'True')
    assert any(lv == DiagnosticStatus.ERROR and 'emergency stop' in m for lv, m in peer.levels)
    only_zeros_while_held(ros, peer, probe)
    enable.publish(Bool(data=True))  # enable does not release an emergency stop
    assert ros.spin_until(lambda: ctrl.supervisor.values()['enabled'] is True)
    only_zeros_while_held(ros, peer, probe)
    estop.publish(Bool(data=False))
    assert said(ros, peer, 'emergency_stop', 'False')
    resumes_from_a_fresh_range(ros, ctrl, peer, probe)


def test_a_latched_emergency_stop_holds_a_controller_started_after_it(ros):
    """Transient local: the e-stop pressed before the controller started is heard at start."""
    platform = ros.add(Node, node_name='platform')
    estop = platform.create_publisher(Bool, 'emergency_stop', LATCHED_QOS)
    estop.publish(Bool(data=True))
    ctrl, peer = connect(ros, range_timeout=60.0)
    assert ros.spin_until(lambda: ctrl.supervisor.gate.emergency_stop)
    probe = Probe(ros, peer)
    only_zeros_while_held(ros, peer, probe)
    assert all(t == ZERO for t in peer.twists) and ctrl.supervisor.accepted == 0
    estop.publish(Bool(data=False))
    assert ros.spin_until(lambda: not ctrl.supervisor.gate.emergency_stop)
    resumes_from_a_fresh_range(ros, ctrl, peer, probe)


def test_the_stop_topics_follow_the_namespace(ros):
    ctrl = ros.add(Controller, {'range_timeout': 60.0}, namespace='robot1')
    peer = ros.add(Node, node_name='peer')
    assert ros.spin_until(lambda: peer.count_subscribers('/robot1/emergency_stop') == 1
                          and peer.count_subscribers('/robot1/enable') == 1)
    assert peer.count_subscribers('/emergency_stop') == 0
    assert peer.count_subscribers('/enable') == 0
    estop = peer.create_publisher(Bool, '/robot1/emergency_stop', LATCHED_QOS)
    estop.publish(Bool(data=True))
    assert ros.spin_until(lambda: ctrl.supervisor.gate.emergency_stop)
