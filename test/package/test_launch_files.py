"""Launch files: valid Python naming only installed executables, nodes and params sections."""
from __future__ import annotations

import ast
import importlib.util
import sys
import types

import pytest

from circumnav_ros import config
from conftest import CONFIG, ROOT

EXECUTABLES = {'controller', 'sim_robot', 'mocap_range', 'fleet_sim'}


@pytest.mark.parametrize('name, params_file', [('sim.launch.py', 'paper_sim.yaml'),
                                               ('khepera.launch.py', 'khepera_iv.yaml'),
                                               ('fleet.launch.py', 'fleet_3.yaml')])
def test_launch_file_names_installed_executables_and_existing_sections(name, params_file):
    """Without launch_ros here: parse the file, check executables and the default config."""
    tree = ast.parse((ROOT / 'launch' / name).read_text())
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
               and isinstance(n.value, str)}
    functions = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in functions
    used = strings & EXECUTABLES
    assert 'controller' in used
    assert params_file in strings
    sections = config.read_sections(CONFIG / params_file)
    assert {'controller'} <= set(sections)
    entry_points = (ROOT / 'setup.py').read_text()
    for exe in used:
        assert f"'{exe} = circumnav_ros.nodes.{exe}:main'" in entry_points


class Made:
    """A stand-in for a launch action or substitution: keeps what it was made with."""

    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


class Configuration:
    """A stand-in for LaunchConfiguration: ``perform`` looks the argument up."""

    def __init__(self, name: str) -> None:
        self.name = name

    def perform(self, context: dict) -> str:
        return context[self.name]


def load_launch_file(name: str, monkeypatch):
    """Import a launch file with stand-ins for launch and launch_ros (not installable here)."""
    fakes = {'launch': {'LaunchContext': dict, 'LaunchDescription': Made},
             'launch.actions': {'DeclareLaunchArgument': Made, 'OpaqueFunction': Made},
             'launch.substitutions': {'LaunchConfiguration': Configuration,
                                      'PathJoinSubstitution': Made},
             'launch_ros.actions': {'Node': Made},
             'launch_ros.substitutions': {'FindPackageShare': Made}}
    for module_name, attributes in fakes.items():
        module = types.ModuleType(module_name)
        module.__dict__.update(attributes)
        monkeypatch.setitem(sys.modules, module_name, module)
    spec = importlib.util.spec_from_file_location(name.replace('.', '_'),
                                                  ROOT / 'launch' / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_fleet_launch_file_remaps_each_controller_to_its_ring_neighbours(monkeypatch):
    launch = load_launch_file('fleet.launch.py', monkeypatch)
    actions = launch.generate_launch_description().args[0]
    defaults = {a.args[0]: a.kwargs['default_value'] for a in actions if a.args}
    assert defaults['robots'] == '3' and defaults['cmd_vel'] == 'cmd_vel'
    assert defaults['use_sim_time'] == 'false' and defaults['autostart'] == 'true'
    assert defaults['params_file'].args[0][-1] == 'fleet_3.yaml'
    assert defaults['all_pairs'] == 'false'
    context = {'robots': '4', 'params_file': str(CONFIG / 'fleet_3.yaml'),
               'cmd_vel': 'wheels/cmd_vel', 'use_sim_time': 'false', 'autostart': 'true',
               'all_pairs': 'false'}
    controllers = launch.nodes(context)
    controller = config.read_sections(CONFIG / 'fleet_3.yaml')['controller']
    assert len(controllers) == 4
    for i, node in enumerate(controllers):
        kw = node.kwargs
        assert (kw['executable'], kw['name'], kw['namespace']) == ('controller', 'controller',
                                                                   f'robot{i}')
        assert kw['parameters'] == [controller, {'use_sim_time': False}, {'autostart': True}]
        assert kw['remappings'] == [('neighbor_ahead/range', f'/robot{(i + 1) % 4}/range'),
                                    ('neighbor_behind/range', f'/robot{(i - 1) % 4}/range'),
                                    ('cmd_vel', 'wheels/cmd_vel')]
    assert launch.nodes(dict(context, use_sim_time='true'))[0].kwargs['parameters'][1] == {
        'use_sim_time': True}
    assert launch.nodes(dict(context, autostart='false'))[0].kwargs['parameters'][2] == {
        'autostart': False}
    with pytest.raises(ValueError, match='robots'):
        launch.nodes(dict(context, robots='13'))
    # all pairs: every controller the fleet's names, the others' ranges remapped to it
    names = [f'robot{i}' for i in range(4)]
    for i, node in enumerate(launch.nodes(dict(context, all_pairs='true'))):
        kw = node.kwargs
        assert kw['parameters'][3] == {'peers': names}
        assert kw['remappings'] == [(f'peers/{n}/target_range', f'/{n}/range')
                                    for n in names if n != f'robot{i}'] + [
            ('cmd_vel', 'wheels/cmd_vel')]
