"""
The annulus for RViz and Foxglove: ``markers`` (visualization_msgs/MarkerArray).

The circles r_i, d and r_o around the target (LINE_STRIP, ns ``annulus``, ids 0, 1, 2:
red, green, blue) and the target itself (CYLINDER, ns ``target``, id 0), in the frame of
the poses the node has. Transient local, depth 1: a display that starts later gets the last
array. ``AnnulusMarkers.update`` sends it again only when the target moved ``MOVED`` or its
frame changed.
"""
from __future__ import annotations

import math
from typing import Any

from geometry_msgs.msg import Point
from rclpy.node import Node
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from circumnav_ros.core.annulus import annulus
from circumnav_ros.ros.qos import LATCHED_QOS as MARKER_QOS
MOVED = 0.005  # m: the array is sent again once the target moved this far
LINE_WIDTH = 0.01  # m
# r_i, d, r_o
COLOURS = ((0.9, 0.2, 0.2), (0.2, 0.8, 0.2), (0.2, 0.4, 0.9))
TARGET_SIZE = (0.05, 0.05, 0.1)  # m: diameter, diameter, height


def annulus_array(stamp: Any, frame_id: str, x: float, y: float, radii: tuple[float, ...]
                  ) -> MarkerArray:
    """Return the annulus about the target (x, y) and the target, stamped, in ``frame_id``."""
    out = MarkerArray()
    for k, (points, (r, g, b)) in enumerate(zip(annulus(x, y, *radii), COLOURS)):
        m = _marker(stamp, frame_id, 'annulus', k, Marker.LINE_STRIP, (r, g, b))
        m.scale.x = LINE_WIDTH
        m.points = [Point(x=px, y=py, z=0.0) for px, py in points]
        out.markers.append(m)
    target = _marker(stamp, frame_id, 'target', 0, Marker.CYLINDER, (0.1, 0.1, 0.1))
    target.pose.position.x, target.pose.position.y = float(x), float(y)
    target.pose.position.z = 0.5 * TARGET_SIZE[2]
    target.scale.x, target.scale.y, target.scale.z = TARGET_SIZE
    out.markers.append(target)
    return out


def _marker(stamp: Any, frame_id: str, ns: str, ident: int, kind: int,
            rgb: tuple[float, float, float]) -> Marker:
    m = Marker(ns=ns, id=ident, type=kind, action=Marker.ADD)
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.pose.orientation.w = 1.0
    m.color = ColorRGBA(r=rgb[0], g=rgb[1], b=rgb[2], a=1.0)
    return m


class AnnulusMarkers:
    """The ``markers`` publisher of a node that knows the target: sent when the target moves."""

    def __init__(self, node: Node, radii: tuple[float, float, float],
                 topic: str = 'markers') -> None:
        self.radii = radii
        self.pub = node.create_publisher(MarkerArray, topic, MARKER_QOS)
        self.sent: tuple[float, float, str] | None = None
        self.count = 0

    def update(self, stamp: Any, frame_id: str, x: float, y: float) -> bool:
        """Send the array for the target at (x, y) unless the last one shows it; say if sent."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        last = self.sent
        if last is not None and last[2] == frame_id and math.hypot(x - last[0],
                                                                   y - last[1]) < MOVED:
            return False
        self.pub.publish(annulus_array(stamp, frame_id, x, y, self.radii))
        self.sent = (x, y, frame_id)
        self.count += 1
        return True
