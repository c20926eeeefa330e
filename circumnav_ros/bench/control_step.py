"""Cost of one control step of the core (``RangeController.update``), in microseconds."""
from __future__ import annotations

import math
import time

from circumnav_ros.bench import Row
from circumnav_ros.core.range_controller import RangeController
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.range_quality import RangeQuality


def _baseline(n: int) -> float:
    """Time the paper's omega formula alone, inline: the least a Python step can cost."""
    v, d, k1, k2, da, db, kappa = 0.5, 0.75, 3.0, 1.0, 0.25, 0.65, 4.0
    z = 0.0
    start = time.perf_counter()
    for k in range(n):
        r = 0.75 + 0.2 * math.sin(k * 1e-3)
        y = 0.5 * r * r
        z = math.exp(-kappa * 0.01) * z + (1.0 - math.exp(-kappa * 0.01)) * y / kappa
        e = r - d
        delta = db if e > 0.0 else da
        _ = v / d + v * k1 * (y - kappa * z) + v * k2 * (e / r) / (delta * delta - e * e)
    return (time.perf_counter() - start) / n * 1e6


def _controller(n: int) -> float:
    ctrl = RangeController(ControllerParams())
    start = time.perf_counter()
    for k in range(n):
        ctrl.update(k * 0.01, 0.75 + 0.2 * math.sin(k * 1e-3))
    return (time.perf_counter() - start) / n * 1e6


def _sensed(n: int) -> float:
    """Time the step with the outlier rule (a noise envelope) and the online estimators on."""
    ctrl = RangeController(ControllerParams(range_noise_std=0.01, max_delay=0.13,
                                            range_offset=0.01))
    quality = RangeQuality()
    start = time.perf_counter()
    for k in range(n):
        t = k * 0.01
        r = 0.76 + 0.2 * math.sin(k * 1e-3)
        out = ctrl.update(t, r)
        quality.add(t - 0.02, r, t, True, getattr(out, 'reason', None) == 'outlier')
    return (time.perf_counter() - start) / n * 1e6


def rows(quick: bool) -> list[Row]:
    """Median of 5 alternating runs of each."""
    n = 20_000 if quick else 200_000
    base, ctrl, sensed = [], [], []
    for _ in range(5):
        base.append(_baseline(n))
        ctrl.append(_controller(n))
        sensed.append(_sensed(n))
    b, c, s = sorted(base)[2], sorted(ctrl)[2], sorted(sensed)[2]
    return [Row('core control step (RangeController.update)', c, 'us/step', b,
                'inline paper omega + z update, no checks', '<= 5 us/step', c <= 5.0),
            Row('the same with the outlier rule and the online estimators (RangeQuality)',
                s, 'us/step', c, 'the control step alone', '<= 6 us/step', s <= 6.0)]
