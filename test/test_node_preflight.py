"""The controller node checks its configuration with the preflight grid at the measured rate."""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus
from node_support import ros_context  # noqa: F401 (fixture ros)

from test_node_safety import connect

PAPER_LAW = dict(k1=14.0, k2=0.5, kappa=7.0, saturation='clip', z_clock='time',
                 z_init='value', barrier_margin=0.0, max_turn_rate=0.0, step_guard=0.0,
                 damping_boost=0.0)


def _feed(ros, ctrl, peer, n: int = 30, period_ns: int = 10_000_000) -> None:
    for k in range(1, n + 1):
        peer.send(0.9, sec=k * period_ns // 10 ** 9, nanosec=k * period_ns % 10 ** 9)
        assert ros.spin_until(lambda: ctrl.accepted == k)


def test_a_configuration_the_grid_marks_unsafe_raises_a_warn(ros):
    ctrl, peer = connect(ros, **PAPER_LAW)
    _feed(ros, ctrl, peer)
    assert ros.spin_until(lambda: ctrl.preflight_rate == 100.0, timeout=60.0)
    assert ctrl.preflight_warnings and 'cross a barrier at 100 Hz' in ctrl.preflight_warnings[0]
    ctrl.publish_diagnostics()
    assert ros.spin_until(lambda: any(lv == DiagnosticStatus.WARN and 'preflight' in m
                                      for lv, m in peer.levels))


def test_the_default_design_passes_and_a_retune_checks_again(ros):
    from rclpy.parameter import Parameter
    ctrl, peer = connect(ros)
    _feed(ros, ctrl, peer)
    assert ros.spin_until(lambda: ctrl.preflight_rate == 100.0, timeout=60.0)
    assert ctrl.preflight_warnings == []
    ctrl.set_parameters_atomically([Parameter(k, value=v) for k, v in PAPER_LAW.items()])
    assert ctrl.params.saturation == 'clip'
    peer.send(0.9, sec=1)
    assert ros.spin_until(lambda: ctrl.preflight_warnings != [], timeout=60.0)


def test_diagnostics_carry_the_damping_boost_and_a_retune_turns_it_off(ros):
    import math

    from rclpy.parameter import Parameter

    from circumnav_ros.core import damping
    ctrl, peer = connect(ros)
    _feed(ros, ctrl, peer, n=3)
    # constant range: r_f is that range (float32 on the wire)
    expected = damping.gain(ctrl.last.range, ctrl.params)
    assert expected > 1.0 and math.isclose(ctrl.last.boost, expected, rel_tol=1e-12)
    ctrl.publish_diagnostics()
    assert ros.spin_until(lambda: 'damping_boost_gain' in peer.values)
    assert math.isclose(float(peer.values['damping_boost_gain']), expected, rel_tol=1e-6)
    assert ctrl.set_parameters([Parameter('damping_boost', value=0.0)])[0].successful
    peer.send(0.9, sec=1)
    assert ros.spin_until(lambda: ctrl.accepted == 4)
    assert ctrl.last.boost == 1.0
