"""The ring's gaps from ranges (law of cosines) and the spacing speed factor (core.ring)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.ring import gap, Spacing, spacing_factor


@pytest.mark.parametrize('a, b, r_a, r_b', [(0.0, 2.0944, 0.75, 0.75), (0.3, 1.2, 0.6, 1.1),
                                            (1.0, 1.0 + math.pi - 1e-6, 0.8, 0.7),
                                            (2.0, 2.0, 0.9, 0.5)])
def test_the_gap_is_the_angle_at_the_target(a, b, r_a, r_b):
    """Two robots at polar angles a, b around a target at (0.3, -0.2): their gap |a - b|."""
    tx, ty = 0.3, -0.2
    pa = np.array([tx + r_a * math.cos(a), ty + r_a * math.sin(a)])
    pb = np.array([tx + r_b * math.cos(b), ty + r_b * math.sin(b)])
    d = float(np.hypot(*(pa - pb)))
    assert gap(r_a, r_b, d) == pytest.approx(abs(b - a), abs=1e-6)
    assert gap(np.array([r_a]), np.array([r_b]), np.array([d]), np)[0] == \
        pytest.approx(gap(r_a, r_b, d), abs=1e-15)


def test_a_gap_beyond_half_a_turn_reads_as_its_complement():
    d = 2.0 * 0.75 * math.sin(0.5 * 4.0)  # chord of a 4 rad gap on the circle
    assert gap(0.75, 0.75, d) == pytest.approx(2.0 * math.pi - 4.0, abs=1e-12)


def test_inconsistent_ranges_give_a_collinear_gap_not_nan():
    assert gap(0.75, 0.75, 1.6) == pytest.approx(math.pi)   # d > r_i + r_j: pi
    assert gap(0.75, 0.70, 0.0) == pytest.approx(0.0)       # d < |r_i - r_j|: 0
    assert math.isfinite(gap(0.75, 0.75, 0.0))


def test_the_spacing_factor_moves_the_crowded_robot_and_is_bounded():
    assert spacing_factor(2.0944, 2.0944, 0.5, 0.5, 1.5) == 1.0  # even: v
    assert spacing_factor(2.5, 1.5, 0.2, 0.5, 1.5) == pytest.approx(1.2)  # room ahead: faster
    assert spacing_factor(1.5, 2.5, 0.2, 0.5, 1.5) == pytest.approx(0.8)
    assert spacing_factor(3.0, 0.1, 1.0, 0.5, 1.5) == 1.5
    assert spacing_factor(0.1, 3.0, 1.0, 0.5, 1.5) == 0.5
    arr = spacing_factor(np.array([3.0, 0.1]), np.array([0.1, 3.0]), 1.0, 0.5, 1.5, np)
    np.testing.assert_array_equal(arr, [1.5, 0.5])


def test_speed_spacing_equalises_the_gaps_of_a_ring():
    """Three robots on the circle at v_i = v factor_i: the gaps converge to 2 pi / 3."""
    angles = np.array([0.0, 0.5, 1.4])  # counter-clockwise order 0 -> 1 -> 2 -> 0
    v, d, dt = 0.5, 0.75, 0.01
    for _ in range(6000):  # 60 s
        ahead = (np.roll(angles, -1) - angles) % (2 * math.pi)
        behind = (angles - np.roll(angles, 1)) % (2 * math.pi)
        angles = angles + v / d * spacing_factor(ahead, behind, 0.5, 0.5, 1.5, np) * dt
    gaps = (np.roll(angles, -1) - angles) % (2 * math.pi)
    np.testing.assert_allclose(gaps, 2 * math.pi / 3, atol=1e-3)


def test_a_neighbour_target_range_of_zero_is_no_gap_and_no_crash():
    """The law of cosines divides by both target ranges: 0 is no triangle, the robot alone."""
    p = ControllerParams()
    spacing = Spacing(p)
    for side, r_j in (('ahead', 0.0), ('behind', 0.75)):
        spacing.neighbour_range(side, 1.0, r_j)
        spacing.inter_range(side, 1.0, 0.3)
    ahead, behind = spacing.gaps(0.75, 1.0)
    assert math.isnan(ahead) and behind == pytest.approx(gap(0.75, 0.75, 0.3))
    assert spacing.factor(0.75, 1.0) == 1.0
