"""Controller outputs: TwistStamped with the range stamp, wheel speeds, wheel joint velocities."""
from __future__ import annotations

from geometry_msgs.msg import TwistStamped
import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import Float64MultiArray

from circumnav_ros.nodes.controller import Controller


def test_stamped_twist_wheel_speeds_and_joint_velocities(ros):
    ctrl = ros.add(Controller, {'cmd_vel_stamped': True, 'wheel_radius': 0.021,
                                'frame_id': 'khepera_base'})
    peer = ros.add(Node, node_name='peer')
    got: dict[str, list] = {'cmd': [], 'wheels': [], 'joints': []}
    peer.create_subscription(TwistStamped, 'cmd_vel', got['cmd'].append, 10)
    peer.create_subscription(Float64MultiArray, 'wheel_speeds', got['wheels'].append, 10)
    peer.create_subscription(JointState, 'wheel_velocities', got['joints'].append, 10)
    pub = peer.create_publisher(Range, 'range', 10)
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0
                          and ctrl.joint_pub.get_subscription_count() > 0
                          and ctrl.cmd_pub.get_subscription_count() > 0
                          and ctrl.wheel_pub.get_subscription_count() > 0)
    msg = Range(range=0.9)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    pub.publish(msg)
    assert ros.spin_until(lambda: all(got.values()))
    cmd, wheels, joints = got['cmd'][0], got['wheels'][0], got['joints'][0]
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (12, 345)
    assert cmd.header.frame_id == 'khepera_base'
    last = ctrl.supervisor.last
    assert cmd.twist.linear.x == pytest.approx(last.linear)
    assert cmd.twist.angular.z == pytest.approx(last.angular)
    assert list(wheels.data) == pytest.approx([last.wheel_left, last.wheel_right])
    assert wheels.layout.dim[0].label == 'left_right' and wheels.layout.dim[0].size == 2
    assert list(joints.name) == ['left_wheel_joint', 'right_wheel_joint']
    assert list(joints.velocity) == pytest.approx([last.wheel_left / 0.021,
                                                   last.wheel_right / 0.021])
