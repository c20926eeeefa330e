"""The fleet preflight: seeded fleet runs, the goals' fractions, the worst cases, the CLI."""
from __future__ import annotations

import csv
from dataclasses import replace
import json
import math

import numpy as np
import pytest

from circumnav_ros import config
from circumnav_ros.cli import main
from circumnav_ros.sim import fleet_preflight
from circumnav_ros.sim.fleet import simulate_fleet
from circumnav_ros.sim.fleet_preflight import FleetOutcome
from conftest import CONFIG

FLEET_3 = str(CONFIG / 'fleet_3.yaml')


def recount(params, scenario, fleet, seed):
    """Return (inside, spacing error deg, closest pair m) of one run, from its positions."""
    run = simulate_fleet(params, scenario, replace(fleet, fleet_seed=seed))
    t = run.robots[0].t
    x = np.array([tr.x - tr.target_x for tr in run.robots])  # (robots, samples)
    y = np.array([tr.y - tr.target_y for tr in run.robots])
    r = np.hypot(x, y)
    inside = bool(np.all((r > params.safe_radius) & (r < params.sensing_radius)))
    n = len(run.robots)
    closest = min(np.hypot(x[i] - x[j], y[i] - y[j]).min()
                  for i in range(n) for j in range(i + 1, n))
    angle = np.arctan2(y, x)
    gaps = np.mod(np.roll(angle, -1, axis=0) - angle, 2.0 * math.pi)  # ahead of each robot
    tail = t >= t[-1] - 10.0
    spacing = np.degrees(np.abs(gaps[:, tail] - 2.0 * math.pi / n).max())
    return inside, spacing, closest


def test_the_fractions_agree_with_individual_runs_recounted_from_their_positions():
    params, scenario = config.load(CONFIG / 'fleet_3.yaml')
    fleet = replace(config.load_fleet(CONFIG / 'fleet_3.yaml'), fleet_seed=10)
    scenario = replace(scenario, duration=25.0)
    outcomes = fleet_preflight.run(params, scenario, fleet, 4)
    assert [o.fleet_seed for o in outcomes] == [10, 11, 12, 13]
    counts = [recount(params, scenario, fleet, seed) for seed in range(10, 14)]
    for o, (inside, spacing, closest) in zip(outcomes, counts):
        assert o.barrier_held == inside
        assert o.spacing_error_deg == pytest.approx(spacing, abs=1e-9)
        assert o.min_robot_distance == pytest.approx(closest, abs=1e-9)
    s = fleet_preflight.summarize(outcomes)
    assert s['safe_fraction'] == np.mean([c[0] for c in counts])
    assert s['spaced_fraction'] == np.mean([c[1] <= 5.0 for c in counts])
    assert s['collision_free_fraction'] == np.mean([c[2] >= 0.15 for c in counts])
    closest = int(np.argmin([c[2] for c in counts]))
    assert s['worst']['min_robot_distance']['fleet_seed'] == 10 + closest


def test_summarize_counts_the_goals_at_their_bounds_and_names_the_worst_seeds():
    outcomes = [FleetOutcome(3, True, 5.0, 0.15, 0.2),    # spaced and clear: at the bounds
                FleetOutcome(4, True, 5.01, 0.5, 0.01),   # not spaced; the smallest margin
                FleetOutcome(5, False, 1.0, 0.149, -0.02),  # out, touching; worst margin
                FleetOutcome(6, True, 30.0, 0.02, 0.3)]   # the largest error, closest pair
    s = fleet_preflight.summarize(outcomes)
    assert (s['runs'], s['safe_fraction'], s['spaced_fraction'],
            s['collision_free_fraction']) == (4, 0.75, 0.5, 0.5)
    assert s['worst'] == {'min_robot_distance': {'fleet_seed': 6, 'value': 0.02},
                          'spacing_error_deg': {'fleet_seed': 6, 'value': 30.0},
                          'barrier_margin': {'fleet_seed': 5, 'value': -0.02}}
    assert fleet_preflight.COLLISION_DISTANCE > 0.14  # the Khepera IV's diameter
    with pytest.raises(ValueError, match='runs: must be >= 1'):
        fleet_preflight.run(*config.load(CONFIG / 'fleet_3.yaml'),
                            config.load_fleet(CONFIG / 'fleet_3.yaml'), 0)


def test_parallel_workers_give_the_same_outcomes():
    params, scenario = config.load(CONFIG / 'fleet_3.yaml')
    fleet = config.load_fleet(CONFIG / 'fleet_3.yaml')
    scenario = replace(scenario, duration=1.0)
    assert fleet_preflight.run(params, scenario, fleet, 3, workers=2) \
        == fleet_preflight.run(params, scenario, fleet, 3, workers=1)


KEYS = {'config', 'robots', 'first_seed', 'rate', 'noise', 'dropout', 'inter_noise',
        'inter_dropout', 'duration', 'radio_failure_robot', 'radio_failure_start',
        'radio_failure_end', 'target_motion', 'target_speed', 'spaced_deg',
        'collision_distance', 'runs', 'safe_fraction', 'spaced_fraction',
        'collision_free_fraction', 'worst', 'outcomes', 'sensor', 'inter_sensor',
        'all_pairs', 'leave_robot', 'leave_time', 'join_robot', 'join_time'}


def test_preflight_cli_runs_a_fleet_file_json_and_csv(capsys, tmp_path):
    out = tmp_path / 'runs.csv'
    code = main(['preflight', '--config', FLEET_3, '--runs', '2', '--duration', '3',
                 '--set', 'fleet_seed=7', '--workers', '1', '--json', '--out', str(out)])
    report = json.loads(capsys.readouterr().out)
    assert set(report) == KEYS
    assert (report['robots'], report['runs'], report['first_seed'], report['duration'],
            report['spaced_deg'], report['collision_distance']) == (3, 2, 7, 3.0, 5.0, 0.15)
    assert [o['fleet_seed'] for o in report['outcomes']] == [7, 8]
    assert set(report['worst']) == {'min_robot_distance', 'spacing_error_deg',
                                    'barrier_margin'}
    assert code == (0 if report['safe_fraction'] == 1.0 else 1)
    # each run is `circumnav sim` of the same file and seed
    main(['sim', '--config', FLEET_3, '--duration', '3', '--set', 'fleet_seed=8', '--json'])
    sim = json.loads(capsys.readouterr().out)
    assert report['outcomes'][1]['min_robot_distance'] == sim['min_robot_distance']
    assert report['outcomes'][1]['spacing_error_deg'] == sim['spacing_error_deg']
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r['min_robot_distance']) for r in rows] \
        == [o['min_robot_distance'] for o in report['outcomes']]
    assert main(['preflight', '--config', FLEET_3, '--runs', '1', '--duration', '1',
                 '--out', str(out)]) == 2  # exists: --force replaces it
    assert 'exists' in capsys.readouterr().err


def test_preflight_cli_text_and_exit_1_when_a_run_leaves_the_annulus(capsys, monkeypatch):
    def one_unsafe(params, scenario, fleet, runs, workers=1):
        return [FleetOutcome(0, True, 1.0, 0.4, 0.1), FleetOutcome(1, False, 2.0, 0.3, -0.01)]
    monkeypatch.setattr(fleet_preflight, 'run', one_unsafe)
    assert main(['preflight', '--config', FLEET_3, '--runs', '2', '--set',
                 'radio_failure_robot=2', '--set', 'radio_failure_end=30']) == 1
    text = capsys.readouterr().out
    assert '2 seeded starts (fleet_seed 0..1)' in text and '120 s' in text
    assert 'robot 2\'s radio down over [0, 30) s' in text
    assert '50.0%' in text and 'barrier margin -10.0 mm (fleet_seed 1)' in text


@pytest.mark.parametrize('config_file, args, message', [
    ('fleet_3.yaml', ['--ranges', '3'], '--ranges: not for a fleet file'),
    ('fleet_3.yaml', ['--headings', '4', '--modes', 'config'], '--headings, --modes: not for'),
    ('fleet_3.yaml', ['--start-margin', '0.1'], '--set start_margin='),
    ('fleet_3.yaml', ['--target-directions', '2'], '--target-directions: not for'),
    ('fleet_3.yaml', ['--plot', 'p.png'], '--plot: not available for a fleet'),
    ('fleet_3.yaml', ['--runs', '0'], '--runs must be >= 1 (got 0)'),
    ('fleet_3.yaml', ['--duration', '-1'], '--duration: must be in [0.001'),
    ('fleet_3.yaml', ['--duration', '0'], '--duration: must be in [0.001'),
    ('fleet_3.yaml', ['--workers', '0'], '--workers must be >= 1'),
    ('fleet_3.yaml', ['--rate', '0'], '--rate: must be in [0.1'),
    ('fleet_3.yaml', ['--set', 'fleet_seed=2147483647', '--runs', '2'], 'beyond 2**31 - 1'),
    ('fleet_6.yaml', ['--runs', '1000', '--duration', '2000'],
     '1,000 runs x 2e+05 samples x 6 robots = 1.2e+09 robot-samples; the limit is 1e+08'),
    ('fleet_3.yaml', ['--set', 'robots=1'], 'robots: must be in [2, 12]'),
    ('khepera_iv.yaml', ['--runs', '3'], '--runs: only for a fleet file'),
    ('khepera_iv.yaml', ['--out', 'runs.csv'], '--out: only for a fleet file'),
])
def test_preflight_cli_refuses_what_does_not_apply(capsys, monkeypatch, config_file,
                                                   args, message):
    def never(*a, **k):
        raise AssertionError('the runs ran')
    monkeypatch.setattr(fleet_preflight, 'run', never)
    monkeypatch.setattr('circumnav_ros.sim.preflight.run', never)
    assert main(['preflight', '--config', str(CONFIG / config_file), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('circumnav preflight: error: '), err
    assert message in err[0]


def test_ten_robots_share_the_circle_of_three_and_six_and_stay_inside():
    """config/fleet_10.yaml: fleet_6's circle and design with ten robots (docs/fleet.md)."""
    ten = config.load(CONFIG / 'fleet_10.yaml')
    six = config.load(CONFIG / 'fleet_6.yaml')
    assert config.load_fleet(CONFIG / 'fleet_10.yaml').robots == 10
    for name in ('desired_radius', 'safe_radius', 'sensing_radius', 'k1', 'k2', 'kappa'):
        assert getattr(ten[0], name) == getattr(six[0], name)
    fleet = replace(config.load_fleet(CONFIG / 'fleet_10.yaml'), fleet_seed=0)
    s = fleet_preflight.summarize(fleet_preflight.run(*ten, fleet, 4))
    assert s['runs'] == 4 and s['safe_fraction'] == 1.0
