"""``circumnav sim`` end to end: JSON keys and values, files, errors."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from circumnav_ros.cli import main
from conftest import CONFIG, ROOT

KEYS = {'final_range', 'final_omega', 'min_range', 'max_range', 'max_abs_omega',
        'max_wheel_speed', 'barrier_held', 'converged'}


def test_sim_json_reproduces_the_paper(capsys, tmp_path):
    png, csv = tmp_path / 'p.png', tmp_path / 'p.csv'
    status = main(['sim', '--config', str(CONFIG / 'paper_sim.yaml'), '--rate', '1000',
                   '--json', '--plot', str(png), '--csv', str(csv)])
    out = json.loads(capsys.readouterr().out)
    assert status == 0
    assert KEYS <= set(out)
    assert out['final_range'] == pytest.approx(0.750, abs=0.001)
    assert out['final_omega'] == pytest.approx(0.6667, abs=0.001)
    assert out['min_range'] == pytest.approx(0.525, abs=0.005)
    assert out['max_range'] == pytest.approx(1.380, abs=0.005)
    assert out['barrier_held'] is True and out['converged'] is True
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20_000
    assert csv.read_text().splitlines()[0].startswith('t,x,y,yaw,range')
    assert len(csv.read_text().splitlines()) == 60_002


def test_sim_overrides_and_failure_status(capsys):
    # a 2 s run cannot converge: exit 1, still a summary
    status = main(['sim', '--config', str(CONFIG / 'khepera_iv.yaml'), '--duration', '2',
                   '--set', 'k1=5.0', '--json'])
    out = json.loads(capsys.readouterr().out)
    assert status == 1 and out['converged'] is False and out['barrier_held'] is True


@pytest.mark.parametrize('args, message', [
    (['--config', 'nope.yaml'], 'cannot read'),
    (['--config', str(CONFIG / 'paper_sim.yaml'), '--set', 'k1=-2.0'],
     'k1: must be in [0.001, 10000]'),
    (['--config', str(CONFIG / 'paper_sim.yaml'), '--set', 'bogus=1'], 'unknown parameter'),
    (['--config', str(CONFIG / 'paper_sim.yaml'), '--rate', '-5'], 'range_rate_hz'),
])
def test_sim_errors_are_one_line_exit_2(capsys, args, message):
    assert main(['sim', *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith('circumnav sim: error:')


def test_console_script_runs_as_a_module():
    out = subprocess.run([sys.executable, '-m', 'circumnav_ros.cli', 'sim', '--help'],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and '--config' in out.stdout


@pytest.mark.parametrize('exe', ['circumnav', 'controller', 'sim_robot', 'mocap_range'])
def test_make_setup_puts_the_executables_in_the_venv(exe):
    """README: .venv/bin/<exe> (linked to lib/circumnav_ros/<exe>, where ros2 run looks)."""
    from pathlib import Path
    path = Path(sys.executable).parent / exe
    assert path.exists(), f'{path} missing: run make setup'
    assert path.resolve().parent.name == 'circumnav_ros'
