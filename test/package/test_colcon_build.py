"""``colcon build`` of this package in a temporary workspace: what ros2 run / launch need."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys

from conftest import ROOT

SOURCES = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'circumnav_ros', 'config',
           'launch')
WORKSPACE_DIRS = ('build', 'install', 'log')


def test_colcon_build_installs_executables_config_and_launch_files(tmp_path):
    import colcon_core  # noqa: F401  (installed by make setup; a failure, never a skip)
    import colcon_ros  # noqa: F401
    before = [(ROOT / d).exists() for d in WORKSPACE_DIRS]
    src = tmp_path / 'src' / 'circumnav_ros'
    src.mkdir(parents=True)
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name,
                            ignore=shutil.ignore_patterns('__pycache__', '*.egg-info'))
        else:
            shutil.copy2(path, src / name)
    env = dict(os.environ, COLCON_HOME=str(tmp_path / 'colcon_home'))
    cmd = [sys.executable, '-c', 'import sys; from colcon_core.command import main; '
           'sys.exit(main())', '--log-base', str(tmp_path / 'log'), 'build',
           '--base-paths', str(tmp_path / 'src'), '--build-base', str(tmp_path / 'build'),
           '--install-base', str(tmp_path / 'install'), '--event-handlers', 'console_direct-']
    done = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    prefix = tmp_path / 'install' / 'circumnav_ros'
    for exe in ('controller', 'sim_robot', 'mocap_range', 'fleet_sim'):
        script = prefix / 'lib' / 'circumnav_ros' / exe
        assert script.is_file() and os.access(script, os.X_OK), exe
        assert f"'console_scripts', '{exe}'" in script.read_text(), exe
    share = prefix / 'share' / 'circumnav_ros'
    for rel in ('package.xml', 'config/paper_sim.yaml', 'config/khepera_iv.yaml',
                'launch/sim.launch.py', 'launch/khepera.launch.py', 'config/fleet_3.yaml',
                'launch/fleet.launch.py'):
        assert (share / rel).is_file(), rel
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
            / 'circumnav_ros').is_file()
    assert [(ROOT / d).exists() for d in WORKSPACE_DIRS] == before  # repo untouched
