"""Differential drive, saturation policies (core.law) and the exact unicycle arc (core.plant)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from circumnav_ros.sim import plant
from circumnav_ros.core.kinematics import (body_speeds, peak_wheel_speed, TURN_RATE_CEILING,
                                           wheel_limit, wheel_speeds)
from circumnav_ros.core.law import Law
from circumnav_ros.core.params import ControllerParams

L, VMAX = 0.1054, 0.814


@pytest.mark.parametrize('v, omega, left, right', [
    (0.5, 0.0, 0.5, 0.5),
    (0.5, 2.0, 0.5 - 0.1054, 0.5 + 0.1054),
    (0.0, -1.0, 0.0527, -0.0527),
])
def test_wheel_speeds_and_inverse(v, omega, left, right):
    assert wheel_speeds(v, omega, L) == pytest.approx((left, right))
    assert body_speeds(left, right, L) == pytest.approx((v, omega))


SAT = [
    # policy, v,   omega, expected (v, omega, factor)
    ('none', 0.5, 20.0, (0.5, 20.0, 1.0)),
    ('scale', 0.5, 2.0, (0.5, 2.0, 1.0)),                       # within the limit
    ('scale', 0.5, 10.0, (0.5 * VMAX / 1.027, 10.0 * VMAX / 1.027, VMAX / 1.027)),
    ('scale', 0.5, -10.0, (0.5 * VMAX / 1.027, -10.0 * VMAX / 1.027, VMAX / 1.027)),
    ('scale', 0.5, math.inf, (0.0, VMAX / (L / 2), 0.0)),
    ('none', 0.5, 1e6, (0.5, TURN_RATE_CEILING, 1.0)),
    ('none', 0.5, -math.inf, (0.5, -TURN_RATE_CEILING, 1.0)),
    ('clip', 0.5, 10.0, (0.5, (VMAX - 0.5) / (L / 2), 1.0)),
    ('clip', 0.5, -10.0, (0.5, -(VMAX - 0.5) / (L / 2), 1.0)),
    ('clip', 0.5, 1.0, (0.5, 1.0, 1.0)),
]


@pytest.mark.parametrize('policy, v, omega, expected', SAT)
def test_saturate(policy, v, omega, expected):
    p = ControllerParams(saturation=policy, max_turn_rate=0.0, step_guard=0.0)
    got = Law(p.with_changes(linear_speed=v)).saturate(omega, 0.75, 0.01)
    assert got == pytest.approx(expected, rel=1e-12)
    if policy != 'none':
        assert max(abs(w) for w in wheel_speeds(got[0], got[1], L)) <= VMAX + 1e-12


@pytest.mark.parametrize('cap, guard', [(0.0, 0.0), (2.0, 0.0), (0.0, 0.3), (2.0, 0.3)])
def test_scale_keeps_curvature(cap, guard):
    p = ControllerParams(max_turn_rate=cap, step_guard=guard)
    v, w, factor = Law(p).saturate(30.0, 0.52, 0.01)
    assert w / v == pytest.approx(30.0 / 0.5) and 0.0 < factor < 1.0
    if cap:
        assert abs(w) <= cap * (1 + 1e-12)
    if guard:  # one period moves at most the guard's fraction of the gap to the barrier
        assert abs(v) * 0.01 <= guard * (0.52 - (0.5 + p.barrier_margin)) * (1 + 1e-12)


def test_hardware_wheel_limit_clips_each_wheel():
    v, w = wheel_limit(0.5, 10.0, L, VMAX)
    left, right = wheel_speeds(v, w, L)
    assert right == pytest.approx(VMAX) and left == pytest.approx(0.5 - 0.527)


def arc_step(x, y, th, v, w, dt):
    """Step the plant's arc from a heading angle, back to an angle."""
    x, y, c, s = plant.arc(x, y, math.cos(th), math.sin(th), v, w, dt)
    return x, y, plant.heading(c, s)


def _euler(x, y, th, v, w, dt, n=200_000):
    h = dt / n
    for _ in range(n):
        x += v * math.cos(th) * h
        y += v * math.sin(th) * h
        th += w * h
    return x, y, th


@pytest.mark.parametrize('v, w, dt', [(0.5, 0.667, 0.5), (0.5, -8.0, 0.1), (0.3, 0.0, 1.0),
                                      (0.5, 1e-9, 1.0), (-0.4, 2.0, 0.3)])
def test_arc_step_matches_fine_integration(v, w, dt):
    got = arc_step(1.3, 0.25, 0.4, v, w, dt)
    ref = _euler(1.3, 0.25, 0.4, v, w, dt)
    assert got[:2] == pytest.approx(ref[:2], abs=2e-6)
    assert got[2] == pytest.approx(math.remainder(ref[2], math.tau), abs=1e-9)


def test_arrays_take_the_same_arithmetic_as_floats():
    """One definition: a vector of arcs equals the arcs one by one, to the bit (but sin)."""
    w = np.array([0.667, -8.0, 0.0, 1e-9, 2.0, 40.0])
    v = np.array([0.5, 0.5, 0.3, 0.5, -0.4, 0.5])
    th = np.linspace(-3.0, 3.0, len(w))
    got = plant.arc(np.ones(6), np.zeros(6), np.cos(th), np.sin(th), v, w, 0.05, np)
    for k in range(len(w)):
        one = plant.arc(1.0, 0.0, math.cos(th[k]), math.sin(th[k]), float(v[k]), float(w[k]),
                        0.05)
        np.testing.assert_allclose([g[k] for g in got], one, rtol=1e-14, atol=1e-15)


def test_arc_step_is_continuous_as_omega_goes_to_zero():
    straight = arc_step(0.0, 0.0, 0.3, 0.5, 0.0, 2.0)
    for w in (1e-4, 1e-6, 1e-7, 1e-9, -1e-9):
        got = arc_step(0.0, 0.0, 0.3, 0.5, w, 2.0)
        assert np.allclose(got[:2], straight[:2], atol=abs(w) * 2.0)


def test_full_circle_returns_home():
    x, y, th = arc_step(1.0, 0.0, math.pi / 2, 0.5, 0.5, 2 * math.pi / 0.5)
    assert (x, y) == pytest.approx((1.0, 0.0), abs=1e-12)


@pytest.mark.parametrize('v, omega, expected', [
    (0.5, 0.0, 0.5), (-0.5, 2.0, 0.5 + 0.1054), (0.0, -10.0, 0.527), (0.3, 5.0, 0.3 + 0.2635)])
def test_peak_wheel_speed_is_the_faster_wheel(v, omega, expected):
    left, right = wheel_speeds(v, omega, 0.1054)
    assert peak_wheel_speed(v, omega, 0.1054) == pytest.approx(max(abs(left), abs(right)))
    assert peak_wheel_speed(v, omega, 0.1054) == pytest.approx(expected)


def test_the_wheel_limit_saturation_and_the_plant_agree_on_the_peak():
    """The law scales a command to the limit, the plant leaves it alone: one peak in both."""
    p = ControllerParams(max_turn_rate=0.0, step_guard=0.0)
    lin, ang, factor = Law(p).saturate(40.0, 0.75, 0.01)
    assert factor < 1.0
    assert peak_wheel_speed(lin, ang, p.wheel_base) == pytest.approx(p.max_wheel_speed)
    assert plant.executed(lin, ang, True, p.wheel_base, p.max_wheel_speed) == pytest.approx(
        (lin, ang), rel=1e-12)
