"""core.annulus: the circles r_i, d, r_o the markers draw."""
from __future__ import annotations

import math

import pytest

from circumnav_ros.core.annulus import annulus, circle, POINTS


def test_a_circle_is_closed_and_every_point_lies_on_it():
    points = circle(1.0, -2.0, 0.75)
    assert len(points) == POINTS + 1 and points[0] == points[-1]
    for x, y in points:
        assert math.hypot(x - 1.0, y + 2.0) == pytest.approx(0.75, abs=1e-12)
    # the polygon's vertices go once round, evenly: its perimeter is the circle's within 0.1 %
    perimeter = sum(math.dist(a, b) for a, b in zip(points, points[1:]))
    assert perimeter == pytest.approx(2 * math.pi * 0.75, rel=1e-3)


def test_the_annulus_is_r_i_d_r_o_about_the_target():
    circles = annulus(0.3, 0.4, 0.5, 0.75, 1.4, points=8)
    assert [math.hypot(c[2][0] - 0.3, c[2][1] - 0.4) for c in circles] == pytest.approx(
        [0.5, 0.75, 1.4])
    assert all(len(c) == 9 for c in circles)
