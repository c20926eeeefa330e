"""``make bench`` modules run (quick) and report a figure beside a baseline of the same run."""
from __future__ import annotations

import math

import numpy as np

from circumnav_ros.bench import control_step


def test_the_control_step_row_sets_the_controller_beside_its_inline_baseline():
    row, sensed = control_step.rows(quick=True)
    assert row.unit == 'us/step' and row.goal == '<= 5 us/step'
    assert math.isfinite(row.value) and math.isfinite(row.baseline)
    assert row.value > row.baseline > 0.0  # the checks cost something: a real measurement
    assert row.met == (row.value <= 5.0)
    # the outlier rule and the estimators, beside the step alone of the same run
    assert sensed.unit == 'us/step' and sensed.goal == '<= 6 us/step'
    assert sensed.baseline == row.value and math.isfinite(sensed.value) and sensed.value > 0
    assert sensed.met == (sensed.value <= 6.0)


def test_the_batch_bench_picks_its_solve_ivp_starts_from_any_starts():
    """The subset of starts the batch bench hands to solve_ivp (a field may be None)."""
    from circumnav_ros.bench.batch_throughput import subset
    from circumnav_ros.sim.batch import grid_starts

    starts = grid_starts(0.52, 1.38, 4, 5)
    pick = np.array([0, 7, 19])
    sub = subset(starts, pick)
    np.testing.assert_array_equal(sub.x, starts.x[pick])
    assert sub.target_heading is None
    headed = starts._replace(target_heading=np.arange(20.0))
    np.testing.assert_array_equal(subset(headed, pick).target_heading, pick.astype(float))
