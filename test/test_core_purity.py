"""The pure core imports only the standard library and numpy, and works without rclpy."""
from __future__ import annotations

import ast
import subprocess
import sys

from conftest import ROOT

CORE = ROOT / 'circumnav_ros' / 'core'
ALLOWED = set(sys.stdlib_module_names) | {'numpy', 'circumnav_ros'}


def test_core_modules_import_only_stdlib_numpy_and_core():
    for path in CORE.glob('*.py'):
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
                    assert mod.startswith('circumnav_ros.core'), f'{path.name} imports {mod}'


def test_core_imports_with_rclpy_unimportable():
    code = ('import sys\n'
            'for m in ("rclpy", "rosbags", "sensor_msgs", "geometry_msgs", "yaml"):\n'
            '    sys.modules[m] = None\n'
            'import importlib, pkgutil, circumnav_ros.core as core\n'
            'for i in pkgutil.iter_modules(core.__path__):\n'
            '    importlib.import_module("circumnav_ros.core." + i.name)\n'
            'from circumnav_ros.core.closed_loop import simulate, Scenario\n'
            'from circumnav_ros.core.params import ControllerParams\n'
            'print(len(simulate(ControllerParams(), Scenario(duration=1.0)).t))\n')
    out = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == '101'
