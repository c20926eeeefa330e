"""Replay == live node: the controller node fed the same Range messages in lockstep over DDS."""
from __future__ import annotations

import json
import math

import numpy as np
from node_support import sections

from circumnav_ros import config
from circumnav_ros.bags.reader import Bag
from circumnav_ros.cli import main
from circumnav_ros.nodes.controller import Controller
from circumnav_ros.sim.closed_loop import Scenario, simulate
from bag_support import read_replay_with_mcap, write_bag
from conftest import CONFIG

T0_NS = 1_000 * 10**9


def samples(n: int = 300) -> list[tuple[int, float]]:
    """Closed-loop ranges at 100 Hz with a NaN, a +inf and a repeated stamp mixed in."""
    params = config.load(CONFIG / 'paper_sim.yaml')[0]
    traj = simulate(params, Scenario(duration=(n - 1) / 100.0, range_rate_hz=100.0))
    out = [(T0_NS + k * 10_000_000, float(r)) for k, r in enumerate(traj.measured)]
    out[50] = (out[50][0], math.nan)
    out[120] = (out[120][0], math.inf)
    out[200] = (out[199][0], out[200][1])
    return out


def test_replay_gives_the_live_nodes_commands(ros, tmp_path, capsys):
    from geometry_msgs.msg import Twist
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import Range

    data = samples()
    overrides = dict(sections(CONFIG / 'paper_sim.yaml')['controller'], range_timeout=60.0)
    ctrl = ros.add(Controller, overrides)
    feeder = ros.add(Node, node_name='feeder')
    pub = feeder.create_publisher(Range, 'range', QoSProfile(depth=100))
    got: list[tuple[float, float]] = []
    feeder.create_subscription(Twist, 'cmd_vel', lambda m: got.append(
        (m.linear.x, m.angular.z)), QoSProfile(depth=1000))
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0
                          and feeder.count_publishers('cmd_vel') > 0, timeout=30.0)
    for k, (ns, r) in enumerate(data):
        msg = Range()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
        msg.header.frame_id = 'uwb'
        msg.radiation_type = 1
        msg.field_of_view = 0.1
        msg.range = r
        pub.publish(msg)
        assert ros.spin_until(
            lambda: ctrl.supervisor.accepted + sum(ctrl.supervisor.rejected.values()) == k + 1
            and len(got) == ctrl.supervisor.accepted, timeout=30.0), k
    assert ctrl.supervisor.rejected['nan'] == 1 and ctrl.supervisor.rejected['no_return'] == 1
    assert ctrl.supervisor.rejected['stale_stamp'] == 1 and ctrl.supervisor.timeouts == 0

    bag = write_bag(tmp_path / 'in', {'/range': data})
    out = tmp_path / 'out'
    assert main(['replay', str(bag), '--config', str(CONFIG / 'paper_sim.yaml'), '--set',
                 'range_timeout=60.0', '--time', 'header', '--out', str(out),
                 '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    assert s['rejected'] == {'nan': 1, 'no_return': 1, 'stale_stamp': 1}
    with Bag(out) as b:
        replayed = [(m.linear.x, m.angular.z) for _, _, m in b.messages(['/cmd_vel'])]
    assert len(replayed) == len(got) == len(data) - 3
    read = read_replay_with_mcap(out, len(got))
    np.testing.assert_allclose([m.angular.z for _, m in read['/cmd_vel']],
                               [w for _, w in got], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(replayed), np.array(got), rtol=0, atol=1e-9)
