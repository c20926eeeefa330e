"""One DiagnosticArray with one DiagnosticStatus: what the nodes publish on /diagnostics."""
from __future__ import annotations

from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node


def status_array(node: Node, what: str, level: bytes, message: str,
                 values: Mapping[str, Any]) -> DiagnosticArray:
    """
    Build the diagnostics of ``node``, stamped with its clock.

    Parameters
    ----------
    node : Node
        Gives the status name ('<node name>: <what>'), hardware_id (its namespace) and stamp.
    what : str
        What the status is about.
    level : bytes
        DiagnosticStatus.OK, WARN or ERROR (1-byte ``bytes`` in these message wheels).
    message : str
        One line for humans.
    values : mapping
        Key -> value, sent as strings.

    """
    status = DiagnosticStatus(level=level, name=f'{node.get_name()}: {what}', message=message,
                              hardware_id=node.get_namespace(),
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = node.get_clock().now().to_msg()
    return array
