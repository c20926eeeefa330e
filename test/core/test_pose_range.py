"""Range from MoCap poses against geometry."""
from __future__ import annotations

import math

import pytest

from circumnav_ros.core.pose_range import PoseSample, range_from_poses


@pytest.mark.parametrize('robot, target, age, expected', [
    (PoseSample(1.0, 3.0, 4.0), PoseSample(1.0, 0.0, 0.0), 0.5, (5.0, None)),
    (PoseSample(1.0, 1.0, 1.0), PoseSample(0.9, 1.0, 2.5), 0.5, (1.5, None)),
    (PoseSample(1.0, 1.0, 1.0), None, 0.5, (None, 'no_target')),
    (PoseSample(2.0, 1.0, 1.0), PoseSample(1.0, 0.0, 0.0), 0.5, (None, 'stale_target')),
    (PoseSample(2.0, 3.0, 4.0), PoseSample(0.0, 0.0, 0.0), 0.0, (5.0, None)),  # fixed
    (PoseSample(1.0, math.nan, 1.0), PoseSample(1.0, 0.0, 0.0), 0.5, (None, 'bad_pose')),
])
def test_range_from_poses(robot, target, age, expected):
    got = range_from_poses(robot, target, age)
    assert got[1] == expected[1]
    if expected[0] is not None:
        assert got[0] == pytest.approx(expected[0])
