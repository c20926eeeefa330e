"""
A recorder node that writes ROS topics to an MCAP bag (rosbag2 format, Jazzy typestore).

Subscriptions are raw: the CDR bytes go to ``rosbags.rosbag2.Writer`` unchanged, with the
message definitions of ``rosbags.typesys.Stores.ROS2_JAZZY``, so the bag opens in
``ros2 bag`` and Foxglove. Timestamps are the node clock (simulated time with use_sim_time).
"""
from __future__ import annotations

from pathlib import Path
import shutil
from typing import Any, Mapping

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE)
# a latched topic (transient local: ``markers``): the last message sent before the recorder
# joined is recorded too
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED = ('visualization_msgs/msg/MarkerArray',)


def type_name(msg_type: Any) -> str:
    """Return the ROS 2 type name of an rclpy message class (e.g. sensor_msgs/msg/Range)."""
    return f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'


class Recorder(Node):
    """
    Record ``topics`` (name -> message class) to a new MCAP bag at ``path``.

    Use as a context manager, or call ``close`` (a finished bag) or ``abort`` (a failed run:
    nothing is left at ``path``); ``counts`` holds messages per topic.
    """

    def __init__(self, path: str | Path, topics: Mapping[str, Any], **kwargs: Any) -> None:
        super().__init__('recorder', **kwargs)
        typestore = get_typestore(Stores.ROS2_JAZZY)
        self.path = Path(path)
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.counts: dict[str, int] = {}
        for topic, msg_type in topics.items():
            name = self.resolve_topic_name(topic)
            connection = self.writer.add_connection(name, type_name(msg_type),
                                                    typestore=typestore)
            self.counts[topic] = 0
            qos = LATCHED_QOS if type_name(msg_type) in LATCHED else RECORD_QOS
            self.create_subscription(msg_type, topic, self._writer_for(topic, connection),
                                     qos, raw=True)

    def _writer_for(self, topic: str, connection: Any):
        clock = self.get_clock()

        def write(data: bytes) -> None:
            self.writer.write(connection, clock.now().nanoseconds, data)
            self.counts[topic] += 1
        return write

    def close(self) -> None:
        """Finish the bag (idempotent)."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    def abort(self) -> None:
        """Give the bag up (a failed run): rosbags' abort, then remove what was written."""
        writer, self.writer = self.writer, None
        if writer is not None:
            try:
                writer.abort()
            finally:
                shutil.rmtree(self.path, ignore_errors=True)

    def __enter__(self) -> 'Recorder':
        """Return the recorder."""
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        """Close the bag, or abort it when the block failed."""
        if exc_type is None:
            self.close()
        else:
            self.abort()
