"""RangeController: input rules, z handling, barrier stop, retune."""
from __future__ import annotations

import math

import numpy as np
import pytest

from circumnav_ros.core.range_controller import (classify_range, Command, RangeController,
                                                 Rejection)
from circumnav_ros.core.params import ControllerParams


@pytest.mark.parametrize('r, lo, hi, reason', [
    (math.nan, 0.0, 0.0, 'nan'),
    (-math.inf, 0.0, 0.0, 'too_close'),
    (math.inf, 0.0, 0.0, 'no_return'),
    (-0.1, 0.0, 0.0, 'negative'),
    (0.7, 0.0, 0.0, None),            # both limits 0: not filled by the driver
    (0.7, 0.1, 5.0, None),
    (0.05, 0.1, 5.0, 'out_of_limits'),
    (6.0, 0.1, 5.0, 'out_of_limits'),
    (5.0, 0.1, 5.0, None),
])
def test_classify_range(r, lo, hi, reason):
    assert classify_range(r, lo, hi) == reason


def test_first_sample_steady_z_and_nominal_circle():
    c = RangeController(ControllerParams())
    cmd = c.update(0.0, 0.75)
    assert isinstance(cmd, Command)
    assert cmd.beta == 0.0 and cmd.z == pytest.approx(0.5 * 0.75 ** 2 / 4.0)
    assert cmd.angular_nominal == pytest.approx(0.5 / 0.75)
    assert cmd.angular / cmd.linear == pytest.approx(1.0 / 0.75)  # curvature 1/d kept
    assert cmd.factor < 1.0  # step guard: sample period unknown, range_timeout assumed
    nxt = c.update(0.01, 0.75)
    assert nxt.factor == 1.0 and nxt.angular == pytest.approx(0.5 / 0.75)
    assert cmd.wheel_right - cmd.wheel_left == pytest.approx(0.1054 * cmd.angular)


def test_z_follows_the_zoh_update():
    p = ControllerParams(z_init='value', initial_z=0.0, saturation='none', damping_boost=0.0)
    c = RangeController(p)
    c.update(0.0, 1.0)
    cmd = c.update(0.01, 0.9)
    decay = math.exp(-p.kappa * 0.01)
    assert cmd.z == pytest.approx((1 - decay) * 0.5 / p.kappa)
    assert cmd.beta == pytest.approx(-p.kappa * cmd.z + 0.5 * 0.81)


@pytest.mark.parametrize('stamp, r, reason', [
    (1.0, math.nan, 'nan'),
    (1.0, math.inf, 'no_return'),
    (1.0, -math.inf, 'too_close'),
    (1.0, -1.0, 'negative'),
    (0.4, 0.8, 'stale_stamp'),        # older than the last (0.5)
    (0.5, 0.8, 'stale_stamp'),        # the same as the last
    (math.nan, 0.8, 'bad_stamp'),
    (math.inf, 0.8, 'bad_stamp'),
])
def test_rejections_change_nothing(stamp, r, reason):
    c = RangeController(ControllerParams())
    c.update(0.5, 0.8)
    before = (c.z, c.last_stamp)
    got = c.update(stamp, r)
    assert isinstance(got, Rejection) and got.reason == reason
    assert (c.z, c.last_stamp) == before


@pytest.mark.parametrize('r', [0.5, 0.3, 1.4, 2.0])
def test_at_or_beyond_a_barrier_stops_and_resets(r):
    c = RangeController(ControllerParams())
    c.update(0.0, 0.8)
    cmd = c.update(0.01, r)
    assert isinstance(cmd, Command) and cmd.stopped
    assert (cmd.linear, cmd.angular, cmd.wheel_left, cmd.wheel_right) == (0.0, 0.0, 0.0, 0.0)
    assert not c.started
    back = c.update(0.02, 0.8)
    assert not back.stopped and back.beta == 0.0  # z re-initialised


def test_gap_longer_than_timeout_reinitialises_z():
    p = ControllerParams(z_init='value', initial_z=0.0)
    c = RangeController(p)
    c.update(0.0, 0.8)
    c.update(0.01, 0.8)
    assert c.z != 0.0
    cmd = c.update(0.01 + p.range_timeout + 0.01, 0.8)
    assert cmd.z == 0.0


def test_range_rate_law_needs_range_rate():
    c = RangeController(ControllerParams(law='range_rate'))
    assert c.update(0.0, 0.8).reason == 'no_range_rate'
    assert c.update(0.0, 0.8, math.nan).reason == 'no_range_rate'
    cmd = c.update(0.0, 0.75, 0.1)
    assert cmd.beta == pytest.approx(0.075)  # s = r rdot (eq. control_1)


def test_commands_are_finite_within_wheel_limits_everywhere():
    c = RangeController(ControllerParams(barrier_margin=0.02))
    t = 0.0
    for k in range(2000):
        t += 0.01
        r = 0.5 + 0.9 * ((k * 0.6180339887) % 1.0)
        cmd = c.update(t, r)
        assert all(math.isfinite(v) for v in (cmd.linear, cmd.angular, cmd.wheel_left,
                                              cmd.wheel_right))
        assert max(abs(cmd.wheel_left), abs(cmd.wheel_right)) <= 0.814 + 1e-9


def test_retune_takes_effect_and_keeps_z():
    base = ControllerParams(damping_boost=0.0)
    c = RangeController(base)
    c.update(0.0, 0.8)
    z = c.z
    c.retune(base.with_changes(k2=2.0))
    before = RangeController(base)
    before.update(0.0, 0.8)
    old = before.update(0.01, 0.9)
    cmd = c.update(0.01, 0.9)
    assert c.params.k2 == 2.0 and cmd.z == old.z == z
    assert cmd.angular_nominal > old.angular_nominal  # larger k2, same e_r > 0


@pytest.mark.parametrize('clock', ['time', 'arc_length', 'adaptive'])
def test_z_clock_sets_the_zoh_interval(clock):
    p = ControllerParams(z_clock=clock, z_init='value', initial_z=0.0)
    c = RangeController(p)
    first = c.update(0.0, 0.6)   # near the inner barrier: scaled, turning fast
    second = c.update(0.01, 0.6)
    h = {'time': 0.01, 'arc_length': 0.01 * first.factor,
         'adaptive': 0.01 * max(first.factor, abs(first.angular) / p.kappa)}[clock]
    decay = math.exp(-p.kappa * h)
    assert first.factor < 1.0
    assert second.z == pytest.approx((1.0 - decay) * 0.5 * 0.36 / p.kappa, rel=1e-12)


@pytest.mark.parametrize('r', [0.506, 0.52, 0.6, 0.75, 1.2, 1.39])
def test_step_guard_and_turn_cap_bound_every_command(r):
    """One period moves at most step_guard x gap, abs(omega) <= max_turn_rate (preflight.md)."""
    p = ControllerParams()
    c = RangeController(p)
    c.update(0.0, r)
    cmd = c.update(0.01, r)
    gap = min(r - (p.safe_radius + p.barrier_margin), (p.sensing_radius - p.barrier_margin) - r)
    assert abs(cmd.linear) * 0.01 <= p.step_guard * gap + 1e-15
    assert abs(cmd.angular) <= p.max_turn_rate + 1e-12
    assert cmd.angular / cmd.linear == pytest.approx(cmd.angular_nominal / p.linear_speed)


def _edge_value(spec, rng):
    """Return a value at an edge of ``spec``'s range (or a random one inside)."""
    if spec.choices:
        return spec.choices[rng.integers(len(spec.choices))]
    if spec.type is bool:
        return bool(rng.integers(2))
    if spec.type is int:
        return int(rng.choice([spec.low, spec.high, spec.low + 2 * rng.integers(
            (spec.high - spec.low) // 2 + 1)]))
    low, high = spec.low, spec.high
    edges = [low, high, spec.default, float(rng.uniform(low, high))]
    if spec.min_abs:
        edges += [spec.min_abs, -spec.min_abs if low < 0 else spec.min_abs]
    return float(rng.choice([e for e in edges if low <= e <= high]))


def edge_parameter_sets(n: int, seed: int = 0):
    """Yield ``n`` valid parameter sets drawn at the edges of every parameter's range."""
    from circumnav_ros.core.params import specs
    rng = np.random.default_rng(seed)
    made = 0
    while made < n:
        values = {name: _edge_value(s, rng) for name, s in specs(ControllerParams).items()}
        radii = np.sort(rng.choice([0.001, 0.01, 0.5, 0.75, 1.4, 10.0, 99.0, 100.0], 3,
                                   replace=False))
        values.update(safe_radius=float(radii[0]), desired_radius=float(radii[1]),
                      sensing_radius=float(radii[2]))
        values['barrier_margin'] = float(rng.choice([0.0, 1e-4, 0.3 * min(
            radii[1] - radii[0], radii[2] - radii[1])]))
        if values['z_init'] == 'steady':
            values['initial_z'] = 0.0
        try:
            yield ControllerParams(**values)
        except ValueError:
            continue
        made += 1


def test_no_accepted_parameter_set_gives_a_non_finite_or_absurd_command():
    """Issue 9: parameter sets at the edges of their ranges, every range, every gap."""
    from circumnav_ros.core.kinematics import TURN_RATE_CEILING
    rng = np.random.default_rng(1)
    for p in edge_parameter_sets(300):
        c = RangeController(p)
        r_i, r_o = p.safe_radius, p.sensing_radius
        ranges = [r_i * (1 + 1e-12), r_i + 1e-9, p.desired_radius, r_o * (1 - 1e-12),
                  r_o - 1e-9, r_i, r_o, 0.0, 1e30, *rng.uniform(r_i, r_o, 20)]
        t = 0.0
        for r in ranges:
            t += float(rng.choice([1e-6, 1e-3, 0.01, 1.0, 2.0 * p.range_timeout]))
            rate = float(rng.uniform(-1.0, 1.0)) * abs(p.linear_speed)  # law range_rate
            cmd = c.update(t, float(r), rate)
            if r - p.range_offset < 0.0:  # the calibration takes it below 0: no range
                assert isinstance(cmd, Rejection) and cmd.reason == 'negative', (p, r, cmd)
                continue
            if isinstance(cmd, Rejection) and cmd.reason == 'outlier':  # a jump, gated
                assert p.range_noise_std > 0.0, (p, r, cmd)
                continue
            assert isinstance(cmd, Command), (p, r)
            outputs = (cmd.linear, cmd.angular, cmd.wheel_left, cmd.wheel_right,
                       cmd.wheel_left / 1e-4, cmd.wheel_right / 1e-4)  # JointState, rad/s
            assert all(math.isfinite(v) for v in outputs), (p, r, cmd)
            assert abs(cmd.angular) <= TURN_RATE_CEILING, (p, r, cmd)
            assert abs(cmd.linear) <= abs(p.linear_speed), (p, r, cmd)


def test_the_issues_overflowing_set_gives_a_bounded_command():
    """The issue's set (saturation none, s^99, k1 1e4, z(0) -297.95) asked 1.8e308 rad/s."""
    from circumnav_ros.core.kinematics import TURN_RATE_CEILING
    p = ControllerParams(saturation='none', design_function='power', design_power=99,
                         damping_boost=0.0, z_init='value', k1=1e4, initial_z=-297.95)
    cmd = RangeController(p).update(1.0, 0.8)
    assert abs(cmd.angular) == TURN_RATE_CEILING
    assert all(math.isfinite(v) and abs(v) < 1e3 for v in (cmd.wheel_left, cmd.wheel_right))


@pytest.mark.parametrize('z_init, initial, r', [
    ('steady', 0.0, 0.9), ('value', 0.3, 1.2), ('value', 0.0, 0.6)])
def test_z_init_is_one_rule_for_floats_and_arrays(z_init, initial, r):
    """``law.initial_z``: the controller's first z and the batch's, for every run at once."""
    import numpy as np

    from circumnav_ros.core import law

    p = ControllerParams(z_init=z_init, initial_z=initial)
    first = RangeController(p)
    first.update(0.0, r)
    expected = 0.5 * r * r / p.kappa if z_init == 'steady' else initial
    assert first.z == pytest.approx(expected, rel=1e-15) == law.initial_z(r, p)
    np.testing.assert_array_equal(law.initial_z(np.array([r, r]), p), [first.z, first.z])


def test_the_outlier_gate_rejects_what_motion_cannot_explain_and_never_locks_out():
    """range_noise_std > 0: a jump beyond |v| dt + 4 sqrt(2) sigma is an outlier, counted."""
    from circumnav_ros.core.range_controller import gate, OUTLIER_RESYNC
    p = ControllerParams(range_noise_std=0.01)
    speed, width = gate(p)
    assert speed == pytest.approx(0.5 * 1.5) and width == pytest.approx(4 * 0.01 * 2 ** 0.5)
    c = RangeController(p)
    assert isinstance(c.update(0.0, 0.9), Command)
    ok = 0.9 + speed * 0.01 + width * 0.99  # explained by motion and noise: accepted
    assert isinstance(c.update(0.01, ok), Command)
    results = [c.update(0.02 + 0.01 * k, ok + 0.4) for k in range(OUTLIER_RESYNC + 1)]
    assert [getattr(r, 'reason', 'accepted') for r in results] == \
        ['outlier'] * OUTLIER_RESYNC + ['accepted']  # a run of them: taken afresh
    fresh = results[-1]
    assert fresh.beta == pytest.approx(0.0, abs=1e-12)  # z re-initialised: beta(0) = 0
    assert c.update(0.07, ok).reason == 'outlier'  # the reference moved with it
    alone = RangeController(ControllerParams())  # no noise declared: no gate, today's law
    alone.update(0.0, 0.9)
    assert isinstance(alone.update(0.01, 1.3), Command)


def test_range_offset_is_taken_off_every_range():
    p = ControllerParams(range_offset=0.25)
    cmd = RangeController(p).update(0.0, 1.0)
    assert cmd.range == pytest.approx(0.75) and cmd.e_r == pytest.approx(0.0)
    assert RangeController(p).update(0.0, 0.2).reason == 'negative'
