"""
``mocap_range`` node: range from motion-capture poses (robot and target, or a fixed target).

Each robot pose gives one sensor_msgs/Range stamped with the robot pose's stamp, computed by
``core.mocap.range_from_poses``; a missing or stale target or a bad pose gives no output, a
count in the diagnostics and a throttled log line.
"""
from __future__ import annotations

from collections import Counter
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import Range

from circumnav_ros import ros_params
from circumnav_ros.core.mocap import PoseSample, range_from_poses
from circumnav_ros.diagnostics import status_array
from circumnav_ros.spin import run

REASONS = ('no_target', 'stale_target', 'bad_pose')
NODE_SPECS: dict[str, dict[str, Any]] = {
    'fixed_target': {'default': False, 'type': bool,
                     'description': 'use target_x, target_y instead of target_pose'},
    'target_x': {'default': 0.0, 'type': float, 'unit': 'm', 'low': -1e3, 'high': 1e3,
                 'description': 'fixed target x (fixed_target)'},
    'target_y': {'default': 0.0, 'type': float, 'unit': 'm', 'low': -1e3, 'high': 1e3,
                 'description': 'fixed target y (fixed_target)'},
    'max_target_age': {'default': 0.5, 'type': float, 'unit': 's', 'low': 0.0, 'high': 3600.0,
                       'description': 'no range when the target pose is older than this '
                                      'relative to the robot pose (0: no check)'},
    'frame_id': {'default': 'base_link', 'type': str,
                 'description': 'frame_id of the range messages'},
    'min_range': {'default': 0.0, 'type': float, 'unit': 'm', 'low': 0.0, 'high': 1e3,
                  'description': 'Range.min_range (0 with max_range 0: not filled)'},
    'max_range': {'default': 0.0, 'type': float, 'unit': 'm', 'low': 0.0, 'high': 1e3,
                  'description': 'Range.max_range (0 with min_range 0: not filled)'},
}


def pose_sample(msg: PoseStamped) -> PoseSample:
    """Convert a PoseStamped to a planar ``PoseSample`` (stamp in s)."""
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    return PoseSample(stamp, msg.pose.position.x, msg.pose.position.y)


class MocapRange(Node):
    """Range between a robot and a target from their MoCap poses."""

    def __init__(self, **kwargs) -> None:
        super().__init__('mocap_range', **kwargs)
        values = ros_params.declare(self, NODE_SPECS, read_only=NODE_SPECS)
        self.max_target_age = float(values['max_target_age'])
        self.target: PoseSample | None = None
        if values['fixed_target']:
            self.target = PoseSample(0.0, float(values['target_x']), float(values['target_y']))
            self.max_target_age = 0.0
        self.template = Range(radiation_type=Range.INFRARED, field_of_view=0.0,
                              min_range=float(values['min_range']),
                              max_range=float(values['max_range']))
        self.template.header.frame_id = str(values['frame_id'])
        self.published = 0
        self.dropped: Counter[str] = Counter({reason: 0 for reason in REASONS})
        self.range_pub = self.create_publisher(Range, 'range', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(PoseStamped, 'robot_pose', self.on_robot_pose, 10)
        if not values['fixed_target']:
            self.create_subscription(PoseStamped, 'target_pose', self.on_target_pose, 10)
        self.create_timer(1.0, self.publish_diagnostics)

    def on_target_pose(self, msg: PoseStamped) -> None:
        """Keep the latest target pose."""
        self.target = pose_sample(msg)

    def on_robot_pose(self, msg: PoseStamped) -> None:
        """Publish the range for this robot pose, or count why not."""
        r, reason = range_from_poses(pose_sample(msg), self.target, self.max_target_age)
        if r is None:
            self.dropped[reason or 'bad_pose'] += 1
            self.get_logger().warn(f'no range: {reason}', throttle_duration_sec=1.0)
            return
        out = self.template
        out.header.stamp = msg.header.stamp
        out.range = r
        self.range_pub.publish(out)
        self.published += 1

    def publish_diagnostics(self) -> None:
        """Publish the output and drop counts (WARN while the last pose gave no range)."""
        dropped = sum(self.dropped.values())
        level = DiagnosticStatus.OK if self.target is not None else DiagnosticStatus.WARN
        values = {'published': self.published}
        values.update({f'dropped_{k}': v for k, v in self.dropped.items()})
        message = 'ok' if self.target is not None else 'no target pose'
        if dropped and level == DiagnosticStatus.OK:
            message = f'{dropped} robot poses without a range'
        self.diag_pub.publish(status_array(self, 'range from poses', level, message, values))


def main(args: Sequence[str] | None = None) -> int:
    """Run the MoCap range node."""
    return run(MocapRange, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
