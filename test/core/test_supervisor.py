"""The controller node's rules without ROS: watchdog on two clocks, inputs, counts, status."""
from __future__ import annotations

import math

import pytest

from circumnav_ros.core.range_controller import Command, Rejection
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.status import ERROR, OK, summary, WARN
from circumnav_ros.core.supervisor import SIM_TIME_BACKSTOP, Supervisor


def started(params=None, **kwargs) -> Supervisor:
    s = Supervisor(params or ControllerParams(range_timeout=0.5), **kwargs)
    s.start(0.0, 100.0)
    return s


def test_nothing_is_commanded_before_the_first_range():
    s = started()
    assert s.tick(10.0, 110.0) == (False, [])  # silent for 10 s, but never commanded
    level, message = summary(s.state(10.0, 110.0))
    assert level == WARN and message == 'waiting for range'


@pytest.mark.parametrize('now, wall, stop', [
    (0.4, 100.4, False),   # both clocks within range_timeout
    (0.6, 100.4, True),    # the node clock says too long
    (0.0, 100.6, True),    # the node clock stands still: the wall clock says too long
])
def test_the_watchdog_counts_on_both_clocks(now, wall, stop):
    s = started()
    assert isinstance(s.on_range(0.0, 0.9, 0.0, 0.0, '', 0.0, 100.0), Command)
    assert s.tick(now, wall)[0] is stop
    assert s.timeouts == int(stop) and s.core.started is not stop


def test_with_simulated_time_the_wall_clock_backstop_is_longer():
    s = started(sim_time=True)
    s.on_range(0.0, 0.9, 0.0, 0.0, '', 0.0, 100.0)
    assert not s.tick(0.0, 100.0 + SIM_TIME_BACKSTOP - 0.1)[0]  # a slow simulation
    assert s.tick(0.0, 100.0 + SIM_TIME_BACKSTOP + 0.1)[0]      # a stopped clock
    level, message = summary(s.state(0.0, 102.5))
    assert level == ERROR and 'no usable range for 2.50 s' in message


def test_a_range_rate_older_than_the_timeout_is_not_used():
    s = started(ControllerParams(law='range_rate', range_timeout=0.5))
    s.on_range_rate(0.1, 0.0)
    assert isinstance(s.on_range(0.3, 0.9, 0.0, 0.0, '', 0.3, 100.3), Command)
    got = s.on_range(0.7, 0.9, 0.0, 0.0, '', 0.7, 100.7)
    assert isinstance(got, Rejection) and got.reason == 'no_range_rate'
    assert s.rejected['no_range_rate'] == 1
    assert s.tick(1.0, 101.0)[0]
    assert '(last sample rejected: no_range_rate)' in summary(s.state(1.0, 101.0))[1]


def test_a_zero_stamp_takes_the_receive_time():
    s = started()
    assert s.on_range(0.0, 0.9, 0.0, 0.0, '', 12.5, 100.0).stamp == 12.5


@pytest.mark.parametrize('kind, value', [('range', 0.0), ('range', -0.1), ('range', math.nan),
                                         ('distance', math.inf), ('distance', -1e-3)])
def test_a_bad_neighbour_datum_is_counted_and_the_robot_keeps_its_speed(kind, value):
    s = started()
    for k in ('range', 'distance'):
        for side in ('ahead', 'behind'):
            assert s.on_neighbour(k, side, 1.0, 0.75 if k == 'range' else 0.9, 1.0)
    assert not s.on_neighbour(kind, 'ahead', 1.0, value, 1.0)
    assert s.rejected['neighbour'] == 1
    assert isinstance(s.on_range(1.0, 0.75, 0.0, 0.0, '', 1.0, 101.0), Command)
    assert s.speed_factor == 1.0  # even gaps (chord 0.9 both sides): the good data still used


def test_a_second_source_is_refused_and_named():
    s = started()
    s.on_range(1.0, 0.9, 0.0, 0.0, 'robot1', 1.0, 101.0)
    got = s.on_range(1.01, 0.6, 0.0, 0.0, 'robot2', 1.01, 101.01)
    assert got.reason == 'foreign_source' and s.foreign_source == 'robot2'
    level, message = summary(s.state(1.01, 101.01))
    assert level == WARN and "second source (frame_id 'robot2'); following 'robot1'" in message


def test_the_first_range_gives_the_certificate_and_a_retune_renews_it():
    s = started()
    s.on_range(1.0, 0.9, 0.0, 0.0, '', 1.0, 101.0)
    first = s.certificate
    assert first is not None and first.covers and s.first_range == pytest.approx(0.9)
    s.retune(s.params.with_changes(k2=2.0))
    assert s.retunes == 1 and s.certificate != first


def test_halt_stops_for_good():
    s = started()
    s.on_range(1.0, 0.9, 0.0, 0.0, '', 1.0, 101.0)
    s.halt('SIGTERM received')
    assert s.on_range(1.01, 0.9, 0.0, 0.0, '', 1.01, 101.01).reason == 'halted'
    assert s.tick(5.0, 105.0)[0] is False  # no more commands at all (halt sent the last)
    level, message = summary(s.state(5.0, 105.0))
    assert level == ERROR and message.startswith('halted: SIGTERM received')
    values = s.values()
    assert values['linear'] == 0.0 and values['angular'] == 0.0 and values['accepted'] == 1


def test_values_report_every_count_and_the_state():
    s = started()
    s.on_range(1.0, 0.9, 0.0, 0.0, '', 1.0, 101.0)
    s.on_range(1.0, math.nan, 0.0, 0.0, '', 1.0, 101.0)
    values = s.values()
    assert values['accepted'] == 1 and values['rejected_nan'] == 1
    assert values['linear'] > 0.0 and values['certificate_covers'] is True
    assert {'z', 'beta', 'e_r', 'saturation_factor', 'damping_boost_gain', 'timeouts',
            'retunes', 'unsafe_outputs', 'preflight_rate', 'source'} <= set(values)


def spaced(stamp_offset: float = 0.0, now: float = 1.0) -> Supervisor:
    """Return a started supervisor with all four neighbour data, stamped ``now + offset``."""
    s = started()
    for kind in ('range', 'distance'):
        for side, value in (('ahead', 1.2 if kind == 'distance' else 0.75),
                            ('behind', 0.6 if kind == 'distance' else 0.75)):
            assert s.on_neighbour(kind, side, now + stamp_offset, value, now)
    return s


@pytest.mark.parametrize('ahead', [5.0, 1e6])
def test_a_future_stamped_neighbour_ages_out_by_its_receive_time(ahead):
    """A neighbour's clock ahead of ours never keeps the spacing on (it did: 1e6 s, for ever)."""
    s = spaced(stamp_offset=ahead)
    assert s.future_neighbour_stamps == 4
    assert isinstance(s.on_range(1.0, 0.75, 0.0, 0.0, '', 1.0, 101.0), Command)
    assert s.speed_factor > 1.0  # more room ahead: the spacing is on, at receipt
    timeout = s.params.spacing_timeout
    s.on_range(1.0 + timeout + 0.01, 0.75, 0.0, 0.0, '', 1.0 + timeout + 0.01, 102.0)
    assert s.speed_factor == 1.0  # silent for spacing_timeout: the single robot's law again
    assert s.values()['future_neighbour_stamps'] == 4


def test_a_neighbour_stamped_in_the_past_keeps_its_stamp():
    s = spaced(stamp_offset=-0.5, now=1.0)
    assert s.future_neighbour_stamps == 0
    s.on_range(1.0, 0.75, 0.0, 0.0, '', 1.0, 101.0)
    assert s.speed_factor > 1.0
    s.on_range(1.6, 0.75, 0.0, 0.0, '', 1.6, 101.6)  # 1.1 s after its stamp: stale
    assert s.speed_factor == 1.0


def test_each_neighbour_topic_follows_its_first_frame_id():
    """As the controller's own range does: a second sensor on a topic is refused, counted."""
    s = started()
    assert s.on_neighbour('range', 'ahead', 1.0, 0.75, 1.0, source='robot1')
    assert s.on_neighbour('range', 'behind', 1.0, 0.75, 1.0, source='robot2')  # its own
    assert not s.on_neighbour('range', 'ahead', 1.1, 0.7, 1.1, source='robot2')
    assert s.neighbour_refusal == 'foreign_source' and s.rejected['neighbour'] == 1
    assert s.spacing.target_ranges['ahead'] == (1.0, 0.75)  # the foreign datum not taken
    assert s.on_neighbour('range', 'ahead', 1.2, 0.74, 1.2, source='robot1')
    assert s.values()['rejected_neighbour'] == 1


def probing() -> tuple[Supervisor, float]:
    """Return a supervisor 1.5 s into a range held 1 cm beyond the inner law barrier, and it."""
    p = ControllerParams(range_timeout=0.5, range_noise_std=0.01)
    r = p.desired_radius - p.delta_a - 0.01
    s = started(p)
    for k in range(150):
        s.on_range(0.01 * k, r, 0.0, 0.0, '', 0.01 * k, 100.0 + 0.01 * k)
    return s, r


def test_the_margin_probe_is_named_in_the_diagnostics_and_warns():
    """Beyond a law barrier with a noisy range: margin_probe's phase, and a WARN naming it."""
    s, _ = probing()
    assert s.values()['margin_probe'] == 'loop'
    level, message = summary(s.state(1.5, 101.5))
    assert level == WARN and 'the margin probe (loop)' in message
    exact = started()
    exact.on_range(0.0, 0.9, 0.0, 0.0, '', 0.0, 100.0)
    assert exact.values()['margin_probe'] == ''


def test_the_start_probe_is_named_in_the_diagnostics_without_a_warning():
    """start_probe_radius: the loop, then the turn, named; the status stays OK."""
    s = started(ControllerParams(start_probe_radius=0.02))
    s.on_range(0.0, 0.9, 0.0, 0.0, '', 0.0, 100.0)
    assert s.values()['start_probe'] == 'loop' and s.values()['margin_probe'] == ''
    level, message = summary(s.state(0.0, 100.0))
    assert level == OK and "start probe's loop" in message
    plain = started()
    plain.on_range(0.0, 0.9, 0.0, 0.0, '', 0.0, 100.0)
    assert plain.values()['start_probe'] == ''


def test_a_hold_ends_the_margin_probe_and_the_release_begins_with_the_law():
    """While probing, enable false gives zeros; after true the next range is the law's, afresh."""
    s, r = probing()
    assert s.values()['margin_probe'] == 'loop'
    s.on_enable(False, 1.5, 101.5)
    held = s.on_range(1.51, r, 0.0, 0.0, '', 1.51, 101.51)
    assert isinstance(held, Command) and held.linear == held.angular == 0.0
    s.on_enable(True, 1.52, 101.52)
    after = s.on_range(1.53, r, 0.0, 0.0, '', 1.53, 101.53)
    assert isinstance(after, Command) and after.probe == 0  # the law, SETTLE before a probe


def test_with_peers_a_silent_peer_puts_the_law_on_the_circle_further_out():
    """All-pairs peers: the supervisor's core makes way (``core.ring.spaced``), and back."""
    p = ControllerParams(make_way_offset=0.3)
    names = ['robot0', 'robot1', 'robot2', 'robot3']
    s = Supervisor(p, peers=names, own='robot0')
    assert s.spacing.peers == ('robot1', 'robot2', 'robot3')
    assert not s.on_neighbour('range', 'robot9', 1.0, 0.75, 1.0)  # not a peer: refused
    assert s.neighbour_refusal == 'unknown'

    def hear(t, who):
        for k, name in enumerate(names[1:], start=1):
            if name in who:
                assert s.on_neighbour('range', name, t, 0.75, t)
                assert s.on_neighbour('distance', name, t,
                                      2 * 0.75 * math.sin(k * math.pi / 4), t)
    t = 1.0
    while t < 3.0:
        hear(t, names[1:] if t < 1.5 else ('robot2', 'robot3'))  # robot1 stops at 1.5 s
        s.on_range(t, 0.75, 0.0, 0.0, '', t, t)
        t = round(t + 0.01, 2)
    assert s.core.params.desired_radius == pytest.approx(1.05)
    assert s.values()['making_way'] and s.params is p
    # the certificate is the set's in force: the circle 0.3 m further out
    away = s.values()
    assert away['certified_range_high'] > 1.05 and away['retunes'] == 0
    hear(t, names[1:])
    s.on_range(t, 0.75, 0.0, 0.0, '', t, t)
    assert s.core.params is p and not s.values()['making_way']
    assert s.values()['certified_range_high'] < away['certified_range_high']
