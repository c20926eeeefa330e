"""The damping boost near the barriers (core/law.py, docs/design.md section 4)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from circumnav_ros.core import law
from circumnav_ros.sim.batch import grid_starts, simulate_batch
from circumnav_ros.sim.closed_loop import Scenario, simulate
from circumnav_ros.core.range_controller import RangeController
from circumnav_ros.core.design_function import design_function
from circumnav_ros.core.lyapunov import storage, transformed_errors, v2
from circumnav_ros.core.params import ControllerParams, DESIGN_FUNCTIONS

PAPER_GAINS = dict(k1=14.0, k2=0.5, kappa=7.0)


def test_gain_by_hand():
    p = ControllerParams()  # k1 3, k2 1, kappa 4, B 120, margin 5 mm
    da = 0.75 - 0.5 - 0.005
    e = 0.6 - 0.75
    expected = 1.0 + 120.0 * 4.0 * 1.0 / 3.0 * e * e / (da * da - e * e)
    assert law.Law(p).boost(0.6) == pytest.approx(expected, rel=1e-12)
    assert law.Law(p).boost(0.75) == 1.0
    # the boost scales with kappa k2 / k1: the paper's gains give 0.25 / (4 / 3) of it
    q = ControllerParams(**PAPER_GAINS)
    assert law.Law(q).boost(0.6) - 1.0 == pytest.approx(
        (expected - 1.0) * (7.0 * 0.5 / 14.0) / (4.0 / 3.0), rel=1e-12)


def test_gain_grows_towards_each_barrier_up_to_the_limit():
    p = ControllerParams()
    inner = np.linspace(0.75, 0.5, 200)
    outer = np.linspace(0.75, 1.4, 200)
    for ranges in (inner, outer):
        lam = np.array([law.Law(p).boost(r) for r in ranges])
        assert lam[0] == 1.0 and np.all(np.diff(lam) >= 0.0)
        assert lam[-1] == p.damping_boost_limit
        np.testing.assert_allclose(law.Law(p).boost(ranges, np), lam, rtol=1e-12)
    beyond = np.array([0.3, 0.501, 1.396, 2.0])
    assert np.all(law.Law(p).boost(beyond, np) == p.damping_boost_limit)


def test_boost_zero_is_the_paper_law():
    p = ControllerParams(damping_boost=0.0, saturation='none', z_init='value', initial_z=0.0)
    c = RangeController(p)
    c.update(0.0, 0.62)
    cmd = c.update(0.01, 0.61)
    assert cmd.boost == 1.0
    expected = law.Law(p).turn_rate(0.61, cmd.beta)
    assert cmd.angular_nominal == pytest.approx(expected, rel=1e-12)
    assert law.Law(p).boost(np.array([0.55, 1.3]), np).tolist() == [1.0, 1.0]


@pytest.mark.parametrize('name', DESIGN_FUNCTIONS)
def test_ratchet_keeps_lambda_beta_and_never_raises_the_storage(name):
    integral = design_function(name, 3).integral
    rng = np.random.default_rng(5)
    for beta, l0, l1 in zip(rng.normal(0.0, 0.5, 300), rng.uniform(1.0, 500.0, 300),
                            rng.uniform(1.0, 500.0, 300)):
        new, _ = law.ratchet(beta, 0.0, 0.0, l0, l1, 4.0)
        before = storage(beta, l0, integral)
        after = storage(new, l1, integral)
        assert after <= before * (1.0 + 1e-12) + 1e-300
        if l1 > l0:
            assert new * l1 == pytest.approx(beta * l0, rel=1e-12)  # Omega's argument kept
        else:
            assert new == beta


def test_controller_applies_the_ratchet_and_the_filter():
    p = ControllerParams(z_clock='time', z_init='value', initial_z=0.0, saturation='none',
                         damping_boost_filter=0.1)
    c = RangeController(p)
    first = c.update(0.0, 0.62)
    assert first.boost == pytest.approx(law.Law(p).boost(0.62))
    cmd = c.update(0.01, 0.60)  # closer to the inner barrier: lambda rises
    r_f = 0.62 + (1.0 - math.exp(-0.01 / 0.1)) * (0.60 - 0.62)
    lam = law.Law(p).boost(r_f)
    decay = math.exp(-p.kappa * 0.01)
    z = decay * first.z + (1.0 - decay) * 0.5 * 0.62 ** 2 / p.kappa
    beta = (0.5 * 0.60 ** 2 - p.kappa * z) * first.boost / lam
    assert lam > first.boost and cmd.boost == pytest.approx(lam, rel=1e-12)
    assert cmd.beta == pytest.approx(beta, rel=1e-9)
    assert cmd.z == pytest.approx((0.5 * 0.60 ** 2 - beta) / p.kappa, rel=1e-12)
    back = c.update(0.02, 0.64)  # moving away: lambda falls, beta is not touched
    assert back.boost < cmd.boost
    decay_z = decay * cmd.z + (1.0 - decay) * 0.5 * 0.60 ** 2 / p.kappa
    assert back.z == pytest.approx(decay_z, rel=1e-12)


def test_filter_zero_takes_the_raw_range():
    p = ControllerParams(damping_boost_filter=0.0)
    c = RangeController(p)
    c.update(0.0, 0.9)
    cmd = c.update(0.01, 0.6)
    assert cmd.boost == law.Law(p).boost(0.6)


def test_certificate_v0_is_the_boosted_v2():
    """With z(0) given (beta(0) != 0), V(0) holds (d k1 / lambda0) I(lambda0 beta0)."""
    from circumnav_ros.core.certificate import initial_v
    p = ControllerParams(z_init='value', initial_z=0.05, design_function='tanh')
    r0, yaw = 0.6, 1.0
    ebx, eby = transformed_errors(r0, 0.0, yaw, 0.0, 0.0, p.desired_radius)
    beta0 = 0.5 * r0 * r0 - p.kappa * p.initial_z
    lam0 = law.Law(p).boost(r0)
    assert lam0 > 10.0
    expected = v2(ebx, eby, r0, beta0, p, lam0)
    assert initial_v(ebx * ebx + eby * eby, r0, beta0, p) == pytest.approx(expected, rel=1e-12)
    assert expected < v2(ebx, eby, r0, beta0, p, lam0 * 2.0)  # the storage grows with lambda


def _v2_along(p, traj):
    out = []
    for k in range(len(traj.t)):
        ebx, eby = transformed_errors(traj.x[k], traj.y[k], traj.yaw[k], 0.0, 0.0,
                                      p.desired_radius)
        out.append(v2(ebx, eby, traj.range[k], traj.beta[k], p, traj.boost[k]))
    return np.array(out)


def test_boosted_v2_is_non_increasing_from_a_start_at_the_barrier():
    """docs/design.md section 4: with the ratchet, (d k1 / lambda) I(lambda beta) keeps V2 down."""
    p = ControllerParams(**PAPER_GAINS)
    sc = Scenario(initial_x=0.52, initial_y=0.0, initial_yaw=math.radians(255.0),
                  range_rate_hz=1000.0, duration=20.0)
    traj = simulate(p, sc)
    assert np.nanmax(traj.boost) > 50.0  # the boost was active
    values = _v2_along(p, traj)
    assert np.diff(values).max() < 1e-4 * values[0]
    assert values[-1] < 0.05 * values[0]


@pytest.mark.parametrize('gains, duration', [(PAPER_GAINS, 60.0),
                                             (dict(k1=3.0, k2=1.0, kappa=4.0), 120.0)])
def test_boost_frees_the_starts_the_paper_law_traps(gains, duration):
    """Starts 2 cm from a barrier heading the wrong way: trapped without the boost."""
    starts = grid_starts(0.52, 1.38, 2, 16)
    sensing = Scenario(range_rate_hz=100.0, noise_std=0.001, duration=duration)
    boosted = simulate_batch(ControllerParams(**gains), starts, sensing)
    plain = simulate_batch(ControllerParams(damping_boost=0.0, **gains), starts, sensing)
    assert boosted.barrier_held.all() and plain.barrier_held.all()
    assert boosted.converged.mean() >= 0.95
    assert boosted.converged.mean() - plain.converged.mean() >= 0.3


def test_noise_cap_keeps_the_noise_lambda_carries_under_the_barrier_turn():
    """range_noise_std: v k1 lambda (r sigma) <= v k2 (|e|/r) eta wherever the cap binds."""
    sigma = 0.01
    p = ControllerParams(range_noise_std=sigma)
    lw = law.Law(p)
    ranges = np.concatenate([np.linspace(0.54, 0.74, 50), np.linspace(0.76, 1.36, 80)])
    lam = lw.boost(ranges, np)
    e = ranges - p.desired_radius
    barrier = p.k2 * np.abs(e) / ranges * (1.0 / (np.where(e > 0, p.delta_b, p.delta_a) ** 2
                                                  - e * e))
    carried = p.k1 * lam * ranges * sigma
    capped = lam < law.Law(p.with_changes(range_noise_std=0.0)).boost(ranges, np)
    assert capped.any() and (~capped).any()
    assert np.all(carried[capped] <= barrier[capped] * (1 + 1e-9))
    assert np.all(lam >= p.damping_floor)
    # scalar and vector alike; an exact range (sigma 0) has no cap: the law of section 4
    assert [lw.boost(float(r)) for r in ranges] == pytest.approx(list(lam), rel=1e-12)
    exact = law.Law(ControllerParams())
    assert exact.noise_boost == 0.0 and exact.boost(1.3) == law.Law(
        ControllerParams(range_noise_std=0.0)).boost(1.3)
