"""Closed-loop properties of the core: the paper's numbers, V2, certificates, convergence."""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from circumnav_ros.core.certificate import certificate, initial_v, upsilon, worst_case
from circumnav_ros.sim.closed_loop import converged_time, Scenario, simulate, summarize
from circumnav_ros.core.lyapunov import transformed_errors, v2
from circumnav_ros.core.params import ControllerParams


@pytest.fixture(scope='module')
def paper_run():
    from circumnav_ros import config
    from conftest import CONFIG
    p, sc = config.load(CONFIG / 'paper_sim.yaml')
    return p, sc, simulate(p, replace(sc, range_rate_hz=1000.0, duration=60.0))


def test_paper_reference_values(paper_run):
    """The reference values (docs/design.md section 0): solve_ivp, rtol 1e-9."""
    p, _, traj = paper_run
    s = summarize(traj, p)
    assert s['final_range'] == pytest.approx(0.750, abs=0.001)
    assert s['final_omega'] == pytest.approx(0.6667, abs=0.001)
    assert s['min_range'] == pytest.approx(0.5251, abs=0.005)
    assert s['max_range'] == pytest.approx(1.3804, abs=0.005)
    assert -8.5 - 0.2 < traj.angular.min() < -8.5 + 0.2
    assert 8.0 - 0.2 < traj.angular.max() < 8.0 + 0.2
    assert s['barrier_held'] and s['converged']


def _v2_along(p, sc, traj):
    out = []
    for k in range(len(traj.t)):
        ebx, eby = transformed_errors(traj.x[k], traj.y[k], traj.yaw[k], sc.target_x,
                                      sc.target_y, p.desired_radius)
        beta = -p.kappa * traj.z[k] + 0.5 * traj.range[k] ** 2
        boost = traj.boost[k] if np.isfinite(traj.boost[k]) else 1.0
        out.append(v2(ebx, eby, traj.range[k], beta, p, boost))
    return np.array(out)


def test_v2_is_non_increasing_at_1khz(paper_run):
    p, sc, traj = paper_run
    values = _v2_along(p, sc, traj)
    rises = np.diff(values)
    # integration error of the sampled loop only: far below the decrease it shows overall
    assert rises.max() < 1e-4 * values[0]
    assert values[-1] < 1e-3 * values[0]


def test_certificate_contains_the_trajectory(paper_run):
    p, sc, traj = paper_run
    ebx, eby = transformed_errors(sc.initial_x, sc.initial_y, sc.initial_yaw, 0.0, 0.0,
                                  p.desired_radius)
    r0 = sc.initial_range
    cert = certificate(initial_v(ebx ** 2 + eby ** 2, r0, 0.5 * r0 ** 2, p), p)
    assert cert.range_low <= traj.range.min() and traj.range.max() <= cert.range_high
    beta = -p.kappa * traj.z + 0.5 * traj.range ** 2
    assert np.abs(beta).max() <= cert.beta_bound
    assert cert.z_low <= np.abs(traj.z).min() and np.abs(traj.z).max() <= cert.z_high


def test_worst_case_heading_bounds_every_heading():
    p = ControllerParams(k1=3.0, k2=1.0, kappa=4.0)
    r0, z0 = 0.9, 0.5 * 0.9 ** 2 / 4.0
    worst = worst_case(r0, z0, p)
    for heading in np.linspace(0, 2 * np.pi, 73):
        ebx, eby = transformed_errors(r0, 0.0, heading, 0.0, 0.0, p.desired_radius)
        assert initial_v(ebx ** 2 + eby ** 2, r0, 0.0, p) <= worst.v0 + 1e-12
    assert worst.covers and p.safe_radius < worst.range_low < worst.range_high < 1.4


@pytest.mark.parametrize('v0, expected', [(0.0, 0.0), (math.inf, 1.0),
                                          (0.375 / 2 * math.log(4.0 / 3.0), 0.5)])
def test_upsilon(v0, expected):
    p = ControllerParams(k2=0.5)  # d k2 = 0.375
    assert upsilon(v0, p) == pytest.approx(expected)


EXPERIMENT = Scenario(initial_x=1.05, initial_y=0.2, initial_yaw=math.pi / 2,
                      range_rate_hz=100.0, duration=120.0)


# s^3 has its own test below (it converges too slowly for this table's 120 s); s^1 is linear
@pytest.mark.parametrize('name, power', [('linear', 1), ('tanh', 1), ('arctan', 1),
                                         ('algebraic', 1)])
@pytest.mark.parametrize('gains', [(14.0, 0.5, 7.0), (3.0, 1.0, 4.0)])
def test_every_design_function_converges(name, power, gains):
    k1, k2, kappa = gains
    p = ControllerParams(k1=k1, k2=k2, kappa=kappa, design_function=name, design_power=power)
    s = summarize(simulate(p, EXPERIMENT), p)
    assert s['barrier_held'] and s['converged'], s
    assert s['final_omega'] == pytest.approx(0.5 / 0.75, abs=0.01)


def test_cubic_design_function_converges_slowly_but_surely():
    """Omega = s^3 has no linear damping near beta = 0: |e_r| shrinks, not exponentially."""
    p = ControllerParams(k1=500.0, k2=1.0, kappa=4.0, design_function='power', design_power=3,
                         saturation='none', z_clock='time')
    traj = simulate(p, replace(EXPERIMENT, range_rate_hz=1000.0, limit_wheels=False))
    s = summarize(traj, p)
    e = np.abs(traj.range - p.desired_radius)
    first, last = e[traj.t < 20.0].max(), e[traj.t > 100.0].max()
    assert s['barrier_held'] and last < 0.5 * first, (first, last)


def test_range_rate_law_converges():
    p = ControllerParams(k1=14.0, k2=0.5, law='range_rate', saturation='none')
    s = summarize(simulate(p, Scenario(range_rate_hz=500.0, limit_wheels=False)), p)
    assert s['barrier_held'] and s['converged'], s


def test_khepera_experiment_with_wheel_limits():
    from circumnav_ros import config
    from conftest import CONFIG
    p, sc = config.load(CONFIG / 'khepera_iv.yaml')
    traj = simulate(p, replace(sc, duration=120.0))
    s = summarize(traj, p)
    assert s['barrier_held'] and s['converged'], s
    assert s['max_wheel_speed'] <= 0.814 + 1e-9


def test_converged_time():
    t = np.arange(10.0)
    r = np.array([1.0, 0.9, 0.8, 0.755, 0.751, 0.749, 0.75, 0.75, 0.75, 0.75])
    assert converged_time(t, r, 0.75) == 3.0
    assert math.isnan(converged_time(t, np.append(r[:-1], 0.9), 0.75))


def test_noise_and_dropouts_are_seeded():
    p = ControllerParams()
    sc = Scenario(range_rate_hz=100.0, duration=5.0, noise_std=0.01, dropout=0.2, seed=3)
    a, b = simulate(p, sc), simulate(p, sc)
    np.testing.assert_array_equal(a.measured, b.measured)
    dropped = np.isnan(a.measured)  # a dropped range is not measured
    assert 0.1 < dropped.mean() < 0.3 and np.all(np.isfinite(a.range))
    c = simulate(p, replace(sc, seed=4))
    assert not np.array_equal(a.measured, c.measured, equal_nan=True)


@pytest.mark.parametrize('changes, message', [
    ({'range_rate_hz': 0.0}, 'range_rate_hz'), ({'duration': -1.0}, 'duration'),
    ({'dropout': 1.0}, 'dropout'), ({'latency': 0.5}, 'latency'),
    ({'noise_std': -0.1}, 'noise_std'), ({'initial_x': math.nan}, 'initial_x'),
])
def test_invalid_scenarios(changes, message):
    with pytest.raises(ValueError, match=message):
        Scenario(**changes)


def test_v2_is_non_increasing_under_the_guarded_design():
    """docs/design.md: scaling v, omega and the z clock together keeps dV2/dt <= 0."""
    from circumnav_ros import config
    from conftest import CONFIG
    p, sc = config.load(CONFIG / 'khepera_iv.yaml')
    assert p.saturation == 'scale' and p.z_clock == 'adaptive' and p.step_guard > 0.0
    traj = simulate(p, replace(sc, range_rate_hz=1000.0, noise_std=0.0, duration=30.0))
    assert np.nanmin(traj.factor) < 0.9  # the rescaling was active
    values = _v2_along(p, sc, traj)[1:]  # from the first held command on
    assert np.diff(values).max() < 1e-4 * values[0]
    assert values[-1] < 0.1 * values[0]
