"""One override rule for every tool: the file, then ``--set``, then an explicit flag."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from circumnav_ros import config
from circumnav_ros.cli import main
from conftest import CONFIG


def khepera_at(tmp_path: Path, rate: float, noise: float) -> Path:
    """Write config/khepera_iv.yaml with another range rate and noise: the file's values."""
    text = (CONFIG / 'khepera_iv.yaml').read_text()
    text = text.replace('    range_rate_hz: 100.0', f'    range_rate_hz: {rate!r}')
    text = text.replace('    noise_std: 0.001', f'    noise_std: {noise!r}')
    path = tmp_path / 'khepera.yaml'
    path.write_text(text)
    return path


def preflight_report(capsys, path: Path, *flags: str) -> dict:
    args = ['preflight', '--config', str(path), '--ranges', '1', '--headings', '2',
            '--duration', '1', '--modes', 'config', '--workers', '1', '--json', *flags]
    assert main(args) == 0
    return json.loads(capsys.readouterr().out)


def test_a_flag_not_given_takes_the_files_value(capsys, tmp_path):
    """The preflight had defaults of its own (100 Hz, 1 mm) that disagreed with the file."""
    path = khepera_at(tmp_path, 50.0, 0.004)
    report = preflight_report(capsys, path)
    assert (report['rate'], report['noise']) == (50.0, 0.004)


def test_set_overrides_the_file_and_a_flag_overrides_set(capsys, tmp_path):
    path = khepera_at(tmp_path, 50.0, 0.004)
    report = preflight_report(capsys, path, '--set', 'range_rate_hz=80', '--set',
                              'noise_std=0.002', '--noise', '0.003')
    assert (report['rate'], report['noise']) == (80.0, 0.003)


def test_sim_takes_the_same_rule(capsys, tmp_path):
    path = khepera_at(tmp_path, 50.0, 0.004)
    for flags, samples in (([], 51), (['--set', 'range_rate_hz=20'], 21),
                           (['--set', 'range_rate_hz=20', '--rate', '10'], 11)):
        main(['sim', '--config', str(path), '--duration', '1', '--json', *flags])
        assert json.loads(capsys.readouterr().out)['samples'] == samples, flags


def test_the_robots_hardware_is_declared_once_in_the_controller_section(tmp_path):
    """The simulated robot takes the controller's wheel base and limit; --set sets both."""
    text = (CONFIG / 'khepera_iv.yaml').read_text().replace('wheel_base: 0.1054',
                                                            'wheel_base: 0.2')
    assert 'wheel_base' not in text.split('sim_robot:')[1]  # the shipped files: once
    path = tmp_path / 'wide.yaml'
    path.write_text(text)
    params, scenario = config.load(path)
    assert params.wheel_base == scenario.wheel_base == 0.2
    params, scenario = config.load(path, {'max_wheel_speed': 0.5})
    assert params.max_wheel_speed == scenario.max_wheel_speed == 0.5
    sections = config.read_sections(path)
    assert config.simulator_parameters('sim_robot', sections)['wheel_base'] == 0.2
    fleet_file = config.read_sections(CONFIG / 'fleet_3.yaml')
    fleet = config.simulator_parameters('fleet_sim', fleet_file)
    assert (fleet['safe_radius'], fleet['sensing_radius'], fleet['robots']) == (0.5, 1.4, 3)


def test_a_simulator_section_may_still_give_its_own_robot(tmp_path):
    text = (CONFIG / 'khepera_iv.yaml').read_text().replace(
        '    limit_wheels: true\n', '    limit_wheels: true\n    max_wheel_speed: 0.6\n')
    path = tmp_path / 'slow.yaml'
    path.write_text(text)
    params, scenario = config.load(path)
    assert (params.max_wheel_speed, scenario.max_wheel_speed) == (0.814, 0.6)


@pytest.mark.parametrize('name, hint', [('robts', 'robots'), ('k_1', 'k1'),
                                        ('noise_stdd', 'noise_std')])
def test_set_suggests_among_every_name_it_takes(name, hint):
    with pytest.raises(config.ConfigError, match=rf'did you mean {hint}\?'):
        config.load_run(CONFIG / 'fleet_3.yaml', {name: 1})


def test_a_flag_is_checked_by_its_parameters_rule_and_named():
    with pytest.raises(config.ConfigError, match=r'^--rate: must be in \[0.1, 10000\] Hz'):
        config.command_overrides([], {'--rate': ('range_rate_hz', 0.0)})
    assert config.command_overrides(['noise_std=0.5'], {'--noise': ('noise_std', None)}) == \
        [{'noise_std': 0.5}, {}]  # the layer of --set, then the flags given


def test_the_demo_hands_its_nodes_the_resolved_run():
    """Hand the demo's nodes the file, then --set, then --rate (``make demo --set``)."""
    from circumnav_ros.demo import fleet_run, single_run

    args = argparse.Namespace(config=CONFIG / 'khepera_iv.yaml')
    sets = ['k1=2.5', 'noise_std=0.003', 'range_rate_hz=50']
    flags = {'--rate': ('range_rate_hz', 40.0), '--duration': ('duration', 2.0)}
    run = config.load_run(args.config, config.command_overrides(sets, flags))
    _, plan = single_run.plan(args, run)
    commands = dict(plan.nodes)
    assert '-p' in commands['controller'] and 'k1:=2.5' in commands['controller']
    sim = commands['sim_robot']
    assert {'noise_std:=0.003', 'range_rate_hz:=40.0', 'stop_after:=2.0',
            'wheel_base:=0.1054'} <= set(sim)
    assert 'k1:=2.5' not in sim and 'duration:=2.0' not in sim  # not a node parameter
    args = argparse.Namespace(config=CONFIG / 'fleet_3.yaml')
    run = config.load_run(args.config, {'fleet_seed': 7, 'inter_dropout': 0.2})
    _, plan = fleet_run.plan(args, run)
    sim = dict(plan.nodes)['fleet_sim']
    assert {'fleet_seed:=7', 'inter_dropout:=0.2', 'safe_radius:=0.5', 'robots:=3'} <= set(sim)
