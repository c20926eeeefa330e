"""Params files read by rcl's rules: YAML anchors and aliases refused, before any expansion."""
from __future__ import annotations

import tracemalloc

import pytest

from circumnav_ros import config
from circumnav_ros.cli import main

ALIASED = 'controller:\n  ros__parameters:\n    k1: &g 3.0\n    k2: *g\n'


def bomb(levels: int) -> str:
    """Return a params file with a 'billion laughs' of ``levels`` levels as one value."""
    lines = ['    a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol, lol]']
    for k in range(1, levels):
        name, prev = chr(ord('a') + k), chr(ord('a') + k - 1)
        lines.append(f'    {name}: &{name} [' + ', '.join([f'*{prev}'] * 10) + ']')
    return ('controller:\n  ros__parameters:\n    k1: 3.0\nbomb:\n  ros__parameters:\n'
            + '\n'.join(lines) + '\n')


@pytest.mark.parametrize('text', [ALIASED, bomb(10)])
def test_anchors_and_aliases_are_refused_by_the_tools_as_by_the_node(capsys, tmp_path, text):
    path = tmp_path / 'aliased.yaml'
    path.write_text(text)
    assert main(['sim', '--config', str(path), '--duration', '1']) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f'circumnav sim: error: {path}: YAML anchors and aliases are not supported '
                   f'(rcl refuses them) at line {3 if text == ALIASED else 6}']
    with pytest.raises(config.ConfigError, match='anchors and aliases'):
        config.node_arguments('controller', ['--ros-args', '--params-file', str(path)])


def test_an_alias_bomb_is_refused_before_anything_is_expanded():
    """Ten levels (10^10 strings expanded) took 41 s and 2.2 GB, or a MemoryError."""
    text = bomb(10)
    tracemalloc.start()
    with pytest.raises(config.params_file.AliasError):
        config.parse_yaml(text)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 1_000_000, peak  # bytes: the text's events, never the expansion


@pytest.mark.parametrize('text', ['k1=*g', 'k1=&g 3.0'])
def test_set_refuses_an_alias_too(text):
    with pytest.raises(config.ConfigError, match='--set'):
        config.parse_assignment(text)
