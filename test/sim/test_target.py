"""The target's motion model (sim.target): each kind against its closed form."""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from circumnav_ros.sim import target
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.sim.streams import target_stream

DT = 0.01


def test_a_static_target_stays_where_it_is():
    m = target.motion(Scenario(target_x=0.3, target_y=-0.2))
    xs, ys = target.path(m, 500, DT)
    assert np.all(xs == 0.3) and np.all(ys == -0.2)


def test_a_constant_target_moves_on_a_line_at_its_velocity():
    m = target.motion(Scenario(target_motion='constant', target_x=1.0, target_vx=0.06,
                               target_vy=-0.08))
    n = 12001  # 120 s
    xs, ys = target.path(m, n, DT)
    t = np.arange(n) * DT
    np.testing.assert_allclose(xs, 1.0 + 0.06 * t, atol=1e-9)
    np.testing.assert_allclose(ys, -0.08 * t, atol=1e-9)


def test_a_circling_target_keeps_its_radius_and_closes_the_circle():
    s = Scenario(target_motion='circle', target_x=0.2, target_y=0.1,
                 target_orbit_radius=0.5, target_speed=0.1)
    assert s.target_start == pytest.approx((0.7, 0.1))
    m = target.motion(s)
    period = 2.0 * math.pi * 0.5 / 0.1
    n = int(round(period / DT)) + 1
    xs, ys = target.path(m, n, DT)
    np.testing.assert_allclose(np.hypot(xs - 0.2, ys - 0.1), 0.5, atol=1e-9)
    assert ys[n // 4] > 0.59  # counter-clockwise: a quarter period later at the top
    assert (xs[-1], ys[-1]) == pytest.approx((0.7, 0.1), abs=0.1 * DT)  # within a step


def test_a_random_target_never_exceeds_its_speed_and_depends_on_the_seed():
    s = Scenario(target_motion='random', target_speed=0.1, seed=3)
    m = target.motion(s)
    n = 6001
    paths = [target.path(m, n, DT, target_stream(seed).standard_normal(n))
             for seed in (3, 3, 4)]
    steps = np.hypot(np.diff(paths[0][0]), np.diff(paths[0][1]))
    assert steps.max() <= 0.1 * DT * (1 + 1e-12)
    assert steps.min() > 0.1 * DT * 0.99  # a chord of a short arc: at its speed
    np.testing.assert_array_equal(paths[0][0], paths[1][0])
    assert not np.array_equal(paths[0][0], paths[2][0])
    headings = np.arctan2(np.diff(paths[0][1]), np.diff(paths[0][0]))
    assert np.ptp(np.unwrap(headings)) > 1.0  # it does wander


def test_the_target_parameters_are_checked():
    with pytest.raises(ValueError, match='target_motion'):
        Scenario(target_motion='teleport')
    with pytest.raises(ValueError, match='target_speed'):
        Scenario(target_motion='circle', target_speed=-0.1)
    with pytest.raises(ValueError, match='target_orbit_radius'):
        replace(Scenario(), target_orbit_radius=0.0)
