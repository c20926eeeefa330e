"""Design functions Omega: values, properties P1/P2, integrals and their inverses."""
from __future__ import annotations

import math

import numpy as np
import pytest

from circumnav_ros.core.design_function import design_function

VALUES = [
    # name,      power, s,    Omega(s)
    ('linear', 1, 0.5, 0.5),
    ('linear', 1, -2.0, -2.0),
    ('power', 3, 2.0, 8.0),
    ('power', 5, -0.5, -0.03125),
    ('power', 1, 1.5, 1.5),
    ('tanh', 3, 1.0, math.tanh(1.0)),
    ('arctan', 3, 1.0, math.pi / 4),
    ('algebraic', 3, 1.0, 1.0 / math.sqrt(2.0)),
    ('algebraic', 3, -3.0, -3.0 / math.sqrt(10.0)),
]
NAMES = [('linear', 1), ('power', 3), ('power', 5), ('tanh', 1), ('arctan', 1),
         ('algebraic', 1)]


@pytest.mark.parametrize('name, power, s, expected', VALUES)
def test_values(name, power, s, expected):
    assert design_function(name, power).value(s) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize('name, power', NAMES)
def test_p1_odd_and_sign(name, power):
    fn = design_function(name, power)
    assert fn.value(0.0) == 0.0
    for s in (1e-6, 0.3, 2.0, 50.0):
        assert fn.value(s) > 0.0 and fn.value(-s) == pytest.approx(-fn.value(s))


@pytest.mark.parametrize('name, power', NAMES)
def test_integral_matches_quadrature_and_inverts(name, power):
    fn = design_function(name, power)
    for s in (0.1, 0.8, 2.5):
        grid = np.linspace(0.0, s, 20001)
        quad = np.trapezoid([fn.value(x) for x in grid], grid)
        assert fn.integral(s) == pytest.approx(quad, rel=1e-6)
        assert fn.integral(-s) == pytest.approx(fn.integral(s))
        assert fn.inverse_integral(fn.integral(s)) == pytest.approx(s, rel=1e-9)
    assert fn.inverse_integral(0.0) == 0.0


def test_power_overflow_is_infinite_not_an_exception():
    fn = design_function('power', 99)
    assert fn.value(1e10) == math.inf and fn.value(-1e10) == -math.inf


@pytest.mark.parametrize('name, power, message', [
    ('cubic', 3, 'design_function: must be one of'),
    ('power', 2, 'design_power: must be an odd integer'),
    ('power', -1, 'design_power: must be an odd integer'),
])
def test_unknown_or_invalid_is_a_clear_error(name, power, message):
    with pytest.raises(ValueError, match=message):
        design_function(name, power)
