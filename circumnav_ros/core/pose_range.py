"""Range from motion-capture poses: shared by ``mocap_range`` and ``circumnav mocap-range``."""
from __future__ import annotations

import math
from typing import Any, NamedTuple

from circumnav_ros.core.samples import stamp_seconds


FLOAT32_MAX = 3.4028234663852886e38  # sensor_msgs/Range carries the range as float32


class PoseSample(NamedTuple):
    """A planar position (m) with its stamp (s)."""

    stamp: float
    x: float
    y: float


def pose_sample(msg: Any) -> PoseSample:
    """Return the planar position of a geometry_msgs/PoseStamped, stamped with its header (s)."""
    p = msg.pose.position
    return PoseSample(stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec),
                      float(p.x), float(p.y))


def planar_range(robot: PoseSample, target: PoseSample) -> float:
    """Return the horizontal distance between robot and target (m), as the paper's r."""
    return math.hypot(robot.x - target.x, robot.y - target.y)


def range_from_poses(robot: PoseSample, target: PoseSample | None,
                     max_target_age: float) -> tuple[float | None, str | None]:
    """
    Return (range, None) or (None, reason) for one robot pose.

    Reasons: ``no_target`` (no target pose yet), ``stale_target`` (the target pose is older
    than ``max_target_age`` s relative to the robot pose; 0 or less disables the check, as
    for a fixed target), ``bad_pose`` (a non-finite coordinate or stamp, or a distance that
    a float32 Range cannot carry).
    """
    if target is None:
        return None, 'no_target'
    if not all(math.isfinite(v) for v in (*robot, *target)):
        return None, 'bad_pose'
    if max_target_age > 0.0 and abs(robot.stamp - target.stamp) > max_target_age:
        return None, 'stale_target'
    r = planar_range(robot, target)
    if not r <= FLOAT32_MAX:
        return None, 'bad_pose'  # finite poses whose distance is inf as Range's float32
    return r, None
