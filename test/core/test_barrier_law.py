"""Barrier (eq. eta, Vr), the turn-rate laws (control_1, control_2a) and the ZOH z update."""
from __future__ import annotations

import math

import pytest

import numpy as np

from circumnav_ros.core.barrier import barriers, eta, inside, potential
from circumnav_ros.core.law import beta, Law, output, z_hold
from circumnav_ros.core.params import ControllerParams

PAPER = Law(ControllerParams(k1=14.0, k2=0.5, kappa=7.0, barrier_margin=0.0))

DA, DB = 0.25, 0.65  # paper: d = 0.75, r_i = 0.5, r_o = 1.4


def test_barriers_of_the_paper():
    assert barriers(0.75, 0.5, 1.4) == pytest.approx((0.25, 0.65))
    assert barriers(0.75, 0.5, 1.4, margin=0.01) == pytest.approx((0.24, 0.64))


@pytest.mark.parametrize('e_r, expected', [
    (0.0, 1.0 / DA ** 2),            # e_r exactly 0 takes the inner branch (sigma = 0)
    (1e-12, 1.0 / DB ** 2),
    (-0.1, 1.0 / (DA ** 2 - 0.01)),
    (0.3, 1.0 / (DB ** 2 - 0.09)),
    (-DA, math.inf),                 # at the barriers
    (DB, math.inf),
    (-0.3, math.inf),                # beyond them
    (0.7, math.inf),
])
def test_eta(e_r, expected):
    assert eta(e_r, DA, DB) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize('e_r, expected', [
    (0.0, 0.0),
    (-0.1, 0.5 * math.log(DA ** 2 / (DA ** 2 - 0.01))),
    (0.3, 0.5 * math.log(DB ** 2 / (DB ** 2 - 0.09))),
    (-DA, math.inf),
    (DB, math.inf),
])
def test_potential(e_r, expected):
    assert potential(e_r, DA, DB) == pytest.approx(expected, rel=1e-12)


def test_inside_is_open():
    assert inside(0.75, 0.5, 1.4)
    assert not inside(0.5, 0.5, 1.4) and not inside(1.4, 0.5, 1.4)


LAW = [
    # r,    s,    expected omega (v = 0.5, d = 0.75, k1 = 14, k2 = 0.5, Omega = s)
    (0.75, 0.0, 0.5 / 0.75),
    (0.75, 0.1, 0.5 / 0.75 + 0.5 * 14 * 0.1),
    (1.0, 0.0, 0.5 / 0.75 + 0.5 * 0.5 * (0.25 / 1.0) / (DB ** 2 - 0.0625)),
    (0.6, -0.2, 0.5 / 0.75 - 0.5 * 14 * 0.2 + 0.5 * 0.5 * (-0.15 / 0.6) / (DA ** 2 - 0.0225)),
]


@pytest.mark.parametrize('r, s, expected', LAW)
def test_turn_rate(r, s, expected):
    assert PAPER.turn_rate(r, s) == pytest.approx(expected, rel=1e-12)
    arrays = PAPER.turn_rate(np.array([r, r]), np.array([s, s]), np)
    np.testing.assert_allclose(arrays, PAPER.turn_rate(r, s), rtol=1e-15)


@pytest.mark.parametrize('r, sign', [(1.4, 1.0), (1.5, 1.0), (0.5, -1.0), (0.45, -1.0)])
def test_turn_rate_at_and_beyond_a_barrier_is_finite_and_pushes_back(r, sign):
    """The barrier gain is infinite there; the law clamps e_r at (1 - 1e-6) of the width."""
    w = PAPER.turn_rate(r, 0.0)
    assert math.isfinite(w) and math.copysign(1.0, w - 0.5 / 0.75) == sign
    assert abs(w) > 1e4


def test_output_and_beta():
    assert output(2.0) == 2.0
    assert beta(0.1, output(1.0), 7.0) == pytest.approx(-0.7 + 0.5)


@pytest.mark.parametrize('z, y, kappa, dt', [
    (0.0, 0.8, 7.0, 1e-3),
    (1.0, 0.2, 4.0, 0.01),
    (-3.0, 0.5, 0.1, 2.5),
    (0.2, 0.3, 7.0, 1e-12),   # tiny dt: z barely moves, no cancellation
])
def test_z_hold_is_the_exact_zoh_solution(z, y, kappa, dt):
    # closed form of z' = -kappa z + y with y constant
    exact = y / kappa + (z - y / kappa) * math.exp(-kappa * dt)
    assert z_hold(z, y, kappa, dt) == pytest.approx(exact, rel=1e-13, abs=1e-15)


def test_z_hold_composes():
    one = z_hold(0.0, 0.8, 7.0, 0.02)
    two = z_hold(z_hold(0.0, 0.8, 7.0, 0.01), 0.8, 7.0, 0.01)
    assert one == pytest.approx(two, rel=1e-14)


def test_z_hold_large_dt_reaches_steady_state():
    assert z_hold(5.0, 0.8, 7.0, 1e3) == pytest.approx(0.8 / 7.0, rel=1e-15)


def test_eta_and_inside_take_arrays_with_the_floats_answers():
    e_r = np.array([0.0, 1e-12, -0.1, 0.3, -DA, DB, -0.3, 0.7])
    with np.errstate(divide='ignore'):
        got = eta(e_r, DA, DB, np)
    np.testing.assert_array_equal(got, [eta(float(e), DA, DB) for e in e_r])
    r = np.array([0.5, 0.50001, 0.75, 1.39999, 1.4, math.nan])
    np.testing.assert_array_equal(inside(r, 0.5, 1.4), [False, True, True, True, False, False])


def test_the_law_and_the_parameters_take_the_barrier_from_core_barrier():
    """
    Take delta_a, delta_b from eq. (barriers) with the law's margin, and eta from eq. (eta).

    The turn's barrier term is v k2 ((r - d)/r) eta(r - d) of those widths.
    """
    p = ControllerParams(k1=14.0, k2=0.5, kappa=7.0, barrier_margin=0.02)
    assert (p.delta_a, p.delta_b) == barriers(0.75, 0.5, 1.4, 0.02)
    law = Law(p)
    for r in (0.55, 0.75, 1.2):
        e = r - p.desired_radius
        expected = 0.5 / 0.75 + 0.5 * 0.5 * (e / r) * eta(e, p.delta_a, p.delta_b)
        assert law.turn_rate(r, 0.0) == pytest.approx(expected, rel=1e-14)
