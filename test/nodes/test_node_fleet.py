"""The controller in a fleet over DDS: neighbour topics change only its speed."""
from __future__ import annotations

import math

import pytest
from sensor_msgs.msg import Range

from circumnav_ros.core.ring import gap, spacing_factor
from node_support import connect

R_OWN = 0.75


def _neighbours(ros, peer, ahead: float, behind: float):
    """Return publishers of the four neighbour topics, connected to the controller."""
    pubs = {name: peer.node.create_publisher(Range, name, 10)
            for name in ('neighbor_ahead/range', 'neighbor_behind/range', 'range_ahead',
                         'range_behind')}
    assert ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()))
    return pubs


def _send_neighbours(pubs, sec: int, gap_ahead: float, gap_behind: float) -> None:
    """Neighbours on the circle at the given gaps (their ranges 0.75 m, the chords)."""
    for side, g in (('ahead', gap_ahead), ('behind', gap_behind)):
        for topic, value in ((f'neighbor_{side}/range', R_OWN),
                             (f'range_{side}', 2.0 * R_OWN * math.sin(0.5 * g))):
            msg = Range(range=value)
            msg.header.stamp.sec = sec
            pubs[topic].publish(msg)


def _command_at(ros, peer, t: float):
    """Send a range on the circle stamped ``t``; return the command it gave."""
    n = len(peer.twists)
    sec = int(t)
    peer.send(R_OWN, sec=sec, nanosec=int(round((t - sec) * 1e9)))
    assert ros.spin_until(lambda: len(peer.twists) > n)
    return peer.twists[-1]


def test_neighbour_data_scales_the_speed_and_its_loss_restores_it(ros):
    ctrl, peer = connect(ros)
    pubs = _neighbours(ros, peer, 2.4, 1.8)
    for k in range(5):  # 100 Hz on the circle: the step guard does not bind
        alone = _command_at(ros, peer, 1.0 + 0.01 * k)
    _send_neighbours(pubs, 1, 2.4, 1.8)
    assert ros.spin_until(lambda: not math.isnan(ctrl.supervisor.spacing.gaps(
        R_OWN, 1.05)[1]))
    spaced = _command_at(ros, peer, 1.05)
    p = ctrl.params
    f = spacing_factor(gap(R_OWN, R_OWN, 2 * R_OWN * math.sin(1.2)),
                       gap(R_OWN, R_OWN, 2 * R_OWN * math.sin(0.9)), p.spacing_gain,
                       p.min_speed_factor, p.max_speed_factor)
    assert f > 1.0
    # only the speed changes: v and omega by the same factor (a time rescaling)
    assert spaced[0] / alone[0] == pytest_approx(f)
    assert spaced[1] / alone[1] == pytest.approx(f, rel=1e-3)  # z moved on by a sample
    values = ctrl.supervisor.values()
    assert values['speed_factor'] == pytest_approx(f)
    assert values['gap_ahead'] == pytest_approx(2.4)
    assert values['gap_behind'] == pytest_approx(1.8)
    # the radio fails: after spacing_timeout the robot circles alone again
    for k in range(5):
        again = _command_at(ros, peer, 1.06 + p.spacing_timeout + 0.01 * k)
    assert again[0] == pytest_approx(alone[0])
    assert ctrl.supervisor.speed_factor == 1.0


def test_bad_neighbour_data_is_ignored_and_counted(ros):
    ctrl, peer = connect(ros)
    pubs = _neighbours(ros, peer, 2.0, 2.0)
    for n, value in enumerate((math.nan, -1.0, math.inf), start=1):
        pubs['range_ahead'].publish(Range(range=value))
        assert ros.spin_until(lambda: ctrl.supervisor.rejected['neighbour'] == n)
    _command_at(ros, peer, 1.0)
    assert ctrl.supervisor.speed_factor == 1.0


def test_a_neighbour_topic_follows_its_first_frame_id_and_ignores_future_stamps(ros):
    """The node hands each neighbour Range's frame_id and stamp to the supervisor's rules."""
    ctrl, peer = connect(ros)
    pubs = _neighbours(ros, peer, 2.0, 2.0)
    sup = ctrl.supervisor
    for handled, frame in enumerate(('robot1', 'robot9', 'robot1'), start=1):
        msg = Range(range=0.9 if frame == 'robot1' else 0.2)
        msg.header.frame_id = frame
        msg.header.stamp.sec = 2 ** 31 - 1  # 2038: far ahead of the node clock
        pubs['range_ahead'].publish(msg)
        # each one is either refused (another sensor) or taken as received (counted)
        assert ros.spin_until(lambda: sup.rejected['neighbour'] + sup.future_neighbour_stamps
                              == handled)
    assert (sup.rejected['neighbour'], sup.future_neighbour_stamps) == (1, 2)
    stamp, value = sup.spacing.distances['ahead']
    assert value == pytest.approx(0.9) and stamp < 2 ** 31 - 1  # robot9's refused; at receipt
    assert sup.neighbour_sources[('distance', 'ahead')] == 'robot1'


def pytest_approx(value):
    """Return a tight approx for ``value``."""
    return pytest.approx(value, rel=1e-6, abs=1e-9)
