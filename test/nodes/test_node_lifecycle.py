"""
The managed controller over DDS: a lifecycle manager drives every transition.

The manager is a client of ``controller/change_state`` and ``controller/get_state``; the
peer sends ranges and records ``cmd_vel`` and ``/diagnostics``; a probe on ``range`` tells
when a range was delivered, so that "nothing was commanded" is checked after the
controller surely had the ranges.
"""
from __future__ import annotations

import signal

from diagnostic_msgs.msg import DiagnosticStatus
import pytest
from rclpy.parameter import Parameter

from circumnav_ros.nodes.controller import Controller
from conftest import ROOT
from node_support import drive_until_moving, Manager, Peer, Probe, said, start_process, ZERO


def test_a_manager_drives_every_transition_and_cmd_vel_follows(ros):
    ctrl = ros.add(Controller, {'autostart': False, 'range_timeout': 60.0})
    peer = Peer(ros)
    probe = Probe(ros, peer)
    manager = Manager(ros)
    assert manager.state() == 'unconfigured' and ctrl.supervisor is None
    assert peer.node.count_publishers('cmd_vel') == 0  # unconfigured: no publishers at all
    probe.send(3)
    assert peer.twists == []

    # configure: publishers and subscriptions, but inactive: nothing commanded
    assert manager.transition('configure') and manager.state() == 'inactive'
    assert ros.spin_until(lambda: ctrl.cmd_pub.get_subscription_count() > 0
                          and peer.pub.get_subscription_count() > 0)
    assert said(ros, peer, 'lifecycle_state', 'inactive')
    probe.send()
    assert peer.twists == [] and ctrl.supervisor.accepted == 0

    # activate: commands from the next range
    assert manager.transition('activate') and manager.state() == 'active'
    assert said(ros, peer, 'lifecycle_state', 'active')
    drive_until_moving(ros, peer)

    def deactivate_gives_two_zeros() -> None:
        assert manager.transition('deactivate') and manager.state() == 'inactive'
        assert ros.spin_until(lambda: peer.twists[-2:] == [ZERO, ZERO])
        assert peer.twists[-3][0] > 0.0  # exactly two zeros after the last command
        assert said(ros, peer, 'lifecycle_state', 'inactive')
        count = len(peer.twists)
        probe.send()  # ranges keep coming while inactive: nothing at all is commanded
        assert len(peer.twists) == count

    deactivate_gives_two_zeros()
    accepted = ctrl.supervisor.accepted

    # activate again: commands again, the law restarted from a fresh range (beta(0) = 0)
    assert manager.transition('activate') and manager.state() == 'active'
    drive_until_moving(ros, peer)
    assert ctrl.supervisor.accepted > accepted
    first = len(peer.twists)
    deactivate_gives_two_zeros()
    assert all(t[0] > 0.0 for t in peer.twists[first - 1:-2])

    # cleanup from inactive: a last zero, the publishers gone, unconfigured
    assert manager.transition('cleanup') and manager.state() == 'unconfigured'
    assert ctrl.supervisor is None and ctrl.cmd_pub is None
    assert ros.spin_until(lambda: peer.node.count_publishers('cmd_vel') == 0)
    assert peer.twists[-1] == ZERO and said(ros, peer, 'lifecycle_state', 'unconfigured')
    count = len(peer.twists)
    probe.send(3)
    assert len(peer.twists) == count

    # configure and activate again, then shutdown from active: ends in a zero twist
    assert manager.transition('configure') and manager.transition('activate')
    assert ros.spin_until(lambda: ctrl.cmd_pub.get_subscription_count() > 0
                          and peer.pub.get_subscription_count() > 0)
    drive_until_moving(ros, peer)
    assert manager.transition('shutdown') and manager.state() == 'finalized'
    assert ros.spin_until(lambda: peer.twists[-1] == ZERO)
    assert said(ros, peer, 'lifecycle_state', 'finalized')
    assert ctrl.supervisor is None


def test_an_invalid_parameter_makes_the_configure_fail(ros):
    """The set is checked as a whole at configure: FAILURE, a clear log line, unconfigured."""
    ctrl = ros.add(Controller, {'autostart': False, 'safe_radius': 0.9})
    peer = Peer(ros)
    probe = Probe(ros, peer)
    manager = Manager(ros)
    assert not manager.transition('configure')
    assert manager.state() == 'unconfigured' and ctrl.supervisor is None
    assert 'safe_radius: must be < desired_radius' in ctrl.configure_error
    probe.send(3)
    assert peer.twists == [] and peer.node.count_publishers('cmd_vel') == 0
    # unconfigured, the parameters take any typed value; configure checks the whole set
    assert ctrl.set_parameters([Parameter('safe_radius', value=0.3)])[0].successful
    assert ctrl.set_parameters([Parameter('safe_radius', value=0.5)])[0].successful
    assert manager.transition('configure') and manager.state() == 'inactive'
    assert ctrl.params.safe_radius == 0.5


def test_the_configure_failure_is_logged_with_the_rule(ros, capfd):
    ctrl = ros.add(Controller, {'autostart': False, 'sensing_radius': 0.7})
    assert not Manager(ros).transition('configure')
    err = capfd.readouterr().err
    assert 'configure failed, invalid parameters: sensing_radius: must be > desired_radius' \
        in err, err
    assert ctrl.cmd_pub is None


def test_autostart_with_an_invalid_set_refuses_to_start(ros):
    """As before the lifecycle: the constructor raises, so the executable exits 1."""
    with pytest.raises(ValueError, match='safe_radius: must be < desired_radius'):
        ros.add(Controller, {'safe_radius': 0.9})


def test_a_namespaced_controller_has_its_services_in_its_namespace(ros):
    """The fleet's controllers: robot{i}/controller/get_state, autostarted as before."""
    ros.add(Controller, {'range_timeout': 60.0}, namespace='robot1')
    manager = Manager(ros, '/robot1/controller')
    assert manager.state() == 'active'
    assert manager.transition('deactivate') and manager.state() == 'inactive'


def test_the_executable_waits_unconfigured_and_follows_its_manager(ros, tmp_path):
    """The executable (its EventsExecutor) serves the lifecycle services; SIGTERM stops it."""
    proc = start_process('''
        import sys
        from circumnav_ros.nodes.controller import main
        sys.exit(main(['controller', '--ros-args', '-p', 'autostart:=false',
                       '-p', 'range_timeout:=30.0']))
    ''', tmp_path, ROOT)
    try:
        peer = Peer(ros)
        manager = Manager(ros, timeout=60.0)
        assert manager.state() == 'unconfigured'
        assert peer.node.count_publishers('cmd_vel') == 0
        assert manager.transition('configure') and manager.transition('activate')
        assert ros.spin_until(lambda: peer.pub.get_subscription_count() > 0
                              and peer.node.count_publishers('cmd_vel') > 0, timeout=60.0)
        drive_until_moving(ros, peer)
        proc.send_signal(signal.SIGTERM)
        assert ros.spin_until(lambda: proc.poll() is not None, timeout=60.0)
        assert ros.spin_until(lambda: any(lv == DiagnosticStatus.ERROR and 'halted' in m
                                          for lv, m in peer.levels), timeout=5.0)
        assert proc.returncode == 0, proc.communicate(timeout=30)[1]
        assert peer.twists[-1] == ZERO
    finally:
        if proc.poll() is None:
            proc.kill()


class FaultyDeactivate(Controller):
    """A controller whose deactivate raises before it sends anything (a bug)."""

    def on_deactivate(self, state):
        raise RuntimeError('injected fault')


def test_an_error_in_a_transition_ends_in_a_zero_twist(ros):
    ctrl = ros.add(FaultyDeactivate, {'range_timeout': 60.0})
    peer = Peer(ros)
    manager = Manager(ros)
    assert ros.spin_until(lambda: peer.pub.get_subscription_count() > 0
                          and ctrl.cmd_pub.get_subscription_count() > 0)
    drive_until_moving(ros, peer)
    assert not manager.transition('deactivate')
    assert manager.state() == 'unconfigured' and ctrl.supervisor is None
    assert ros.spin_until(lambda: peer.twists[-1] == ZERO)
