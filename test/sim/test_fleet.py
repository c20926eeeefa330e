"""The offline fleet: starts, the single robot inside it, spacing, clearance, the CLI."""
from __future__ import annotations

import csv
from dataclasses import replace
import json
import math

import numpy as np
import pytest

from circumnav_ros import config
from circumnav_ros.cli import main
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.sim.closed_loop import simulate
from circumnav_ros.sim.fleet import (CSV_HEADER, Fleet, simulate_fleet, starts,
                                     summarize_fleet)
from circumnav_ros.sim.scenario import Scenario
from conftest import CONFIG

PARAMS = ControllerParams()
SENSING = Scenario(range_rate_hz=100.0, noise_std=0.001)


@pytest.mark.parametrize('robots', [2, 3, 6, 12])
def test_starts_lie_in_the_annulus_apart_and_in_ring_order(robots):
    fleet = Fleet(robots=robots, min_start_distance=0.3 if robots < 12 else 0.2)
    s = starts(PARAMS, fleet, seed=5)
    r = np.hypot(s.x, s.y)
    assert np.all(r >= PARAMS.safe_radius + fleet.start_margin)
    assert np.all(r <= PARAMS.sensing_radius - fleet.start_margin)
    pair = np.hypot(s.x[:, None] - s.x[None, :], s.y[:, None] - s.y[None, :])
    assert pair[np.triu_indices(robots, 1)].min() >= fleet.min_start_distance
    assert np.all(np.diff(np.arctan2(s.y, s.x)) > 0.0)  # ids counter-clockwise
    again = starts(PARAMS, fleet, seed=5)
    np.testing.assert_array_equal(s.x, again.x)
    with pytest.raises(ValueError, match='do not fit'):
        starts(PARAMS, Fleet(robots=12, min_start_distance=2.0))


@pytest.mark.parametrize('spread', [0.0, math.pi / 4, math.pi])
def test_start_headings_face_counter_clockwise_within_the_spread(spread):
    """Heading minus the counter-clockwise tangent, over many fleets: within +-spread."""
    fleet = Fleet(robots=6, start_heading_spread=spread)
    off = np.concatenate([
        (s.yaw - np.arctan2(s.y, s.x) - 0.5 * math.pi + math.pi) % (2 * math.pi) - math.pi
        for s in (starts(PARAMS, fleet, seed=k) for k in range(40))])
    assert np.all(np.abs(off) <= spread + 1e-12)
    if spread > 0.0:  # spread out over the whole interval, not bunched
        assert off.min() < -0.8 * spread and off.max() > 0.8 * spread


def test_without_spacing_each_robot_is_the_single_robot():
    """spacing_gain 0: robot i is closed_loop.simulate from its start with seed + i."""
    params = PARAMS.with_changes(spacing_gain=0.0)
    fleet = Fleet(robots=3)
    sensing = replace(SENSING, duration=20.0, seed=4)
    s = starts(params, fleet)
    run = simulate_fleet(params, sensing, fleet, s)
    for i, traj in enumerate(run.robots):
        alone = simulate(params, replace(sensing, initial_x=float(s.x[i]),
                                         initial_y=float(s.y[i]),
                                         initial_yaw=float(s.yaw[i]), seed=4 + i))
        np.testing.assert_array_equal(traj.x, alone.x)
        np.testing.assert_array_equal(traj.angular, alone.angular)


@pytest.mark.parametrize('robots, seed', [(3, 0), (3, 1), (6, 2)])
def test_a_fleet_spaces_itself_evenly_and_keeps_every_barrier(robots, seed):
    fleet = Fleet(robots=robots)
    run = simulate_fleet(PARAMS, replace(SENSING, duration=120.0), fleet,
                         starts(PARAMS, fleet, seed))
    s = summarize_fleet(run, PARAMS)
    assert s['barrier_held']
    assert s['spacing_error_deg'] < 5.0
    assert s['min_robot_distance'] >= 0.15
    # spaced by speed alone: every robot's turn law is the single robot's, time-rescaled
    factors = np.array([traj.factor for traj in run.robots])
    assert np.nanmax(factors) > 1.05 and np.nanmin(factors) < 0.95
    # the gaps started uneven
    assert np.degrees(run.gap_error[0]) > 20.0


def test_sim_cli_runs_a_fleet_file_with_its_keys_and_csv(capsys, tmp_path):
    out = tmp_path / 'fleet.csv'
    code = main(['sim', '--config', str(CONFIG / 'fleet_3.yaml'), '--duration', '20',
                 '--json', '--csv', str(out)])
    s = json.loads(capsys.readouterr().out)
    assert {'robots', 'spacing_error_deg', 'min_robot_distance', 'barrier_held'} <= set(s)
    assert len(s['robots']) == 3 and all('final_range' in r for r in s['robots'])
    assert code == (0 if s['barrier_held'] and s['spacing_error_deg'] <= 5.0 else 1)
    with open(out) as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == CSV_HEADER
    assert len(rows) == 1 + 3 * 2001
    first = [float(v) for v in rows[1]]
    assert first[1] == 0.0 and first[0] == 0.0
    r = math.hypot(first[2] - first[5], first[3] - first[6])
    assert first[7] == pytest.approx(r)  # the true range, SI units


def test_sim_cli_draws_a_fleet(capsys, tmp_path):
    png = tmp_path / 'fleet.png'
    code = main(['sim', '--config', str(CONFIG / 'fleet_3.yaml'), '--duration', '10',
                 '--plot', str(png)])
    assert code in (0, 1) and png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'spacing_error_deg' in capsys.readouterr().out
    # a bad format is refused before the run, and nothing is written
    assert main(['sim', '--config', str(CONFIG / 'fleet_3.yaml'), '--plot',
                 str(tmp_path / 'p.bmpx')]) == 2
    assert not (tmp_path / 'p.bmpx').exists()


def test_fleet_files_are_the_experiment_and_valid():
    """The Khepera experiment's controller, making way past a robot that leaves."""
    khepera = config.read_sections(CONFIG / 'khepera_iv.yaml')['controller']
    assert khepera['make_way_offset'] == 0.0
    for name, robots in (('fleet_3.yaml', 3), ('fleet_6.yaml', 6)):
        sections = config.read_sections(CONFIG / name)
        assert sections['controller'] == dict(khepera, make_way_offset=0.3)
        assert config.load_fleet(CONFIG / name).robots == robots
    assert config.load_fleet(CONFIG / 'khepera_iv.yaml') is None


def test_sim_cli_set_reaches_the_fleet(capsys):
    assert main(['sim', '--config', str(CONFIG / 'fleet_3.yaml'), '--duration', '5',
                 '--set', 'fleet_seed=12', '--json']) in (0, 1)
    s = json.loads(capsys.readouterr().out)
    fleet = Fleet(robots=3, fleet_seed=12)
    params, scenario = config.load(CONFIG / 'fleet_3.yaml')
    run = simulate_fleet(params, replace(scenario, duration=5.0), fleet)
    assert s['min_robot_distance'] == summarize_fleet(run, params)['min_robot_distance']
    assert main(['sim', '--config', str(CONFIG / 'khepera_iv.yaml'), '--set',
                 'fleet_seed=1']) == 2
    assert 'has no fleet_sim section' in capsys.readouterr().err


def _alone(sensing, s, i):
    """Return robot i's single-robot run from its fleet start (seed + i, as in the fleet)."""
    return simulate(PARAMS, replace(sensing, initial_x=float(s.x[i]), initial_y=float(s.y[i]),
                                    initial_yaw=float(s.yaw[i]), seed=sensing.seed + i))


def _radio_down_at_first(robots, until, duration):
    """Return (sensing, starts, run) of a fleet whose robot 0 has no radio until ``until``."""
    fleet = Fleet(robots=robots, radio_failure_robot=0, radio_failure_end=until)
    sensing = replace(SENSING, duration=duration)
    s = starts(PARAMS, fleet)
    return sensing, s, simulate_fleet(PARAMS, sensing, fleet, s)


def test_without_a_radio_failure_the_fleet_runs_as_before():
    """Robot -1, an empty window, a window after the end: the same run, sample for sample."""
    sensing = replace(SENSING, duration=5.0, dropout=0.1)
    plain = simulate_fleet(PARAMS, sensing, Fleet(robots=3))
    failed = simulate_fleet(PARAMS, sensing, Fleet(robots=3, radio_failure_robot=1,
                                                   radio_failure_start=1.0,
                                                   radio_failure_end=4.0))
    assert not np.array_equal(plain.robots[1].x, failed.robots[1].x)  # a failure does act
    for fleet in (Fleet(robots=3, radio_failure_start=1.0, radio_failure_end=4.0),
                  Fleet(robots=3, radio_failure_robot=1, radio_failure_start=2.0,
                        radio_failure_end=2.0),
                  Fleet(robots=3, radio_failure_robot=1, radio_failure_start=6.0,
                        radio_failure_end=9.0)):
        run = simulate_fleet(PARAMS, sensing, fleet)
        np.testing.assert_array_equal(run.gap_error, plain.gap_error)
        for a, b in zip(run.robots, plain.robots):
            for field in ('x', 'y', 'yaw', 'linear', 'angular', 'factor'):
                np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_a_robot_whose_radio_fails_circles_alone_safely_and_the_fleet_respaces_after():
    """Robot 0's radio is down for the first 60 s of 120: all three circle alone, then space."""
    sensing, s, run = _radio_down_at_first(3, 60.0, 120.0)
    t = run.robots[0].t
    down = t < 60.0
    for i in range(3):  # robot 0 and, losing their links to it, both its neighbours
        alone = _alone(replace(sensing, duration=60.0), s, i)
        np.testing.assert_array_equal(run.robots[i].x[down], alone.x[:-1])
        np.testing.assert_array_equal(run.robots[i].factor[down], alone.factor[:-1])
    summary = summarize_fleet(run, PARAMS)
    assert summary['robots'][0]['barrier_held'] and summary['barrier_held']
    assert np.degrees(run.gap_error[np.searchsorted(t, 60.0)]) > 10.0  # not spaced then
    assert summary['spacing_error_deg'] < 5.0  # spaced by the end
    after = t > 61.0
    spacing = np.array([np.abs(r.factor[after] - 1.0) for r in run.robots])
    assert np.nanmax(spacing) > 0.05  # by speed: they space again


def test_in_a_fleet_of_six_only_the_failed_robot_and_its_neighbours_circle_alone():
    sensing, s, run = _radio_down_at_first(6, 30.0, 30.0)
    for i in range(6):
        alone = _alone(sensing, s, i)
        same = np.array_equal(run.robots[i].x, alone.x)
        assert same == (i in (5, 0, 1)), i  # 2, 3, 4 still space on what they hear
    assert summarize_fleet(run, PARAMS)['barrier_held']


@pytest.mark.parametrize('values, message', [
    (dict(radio_failure_robot=3), 'radio_failure_robot: must be -1 or a robot id < robots'),
    (dict(radio_failure_robot=-2), 'radio_failure_robot: must be in'),
    (dict(radio_failure_start=5.0, radio_failure_end=4.0),
     'radio_failure_end: must be >= radio_failure_start (5)'),
])
def test_a_radio_failure_must_name_a_robot_and_a_window(values, message):
    with pytest.raises(ValueError, match=message.replace('(', r'\(').replace(')', r'\)')):
        Fleet(robots=3, **values)


def test_around_a_moving_target_a_robot_held_back_waits_below_the_floor_in_the_band():
    """
    ``spacing_wait_band``: six robots round a target on a circle at 0.1 m/s (docs/fleet.md).

    With the speed floor holding every robot (band 0) a robot held back behind the one
    ahead still drives at 1.5 ubar and runs into it; with the band it waits (a factor below
    the floor) and every pair stays 0.15 m apart, every robot inside (seed 11: 0.06 m
    against 0.54 m).
    """
    run = config.load_run(CONFIG / 'fleet_6.yaml', dict(
        max_target_speed=0.1, make_way_offset=0.0, spacing_gain=3.0, min_speed_factor=0.15,
        target_motion='circle', target_speed=0.1, fleet_seed=11, duration=20.0))
    floor = run.params.speed_floor
    floored = simulate_fleet(run.params, run.scenario, run.fleet)
    waits = run.params.with_changes(spacing_wait_band=0.35)
    waited = simulate_fleet(waits, run.scenario, run.fleet)
    assert floored.min_distance.min() < 0.15 <= waited.min_distance.min()
    assert min(np.nanmin(tr.factor) for tr in floored.robots) >= floor * (1.0 - 1e-12)
    assert min(np.nanmin(tr.factor) for tr in waited.robots) < floor
    assert summarize_fleet(waited, waits)['barrier_held']


def test_set_down_in_any_heading_the_start_probe_keeps_every_pair_apart():
    """
    ``start_probe_radius``: six robots set down in any heading (seed 12, docs/fleet.md).

    Without it a robot that starts clockwise runs into its neighbour in the first seconds;
    with it every robot first loops near where it was set down and turns to the tangent,
    and the law starts for all together, as from the starts facing counter-clockwise.
    """
    run = config.load_run(CONFIG / 'fleet_6.yaml', dict(
        start_heading_spread=math.pi, fleet_seed=12, duration=30.0))
    plain = simulate_fleet(run.params, run.scenario, run.fleet)
    probing = run.params.with_changes(start_probe_radius=0.02)
    probed = simulate_fleet(probing, run.scenario, run.fleet)
    assert plain.min_distance.min() < 0.15 <= probed.min_distance.min()
    assert summarize_fleet(probed, probing)['barrier_held']
    # until the law starts (9.9 s) no robot leaves 2 rho around where it was set down
    t = probed.robots[0].t
    early = t < 9.9
    for traj in probed.robots:
        moved = np.hypot(traj.x[early] - traj.x[0], traj.y[early] - traj.y[0])
        assert moved.max() <= 0.04 + 1e-9
        assert np.abs(traj.linear[~early]).max() > 0.2  # then the law, at its speed
