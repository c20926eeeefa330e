"""Launch files: valid Python naming only installed executables, nodes and params sections."""
from __future__ import annotations

import ast

import pytest

from circumnav_ros import config
from conftest import CONFIG, ROOT

EXECUTABLES = {'controller', 'sim_robot', 'mocap_range'}


@pytest.mark.parametrize('name, params_file', [('sim.launch.py', 'paper_sim.yaml'),
                                               ('khepera.launch.py', 'khepera_iv.yaml')])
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
