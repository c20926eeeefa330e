"""Node start-up with bad arguments: one ``error:`` line and exit 1, never an rclpy traceback."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from circumnav_ros import config
from circumnav_ros.nodes.controller import main as controller_main
from circumnav_ros.nodes.mocap_range import main as mocap_main
from circumnav_ros.nodes.sim_robot import main as sim_main
from conftest import CONFIG

GOOD = str(CONFIG / 'khepera_iv.yaml')


def _file(tmp_path, text: str) -> str:
    path = tmp_path / 'params.yaml'
    path.write_text(text)
    return str(path)


def _section(body: str, node: str = 'controller') -> str:
    lines = ''.join(f'    {line}\n' for line in body.splitlines())
    return f'{node}:\n  ros__parameters:\n{lines}'


CASES = [
    # (node main, arguments after --ros-args (FILE: a params file with that text), message)
    (controller_main, ['--params-file', '/no/such/params.yaml'], 'cannot read'),
    (controller_main, ['--params-file', 'FILE:controller: [1, 2'], 'not valid YAML'),
    (controller_main, ['--params-file', '/dev/zero'], 'not a regular file'),
    (controller_main, ['--params-file', 'FILE:' + _section('k1: fast')],
     "k1: must be a finite number (got 'fast')"),
    (controller_main, ['-p', 'range_timeout:=100.0'], 'range_timeout: must be in [0.01, 60]'),
    (sim_main, ['-p', 'range_rate_hz:=0.0'], 'range_rate_hz: must be in [0.1, 10000]'),
    (controller_main, ['--params-file', 'FILE:' + _section('kl: 3.0')],
     "unknown parameter 'kl' (did you mean k1?)"),
    (controller_main, ['--params-file', 'FILE:' + _section('range_timeuot: 1.0')],
     "unknown parameter 'range_timeuot' (did you mean range_timeout?)"),
    (controller_main, ['--params-file', 'FILE:' + _section('k1: 3.0', 'controler')],
     "unknown node section 'controler' (did you mean controller?)"),
    (controller_main, ['--params-file', 'FILE:' + _section('initial_z: 2.0')],
     'initial_z: is used only with z_init: value'),
    (controller_main, ['-p', 'safe_radius:=0.9'], 'safe_radius: must be < desired_radius'),
    (controller_main, ['-p', 'k1:=' + 'x' * 100_000], 'k1: must be a finite number'),
    (mocap_main, ['-p', 'max_range:=-1.0'], 'max_range: must be in [0, 1000]'),
    (sim_main, ['--params-file', GOOD, '-p', 'wheels:=3'], "unknown parameter 'wheels'"),
    # rcl refuses aliasing with a 17-line traceback: the package refuses it first, one line
    (controller_main, ['--params-file', 'FILE:' + _section('k1: &g 3.0\nk2: *g')],
     'YAML anchors and aliases are not supported (rcl refuses them) at line 3'),
]


@pytest.mark.parametrize('node_main, args, message', CASES)
def test_bad_start_up_arguments_are_one_error_line(capsys, tmp_path, node_main, args, message):
    args = [_file(tmp_path, a[5:]) if a.startswith('FILE:') else a for a in args]
    assert node_main(['node', '--ros-args', *args]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: ') and message in err[0], err
    assert len(err[0]) < 400  # a long value is cut


def test_an_integer_for_a_double_and_exponents_pass_the_start_up_check():
    """``k1: 3`` and ``-p k1:=1e3`` are what rcl passes; the node must take them."""
    values = config.node_arguments('controller', ['x', '--ros-args', '--params-file', GOOD,
                                                  '-p', 'k1:=1e3', '-p', 'k2:=2'])
    assert values['k1'] == 1000.0 and values['k2'] == 2
    assert config.node_arguments('controller', ['x', '--ros-args', '-p',
                                                'controller:kappa:=5.0',
                                                '-p', 'other_node:bogus:=1']) == {'kappa': 5.0}


def test_sections_for_other_nodes_and_wildcards_apply_as_rcl_does(tmp_path):
    path = _file(tmp_path, '/**:\n  ros__parameters:\n    use_sim_time: true\n'
                 + _section('k1: 7.0', '/robot1/controller')
                 + _section('k1: 9.0', 'khepera_driver') + _section('k1: 5.0', '/*/controller'))
    values = config.node_arguments('controller', ['x', '--ros-args', '--params-file', path,
                                                  '-r', '__ns:=/robot1'])
    assert values == {'use_sim_time': True, 'k1': 5.0}
    values = config.node_arguments('controller', ['x', '--ros-args', '--params-file', path])
    assert values == {'use_sim_time': True}


def test_the_executable_refuses_a_missing_params_file_without_a_traceback():
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    done = subprocess.run([sys.executable, '-m', 'circumnav_ros.nodes.controller', '--ros-args',
                           '--params-file', '/no/such/params.yaml'], env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    assert done.stderr.strip() == 'error: /no/such/params.yaml: cannot read (No such file or ' \
                                  'directory)'
