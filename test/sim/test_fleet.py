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
    assert main(['sim', '--config', str(CONFIG / 'fleet_3.yaml'), '--plot',
                 str(tmp_path / 'p.png')]) == 2
    assert 'not available for a fleet' in capsys.readouterr().err


def test_fleet_files_are_the_experiment_and_valid():
    khepera = config.read_sections(CONFIG / 'khepera_iv.yaml')['controller']
    for name, robots in (('fleet_3.yaml', 3), ('fleet_6.yaml', 6)):
        sections = config.read_sections(CONFIG / name)
        assert sections['controller'] == khepera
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
