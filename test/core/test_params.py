"""The one definition of controller parameters: defaults, rules, YAML files."""
from __future__ import annotations

import math
import re

import pytest

from circumnav_ros import config
from circumnav_ros.core.params import (ControllerParams, describe, from_mapping, names,
                                       PAPER_DESIGN)
from conftest import CONFIG


def test_defaults_are_valid_and_described():
    p = ControllerParams()
    spec = describe()
    assert tuple(spec) == names()
    for name, item in spec.items():
        assert item['description'], name
        assert isinstance(getattr(p, name), item['type']), name


INVALID = [
    ({'safe_radius': 0.0}, 'safe_radius: must be in [0.001, 100] m'),
    ({'safe_radius': -0.1}, 'safe_radius: must be in [0.001, 100] m'),
    ({'safe_radius': 0.8}, 'safe_radius: must be < desired_radius'),
    ({'sensing_radius': 0.7}, 'sensing_radius: must be > desired_radius'),
    ({'desired_radius': 2.0}, 'sensing_radius: must be > desired_radius'),
    ({'k1': 0.0}, 'k1: must be in [0.001, 10000]'),
    ({'k2': -1.0}, 'k2: must be in [0.001, 10000]'),
    ({'kappa': 0.0}, 'kappa: must be in [0.001, 10000]'),
    ({'linear_speed': 0.0}, 'linear_speed: must be non-zero, at least 0.001 in magnitude'),
    ({'linear_speed': math.inf}, 'linear_speed: must be a finite number'),
    ({'linear_speed': math.nan}, 'linear_speed: must be a finite number'),
    ({'wheel_base': 0.0}, 'wheel_base: must be in [0.001, 10] m'),
    ({'max_wheel_speed': -0.8}, 'max_wheel_speed: must be in [0.001, 100] m/s'),
    ({'range_timeout': 0.0}, 'range_timeout: must be in [0.01, 60] s'),
    ({'design_function': 'cubic'}, 'design_function: must be one of'),
    ({'design_power': 2}, 'design_power: must be an odd integer'),
    ({'design_power': 0}, 'design_power: must be in [1, 99]'),
    ({'design_power': 3.0}, 'design_power: must be an integer'),
    ({'law': 'bearing'}, 'law: must be one of'),
    ({'saturation': 'soft'}, 'saturation: must be one of'),
    ({'z_clock': 'wall'}, 'z_clock: must be one of'),
    ({'z_init': 'zero'}, 'z_init: must be one of'),
    ({'initial_z': math.nan}, 'initial_z: must be a finite number'),
    ({'barrier_margin': 0.3}, 'barrier_margin: must be smaller'),
    ({'barrier_margin': -0.01}, 'barrier_margin: must be in [0, 10] m'),
    ({'max_turn_rate': -1.0}, 'max_turn_rate: must be in [0, 10000] rad/s'),
    ({'step_guard': 1.0}, 'step_guard: must be in [0, 0.99]'),
    ({'damping_boost': -1.0}, 'damping_boost: must be in [0, 1e+06]'),
    ({'damping_boost_limit': 0.5}, 'damping_boost_limit: must be in [1, 1e+09]'),
    ({'damping_boost_filter': -0.1}, 'damping_boost_filter: must be in [0, 60] s'),
    ({'saturation': 'clip', 'linear_speed': 0.9}, 'linear_speed: |v| must be <'),
    ({'k1': 'fast'}, 'k1: must be a finite number'),
    ({'k1': True}, 'k1: must be a finite number'),
    # values that pass "> 0" but cannot work (issue 9): denormals, products that overflow
    ({'kappa': 5e-324}, 'kappa: must be in [0.001, 10000]'),
    ({'k1': 5e-324}, 'k1: must be in [0.001, 10000]'),
    ({'k2': 5e-324}, 'k2: must be in [0.001, 10000]'),
    ({'wheel_base': 5e-324, 'saturation': 'clip'}, 'wheel_base: must be in [0.001, 10] m'),
    ({'linear_speed': 1e-300}, 'linear_speed: must be non-zero, at least 0.001 in magnitude'),
    ({'max_turn_rate': 1e-300}, 'max_turn_rate: must be 0 (off) or at least 0.001'),
    ({'step_guard': 5e-324}, 'step_guard: must be 0 (off) or at least 0.001'),
    ({'damping_boost_filter': 1e-300}, 'damping_boost_filter: must be 0 (off) or at least'),
    ({'k1': 2e4}, 'k1: must be in [0.001, 10000]'),
    # initial_z without z_init value was silently ignored
    ({'initial_z': -297.95}, 'initial_z: is used only with z_init: value'),
]


@pytest.mark.parametrize('changes, message', INVALID)
def test_invalid_sets_are_rejected_with_the_rule(changes, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        ControllerParams().with_changes(**changes)


def test_a_rejected_change_leaves_the_original():
    p = ControllerParams()
    with pytest.raises(ValueError):
        p.with_changes(k1=5.0, safe_radius=0.9)
    assert p.k1 == ControllerParams().k1 and p.safe_radius == 0.5


def test_unknown_names_are_rejected_with_a_suggestion():
    with pytest.raises(ValueError, match="unknown parameter 'k3' .did you mean k[12]"):
        from_mapping({'k3': 1.0})
    with pytest.raises(ValueError, match="unknown parameter 'range_timeuot' .did you mean "
                                         "range_timeout"):
        ControllerParams().with_changes(range_timeuot=1.0)


def test_long_values_are_cut_in_messages():
    with pytest.raises(ValueError) as info:
        from_mapping({'design_function': 'x' * 10_000_000})
    assert len(str(info.value)) < 300 and '...' in str(info.value)


def test_integer_values_of_float_parameters_are_accepted():
    assert from_mapping({'k1': 14}).k1 == 14.0


@pytest.mark.parametrize('name', ['paper_sim.yaml', 'khepera_iv.yaml'])
def test_params_files_list_every_controller_parameter(name):
    sections = config.read_sections(CONFIG / name)
    assert set(sections['controller']) == set(names())
    for key, value in sections['controller'].items():
        if describe()[key]['type'] is float:
            assert isinstance(value, float), f'{name}: {key} must be written as a float'
    config.load(CONFIG / name)


def test_paper_file_is_the_paper():
    p, sc = config.load(CONFIG / 'paper_sim.yaml')
    assert (p.k1, p.k2, p.kappa) == (14.0, 0.5, 7.0)
    assert (p.safe_radius, p.desired_radius, p.sensing_radius) == (0.5, 0.75, 1.4)
    assert (sc.initial_x, sc.initial_y) == (1.3, 0.25)
    assert math.degrees(sc.initial_yaw) == pytest.approx(25.0)
    assert p.initial_z == 0.0 and p.saturation == 'none'


def test_experiment_file_is_the_experiment():
    p, sc = config.load(CONFIG / 'khepera_iv.yaml')
    assert (p.k1, p.k2, p.kappa) == (3.0, 1.0, 4.0)
    assert (sc.initial_x, sc.initial_y) == (1.05, 0.2)
    assert math.degrees(sc.initial_yaw) == pytest.approx(90.0)
    assert (p.wheel_base, p.max_wheel_speed) == (0.1054, 0.814)


def test_config_errors_name_the_file_and_parameter(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('controller:\n  ros__parameters:\n    k1: -1.0\n')
    with pytest.raises(config.ConfigError,
                       match=re.escape('bad.yaml: controller: k1: must be in [0.001, 10000]')):
        config.load(bad)
    bad.write_text('controller: [1, 2]\n')
    with pytest.raises(config.ConfigError, match='no ros__parameters'):
        config.load(bad)
    with pytest.raises(config.ConfigError, match='cannot read'):
        config.load(tmp_path / 'missing.yaml')
    bad.write_text('sim_robot:\n  ros__parameters:\n    wheels: 3\n')
    with pytest.raises(config.ConfigError, match='unknown parameter.*wheels'):
        config.load(bad)


def test_typos_in_a_params_file_are_errors_with_a_suggestion(tmp_path):
    bad = tmp_path / 'typo.yaml'
    for text, message in [
            ('controller:\n  ros__parameters:\n    kl: 3.0\n', "'kl' (did you mean k1?)"),
            ('controller:\n  ros__parameters:\n    range_timeuot: 1.0\n',
             "'range_timeuot' (did you mean range_timeout?)"),
            ('controler:\n  ros__parameters:\n    k1: 3.0\n',
             "unknown node section 'controler' (did you mean controller?)"),
            ('sim_robot:\n  ros__parameters:\n    cmd_timeout: -1.0\n', 'cmd_timeout: must be'),
    ]:
        bad.write_text(text)
        with pytest.raises(config.ConfigError, match=re.escape(message)):
            config.load(bad)


def test_other_nodes_sections_and_wildcards_are_left_to_them(tmp_path):
    ok = tmp_path / 'shared.yaml'
    ok.write_text('/**:\n  ros__parameters:\n    use_sim_time: true\n'
                  'khepera_driver:\n  ros__parameters:\n    port: 5\n'
                  'controller:\n  ros__parameters:\n    k1: 3\n    use_sim_time: true\n')
    assert config.load(ok)[0].k1 == 3.0


@pytest.mark.parametrize('text, value', [('k1=1e4', 1e4), ('k1=-2.5E-3', -2.5e-3),
                                         ('k1=.5', 0.5), ('k1=3', 3), ('law=range_rate',
                                                                       'range_rate')])
def test_set_parses_values_as_rcl_does(text, value):
    assert config.parse_assignment(text) == (text.split('=')[0], value)


def test_set_of_a_long_value_is_cut_in_the_message():
    with pytest.raises(config.ConfigError) as info:
        config.parse_assignment('k1' + '=[' * 100_000)
    assert len(str(info.value)) < 300


def test_paper_is_the_law_as_written_on_the_same_gains():
    base = ControllerParams(k1=14.0, k2=0.5, kappa=7.0, linear_speed=0.4)
    paper = base.paper()
    assert {k: getattr(paper, k) for k in PAPER_DESIGN} == PAPER_DESIGN
    assert (paper.k1, paper.k2, paper.kappa, paper.linear_speed) == (14.0, 0.5, 7.0, 0.4)
    assert (paper.saturation, paper.z_clock, paper.damping_boost) == ('none', 'time', 0.0)
    assert paper.delta_a == 0.25 and paper.delta_b == pytest.approx(0.65)  # no margin
    assert paper.boost_scale == 0.0


def test_config_paper_sim_is_the_paper_law():
    """config/paper_sim.yaml (section V.A) is ControllerParams.paper() of its gains."""
    from conftest import CONFIG
    p = config.load(CONFIG / 'paper_sim.yaml')[0]
    assert all(getattr(p, k) == v for k, v in PAPER_DESIGN.items() if k != 'radial_gain')


def test_the_core_exports_the_controller_api():
    import circumnav_ros.core as core
    from circumnav_ros.core.range_controller import Command, Rejection
    assert core.Command is Command and core.Rejection is Rejection
    result = core.RangeController(core.ControllerParams()).update(0.0, float('nan'))
    assert isinstance(result, core.Rejection) and result.reason == 'nan'


@pytest.mark.parametrize('peers, rule', [(['robot1', ''], 'must not hold an empty name'),
                                         (['robot1', 'robot1'], 'must not name one twice'),
                                         ('robot1', 'must be a list of strings'),
                                         ([1, 2], 'must be a list of strings')])
def test_peers_is_a_list_of_distinct_names(peers, rule):
    from circumnav_ros.config.options import ControllerOptions

    with pytest.raises(ValueError, match=f'peers: {rule}'):
        ControllerOptions(peers=peers)
    assert ControllerOptions(peers=['robot0', 'robot1']).peers == ('robot0', 'robot1')
