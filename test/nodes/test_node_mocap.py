"""mocap_range node against geometry: range of the poses, stale and missing target."""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import pytest
from rclpy.node import Node
from sensor_msgs.msg import Range

from circumnav_ros.nodes.mocap_range import MocapRange


def pose(sec: float, x: float, y: float, z: float = 0.0) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp.sec = int(sec)
    msg.header.stamp.nanosec = int(round((sec - int(sec)) * 1e9))
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
    return msg


class Rig:
    """Publish robot and target poses, collect the ranges."""

    def __init__(self, ros, overrides) -> None:
        self.mocap = ros.add(MocapRange, overrides)
        self.node = ros.add(Node, node_name='rig')
        self.robot = self.node.create_publisher(PoseStamped, 'robot_pose', 10)
        self.target = self.node.create_publisher(PoseStamped, 'target_pose', 10)
        self.ranges: list[Range] = []
        self.diags: list[DiagnosticArray] = []
        self.node.create_subscription(Range, 'range', self.ranges.append, 100)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append, 10)
        assert ros.spin_until(lambda: self.robot.get_subscription_count() > 0
                              and self.mocap.range_pub.get_subscription_count() > 0)


GEOMETRY = [
    ((3.0, 4.0), (0.0, 0.0), 5.0),
    ((1.0, 1.0), (1.0, 1.0), 0.0),
    ((-2.0, 0.5), (1.0, -3.5), 5.0),
    ((0.75, 0.0), (0.0, 0.0), 0.75),
]


@pytest.mark.parametrize('robot, target, expected', GEOMETRY)
def test_range_is_the_planar_distance_stamped_with_the_robot_pose(ros, robot, target, expected):
    rig = Rig(ros, {'max_target_age': 0.5})
    rig.target.publish(pose(10.0, *target, 2.0))  # height is ignored
    assert ros.spin_until(lambda: rig.mocap.target is not None)
    rig.robot.publish(pose(10.25, *robot))
    assert ros.spin_until(lambda: len(rig.ranges) == 1)
    msg = rig.ranges[0]
    assert msg.range == pytest.approx(expected, abs=1e-6)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (10, 250_000_000)


def test_stale_or_missing_target_gives_no_range_and_a_diagnostic(ros):
    rig = Rig(ros, {'max_target_age': 0.5})
    rig.robot.publish(pose(1.0, 1.0, 0.0))  # no target yet
    assert ros.spin_until(lambda: rig.mocap.dropped['no_target'] == 1)
    rig.target.publish(pose(1.0, 0.0, 0.0))
    assert ros.spin_until(lambda: rig.mocap.target is not None)
    rig.robot.publish(pose(2.0, 1.0, 0.0))  # target 1 s old
    rig.robot.publish(pose(1.2, math.nan, 0.0))
    assert ros.spin_until(lambda: rig.mocap.dropped['stale_target'] == 1
                          and rig.mocap.dropped['bad_pose'] == 1)
    assert rig.ranges == []
    rig.mocap.publish_diagnostics()
    assert ros.spin_until(lambda: len(rig.diags) > 0)
    values = {kv.key: kv.value for kv in rig.diags[-1].status[0].values}
    assert values['dropped_stale_target'] == '1' and values['dropped_no_target'] == '1'
    assert 'without a range' in rig.diags[-1].status[0].message


def test_fixed_target_from_parameters(ros):
    rig = Rig(ros, {'fixed_target': True, 'target_x': 1.0, 'target_y': 2.0})
    rig.robot.publish(pose(100.0, 4.0, 6.0))
    assert ros.spin_until(lambda: len(rig.ranges) == 1)
    assert rig.ranges[0].range == pytest.approx(5.0)


def test_finite_poses_whose_distance_overflows_give_no_range(ros):
    """Poses at x = 1e308 and -1e308 gave an infinite range although both are finite."""
    rig = Rig(ros, {'max_target_age': 0.5})
    rig.target.publish(pose(1.0, -1e308, 0.0))
    assert ros.spin_until(lambda: rig.mocap.target is not None)
    rig.robot.publish(pose(1.0, 1e308, 0.0))
    rig.robot.publish(pose(1.0, 3e38, 0.0))  # finite in float64, inf as Range's float32
    assert ros.spin_until(lambda: rig.mocap.dropped['bad_pose'] == 2)
    rig.target.publish(pose(1.0, 0.0, 0.0))
    assert ros.spin_until(lambda: rig.mocap.target.x == 0.0)
    rig.robot.publish(pose(1.0, 3.0, 4.0))
    assert ros.spin_until(lambda: len(rig.ranges) == 1)
    assert rig.ranges[0].range == pytest.approx(5.0)
