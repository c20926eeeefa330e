"""``markers`` (visualization_msgs/MarkerArray): the annulus of the simulators and mocap_range."""
from __future__ import annotations

import math

from geometry_msgs.msg import PoseStamped
import pytest
from rclpy.node import Node
from visualization_msgs.msg import Marker, MarkerArray

from circumnav_ros.nodes.fleet_sim import FleetSim
from circumnav_ros.nodes.mocap_range import MocapRange
from circumnav_ros.nodes.sim_robot import SimRobot
from circumnav_ros.ros.markers import annulus_array, MARKER_QOS, MOVED


def listen(ros, topic: str = 'markers') -> list[MarkerArray]:
    """Subscribe (transient local, as RViz and Foxglove may) and collect the arrays."""
    got: list[MarkerArray] = []
    ros.add(Node, node_name='display').create_subscription(MarkerArray, topic, got.append,
                                                           MARKER_QOS)
    return got


def check_annulus(array: MarkerArray, x: float, y: float, radii, frame: str) -> None:
    """Three LINE_STRIP circles (ns annulus) about (x, y) and the target, in ``frame``."""
    lines = [m for m in array.markers if m.ns == 'annulus']
    assert [m.id for m in lines] == [0, 1, 2]
    assert all(m.type == Marker.LINE_STRIP and m.header.frame_id == frame for m in lines)
    for m, r in zip(lines, radii):
        assert m.points[0] == m.points[-1]
        assert all(math.hypot(p.x - x, p.y - y) == pytest.approx(r, abs=1e-6) for p in m.points)
    (target,) = [m for m in array.markers if m.ns == 'target']
    assert (target.pose.position.x, target.pose.position.y) == pytest.approx((x, y), abs=1e-6)
    assert target.header.frame_id == frame


def test_the_array_is_the_annulus_in_the_frame_asked():
    array = annulus_array(None, 'mocap', 1.0, 2.0, (0.5, 0.75, 1.4))
    check_annulus(array, 1.0, 2.0, (0.5, 0.75, 1.4), 'mocap')
    assert len(array.markers) == 4


def test_sim_robot_latches_the_annulus_of_its_params_for_a_later_display(ros):
    """Transient local: a display that joins after the first step still gets it, once."""
    sim = ros.add(SimRobot, {'desired_radius': 1.0, 'safe_radius': 0.6,
                             'sensing_radius': 1.5, 'target_x': 0.2, 'target_y': -0.1})
    assert ros.spin_until(lambda: sim.markers.count >= 1)
    got = listen(ros)
    assert ros.spin_until(lambda: len(got) >= 1)
    check_annulus(got[0], 0.2, -0.1, (0.6, 1.0, 1.5), sim.odom_frame)
    ros.spin_until(lambda: sim.step_index > 20, timeout=5.0)
    assert sim.markers.count == 1  # a static target: sent once


def test_a_moving_target_sends_the_annulus_again_as_it_moves(ros):
    sim = ros.add(SimRobot, {'target_motion': 'constant', 'target_vx': 0.1,
                             'range_rate_hz': 100.0})
    got = listen(ros)
    assert ros.spin_until(lambda: len(got) >= 3)
    xs = [a.markers[-1].pose.position.x for a in got]
    assert all(b - a >= MOVED - 1e-9 for a, b in zip(xs, xs[1:]))  # each after MOVED
    assert sim.markers.count >= 3


def test_fleet_sim_draws_the_one_annulus_of_its_fleet(ros):
    fleet = ros.add(FleetSim, {'robots': 3, 'desired_radius': 0.8, 'safe_radius': 0.5,
                               'sensing_radius': 1.4})
    got = listen(ros)
    assert ros.spin_until(lambda: len(got) >= 1)
    check_annulus(got[0], 0.0, 0.0, (0.5, 0.8, 1.4), fleet.odom_frame)


def test_mocap_range_draws_the_annulus_about_the_target_pose_in_its_frame(ros):
    mocap = ros.add(MocapRange, {'desired_radius': 0.75, 'safe_radius': 0.5,
                                 'sensing_radius': 1.4})
    got = listen(ros)
    pub = ros.add(Node, node_name='mocap').create_publisher(PoseStamped, 'target_pose', 10)
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0)
    for x in (1.0, 1.001, 1.2):  # the second moved less than MOVED: not sent again
        msg = PoseStamped()
        msg.header.frame_id = 'world'
        msg.pose.position.x, msg.pose.position.y = x, 0.5
        pub.publish(msg)
        assert ros.spin_until(lambda: mocap.target is not None and mocap.target.x == x)
    assert ros.spin_until(lambda: len(got) >= 2)
    check_annulus(got[0], 1.0, 0.5, (0.5, 0.75, 1.4), 'world')
    check_annulus(got[-1], 1.2, 0.5, (0.5, 0.75, 1.4), 'world')
    assert mocap.markers.count == 2
