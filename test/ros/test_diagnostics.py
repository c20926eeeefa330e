"""The DiagnosticArray the nodes publish (``ros.diagnostics.status_array``)."""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node

from circumnav_ros.ros.diagnostics import status_array


def test_one_status_named_by_the_node_stamped_by_its_clock_values_as_strings(ros):
    node = ros.add(Node, node_name='probe', namespace='/robot3')
    before = node.get_clock().now().nanoseconds
    array = status_array(node, 'circumnavigation', DiagnosticStatus.WARN, 'waiting for range',
                         {'z': math.nan, 'accepted': 0, 'source': 'base_link', 'covers': False})
    (status,) = array.status
    assert status.name == 'probe: circumnavigation' and status.hardware_id == '/robot3'
    assert status.level == DiagnosticStatus.WARN and status.message == 'waiting for range'
    assert [(kv.key, kv.value) for kv in status.values] == [
        ('z', 'nan'), ('accepted', '0'), ('source', 'base_link'), ('covers', 'False')]
    stamp = array.header.stamp.sec * 1_000_000_000 + array.header.stamp.nanosec
    assert before <= stamp <= node.get_clock().now().nanoseconds
