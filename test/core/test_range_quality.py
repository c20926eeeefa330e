"""Online estimates of the range input (``core.range_quality``) and their warnings."""
from __future__ import annotations

import math

import numpy as np
import pytest

from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.range_controller import Command
from circumnav_ros.core.range_quality import RangeQuality
from circumnav_ros.core.supervisor import Supervisor


def fed(sigma: float, rate: float = 100.0, age: float = 0.0, outliers: float = 0.0,
        n: int = 1200, seed: int = 0) -> RangeQuality:
    """Feed a robot circling at 0.75 m (the range drifting slowly) with noisy ranges."""
    rng = np.random.default_rng(seed)
    q = RangeQuality()
    for k in range(n):
        stamp = k / rate
        r = 0.75 + 0.05 * math.sin(0.5 * stamp) + sigma * rng.standard_normal()
        gated = rng.random() < outliers
        q.add(stamp, r, stamp + age, valid=True, outlier=gated)
    return q


@pytest.mark.parametrize('sigma, rate', [(0.001, 100.0), (0.01, 100.0), (0.05, 10.0)])
def test_the_noise_estimate_finds_the_sigma(sigma, rate):
    assert fed(sigma, rate).noise() == pytest.approx(sigma, rel=0.15)


def test_age_rate_and_outliers_are_measured_over_the_last_second():
    q = fed(0.001, rate=50.0, age=0.07, outliers=0.1)
    now = 1199 / 50.0 + 0.07
    values = q.values(now)
    assert values['range_age'] == pytest.approx(0.07)
    assert values['range_rate_hz'] == pytest.approx(50.0, abs=1.0)
    assert values['outlier_fraction'] == pytest.approx(0.1, abs=0.07)  # of the last 200


@pytest.mark.parametrize('rate', [10.0, 77.0, 100.0])
def test_the_rate_counts_a_window_of_ranges_once(rate):
    """(now - 1 s, now]: a range exactly a window old is not counted twice with the newest."""
    q = RangeQuality()
    for k in range(int(3 * rate) + 1):
        t = k / rate
        q.add(t, 1.0, t, True, False)
    assert q.rate(3.0) == pytest.approx(rate, abs=1.0) and q.rate(3.0) <= rate


def test_warnings_name_the_estimate_and_the_envelope_it_leaves():
    noisy = fed(0.03, age=0.15)
    warned = noisy.warnings(range_noise_std=0.01, max_delay=0.1)
    assert warned[0].startswith('range noise about 0.03') and 'range_noise_std 0.010 m' in \
        warned[0]
    assert warned[1].startswith('range age about 0.150 s exceeds max_delay 0.100 s')
    assert fed(0.01, age=0.1).warnings(range_noise_std=0.01, max_delay=0.1) == []
    assert 'without range_noise_std' in fed(0.01).warnings(0.0, 0.0)[0]
    assert fed(0.001, age=0.01).warnings(0.0, 0.0) == []  # MoCap-grade: what the design holds
    assert 'outliers: ' in fed(0.001, outliers=0.3).warnings(0.0, 0.0)[0]


def test_the_supervisor_reports_the_estimates_and_warns_once_a_second():
    s = Supervisor(ControllerParams(range_noise_std=0.01, max_delay=0.05))
    s.start(0.0, 0.0)
    rng = np.random.default_rng(3)
    for k in range(300):
        t = 0.01 * k
        r = 0.75 + 0.04 * rng.standard_normal()  # 4 cm: beyond the envelope
        s.on_range(t, r, 0.0, 0.0, '', t + 0.02, t + 0.02)
        if k % 10 == 0:
            s.tick(t + 0.02, t + 0.02)
    values = s.values()
    assert values['range_noise_estimate'] == pytest.approx(0.04, rel=0.2)
    assert values['range_age'] == pytest.approx(0.02)
    assert values['rejected_outlier'] > 0 and values['outlier_fraction'] > 0.0
    assert any(w.startswith('range noise about') for w in s.warnings())
    assert isinstance(s.last, Command)
