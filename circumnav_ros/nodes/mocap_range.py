"""
``mocap_range`` node: range from motion-capture poses (robot and target, or a fixed target).

Each robot pose gives one sensor_msgs/Range stamped with the robot pose's stamp, computed by
``core.pose_range.range_from_poses``; a missing or stale target or a bad pose gives no output, a
count in the diagnostics and a throttled log line. ``markers`` (``ros.markers``) draws
r_i, d and r_o about the target in its poses' frame, again when the target moves (a fixed
target: in the robot poses' frame, once).
"""
from __future__ import annotations

from collections import Counter
from typing import Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Range

from circumnav_ros.ros import parameters as ros_params
from circumnav_ros.core.pose_range import pose_sample, PoseSample, range_from_poses
from circumnav_ros.ros.diagnostics import status_array
from circumnav_ros.config.options import AnnulusOptions, MocapRangeOptions
from circumnav_ros.ros.executor import run
from circumnav_ros.ros.markers import AnnulusMarkers

REASONS = ('no_target', 'stale_target', 'bad_pose')


class MocapRange(Node):
    """Range between a robot and a target from their MoCap poses."""

    NAME = 'mocap_range'

    def __init__(self, **kwargs) -> None:
        super().__init__(self.NAME, **kwargs)
        options = ros_params.declare(self, MocapRangeOptions, read_only=True)
        self.markers = AnnulusMarkers(
            self, ros_params.declare(self, AnnulusOptions, read_only=True).radii)
        self.max_target_age = options.max_target_age
        self.target: PoseSample | None = None
        self.fixed = options.fixed_target
        if options.fixed_target:
            self.target = PoseSample(0.0, options.target_x, options.target_y)
            self.max_target_age = 0.0
        self.template = Range(radiation_type=Range.INFRARED, field_of_view=0.0,
                              min_range=options.min_range, max_range=options.max_range)
        self.template.header.frame_id = options.frame_id
        self.published = 0
        self.dropped: Counter[str] = Counter({reason: 0 for reason in REASONS})
        self.range_pub = self.create_publisher(Range, 'range', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        if not options.fixed_target:  # first: a target pose that came with a robot pose is
            # taken before it (the executor serves ready subscriptions in creation order)
            self.create_subscription(PoseStamped, 'target_pose', self.on_target_pose, 10)
        self.create_subscription(PoseStamped, 'robot_pose', self.on_robot_pose, 10)
        self.create_timer(1.0, self.publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def on_target_pose(self, msg: PoseStamped) -> None:
        """Keep the latest target pose; draw the annulus about it."""
        self.target = pose_sample(msg)
        self.markers.update(msg.header.stamp, msg.header.frame_id, self.target.x,
                            self.target.y)

    def on_robot_pose(self, msg: PoseStamped) -> None:
        """Publish the range for this robot pose, or count why not."""
        r, reason = range_from_poses(pose_sample(msg), self.target, self.max_target_age)
        if r is None:
            self.dropped[reason or 'bad_pose'] += 1
            self.get_logger().warn(f'no range: {reason}', throttle_duration_sec=1.0)
            return
        if self.fixed and self.markers.sent is None:
            self.markers.update(msg.header.stamp, msg.header.frame_id, self.target.x,
                                self.target.y)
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
