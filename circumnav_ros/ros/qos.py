"""The QoS profiles the nodes share."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# latched: the last message is kept for a late joiner (``enable``, ``emergency_stop``: a
# controller started after the e-stop was pressed still hears it; ``markers``: a display
# started later still draws the annulus)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
