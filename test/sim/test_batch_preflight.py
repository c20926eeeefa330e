"""Batch simulator against the scalar loop, and the preflight's modes and figures."""
from __future__ import annotations

from dataclasses import replace
import json

import numpy as np
import pytest

from circumnav_ros.cli import main
from circumnav_ros.sim import preflight
from circumnav_ros.sim.batch import grid_starts, simulate_batch, Starts
from circumnav_ros.sim.closed_loop import Scenario, simulate, summarize
from circumnav_ros.core.params import ControllerParams
from conftest import CONFIG

PAPER_GAINS = dict(k1=14.0, k2=0.5, kappa=7.0)
EXPERIMENT_GAINS = dict(k1=3.0, k2=1.0, kappa=4.0)


@pytest.mark.parametrize('mode', ['paper', 'clip', 'scale', 'guarded'])
def test_batch_agrees_with_the_scalar_loop_run_by_run(mode):
    params, limit = preflight.mode_params(ControllerParams(**PAPER_GAINS), mode)
    starts = grid_starts(0.51, 1.39, 3, 5)
    sensing = Scenario(range_rate_hz=100.0, noise_std=0.002, dropout=0.05, duration=15.0,
                       limit_wheels=limit)
    batch = simulate_batch(params, starts, sensing, chunk=4)
    for i in range(len(starts.x)):
        sc = Scenario(initial_x=float(starts.x[i]), initial_y=0.0,
                      initial_yaw=float(starts.yaw[i]), range_rate_hz=100.0, noise_std=0.002,
                      dropout=0.05, duration=15.0, limit_wheels=limit,
                      seed=int(starts.seed[i]))
        s = summarize(simulate(params, sc), params)
        assert batch.barrier_held[i] == s['barrier_held']
        # rounding differs (numpy vs math); after a run has crossed a barrier the paper's
        # law turns by up to 1e4 rad/s per held sample and the two diverge, so only the
        # crossing itself is compared there
        tol = 1e-6 if s['barrier_held'] else 1e-3
        assert batch.inner_margin[i] == pytest.approx(s['min_range'] - 0.5, abs=tol)
        assert batch.outer_margin[i] == pytest.approx(1.4 - s['max_range'], abs=tol)
        if s['barrier_held']:
            assert batch.final_range[i] == pytest.approx(s['final_range'], abs=tol)
            # the arcs differ in rounding (1e-12 m a step): a guard-limited peak by 1e-8
            assert batch.max_wheel_speed[i] == pytest.approx(s['max_wheel_speed'], rel=1e-6)
        assert batch.converged[i] == s['converged']


@pytest.mark.parametrize('saturation', ['scale', 'none'])
def test_batch_agrees_with_the_scalar_loop_on_an_unbounded_turn_rate(saturation):
    """
    Omega(s) = s^99 overflows: the controller turns in place (scale) or asks the ceiling.

    With ``none`` the command is clipped to kinematics.TURN_RATE_CEILING (never inf) and the
    hardware's wheel limit turns that into spinning in place at 2 v_max / L.
    """
    params = ControllerParams(design_function='power', design_power=99, z_init='value',
                              initial_z=-1000.0, saturation=saturation)
    starts = grid_starts(0.7, 1.1, 2, 3)
    sensing = Scenario(range_rate_hz=100.0, duration=0.5)
    batch = simulate_batch(params, starts, sensing)
    for i in range(len(starts.x)):
        traj = simulate(params, replace(sensing, initial_x=float(starts.x[i]), initial_y=0.0,
                                        initial_yaw=float(starts.yaw[i]),
                                        seed=int(starts.seed[i])))
        assert np.isinf(traj.angular).sum() == 0
        s = summarize(traj, params)
        assert batch.max_abs_omega[i] == pytest.approx(s['max_abs_omega'], rel=1e-9)
        assert batch.final_range[i] == pytest.approx(s['final_range'], abs=1e-9)
    spin = 2.0 * sensing.max_wheel_speed / sensing.wheel_base
    assert batch.max_abs_omega.max() == pytest.approx(2.0 if saturation == 'scale' else spin)


def test_paper_mode_matches_design_table():
    """The reference table (docs/design.md section 0): the law as written keeps about 70 %."""
    base = ControllerParams(**PAPER_GAINS)
    starts = preflight.start_grid(base, 12, 48)
    assert (starts.x.min(), starts.x.max()) == pytest.approx((0.52, 1.38))  # the reference grid
    sensing = Scenario(range_rate_hz=100.0, noise_std=0.001, duration=60.0)
    res = preflight.run(base, ('paper', 'clip'), 12, 48, sensing)
    paper, clip = (preflight.summarize(r) for r in res)
    assert paper['safe_fraction'] == pytest.approx(0.70, abs=0.03)
    assert paper['converged_fraction'] == pytest.approx(0.70, abs=0.03)
    assert clip['safe_fraction'] == pytest.approx(0.60, abs=0.03)
    # the table's last row: scaling with the barriers moved 1 cm inwards
    scaled, _ = preflight.mode_params(base, 'scale')
    row = preflight.summarize(preflight.run(scaled.with_changes(barrier_margin=0.01),
                                            ('config',), 12, 48, sensing)[0])
    assert row['safe_fraction'] == 1.0
    assert row['converged_fraction'] == pytest.approx(0.78, abs=0.03)


@pytest.mark.parametrize('gains', [PAPER_GAINS, EXPERIMENT_GAINS])
def test_default_design_keeps_every_start_inside(gains):
    base = ControllerParams(**gains)
    sensing = Scenario(range_rate_hz=100.0, noise_std=0.001, duration=20.0)
    res = preflight.run(base, ('guarded',), 6, 24, sensing)[0]
    assert res.outcomes.barrier_held.all(), res.outcomes.margin.min()
    assert res.outcomes.margin.min() > 0.001
    assert res.outcomes.max_wheel_speed.max() <= 0.814 + 1e-9


@pytest.mark.parametrize('gains, duration', [(PAPER_GAINS, 60.0), (EXPERIMENT_GAINS, 120.0)])
def test_default_design_meets_the_issue_targets(gains, duration):
    """Issue 5: Khepera IV at 100 Hz, 1 mm noise: 100 % safe, >= 99 % converged in time."""
    sensing = Scenario(range_rate_hz=100.0, noise_std=0.001, duration=duration)
    res = preflight.run(ControllerParams(**gains), ('guarded',), 12, 48, sensing)[0]
    row = preflight.summarize(res)
    assert row['safe_fraction'] == 1.0
    assert row['converged_fraction'] >= 0.99
    assert row['max_wheel_speed'] <= 0.814 + 1e-9


def test_trajectories_stay_inside_their_certified_envelope():
    params = ControllerParams(**EXPERIMENT_GAINS)
    for r0, heading in [(0.6, 1.0), (0.9, 2.5), (1.2, 4.0)]:
        traj = simulate(params, Scenario(initial_x=r0, initial_y=0.0, initial_yaw=heading,
                                         range_rate_hz=100.0, duration=60.0))
        env = preflight.envelopes(params, np.array([r0]))[0]
        assert env['covers']
        assert env['range_low'] <= traj.range.min() and traj.range.max() <= env['range_high']


def test_quick_check_flags_the_paper_law_and_passes_the_default():
    paper, _ = preflight.mode_params(ControllerParams(**PAPER_GAINS), 'clip')
    warnings = preflight.quick_check(paper, 100.0)
    assert warnings and 'cross a barrier' in warnings[0]
    assert preflight.quick_check(ControllerParams(**PAPER_GAINS), 100.0) == []
    assert 'no usable sample rate' in preflight.quick_check(ControllerParams(), 0.0)[0]


def test_preflight_cli_json(capsys, tmp_path):
    png = tmp_path / 'map.png'
    status = main(['preflight', '--config', str(CONFIG / 'khepera_iv.yaml'), '--ranges', '3',
                   '--headings', '8', '--duration', '10', '--json', '--plot', str(png)])
    out = json.loads(capsys.readouterr().out)
    assert out['default_mode'] == 'guarded'
    assert [r['mode'] for r in out['rows']] == list(preflight.MODES)
    for row in out['rows']:
        assert {'mode', 'safe_fraction', 'converged_fraction', 'worst_margin'} <= set(row)
        assert 0.0 <= row['safe_fraction'] <= 1.0
    config_row = out['rows'][-1]
    assert status == (0 if config_row['safe_fraction'] == 1.0 else 1)
    assert len(out['certified_envelope']) == 3
    assert png.read_bytes()[:4] == b'\x89PNG'


def test_preflight_cli_set_overrides_the_file(capsys):
    args = ['preflight', '--config', str(CONFIG / 'khepera_iv.yaml'), '--ranges', '2',
            '--headings', '4', '--duration', '5', '--modes', 'config', '--json']
    status = main(args + ['--set', 'damping_boost=0'])
    plain = json.loads(capsys.readouterr().out)['rows'][0]
    assert status == (0 if plain['safe_fraction'] == 1.0 else 1)  # exit 1: the file is unsafe
    status = main(args)
    boosted = json.loads(capsys.readouterr().out)['rows'][0]
    assert status == (0 if boosted['safe_fraction'] == 1.0 else 1)
    assert plain['worst_margin'] != boosted['worst_margin']  # a different law ran
    assert main(args + ['--set', 'damping_boost=-1']) == 2
    assert 'damping_boost: must be in [0, 1e+06]' in capsys.readouterr().err


@pytest.mark.parametrize('args, message', [
    (['--modes', 'magic'], 'unknown mode'),
    (['--ranges', '0'], '--ranges'),
    (['--rate', '0'], '--rate'),
    (['--set', 'start_probe_radius=0.02'], 'does not simulate the start probe'),
])
def test_preflight_cli_errors(capsys, args, message):
    assert main(['preflight', '--config', str(CONFIG / 'khepera_iv.yaml'), *args]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize('args, message', [
    (['--ranges', '1000', '--headings', '1001'], '1,001,000 starts; the limit is 1,000,000'),
    (['--duration', '1e6'], '1e+08 samples per run; the limit is 1,000,000'),
    (['--rate', '10000', '--duration', '1000'], '1e+07 samples per run'),
    (['--ranges', '1000', '--headings', '1000', '--duration', '100'],
     '1,000,000 starts x 1e+04 samples x 5 modes = 5e+10 run-samples; the limit is 1e+10'),
    (['--workers', '0'], '--workers must be >= 1 (got 0)'),
])
def test_preflight_cli_refuses_absurd_sizes_in_one_line(capsys, monkeypatch, args, message):
    def never(*a, **k):
        raise AssertionError('the grid ran')
    monkeypatch.setattr(preflight, 'run', never)
    assert main(['preflight', '--config', str(CONFIG / 'khepera_iv.yaml'), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('circumnav preflight: error: '), err
    assert message in err[0]


@pytest.mark.parametrize('asked', [1, 16])
def test_preflight_workers_are_capped_at_the_usable_cores(capsys, monkeypatch, asked):
    import os
    cores = len(os.sched_getaffinity(0))
    seen = []

    def record(*args, workers, **kwargs):
        seen.append(workers)
        raise RuntimeError('stop here')
    monkeypatch.setattr(preflight, 'run', record)
    with pytest.raises(RuntimeError, match='stop here'):
        main(['preflight', '--config', str(CONFIG / 'khepera_iv.yaml'),
              '--workers', str(asked)])
    assert seen == [min(asked, cores)]


def test_parallel_workers_give_the_same_outcomes():
    params = ControllerParams(**PAPER_GAINS)
    starts = grid_starts(0.51, 1.39, 3, 4)
    sensing = Scenario(range_rate_hz=100.0, noise_std=0.001, dropout=0.02, duration=3.0)
    one = simulate_batch(params, starts, sensing, chunk=5)
    two = simulate_batch(params, starts, sensing, chunk=5, workers=2)
    for name in ('inner_margin', 'outer_margin', 'final_range', 'max_wheel_speed'):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name))


@pytest.mark.parametrize('gains', [PAPER_GAINS, EXPERIMENT_GAINS])
def test_every_grid_run_stays_inside_its_certified_envelope(gains):
    """
    Check Theorem 4 (worst-case heading) per start range against every run of the grid.

    The certificate is for the continuous-time law; the 100 Hz loop may leave it by less
    than what one guarded sample period can move (step_guard x v / rate, 1.5 mm; measured:
    at most 0.8 mm), which the 5 mm barrier margin absorbs.
    """
    params = ControllerParams(**gains)
    n_r, n_h, rate = 6, 24, 100.0
    sensing = Scenario(range_rate_hz=rate, duration=20.0)
    res = preflight.run(params, ('guarded',), n_r, n_h, sensing)[0]
    starts = preflight.start_grid(params, n_r, 1)
    env = preflight.envelopes(res.params, starts.x)
    allowance = res.params.step_guard * res.params.linear_speed / rate
    low = np.repeat([e['range_low'] for e in env], n_h) - allowance
    high = np.repeat([e['range_high'] for e in env], n_h) + allowance
    o = res.outcomes
    assert all(e['covers'] for e in env)
    assert np.all(params.safe_radius + o.inner_margin >= low)
    assert np.all(params.sensing_radius - o.outer_margin <= high)
    assert o.barrier_held.all()


def test_batch_starts_are_relative_to_an_offset_target():
    params = ControllerParams(**PAPER_GAINS)
    starts = grid_starts(0.6, 1.3, 2, 3)
    sensing = Scenario(range_rate_hz=100.0, noise_std=0.001, duration=5.0)
    centred = simulate_batch(params, starts, sensing)
    offset = simulate_batch(params, starts, replace(sensing, target_x=1.0, target_y=2.0))
    np.testing.assert_allclose(offset.inner_margin, centred.inner_margin, atol=1e-12)
    np.testing.assert_allclose(offset.final_range, centred.final_range, atol=1e-12)


def test_sigterm_stops_a_parallel_preflight_and_its_workers(tmp_path):
    """Before, the parent waited for every running chunk to finish (a whole mode each)."""
    import os
    import signal
    import subprocess
    import sys
    import time
    proc = subprocess.Popen(
        [sys.executable, '-m', 'circumnav_ros.cli', 'preflight', '--config',
         str(CONFIG / 'khepera_iv.yaml'), '--ranges', '40', '--headings', '100',
         '--duration', '120', '--workers', '2', '--modes', 'config'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        def workers() -> list[int]:
            out = subprocess.run(['pgrep', '-P', str(proc.pid)], capture_output=True,
                                 text=True).stdout
            return [int(pid) for pid in out.split()]
        deadline = time.monotonic() + 120.0
        while len(workers()) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)  # polling for the workers to exist (an event, with a deadline)
        children = workers()
        assert len(children) >= 2
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143 and err.strip() == 'circumnav preflight: interrupted'
    for pid in children:  # no worker left running
        deadline = time.monotonic() + 30.0
        while os.path.exists(f'/proc/{pid}') and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not os.path.exists(f'/proc/{pid}') or \
            open(f'/proc/{pid}/stat').read().split()[2] == 'Z'


@pytest.mark.parametrize('motion', [
    dict(target_motion='constant', target_vx=0.08, target_vy=-0.06),
    dict(target_motion='circle', target_orbit_radius=0.5, target_speed=0.1),
    dict(target_motion='random', target_speed=0.1)])
def test_batch_agrees_with_the_scalar_loop_for_a_moving_target(motion):
    """The moving-target design (floor, gate, escape) in both state machines, run by run."""
    params = ControllerParams(**EXPERIMENT_GAINS, max_target_speed=0.1)
    starts = grid_starts(0.52, 1.38, 3, 4)
    sensing = Scenario(range_rate_hz=100.0, noise_std=0.001, duration=25.0, target_x=0.3,
                       **motion)
    headings = None
    if motion['target_motion'] == 'constant':  # one direction per run, speed kept
        headings = np.linspace(0.0, 2.0 * np.pi, len(starts.x), endpoint=False)
        starts = starts._replace(target_heading=headings)
    batch = simulate_batch(params, starts, sensing, chunk=4)
    tx0, ty0 = sensing.target_start
    for i in range(len(starts.x)):
        sc = replace(sensing, initial_x=tx0 + float(starts.x[i]), initial_y=ty0,
                     initial_yaw=float(starts.yaw[i]), seed=int(starts.seed[i]))
        if headings is not None:
            sc = replace(sc, target_vx=0.1 * np.cos(headings[i]),
                         target_vy=0.1 * np.sin(headings[i]))
        traj = simulate(params, sc)
        s = summarize(traj, params)
        assert np.ptp(traj.target_x) + np.ptp(traj.target_y) > 0.5  # it did move
        assert batch.barrier_held[i] == s['barrier_held']
        assert batch.inner_margin[i] == pytest.approx(s['min_range'] - 0.5, abs=1e-6)
        assert batch.final_range[i] == pytest.approx(s['final_range'], abs=1e-6)
        assert batch.radial_error_p95[i] == pytest.approx(s['radial_error_p95'], abs=1e-6)


def test_preflight_cli_spreads_a_constant_target_over_directions(capsys):
    code = main(['preflight', '--config', str(CONFIG / 'khepera_iv.yaml'), '--ranges', '2',
                 '--headings', '3', '--duration', '5', '--modes', 'config', '--workers', '1',
                 '--target-motion', 'constant', '--target-speed', '0.05',
                 '--target-directions', '4', '--start-margin', '0.05', '--json'])
    report = json.loads(capsys.readouterr().out)
    row = report['rows'][0]
    assert (report['target_motion'], report['target_speed'], report['target_directions']) \
        == ('constant', 0.05, 4)
    assert row['runs'] == 2 * 3 * 4 and report['start_margin'] == 0.05
    worst = row['worst_start']['range']  # the grid's two ranges: r_i + 5 cm, r_o - 5 cm
    assert min(abs(worst - 0.55), abs(worst - 1.35)) < 1e-9
    assert code == (0 if row['safe_fraction'] == 1.0 else 1)
    assert 0.0 <= row['worst_start']['target_direction'] < 2.0 * np.pi
    assert row['radial_error_p95'] > 0.0


@pytest.mark.parametrize('args, message', [
    (['--target-motion', 'constant'], 'needs --target-speed'),
    (['--target-speed', '-1'], '--target-speed: must be in [0, 10]'),
    (['--duration', '0'], '--duration: must be in [0.001'),
    (['--noise', '-0.1'], '--noise: must be in [0, 10]'),
    (['--dropout', '1'], '--dropout: must be in [0, 0.99]'),
    (['--target-directions', '0'], '--target-directions must be >= 1'),
    (['--start-margin', '0.5'], '--start-margin must be in [0, 0.45) m')])
def test_preflight_cli_target_errors(capsys, args, message):
    code = main(['preflight', '--config', str(CONFIG / 'khepera_iv.yaml'), *args])
    assert code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize('motion, speed, worst_error', [
    ('constant', 0.05, 0.03), ('circle', 0.1, 0.06)])
def test_the_moving_target_design_keeps_the_barrier_and_a_small_error(
        motion, speed, worst_error):
    """A small grid of the moving-target table (docs): every start safe, error bounded."""
    base = ControllerParams(**EXPERIMENT_GAINS, max_target_speed=0.1)
    sensing = Scenario(range_rate_hz=100.0, noise_std=0.001, duration=120.0,
                       target_motion=motion, target_vx=speed, target_speed=speed,
                       target_orbit_radius=0.5)
    res = preflight.run(base, ('config',), 3, 16, sensing, workers=1, directions=4,
                        margin=0.05)[0]
    row = preflight.summarize(res)
    assert row['runs'] == 3 * 16 * (4 if motion == 'constant' else 1)
    assert row['safe_fraction'] == 1.0
    assert row['radial_error_p95'] <= worst_error
    static = preflight.run(base.with_changes(max_target_speed=0.0), ('config',), 3, 16,
                           sensing, workers=1, directions=4, margin=0.05)[0]
    assert preflight.summarize(static)['safe_fraction'] < 1.0  # the static design does not


def test_wrong_way_starts_7_cm_inside_stay_inside_a_target_at_the_bound():
    """
    The moving-target page (docs): the hardest starts stay inside when 7 cm from a barrier.

    Heading along a barrier with the target on the right, the target at max_target_speed
    along the line of sight: towards the robot at the inner barrier, away at the outer.
    """
    base = ControllerParams(**EXPERIMENT_GAINS, max_target_speed=0.1)
    headings = np.radians(np.arange(240.0, 300.1, 7.5))
    n = len(headings)
    ranges = np.repeat([base.safe_radius + 0.07, base.sensing_radius - 0.07], n)
    starts = Starts(ranges, np.zeros(2 * n), np.tile(headings, 2), np.arange(2 * n),
                    np.repeat([0.0, np.pi], n))
    sensing = Scenario(range_rate_hz=100.0, noise_std=0.001, duration=10.0,
                       target_motion='constant', target_vx=0.1)
    o = simulate_batch(base, starts, sensing)
    assert o.barrier_held.all(), o.margin
    # the same starts with the static design: the target walks through the barrier
    static = simulate_batch(base.with_changes(max_target_speed=0.0), starts, sensing)
    assert not static.barrier_held.all()


def _independent_run(params, r0, yaw, direction, speed, duration, seed):
    """Run a closed loop written outside the package: a sub-stepped unicycle, own noise."""
    from circumnav_ros.core.range_controller import Command, RangeController

    rate, sub = 100.0, 20
    dt = 1.0 / rate
    rng = np.random.default_rng(seed)
    ctrl = RangeController(params)
    x, y, th = r0, 0.0, yaw
    ux, uy = speed * np.cos(direction), speed * np.sin(direction)
    held = (0.0, 0.0)
    ranges = []
    half = 0.5 * params.wheel_base
    for k in range(int(duration * rate) + 1):
        t = k * dt
        tx, ty = ux * t, uy * t
        r = float(np.hypot(x - tx, y - ty))
        ranges.append(r)
        cmd = ctrl.update(t, r + 0.001 * float(rng.standard_normal()))
        v, w = (cmd.linear, cmd.angular) if isinstance(cmd, Command) else held
        left = min(max(v - half * w, -params.max_wheel_speed), params.max_wheel_speed)
        right = min(max(v + half * w, -params.max_wheel_speed), params.max_wheel_speed)
        v, w = 0.5 * (left + right), (right - left) / params.wheel_base
        for _ in range(sub):  # midpoint steps: 0.5 ms
            h = dt / sub
            mid = th + 0.5 * w * h
            x, y, th = x + v * h * np.cos(mid), y + v * h * np.sin(mid), th + w * h
        held = (v, w)
    return np.array(ranges)


def test_an_independent_closed_loop_agrees_with_the_moving_target_preflight():
    """The preflight's outcomes against a loop whose plant and noise are the test's own."""
    base = ControllerParams(**EXPERIMENT_GAINS, max_target_speed=0.1)
    sensing = Scenario(range_rate_hz=100.0, noise_std=0.001, duration=40.0,
                       target_motion='constant', target_vx=0.1)
    res = preflight.run(base, ('config',), 2, 4, sensing, workers=1, directions=2,
                        margin=0.05)[0]
    s, o = res.starts, res.outcomes
    compared = settled = 0
    for i in range(len(s.x)):
        if o.margin[i] < 0.005:
            # near the edge of the failing family (docs/design.md, section 5) the outcome
            # depends on the noise draws; compare the clear cases
            continue
        compared += 1
        r = _independent_run(base, s.x[i], s.yaw[i], s.target_heading[i], 0.1, 40.0, i)
        margin = min(r.min() - base.safe_radius, base.sensing_radius - r.max())
        # other noise draws and another integrator: the same run within a few mm
        assert margin == pytest.approx(o.margin[i], abs=5e-3)
        if o.radial_error_p95[i] < 0.1:  # settled by 20 s (starts near r_o take longer)
            tail = np.abs(r[-2000:] - base.desired_radius)
            assert np.percentile(tail, 95) == pytest.approx(o.radial_error_p95[i], abs=5e-3)
            settled += 1
    assert compared >= 12 and settled >= 6


@pytest.mark.parametrize('changes, scenario', [
    (dict(law='range_rate'), {}),                              # the rate at the speed in force
    ({}, dict(latency=0.004)),                                 # commands take effect late
    (dict(range_timeout=2.0), dict(dropout=0.9, cmd_timeout=0.15)),  # the robot's own stop
    ({}, dict(dropout=0.6)),                                   # the controller's watchdog
    (dict(max_target_speed=0.05), dict(target_motion='random', target_speed=0.05)),
    # the sensor and the link (sim.sensing), each part alone, then all of them at once
    ({}, dict(noise_std=0.01, noise_correlation=0.6)),
    ({}, dict(range_bias=0.05, outlier_probability=0.1, outlier_scale=0.2)),
    ({}, dict(dropout=0.3, dropout_burst=4.0)),
    ({}, dict(measurement_latency=0.025)),                     # 2.5 periods
    (dict(law='range_rate'), dict(measurement_latency=0.03)),  # whole periods
    ({}, dict(actuation_delay=0.013, latency=0.002)),          # within the second period
    ({}, dict(actuation_delay=0.05, delay_spike_probability=0.3, delay_spike_size=0.065)),
    ({}, dict(actuation_delay=0.02, delay_spike_probability=0.5, delay_spike_size=0.03)),
    (dict(max_target_speed=0.05), dict(target_motion='circle', target_speed=0.05,
                                       measurement_latency=0.017, actuation_delay=0.04)),
    ({}, dict(sensor_profile='mocap_wifi', noise_std=0.01, measurement_latency=0.02,
              actuation_delay=0.05, delay_spike_probability=0.05, dropout=0.05,
              noise_correlation=0.3, outlier_probability=0.02, dropout_burst=3.0)),
    ({}, dict(range_rate_hz=10.0, noise_std=0.05, noise_correlation=0.04,
              outlier_probability=0.05, dropout=0.05, actuation_delay=0.05)),
    # the controller's envelope: the calibration, the margin, the delay's guard and damping
    (dict(range_offset=0.05, range_noise_std=0.01), dict(range_bias=0.05, noise_std=0.01)),
    (dict(range_noise_std=0.01, max_delay=0.13),
     dict(noise_std=0.01, measurement_latency=0.02, actuation_delay=0.05, dropout=0.05,
          delay_spike_probability=0.05)),
    # the outlier gate: rejections, and resynchronisation after a run of them
    (dict(range_noise_std=0.01), dict(noise_std=0.01, outlier_probability=0.2,
                                      outlier_scale=0.5, dropout_burst=3.0, dropout=0.1)),
    (dict(range_noise_std=0.002), dict(noise_std=0.01, outlier_probability=0.3)),
])
def test_batch_agrees_with_the_scalar_loop_in_every_part_of_the_step(changes, scenario):
    """The batch is the one closed-loop step in vector form: run by run, every rule of it."""
    params = ControllerParams(**EXPERIMENT_GAINS, **changes)
    starts = grid_starts(0.56, 1.34, 2, 3)
    sensing = Scenario(**{'noise_std': 0.002, 'duration': 8.0, **scenario})
    batch = simulate_batch(params, starts, sensing, chunk=6)
    stopped = 0
    for i in range(len(starts.x)):
        tx, ty = sensing.target_start  # the batch's starts are relative to it
        sc = replace(sensing, initial_x=tx + float(starts.x[i]), initial_y=ty,
                     initial_yaw=float(starts.yaw[i]), seed=int(starts.seed[i]))
        traj = simulate(params, sc)
        s = summarize(traj, params)
        stopped += int(np.sum((traj.linear == 0.0) & (traj.angular == 0.0)))
        assert batch.inner_margin[i] == pytest.approx(s['min_range'] - 0.5, abs=1e-9)
        assert batch.outer_margin[i] == pytest.approx(1.4 - s['max_range'], abs=1e-9)
        assert batch.final_range[i] == pytest.approx(s['final_range'], abs=1e-9)
        assert batch.max_wheel_speed[i] == pytest.approx(s['max_wheel_speed'], rel=1e-9)
    if sensing.dropout > 0.5:
        assert stopped > 0  # the stop rules were exercised


def probe_runs_agree(params: ControllerParams, sensing: Scenario):
    """
    Run starts just beyond the inner law barrier in the batch and the scalar loop.

    Assert each run's inner margin and final range agree (the probe's loop, turn and leg,
    run by run) and return the batch's outcomes.
    """
    lo = params.desired_radius - params.delta_a
    starts = grid_starts(lo - 0.012, lo - 0.006, 2, 3)
    batch = simulate_batch(params, starts, sensing, chunk=6)
    for i in range(len(starts.x)):
        sc = replace(sensing, initial_x=float(starts.x[i]), initial_y=0.0,
                     initial_yaw=float(starts.yaw[i]), seed=int(starts.seed[i]))
        s = summarize(simulate(params, sc), params)
        assert batch.inner_margin[i] == pytest.approx(s['min_range'] - 0.5, abs=1e-9)
        assert batch.final_range[i] == pytest.approx(s['final_range'], abs=1e-9)
    return batch


@pytest.mark.parametrize('scenario', [
    dict(noise_std=0.01),
    dict(noise_std=0.01, dropout=0.05, actuation_delay=0.05, delay_spike_probability=0.05,
         measurement_latency=0.02),
])
def test_batch_agrees_with_the_scalar_loop_through_the_margin_probe(scenario):
    """Starts beyond the inner law barrier: the probe's loop, turn and leg, run by run."""
    params = ControllerParams(**EXPERIMENT_GAINS, range_noise_std=0.01, max_delay=0.13)
    batch = probe_runs_agree(params, Scenario(**{'duration': 40.0, **scenario}))
    assert batch.barrier_held.all()
    # the probe brought the starts back to the circle (the law alone turns them in place)
    assert np.mean(np.abs(batch.final_range - params.desired_radius) < 0.05) >= 5 / 6


@pytest.mark.parametrize('mode', ['paper', 'clip', 'scale'])
def test_the_preflights_modes_run_through_the_margin_probe(mode):
    """
    The paper's law (a constant speed: one number for every run) with the envelope's probe.

    ``circumnav preflight`` runs these modes beside the design; a probe's command written
    into the law's constant speed once failed (a float has no copy).
    """
    base = ControllerParams(**EXPERIMENT_GAINS, range_noise_std=0.01, max_delay=0.13)
    params, limit = preflight.mode_params(base, mode)
    probe_runs_agree(params, Scenario(noise_std=0.01, duration=10.0, limit_wheels=limit))


def test_the_batch_refuses_a_start_probe_it_does_not_simulate():
    """start_probe_radius > 0: an error, not a run that differs from the scalar loop."""
    params = ControllerParams(start_probe_radius=0.02)
    starts = grid_starts(0.7, 0.8, 1, 2)
    with pytest.raises(ValueError, match='start_probe_radius'):
        simulate_batch(params, starts, Scenario(duration=1.0))
