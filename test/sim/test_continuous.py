"""The continuous-time model against the sampled loop at 1 kHz: the same design, every option."""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from circumnav_ros.sim.closed_loop import Scenario, simulate
from circumnav_ros.sim.continuous import integrate, model
from circumnav_ros.core.params import ControllerParams, PAPER_DESIGN

PAPER_GAINS = dict(k1=14.0, k2=0.5, kappa=7.0)
PAPER_LAW = dict(PAPER_GAINS, **PAPER_DESIGN)
START = dict(initial_x=1.3, initial_y=0.25, initial_yaw=math.radians(25.0))


def _ranges(params, scenario):
    rows = integrate(model(params, scenario), scenario.duration, 1e-3)
    cont = np.hypot(rows[:, 1] - scenario.target_x, rows[:, 2] - scenario.target_y)
    return cont, simulate(params, scenario).range


@pytest.mark.parametrize('changes, start', [
    (PAPER_LAW, dict(START, limit_wheels=False)),  # the paper's law as written
    ({}, dict(initial_x=0.52, initial_y=0.0, initial_yaw=math.radians(255.0))),
    ({}, dict(initial_x=1.38, initial_y=0.0, initial_yaw=math.radians(270.0))),
    (dict(z_clock='arc_length'), START),
    (dict(z_clock='time', damping_boost_filter=0.0), START),
    (dict(design_function='tanh', saturation='clip', linear_speed=0.3), START),
    # the ODE's r rdot is at the nominal speed, the sampled robot's at the speed in force:
    # the same while no limit slows the robot
    (dict(law='range_rate', saturation='none'), dict(START, limit_wheels=False)),
    (dict(z_init='value', initial_z=0.1, max_turn_rate=0.0), START),
])
def test_the_continuous_model_honours_every_option(changes, start):
    """The extremes of the range, continuous against sampled at 1 kHz, within 3 mm."""
    p = ControllerParams(**changes)
    sc = Scenario(range_rate_hz=1000.0, duration=20.0, **start)
    cont, sampled = _ranges(p, sc)
    assert abs(cont.min() - sampled.min()) < 3e-3
    assert abs(cont.max() - sampled.max()) < 3e-3


def test_the_default_design_in_continuous_time_matches_the_sampled_loop():
    """Paper gains, 60 s: the final range to 1e-4 m and the smallest to 5e-4 m."""
    p = ControllerParams(**PAPER_GAINS)
    sc = Scenario(range_rate_hz=1000.0, duration=60.0, **START)
    cont, sampled = _ranges(p, sc)
    assert abs(cont[-1] - sampled[-1]) < 1e-4 and abs(cont[-1] - p.desired_radius) < 1e-4
    assert abs(cont.min() - sampled.min()) < 5e-4


def test_the_paper_reference_minimum_in_continuous_time():
    """The reference values (docs/design.md section 0): min r 0.5251 m, r(60 s) 0.75000."""
    p = ControllerParams(**PAPER_LAW)
    sc = Scenario(duration=60.0, limit_wheels=False, **START)
    rows = integrate(model(p, sc), 60.0, 1e-3)
    r = np.hypot(rows[:, 1], rows[:, 2])
    assert r.min() == pytest.approx(0.5251, abs=1e-4)
    assert r[-1] == pytest.approx(0.75, abs=1e-5)


def test_an_offset_target_and_the_wheel_limit_change_nothing_but_the_frame():
    p = ControllerParams()
    sc = Scenario(duration=10.0, **START)
    moved = replace(sc, initial_x=sc.initial_x + 2.0, target_x=2.0, initial_y=sc.initial_y - 1,
                    target_y=-1.0)
    a = integrate(model(p, sc), 10.0, 1e-3)
    b = integrate(model(p, moved), 10.0, 1e-3)
    np.testing.assert_allclose(np.hypot(b[:, 1] - 2.0, b[:, 2] + 1.0), np.hypot(a[:, 1], a[:, 2]),
                               atol=1e-9)
