"""All-pairs ranging (peers), a robot that leaves the ring and one that joins it, offline."""
from __future__ import annotations

from dataclasses import replace
import json
import math

import numpy as np
import pytest

from circumnav_ros import config
from circumnav_ros.cli import main
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.figures.panels import even_gap_deg
from circumnav_ros.sim import fleet as fleet_sim
from circumnav_ros.sim.fleet import (Fleet, links, links_down, Radio, respaced_time,
                                     simulate_fleet, starts, summarize_fleet)
from circumnav_ros.sim.scenario import Scenario
from conftest import CONFIG

PARAMS = ControllerParams()
SENSING = Scenario(range_rate_hz=100.0, noise_std=0.001)


def test_all_pairs_links_every_robot_in_ring_order_from_the_one_ahead():
    assert links(Fleet(robots=4, all_pairs=True)) == [[1, 2, 3], [2, 3, 0], [3, 0, 1],
                                                      [0, 1, 2]]
    assert links(Fleet(robots=4)) == [[1, 3], [2, 0], [3, 1], [0, 2]]


def test_the_all_pairs_radio_measures_every_pair_and_drops_a_failed_robots_links():
    fleet = Fleet(robots=4, all_pairs=True, inter_dropout=0.0, radio_failure_robot=2,
                  radio_failure_start=0.5, radio_failure_end=1.0)
    poses = [(math.cos(a), math.sin(a), 1.0, 0.0) for a in (0.0, 1.0, 2.5, 4.0)]
    radio = Radio(fleet)
    for i, row in enumerate(radio.ranges(poses, 0.0)):
        for j, d in zip(radio.links[i], row):
            assert d == pytest.approx(math.dist(poses[i][:2], poses[j][:2]), abs=0.006)
    down = radio.ranges(poses, 0.7)
    for i, row in enumerate(down):
        for j, d in zip(radio.links[i], row):
            assert math.isnan(d) == (2 in (i, j))
    assert links_down(fleet, 0.7).shape == (4, 3)


def test_a_fleet_with_all_pairs_spaces_inside_and_apart():
    sensing = replace(SENSING, duration=40.0)
    run = simulate_fleet(PARAMS, sensing, Fleet(robots=6, all_pairs=True))
    summary = summarize_fleet(run, PARAMS)
    assert summary['barrier_held']
    assert summary['spacing_error_deg'] < 5.0
    assert summary['min_robot_distance'] >= 0.15
    assert summary['active_robots'] == list(range(6)) and summary['respaced_time'] is None


MAKING_WAY = ControllerParams(make_way_offset=0.3)


def _leave_and_join(params=PARAMS, **changes):
    fleet = Fleet(robots=6, all_pairs=True, **changes)
    sensing = replace(SENSING, duration=60.0)
    s = starts(params, fleet)
    return fleet, s, simulate_fleet(params, sensing, fleet, s)


def test_without_making_way_the_others_run_into_the_robot_that_left():
    """What make_way_offset is for: on the circle, the robot that stopped is in the way."""
    _, _, run = _leave_and_join(leave_robot=2, leave_time=25.0)
    assert summarize_fleet(run, PARAMS)['min_robot_distance'] < 0.15


def test_a_robot_that_leaves_stops_where_it_is_and_the_others_respace_without_it():
    fleet, _, run = _leave_and_join(MAKING_WAY, leave_robot=2, leave_time=25.0)
    t = run.robots[0].t
    gone = run.robots[2]
    after = t >= 25.0
    assert np.ptp(gone.x[after]) < 1e-3 and np.ptp(gone.y[after]) < 1e-3  # stopped at once
    assert np.ptp(gone.x[t < 25.0]) > 0.1
    summary = summarize_fleet(run, MAKING_WAY)
    assert summary['active_robots'] == [0, 1, 3, 4, 5]
    assert summary['barrier_held'] and summary['min_robot_distance'] >= 0.15
    # the others make way: slowly off the circle, then on the one 0.3 m further out
    for i in (0, 1, 3, 4, 5):
        traj = run.robots[i]
        assert np.abs(traj.range[-500:] - 1.05).max() < 0.02, i
        off = np.flatnonzero((np.abs(traj.range - 0.75) >= 0.15) & after)
        k = int(off[0])
        assert np.abs(traj.range[k - 300:k] - 0.75).max() < 0.15
        assert np.abs(traj.linear[k - 300:k - 1]).max() <= 0.07 * 1.5 + 1e-9, i
        assert np.abs(traj.linear[-500:]).max() > 0.3, i
    # the five left re-space to 72 deg (the gaps of the ring without robot 2)
    assert summary['respaced_time'] is not None and 25.0 < summary['respaced_time'] < 55.0
    gaps = run.ring.gaps[:, -1]
    assert math.isnan(gaps[2])
    np.testing.assert_allclose(np.degrees(gaps[[0, 1, 3, 4, 5]]), 72.0, atol=5.0)
    # the closest pair counts the stopped robot: it is still on the field
    assert fleet_sim.on_field(fleet, t[-1]).all()


def test_a_robot_that_joins_is_set_down_in_its_slot_and_the_ring_respaces_with_it():
    fleet, s, run = _leave_and_join(join_robot=3, join_time=25.0)
    t = run.robots[0].t
    late = run.robots[3]
    before = t < 25.0
    # off the field: where it was drawn, and no pair with it counts
    np.testing.assert_allclose(late.x[before], s.x[3])
    k = int(np.searchsorted(t, 25.0))
    bearing = [math.atan2(run.robots[i].y[k], run.robots[i].x[k]) for i in (2, 3, 4)]
    a, b = bearing[0], bearing[2]
    middle = a + 0.5 * ((b - a) % (2.0 * math.pi))
    assert math.remainder(bearing[1] - middle, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert math.hypot(late.x[k], late.y[k]) == pytest.approx(math.hypot(s.x[3], s.y[3]))
    summary = summarize_fleet(run, PARAMS)
    assert summary['active_robots'] == list(range(6))
    assert summary['respaced_time'] is not None and summary['respaced_time'] > 25.0
    assert summary['min_robot_distance'] >= 0.15 and summary['barrier_held']
    assert math.isnan(run.ring.gaps[3, 0])  # not in the ring before it joins


def test_respaced_time_is_from_the_last_change_and_none_without_one():
    t = np.arange(10.0)
    ringed = np.ones((3, 10), dtype=bool)
    err = np.radians([9, 9, 1, 1, 9, 1, 1, 1, 1, 1])
    assert respaced_time(t, err, ringed) is None
    ringed[1, 3:] = False
    assert respaced_time(t, err, ringed) == 5.0
    assert respaced_time(t, np.radians([9.0] * 10), ringed) is None


@pytest.mark.parametrize('changes, message', [
    ({'leave_robot': 3}, 'leave_robot: must be -1 or a robot id < robots'),
    ({'join_robot': 1, 'leave_robot': 1, 'all_pairs': True}, 'must differ'),
    ({'leave_robot': 1}, 'all_pairs: must be true'),
])
def test_leave_and_join_parameters_are_checked(changes, message):
    with pytest.raises(ValueError, match=message):
        Fleet(robots=3, **changes)


def test_the_sim_json_reports_the_active_robots_and_when_they_respaced(capsys):
    main(['sim', '--config', str(CONFIG / 'fleet_3.yaml'), '--duration', '40', '--set',
          'robots=4', '--set', 'all_pairs=true', '--set', 'join_robot=1', '--set',
          'join_time=10', '--json'])
    out = json.loads(capsys.readouterr().out)
    assert out['active_robots'] == [0, 1, 2, 3]
    assert out['respaced_time'] > 10.0
    main(['sim', '--config', str(CONFIG / 'fleet_3.yaml'), '--duration', '12', '--set',
          'all_pairs=true', '--set', 'leave_robot=1', '--set', 'leave_time=10', '--json'])
    assert json.loads(capsys.readouterr().out)['active_robots'] == [0, 2]


def test_the_fleet_plot_draws_the_even_gap_of_the_robots_in_the_ring(tmp_path):
    ringed = np.array([[True, True, True], [True, False, False], [True, True, False]])
    assert even_gap_deg(ringed) == pytest.approx([120.0, 180.0, 360.0])
    assert math.isnan(even_gap_deg(np.zeros((2, 1), dtype=bool))[0])
    plot = tmp_path / 'leave.png'
    main(['sim', '--config', str(CONFIG / 'fleet_3.yaml'), '--duration', '3', '--set',
          'all_pairs=true', '--set', 'leave_robot=1', '--set', 'leave_time=2', '--plot',
          str(plot)])
    assert plot.stat().st_size > 0


def test_a_ring_of_two_is_spaced_by_the_robot_that_learns_which_side_the_other_is_on():
    """
    Three robots, one leaves: the two left re-space to 180 deg (``core.ring.PairSide``).

    One gap is the same whichever of two is ahead; the robot with the greater name spaces
    the pair, from how the gap answers its own speed. Without it the pair kept its gap.
    """
    run = config.load_run(CONFIG / 'fleet_3.yaml', dict(
        all_pairs=True, leave_robot=1, leave_time=20.0, duration=70.0))
    result = simulate_fleet(run.params, run.scenario, run.fleet)
    summary = summarize_fleet(result, run.params)
    assert summary['active_robots'] == [0, 2] and summary['barrier_held']
    assert summary['min_robot_distance'] >= 0.15
    assert summary['respaced_time'] is not None and summary['spacing_error_deg'] < 5.0
    np.testing.assert_allclose(np.degrees(result.ring.gaps[[0, 2], -1]), 180.0, atol=5.0)
    # the greater name (robot 2) spaced it; robot 0 ran at factor 1 after the leave
    after = result.robots[0].t > 21.0
    assert np.nanmax(np.abs(result.robots[0].factor[after] - 1.0)) < 1e-9
    assert np.nanmax(np.abs(result.robots[2].factor[after] - 1.0)) > 0.1


def test_ten_robots_make_way_by_a_radial_hop_and_keep_clear_of_the_one_that_left():
    """
    ``make_way_hop`` (fleet_10.yaml): the robot just behind passes at 0.28 m, not 0.12.

    The law's path needs about 43 deg of the ring to get the robot behind 0.15 m clear of
    the one that stopped, and ten robots leave 28; a hop straight out needs none.
    """
    run = config.load_run(CONFIG / 'fleet_10.yaml', dict(
        all_pairs=True, leave_robot=4, leave_time=20.0, duration=40.0))
    assert run.params.make_way_hop
    hopped = simulate_fleet(run.params, run.scenario, run.fleet)
    path = run.params.with_changes(make_way_hop=False)
    followed = simulate_fleet(path, run.scenario, run.fleet)
    assert followed.min_distance.min() < 0.15 <= hopped.min_distance.min()
    summary = summarize_fleet(hopped, run.params)
    assert summary['barrier_held'] and summary['respaced_time'] is not None
    # every robot left is on the circle 0.3 m further out by the end
    for i in summary['active_robots']:
        assert abs(hopped.robots[i].range[-1] - 1.05) < 0.02, i


def test_a_join_with_the_start_probe_is_refused_with_a_clear_message(capsys):
    """The probe's 10 s in place would stand the joiner in the running ring: exit 2."""
    assert main(['sim', '--config', str(CONFIG / 'fleet_3.yaml'), '--duration', '12', '--set',
                 'all_pairs=true', '--set', 'join_robot=1', '--set', 'join_time=5', '--set',
                 'start_probe_radius=0.02']) == 2
    err = capsys.readouterr().err
    assert 'join_robot: the start probe' in err and 'set start_probe_radius to 0' in err
    # without the join the probe runs (and without the probe the join: the test above)
    main(['sim', '--config', str(CONFIG / 'fleet_3.yaml'), '--duration', '2', '--set',
          'start_probe_radius=0.02', '--json'])
    assert json.loads(capsys.readouterr().out)['barrier_held']
