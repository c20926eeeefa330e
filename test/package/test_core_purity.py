"""The pure core and the simulation import only the standard library and numpy, never rclpy."""
from __future__ import annotations

import ast
import subprocess
import sys

import pytest

from conftest import ROOT

PACKAGE = ROOT / 'circumnav_ros'
ALLOWED = set(sys.stdlib_module_names) | {'numpy', 'circumnav_ros'}
# what each pure folder may import of the package: core only itself, sim the core too
PURE = {'core': ('circumnav_ros.core',), 'sim': ('circumnav_ros.core', 'circumnav_ros.sim')}


@pytest.mark.parametrize('folder', sorted(PURE))
def test_pure_modules_import_only_stdlib_numpy_and_the_layers_below(folder):
    for path in (PACKAGE / folder).glob('*.py'):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                mods = [node.module or '']
            else:
                continue
            for mod in mods:
                top = mod.split('.')[0]
                assert top in ALLOWED, f'{path.name} imports {mod}'
                if top == 'circumnav_ros':
                    assert mod.startswith(PURE[folder]), f'{folder}/{path.name} imports {mod}'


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
