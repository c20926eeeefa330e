"""The motion gate (lifecycle, enable, emergency stop) and the supervisor's use of it."""
from __future__ import annotations

import pytest

from circumnav_ros.core.motion_gate import Change, MotionGate, Verdict
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.range_controller import Command, Rejection
from circumnav_ros.core.status import ERROR, summary, WARN
from circumnav_ros.core.supervisor import INACTIVE, Supervisor

H, R, N = Change.HOLD, Change.RELEASE, Change.NONE


@pytest.mark.parametrize('start, setter, value, change, verdict', [
    # (gate before, input, its new value, the change, what a range then gives)
    ({}, 'set_enabled', False, H, Verdict.ZERO),
    ({}, 'set_enabled', True, N, Verdict.COMMAND),
    ({'enabled': False}, 'set_enabled', True, R, Verdict.COMMAND),
    ({}, 'set_emergency_stop', True, H, Verdict.ZERO),
    ({'emergency_stop': True}, 'set_emergency_stop', True, N, Verdict.ZERO),
    ({'emergency_stop': True}, 'set_emergency_stop', False, R, Verdict.COMMAND),
    # both hold: releasing one is not a release
    ({'enabled': False, 'emergency_stop': True}, 'set_emergency_stop', False, N, Verdict.ZERO),
    ({'enabled': False, 'emergency_stop': True}, 'set_enabled', True, N, Verdict.ZERO),
    # the lifecycle: not active commands nothing, not even a zero
    ({}, 'set_lifecycle', 'inactive', H, Verdict.NOTHING),
    ({'lifecycle': 'inactive'}, 'set_lifecycle', 'active', R, Verdict.COMMAND),
    ({'lifecycle': 'inactive', 'emergency_stop': True}, 'set_lifecycle', 'active', N,
     Verdict.ZERO),
    ({'lifecycle': 'inactive'}, 'set_enabled', False, N, Verdict.NOTHING),
    ({'lifecycle': 'inactive', 'enabled': False}, 'set_enabled', True, N, Verdict.NOTHING),
])
def test_each_input_holds_or_releases(start, setter, value, change, verdict):
    gate = MotionGate(**start)
    assert getattr(gate, setter)(value) is change
    assert gate.verdict() is verdict
    assert gate.commanding is (verdict is Verdict.COMMAND)


def started(**kwargs) -> Supervisor:
    s = Supervisor(ControllerParams(range_timeout=0.5), **kwargs)
    s.start(0.0, 100.0)
    return s


def command(s: Supervisor, t: float, r: float = 0.9) -> Command | Rejection:
    """One range at node time ``t`` (wall 100 + t)."""
    return s.on_range(t, r, 0.0, 0.0, '', t, 100.0 + t)


@pytest.mark.parametrize('stop, release', [('on_enable', 'on_enable'),
                                           ('on_emergency_stop', 'on_emergency_stop')])
def test_a_hold_gives_zeros_until_the_release_then_the_law_restarts(stop, release):
    s = started()
    assert command(s, 0.01).linear > 0.0
    held = stop == 'on_emergency_stop'
    assert getattr(s, stop)(held, 0.02, 100.02) is True  # stop now: a zero twist
    assert not s.core.started and not s.gate.commanding  # z reset
    for k in range(3, 8):
        got = command(s, 0.01 * k)
        assert isinstance(got, Command) and got.stopped and got.linear == got.angular == 0.0
        assert got.wheel_left == got.wheel_right == 0.0
    assert s.accepted == 1  # the held ranges never reached the law
    assert s.tick(5.0, 105.0) == (False, [])  # no watchdog while held: the zero was sent
    assert s.values()['linear'] == 0.0
    assert getattr(s, release)(not held, 5.0, 105.0) is False  # released: no zero
    assert s.last is None and s.tick(5.1, 105.1)[0] is False  # nothing before a fresh range
    got = command(s, 5.2, r=1.1)  # a fresh range, received after the release
    assert isinstance(got, Command) and got.linear > 0.0 and s.accepted == 2
    # z re-initialised from the fresh range by the z_init rule (steady: beta = 0)
    assert got.z == pytest.approx(s.core.initial_z(1.1)) and got.beta == pytest.approx(0.0)
    assert s.first_range == pytest.approx(1.1)  # the certificate is the new start's
    assert s.tick(5.8, 105.8)[0] is True  # the watchdog counts again


def test_the_emergency_stop_outlasts_enable_and_is_reported():
    s = started()
    command(s, 0.01)
    assert s.on_emergency_stop(True, 0.02, 100.02)
    assert s.on_enable(False, 0.03, 100.03)  # still held: a zero per message
    assert s.on_enable(True, 0.04, 100.04)   # the emergency stop still holds
    assert command(s, 0.05).stopped
    level, message = summary(s.state(0.05, 100.05))
    assert level == ERROR and 'emergency stop: zero twist until released' in message
    values = s.values()
    assert values['emergency_stop'] is True and values['enabled'] is True
    assert not s.on_emergency_stop(False, 0.06, 100.06)
    assert s.values()['emergency_stop'] is False
    assert command(s, 0.07).linear > 0.0


def test_disabled_is_a_warning_and_named():
    s = started()
    s.on_enable(False, 0.0, 100.0)
    level, message = summary(s.state(0.0, 100.0))
    assert level == WARN and 'disabled (enable false)' in message
    assert s.values()['enabled'] is False


def test_an_inactive_supervisor_commands_nothing_and_counts_nothing():
    s = started(lifecycle='inactive')
    got = command(s, 0.01)
    assert isinstance(got, Rejection) and got.reason == INACTIVE
    assert s.accepted == 0 and sum(s.rejected.values()) == 0
    assert not s.on_emergency_stop(True, 0.02, 100.02)  # inactive: not even a zero
    assert not s.on_emergency_stop(False, 0.03, 100.03)
    level, message = summary(s.state(0.03, 100.03))
    assert 'lifecycle state inactive: commanding nothing' in message
    assert s.values()['lifecycle_state'] == 'inactive'
    s.set_lifecycle('active', 0.04, 100.04)
    assert command(s, 0.05).linear > 0.0
    s.set_lifecycle('inactive', 0.06, 100.06)
    assert not s.core.started and s.tick(9.0, 109.0)[0] is False  # no watchdog zeros
    assert s.values()['linear'] == 0.0
