"""The layers of docs/architecture.md: what each folder may import, no cycle, no loose module."""
from __future__ import annotations

import ast
from pathlib import Path
import subprocess
import sys

import pytest

from conftest import ROOT

PACKAGE = ROOT / 'circumnav_ros'
# folder -> the package's folders it may import (itself included): docs/architecture.md
LAYERS = {
    'core': {'core'},
    'sim': {'core', 'sim'},
    'process': {'process'},
    'config': {'core', 'sim', 'config'},
    'figures': {'core', 'figures'},
    'bags': {'core', 'process', 'figures', 'bags'},
    'ros': {'core', 'sim', 'config', 'process', 'ros'},
    'nodes': {'core', 'sim', 'config', 'process', 'ros', 'nodes'},
    'cli': {'core', 'sim', 'config', 'process', 'figures', 'bags', 'cli'},
    'bench': {'core', 'sim', 'bags', 'bench'},
    'demo': {'core', 'sim', 'config', 'process', 'figures', 'bags', 'ros', 'demo'},
}
# the pure layers: the standard library and numpy only, never rclpy, rosbags or yaml
PURE = {'core', 'sim', 'process'}
ALLOWED = set(sys.stdlib_module_names) | {'numpy', 'circumnav_ros'}


def modules() -> dict[str, Path]:
    """Return module name -> path of every module of the package."""
    out = {}
    for path in PACKAGE.rglob('*.py'):
        parts = path.relative_to(ROOT).with_suffix('').parts
        name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
        out[name] = path
    return out


def imports(path: Path) -> list[str]:
    """Return every module ``path`` imports, at any depth (a function's imports too)."""
    found = []
    package = '.'.join(path.relative_to(ROOT).with_suffix('').parts[:-1])
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.extend(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                base = '.'.join(package.split('.')[:len(package.split('.')) - node.level + 1]
                                + ([base] if base else []))
            found.append(base)
            found.extend(f'{base}.{a.name}' for a in node.names)  # a module, if it is one
    return found


def folder(module: str) -> str:
    """Return the layer of a package module: sim for ``circumnav_ros.sim.fleet``."""
    return module.split('.')[1] if module.count('.') >= 1 else ''


def test_every_module_lives_in_a_layer():
    loose = [p.name for p in PACKAGE.glob('*.py') if p.name != '__init__.py']
    assert loose == []
    assert {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / '__init__.py').exists()} \
        == set(LAYERS)


@pytest.mark.parametrize('layer', sorted(LAYERS))
def test_a_layer_imports_only_the_layers_below_it(layer):
    known = modules()
    for name, path in known.items():
        if folder(name) != layer:
            continue
        for mod in imports(path):
            top = mod.split('.')[0]
            if layer in PURE:
                assert top in ALLOWED, f'{name} imports {mod}'
            if top == 'circumnav_ros' and mod in known and mod != 'circumnav_ros':
                assert folder(mod) in LAYERS[layer], f'{name} imports {mod}'


def test_the_layers_form_no_cycle():
    """The allowed imports between folders are a partial order: no folder reaches itself."""
    def reach(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for nxt in LAYERS[todo.pop()] - {start}:
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen
    for layer in LAYERS:
        assert all(layer not in LAYERS[other] or other == layer for other in reach(layer)), layer


def test_no_two_modules_import_each_other_at_any_depth():
    known = modules()
    graph = {name: {m for m in imports(path) if m in known and m != name}
             for name, path in known.items()}
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if known[nxt].name == '__init__.py':
                continue  # a package's face hands names on: no module of its own
            assert state.get(nxt) != 1, ' -> '.join([*trail, node, nxt])
            if nxt not in state:
                visit(nxt, [*trail, node])
        state[node] = 2
    for name in sorted(graph):
        if name not in state:
            visit(name, [])


def test_core_and_sim_import_with_rclpy_unimportable():
    code = ('import sys\n'
            'for m in ("rclpy", "rosbags", "sensor_msgs", "geometry_msgs", "yaml"):\n'
            '    sys.modules[m] = None\n'
            'import importlib, pkgutil, circumnav_ros.core as core, circumnav_ros.sim as sim\n'
            'for pkg in (core, sim):\n'
            '    for i in pkgutil.iter_modules(pkg.__path__):\n'
            '        importlib.import_module(pkg.__name__ + "." + i.name)\n'
            'from circumnav_ros.sim.closed_loop import simulate, Scenario\n'
            'from circumnav_ros.core import ControllerParams, RangeController\n'
            'print(len(simulate(ControllerParams(), Scenario(duration=1.0)).t))\n')
    out = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == '101'


def test_no_two_modules_share_a_name_outside_cli():
    names: dict[str, str] = {}
    for path in PACKAGE.rglob('*.py'):
        if path.name in ('__init__.py', '__main__.py') or path.parent.name == 'cli':
            continue
        other = names.setdefault(path.name, str(path.relative_to(PACKAGE)))
        assert other == str(path.relative_to(PACKAGE)), (other, path)
