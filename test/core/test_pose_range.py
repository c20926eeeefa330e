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


def test_a_stamp_and_a_pose_convert_once_for_the_node_and_the_bags():
    """Read a header stamp as sec + nanosec * 1e-9: in the node, and in the bag replay too."""
    from types import SimpleNamespace as NS

    from circumnav_ros.bags.replay import seconds
    from circumnav_ros.core.pose_range import pose_sample
    from circumnav_ros.core.samples import stamp_seconds

    assert stamp_seconds(12, 345_000_000) == 12 + 345_000_000 * 1e-9
    assert seconds(12_345_000_000) == stamp_seconds(12, 345_000_000)
    msg = NS(header=NS(stamp=NS(sec=3, nanosec=500_000_000)),
             pose=NS(position=NS(x=1, y=-2.5, z=9.0)))
    assert pose_sample(msg) == PoseSample(3.5, 1.0, -2.5)
