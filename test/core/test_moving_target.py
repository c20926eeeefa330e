"""The moving-target design (max_target_speed > 0): radial term, gate, floor, escape, estimate."""
from __future__ import annotations

import math

import numpy as np
import pytest

from circumnav_ros.core import law
from circumnav_ros.core.params import (ControllerParams, SPEED_FLOOR_GAIN,
                                       TARGET_MARGIN_TIME)
from circumnav_ros.core.range_controller import Command, RangeController
from circumnav_ros.core.status import ControllerState, ERROR, reasons, WARN
from circumnav_ros.core.supervisor import Supervisor
from circumnav_ros.core.target_speed import speed_over_last_turn, TargetSpeedEstimator

MOVING = ControllerParams(max_target_speed=0.1)


def _sweep(params: ControllerParams, n: int = 400, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)
    c = RangeController(params)
    out = []
    for k in range(n):
        out.append(c.update(0.01 * (k + 1), float(rng.uniform(0.3, 1.6))))
    return out


def test_a_static_design_ignores_the_radial_gain():
    """max_target_speed 0 is today's law, bit for bit, whatever radial_gain says."""
    base = _sweep(ControllerParams())
    other = _sweep(ControllerParams(radial_gain=500.0))
    assert base == other


def test_the_law_margin_grows_with_the_target_speed():
    p = ControllerParams(barrier_margin=0.005, max_target_speed=0.08)
    assert p.law_margin == pytest.approx(0.005 + 0.08 * TARGET_MARGIN_TIME)
    assert p.delta_a == pytest.approx(0.75 - 0.5 - p.law_margin)
    assert p.speed_floor == pytest.approx(SPEED_FLOOR_GAIN * 0.08 / 0.5)
    with pytest.raises(ValueError, match='max_target_speed: must be < |linear_speed|'):
        ControllerParams(max_target_speed=0.5)
    with pytest.raises(ValueError, match='max_target_speed'):
        ControllerParams(max_target_speed=0.2, barrier_margin=0.2)


@pytest.mark.parametrize('r, s', [(0.6, 0.3), (0.6, -0.3), (1.2, -0.3), (1.2, 0.3),
                                  (0.8, -0.3), (0.7, 0.3)])
def test_the_barrier_turns_only_while_the_error_grows(r, s):
    """Eq. control_2a plus v k3 (r - d)/r; its barrier term is off when e s < 0 near it."""
    p = MOVING
    lw = law.Law(p)
    e = r - p.desired_radius
    delta = p.delta_b if e > 0 else p.delta_a
    v = p.linear_speed
    barrier = v * p.k2 * (e / r) / (delta * delta - e * e)
    expected = v / p.desired_radius + v * p.k1 * s + v * p.radial_gain * e / r
    if e * s >= 0.0 or e * e <= law.GATE_BAND * delta * delta:  # near the circle: kept
        expected += barrier
    assert lw.turn_rate(r, s) == pytest.approx(expected, rel=1e-12)


def test_every_command_keeps_at_least_the_floor_speed():
    for cmd in _sweep(MOVING, seed=3):
        assert isinstance(cmd, Command)
        assert cmd.linear >= MOVING.speed_floor * MOVING.linear_speed * (1 - 1e-12)
        wheels = abs(cmd.linear) + 0.5 * MOVING.wheel_base * abs(cmd.angular)
        assert wheels <= MOVING.max_wheel_speed * (1 + 1e-9)


@pytest.mark.parametrize('r', [0.0, 0.3, 0.5, 1.4, 2.5])
def test_at_or_beyond_a_barrier_a_moving_target_design_escapes(r):
    c = RangeController(MOVING)
    c.update(0.0, 0.75)
    cmd = c.update(0.01, r)
    assert isinstance(cmd, Command)
    assert cmd.escape and not cmd.stopped
    assert cmd.linear > 0.0 and math.isfinite(cmd.angular)
    assert c.started  # z runs on
    static = RangeController(ControllerParams())
    static.update(0.0, 0.75)
    assert static.update(0.01, r).stopped


def _circling(speed: float, turns: float = 1.5, r: float = 0.75, v: float = 0.5,
              rate: float = 100.0):
    """Return samples of a robot circling, at range r, a target that moves at ``speed`` along x."""
    w = v / r
    n = int(turns * 2 * math.pi / w * rate)
    t = np.arange(n) / rate
    # relative motion: the circle; world motion: the circle plus the target's drift
    x = r * np.cos(w * t) + speed * t
    y = r * np.sin(w * t)
    vx, vy = np.gradient(x, t), np.gradient(y, t)
    lin = np.hypot(vx, vy)
    heading = np.unwrap(np.arctan2(vy, vx))
    ang = np.gradient(heading, t)
    return t, np.full(n, r), lin, ang


@pytest.mark.parametrize('speed', [0.0, 0.05, 0.1])
def test_the_estimate_is_the_drift_over_the_last_full_turn(speed):
    t, r, lin, ang = _circling(speed)
    assert speed_over_last_turn(t, r, lin, ang) == pytest.approx(speed, abs=0.005)
    est = TargetSpeedEstimator()
    for row in zip(t, r, lin, ang):
        est.add(*row)
    assert est.estimate() == pytest.approx(speed, abs=0.005)


def test_no_estimate_before_a_full_turn_or_while_the_range_moves():
    t, r, lin, ang = _circling(0.1, turns=0.9)
    assert math.isnan(speed_over_last_turn(t, r, lin, ang))
    t, r, lin, ang = _circling(0.1)
    r = np.linspace(0.7, 0.9, len(t))  # converging: the relative position changed
    assert math.isnan(speed_over_last_turn(t, r, lin, ang))
    assert math.isnan(TargetSpeedEstimator().estimate())


def test_a_target_faster_than_the_design_warns_with_its_speed():
    state = ControllerState(started=True, target_speed=0.15, max_target_speed=0.1)
    assert (WARN, 'target too fast: about 0.150 m/s, the design holds up to '
                  'max_target_speed 0.1 m/s') in reasons(state)
    assert not any('too fast' in text for _, text in
                   reasons(ControllerState(started=True, target_speed=0.05,
                                           max_target_speed=0.1)))
    assert not any('too fast' in text for _, text in
                   reasons(ControllerState(started=True, target_speed=0.05)))


def test_the_supervisor_reports_escape_and_the_estimate():
    sup = Supervisor(MOVING)
    sup.start(0.0, 0.0)
    t, r, lin, ang = _circling(0.12)
    for k, stamp in enumerate(t):
        # the controller's own commands differ from the synthetic ones; feed the estimator
        sup.on_range(stamp, float(r[k]), 0.0, 0.0, '', stamp, stamp)
        sup.estimator._samples[-1] = (stamp, r[k], lin[k], ang[k])
    sup.tick(t[-1], t[-1])
    assert sup.values()['target_speed_estimate'] == pytest.approx(0.12, abs=0.005)
    level, text = max(reasons(sup.state(t[-1], t[-1])))
    assert level == WARN and 'target too fast: about 0.12' in text
    sup.on_range(t[-1] + 0.01, 0.45, 0.0, 0.0, '', t[-1] + 0.01, t[-1] + 0.01)
    assert sup.values()['escaping'] == 'inner'
    assert (ERROR, 'range at or beyond the inner barrier: escaping (moving away from the '
                   'target)') in reasons(sup.state(t[-1], t[-1]))


def test_the_spacing_factor_waits_below_the_floor_only_within_the_wait_band():
    """spacing_wait_band: near the circle a fleet's factor below the floor is kept, to 0."""
    waits = ControllerParams(max_target_speed=0.1, spacing_wait_band=0.5)
    floor = waits.speed_floor
    d = waits.desired_radius
    inner, outer = d - 0.5 * waits.delta_a, d + 0.5 * waits.delta_b
    plain, lw = law.Law(MOVING), law.Law(waits)
    omega = 0.8
    for r in (d, inner + 1e-3, outer - 1e-3):
        for speed in (0.0, 0.5 * floor):
            lin, ang, factor = lw.saturate(omega, r, 0.01, speed=speed)
            assert factor == speed and lin == waits.linear_speed * speed
            assert ang == pytest.approx(omega * speed)
            assert plain.saturate(omega, r, 0.01, speed=speed)[2] == floor  # the floor holds
    for r in (inner - 1e-3, outer + 1e-3):  # outside the band: the floor as ever
        assert lw.saturate(omega, r, 0.01, speed=0.0) == plain.saturate(omega, r, 0.01, speed=0.0)
    for speed in (floor, 1.0, 1.4):  # a factor at or above the floor: no change
        assert lw.saturate(omega, d, 0.01, speed=speed) == \
            plain.saturate(omega, d, 0.01, speed=speed)
    # an undefined (infinite) nominal turn while waiting: the spin scaled down with the factor
    lin, ang, factor = lw.saturate(math.inf, d, 0.01, speed=0.0)
    assert (lin, ang, factor) == (0.0, 0.0, 0.0)
    half = lw.saturate(math.inf, d, 0.01, speed=0.5 * floor)
    assert half[1] == pytest.approx(0.5 * plain.saturate(math.inf, d, 0.01, speed=0.0)[1])
    xs = np.array([d, inner - 1e-3])  # the vector form agrees
    lin, ang, factor = lw.saturate(np.full(2, omega), xs, 0.01, np, speed=np.zeros(2))
    assert factor.tolist() == [0.0, floor]
    static = law.Law(ControllerParams(spacing_wait_band=0.5))  # inert for a static target
    assert static.saturate(omega, d, 0.01, speed=0.0) == \
        law.Law(ControllerParams()).saturate(omega, d, 0.01, speed=0.0)
