"""Differential drive, saturation policies and the exact unicycle step."""
from __future__ import annotations

import math

import numpy as np
import pytest

from circumnav_ros.core.kinematics import (arc_step, body_speeds, saturate, wheel_limit,
                                           wheel_speeds)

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
    ('clip', 0.5, 10.0, (0.5, (VMAX - 0.5) / (L / 2), 1.0)),
    ('clip', 0.5, -10.0, (0.5, -(VMAX - 0.5) / (L / 2), 1.0)),
    ('clip', 0.5, 1.0, (0.5, 1.0, 1.0)),
]


@pytest.mark.parametrize('policy, v, omega, expected', SAT)
def test_saturate(policy, v, omega, expected):
    got = saturate(v, omega, L, VMAX, policy)
    assert got == pytest.approx(expected, rel=1e-12)
    if policy != 'none':
        assert max(abs(w) for w in wheel_speeds(got[0], got[1], L)) <= VMAX + 1e-12


def test_scale_keeps_curvature():
    v, w, _ = saturate(0.5, 30.0, L, VMAX, 'scale')
    assert w / v == pytest.approx(30.0 / 0.5)


def test_unknown_policy():
    with pytest.raises(ValueError, match='saturation: must be one of'):
        saturate(0.5, 1.0, L, VMAX, 'soft')


def test_hardware_wheel_limit_clips_each_wheel():
    v, w = wheel_limit(0.5, 10.0, L, VMAX)
    left, right = wheel_speeds(v, w, L)
    assert right == pytest.approx(VMAX) and left == pytest.approx(0.5 - 0.527)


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


def test_arc_step_is_continuous_as_omega_goes_to_zero():
    straight = arc_step(0.0, 0.0, 0.3, 0.5, 0.0, 2.0)
    for w in (1e-4, 1e-6, 1e-7, 1e-9, -1e-9):
        got = arc_step(0.0, 0.0, 0.3, 0.5, w, 2.0)
        assert np.allclose(got[:2], straight[:2], atol=abs(w) * 2.0)


def test_full_circle_returns_home():
    x, y, th = arc_step(1.0, 0.0, math.pi / 2, 0.5, 0.5, 2 * math.pi / 0.5)
    assert (x, y) == pytest.approx((1.0, 0.0), abs=1e-12)
