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
    (['--config', str(CONFIG / 'paper_sim.yaml'), '--rate', '-5'], '--rate: must be in [0.1'),
    # a zero is refused, never the file's value in its place (it was: 100 Hz)
    (['--config', str(CONFIG / 'khepera_iv.yaml'), '--rate', '0'], '--rate: must be in [0.1'),
    (['--config', str(CONFIG / 'khepera_iv.yaml'), '--duration', '0'],
     '--duration: must be in [0.001'),
    (['--config', str(CONFIG / 'khepera_iv.yaml'), '--rate', 'fast'], "invalid float value"),
])
def test_sim_errors_are_one_line_exit_2(capsys, args, message):
    assert main(['sim', *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith('circumnav sim: error:')


@pytest.mark.parametrize('args, need', [
    (['--rate', '1000', '--duration', '1e7'], '1.13e+03 GiB'),  # 1e10 samples of 121 bytes
    (['--rate', '10000', '--duration', '100000'], '113 GiB'),
    (['--rate', '1000', '--duration', '10000', '--plot', 'p.png'],
     '2.43 GiB'),  # 1.13 GiB without the plot
])
def test_an_absurd_run_is_refused_before_it_allocates(capsys, tmp_path, args, need):
    args = [str(tmp_path / a) if a.endswith('.png') else a for a in args]
    assert main(['sim', '--config', str(CONFIG / 'paper_sim.yaml'), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('circumnav sim: error: --duration'), err
    assert f'would need {need} of memory; the limit is 2 GiB' in err[0]
    assert list(tmp_path.iterdir()) == []


def test_the_memory_limit_lets_a_long_run_through(capsys, monkeypatch):
    # 3 h at 1 kHz (10.8 M samples, 1.2 GiB) passes the check: simulate is reached
    from circumnav_ros.cli import sim

    def reached(params, scenario):
        raise RuntimeError(f'reached with {scenario.duration * scenario.range_rate_hz:g}')
    monkeypatch.setattr(sim, 'simulate', reached)
    with pytest.raises(RuntimeError, match='reached with 1.08e[+]07'):
        main(['sim', '--config', str(CONFIG / 'paper_sim.yaml'), '--duration', '10800',
              '--rate', '1000'])


def test_a_csv_of_many_blocks_equals_one_written_at_once(tmp_path, paper_params):
    import csv
    from circumnav_ros.cli.sim import CSV_BLOCK, write_csv
    from circumnav_ros.sim.closed_loop import Scenario, simulate
    traj = simulate(paper_params, Scenario(duration=CSV_BLOCK * 2.5 / 1000.0,
                                           range_rate_hz=1000.0))
    write_csv(tmp_path / 'c.csv', traj)
    with open(tmp_path / 'whole.csv', 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(traj._fields)
        w.writerows(zip(*(a.tolist() for a in traj)))
    assert (tmp_path / 'c.csv').read_bytes() == (tmp_path / 'whole.csv').read_bytes()


@pytest.mark.parametrize('exc, line', [
    (ValueError('first line\nsecond line\n' + 'x' * 5000), 'first line ...'),
    (OSError('x' * 5000), 'x' * 496 + ' ...'),
    (RuntimeError('a bug'), None),
    (MemoryError(), None),
])
def test_user_errors_are_one_short_line_bugs_are_tracebacks(capsys, monkeypatch, exc, line):
    from circumnav_ros.bags.errors import MESSAGE_CHARS
    from circumnav_ros.cli import sim

    def fail(*args, **kwargs):
        raise exc
    monkeypatch.setattr(sim.config, 'load_run', fail)
    argv = ['sim', '--config', str(CONFIG / 'paper_sim.yaml')]
    if line is None:
        with pytest.raises(type(exc)):
            main(argv)
        return
    assert main(argv) == 2
    assert capsys.readouterr().err.splitlines() == [f'circumnav sim: error: {line}']
    assert len(line) <= MESSAGE_CHARS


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


def test_sim_json_reports_the_moving_targets_speed_and_the_steady_error(capsys):
    """The issue's command: a target at 0.1 m/s, the estimate and the p95 error in the JSON."""
    code = main(['sim', '--config', str(CONFIG / 'khepera_iv.yaml'), '--set',
                 'target_motion=constant', '--set', 'target_vx=0.1', '--set',
                 'max_target_speed=0.1', '--json'])
    s = json.loads(capsys.readouterr().out)
    assert s['barrier_held'] and code == 0  # a moving target is not converged to
    assert s['target_speed_estimate'] == pytest.approx(0.1, abs=0.005)
    assert 0.0 < s['radial_error_p95'] <= 0.06
    # the static design loses some of it: the same run, max_target_speed 0
    main(['sim', '--config', str(CONFIG / 'khepera_iv.yaml'), '--set',
          'target_motion=constant', '--set', 'target_vx=0.1', '--json'])
    assert json.loads(capsys.readouterr().out)['radial_error_p95'] > 2 * s['radial_error_p95']


def test_sim_set_refuses_an_unknown_name_with_a_suggestion(capsys):
    assert main(['sim', '--config', str(CONFIG / 'khepera_iv.yaml'), '--set',
                 'target_moton=circle']) == 2
    assert 'unknown parameter \'target_moton\' (did you mean target_motion?)' \
        in capsys.readouterr().err


def test_a_circling_targets_certificate_is_taken_from_where_the_target_starts():
    """e-bar(0) and r(0) from one point: the target's start, not its circle's centre."""
    from circumnav_ros import config
    from circumnav_ros.cli.sim import true_certificate
    from circumnav_ros.core.certificate import certificate, initial_v
    from circumnav_ros.core.lyapunov import transformed_errors

    params, scenario = config.load(CONFIG / 'moving_target.yaml')
    assert scenario.target_motion == 'circle'
    tx, ty = scenario.target_start
    assert (tx, ty) != (scenario.target_x, scenario.target_y)
    ebx, eby = transformed_errors(scenario.initial_x, scenario.initial_y,
                                  scenario.initial_yaw, tx, ty, params.desired_radius)
    beta0 = 0.0  # z_init steady
    expected = certificate(initial_v(ebx ** 2 + eby ** 2, scenario.initial_range, beta0,
                                     params), params)
    got = true_certificate(params, scenario)
    assert got.v0 == pytest.approx(expected.v0, rel=1e-12, abs=1e-15)
    assert (got.range_low, got.range_high) == pytest.approx((expected.range_low,
                                                             expected.range_high))
