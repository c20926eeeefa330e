"""sim_robot node: held commands, per-wheel limit, command timeout, the range_rate law loop."""
from __future__ import annotations

from geometry_msgs.msg import Twist
from node_support import sections
import numpy as np
import pytest
from rclpy.node import Node

from circumnav_ros.nodes.controller import Controller
from circumnav_ros.core.kinematics import wheel_limit
from circumnav_ros.nodes.sim_robot import SimRobot
from conftest import CONFIG


def test_free_running_sim_limits_each_wheel_and_stops_without_commands(ros):
    sim = ros.add(SimRobot, {'range_rate_hz': 100.0, 'cmd_timeout': 0.2, 'limit_wheels': True})
    peer = ros.add(Node, node_name='driver')
    pub = peer.create_publisher(Twist, 'cmd_vel', 10)
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0)
    twist = Twist()
    twist.linear.x, twist.angular.z = 0.5, 20.0
    pub.publish(twist)
    expected = wheel_limit(0.5, 20.0, sim.scenario.wheel_base, sim.scenario.max_wheel_speed)
    assert ros.spin_until(lambda: sim.v_held != 0.0)
    assert (sim.v_held, sim.w_held) == pytest.approx(expected)
    start = sim.step_index
    assert ros.spin_until(lambda: sim.v_held == 0.0 and sim.w_held == 0.0)
    # stopped after cmd_timeout of simulated steps (0.2 s at 100 Hz: about 20 steps)
    assert sim.step_index - start >= 20
    x, y = sim.pose[:2]
    assert ros.spin_until(lambda: sim.step_index > start + 40)  # it keeps stepping ...
    assert sim.pose[:2] == (x, y)  # ... and stays where it stopped


def test_range_rate_law_over_dds_stays_inside_and_approaches_d(ros):
    s = sections(CONFIG / 'paper_sim.yaml')
    ctrl = ros.add(Controller, dict(s['controller'], use_sim_time=True, law='range_rate'))
    sim = ros.add(SimRobot, dict(s['sim_robot'], publish_clock=True, lockstep=True,
                                 range_rate_hz=100.0))
    ranges = []
    probe = ros.add(Node, node_name='probe')
    from sensor_msgs.msg import Range
    probe.create_subscription(Range, 'range', lambda m: ranges.append(m.range), 1000)
    assert ros.spin_until(lambda: sim.t >= 30.0, timeout=120.0)
    r = np.array(ranges)
    assert ctrl.supervisor.accepted >= 2900
    assert ctrl.supervisor.rejected['no_range_rate'] == 0
    assert np.all((r > 0.5) & (r < 1.4))
    assert abs(r[-1] - 0.75) < 0.01


def test_an_absurd_command_cannot_make_the_simulated_robot_non_finite(ros):
    """limit_wheels false and a command of 1.7e308: range inf and odom NaN for good, before."""
    import math

    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Range

    from circumnav_ros.core.kinematics import SPEED_CEILING, TURN_RATE_CEILING
    sim = ros.add(SimRobot, {'range_rate_hz': 100.0, 'limit_wheels': False})
    peer = ros.add(Node, node_name='driver')
    pub = peer.create_publisher(Twist, 'cmd_vel', 10)
    ranges, odoms = [], []
    peer.create_subscription(Range, 'range', lambda m: ranges.append(m.range), 100)
    peer.create_subscription(Odometry, 'odom', odoms.append, 100)
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0 and len(odoms) > 0)
    for v, w in ((1.7e308, 0.0), (-1.7e308, 1.7e308), (0.3, -1.7e308)):
        twist = Twist()
        twist.linear.x, twist.angular.z = v, w
        pub.publish(twist)
        assert ros.spin_until(lambda: sim.commands >= 1 and (sim.v_held, sim.w_held) != (0, 0))
        count = len(odoms)
        assert ros.spin_until(lambda: len(odoms) >= count + 5)
        assert abs(sim.v_held) <= SPEED_CEILING and abs(sim.w_held) <= TURN_RATE_CEILING
    last = odoms[-1].pose.pose
    assert all(math.isfinite(v) for v in (last.position.x, last.position.y,
                                          last.orientation.z, last.orientation.w))
    assert ranges and all(math.isfinite(r) for r in ranges)
