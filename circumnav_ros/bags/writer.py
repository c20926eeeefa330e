"""
MCAP bag writer (rosbag2 metadata v9, Jazzy typestore) on rosbags' public API.

``BagWriter`` writes through ``rosbags.rosbag2.Writer`` (``add_connection``, ``write``) and
aborts it on failure, as rosbags' own context manager does. With the one rosbags release the
packed-records storage of ``bags.mcap_fast`` was written for (``FAST_ROSBAGS``), the replay's
fixed-layout frames go through that instead (a test keeps both paths' messages equal); any
other release takes the public path.

The bag is created at a path that must not exist and removed again when the ``with`` block
ends with an exception. The commands write it inside ``outputs.Outputs``, which puts it in
place atomically.
"""
from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version
import os
from pathlib import Path
import shutil
from types import TracebackType
from typing import Any, Sequence

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import get_typestore, Stores
from rosbags.typesys.store import Typestore

from circumnav_ros.bags.cdr import FixedLayout
from circumnav_ros.bags.errors import BagError
from circumnav_ros.bags.reader import POSE_STAMPED

FAST_ROSBAGS = '0.11.9'
"""The rosbags release whose MCAP storage internals ``bags.mcap_fast`` builds on."""


def fast_available() -> bool:
    """Return whether the installed rosbags is exactly ``FAST_ROSBAGS``."""
    try:
        return version('rosbags') == FAST_ROSBAGS
    except PackageNotFoundError:
        return False


def typestore() -> Typestore:
    """Return the Jazzy typestore the output bags are written with."""
    return get_typestore(Stores.ROS2_JAZZY)


def frame_bytes(layout: FixedLayout, values: np.ndarray) -> tuple[memoryview, int]:
    """Return the CDR bytes of one message per row of ``values``, back to back, and the size."""
    dtype = np.dtype([('prefix', f'V{len(layout.prefix)}'), ('v', '<f8', (layout.count,))])
    records = np.zeros(len(values), dtype=dtype)
    records['prefix'] = np.void(layout.prefix)
    records['v'] = values
    return memoryview(records.tobytes()), dtype.itemsize


class BagWriter:
    """
    Write an MCAP bag; on failure it is aborted and removed.

    Parameters
    ----------
    path : path
        The bag directory to create; must not exist.
    topics : sequence of (topic, msgtype)
        The connections, in order; ``write(index, ...)`` refers to them by position.
    fast : bool, optional
        Write ``write_frames`` through ``bags.mcap_fast`` (default: when
        ``fast_available()``); True with another rosbags release is a ValueError.

    """

    def __init__(self, path: str | Path, topics: Sequence[tuple[str, str]],
                 fast: bool | None = None) -> None:
        if fast and not fast_available():
            raise ValueError(f'the fast MCAP writer needs rosbags {FAST_ROSBAGS}, not '
                             f'{version("rosbags")}')
        self.path = Path(path)
        self.topics = list(topics)
        self.fast = fast_available() if fast is None else fast
        self.typestore = typestore()
        self.written = 0
        self._created = False
        self._writer: Any = None
        self._conns: list[Connection] = []

    def __enter__(self) -> 'BagWriter':
        """Create the bag; raise BagError when ``path`` exists or cannot be written."""
        if os.path.lexists(self.path):
            raise BagError(f'{self.path}: exists already, not overwriting')
        if self.fast:
            from circumnav_ros.bags.mcap_fast import FastWriter
            cls: type[Writer] = FastWriter
        else:
            cls = Writer
        try:
            self._writer = cls(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
            self._created = True
            self._conns = [self._writer.add_connection(t, m, typestore=self.typestore)
                           for t, m in self.topics]
        except (OSError, ValueError, WriterError) as exc:
            self._discard()
            raise BagError(f'{self.path}: cannot write ({exc})') from None
        return self

    def write(self, index: int, stamp_ns: int, data: bytes | memoryview) -> None:
        """Write serialized ``data`` on topic number ``index`` at log time ``stamp_ns``."""
        self._writer.write(self._conns[index], stamp_ns, data)
        self.written += 1

    def write_frames(self, stamps: Sequence[int], layouts: Sequence[FixedLayout],
                     values: Sequence[np.ndarray]) -> None:
        """
        Write one message on every topic per stamp, from fixed-layout values.

        ``values[i]`` has shape (len(stamps), layouts[i].count): the float64 fields of
        topic i's messages. The messages of a stamp are written in topic order, stamp
        after stamp.
        """
        n = len(stamps)
        if not n:
            return
        conns = self._conns[:len(layouts)]
        if self.fast:
            self._writer.write_frames(conns, stamps, layouts, values)
        else:
            frames = [frame_bytes(lay, v) for lay, v in zip(layouts, values)]
            write = self._writer.write
            for k, stamp in enumerate(stamps):
                t = int(stamp)
                for conn, (data, size) in zip(conns, frames):
                    write(conn, t, data[k * size:(k + 1) * size])
        self.written += n * len(layouts)

    def serialize(self, msg: object, msgtype: str) -> bytes:
        """Serialize a message with the output typestore."""
        return bytes(self.typestore.serialize_cdr(msg, msgtype))

    def serialize_pose(self, msg: Any) -> bytes:
        """Serialize a PoseStamped of any distro's typestore (ROS 1 too) as the output's."""
        t = self.typestore.types
        head, pose = msg.header, msg.pose
        p, q = pose.position, pose.orientation
        out = t[POSE_STAMPED](
            header=t['std_msgs/msg/Header'](
                stamp=t['builtin_interfaces/msg/Time'](sec=head.stamp.sec,
                                                       nanosec=head.stamp.nanosec),
                frame_id=head.frame_id),
            pose=t['geometry_msgs/msg/Pose'](
                position=t['geometry_msgs/msg/Point'](x=p.x, y=p.y, z=p.z),
                orientation=t['geometry_msgs/msg/Quaternion'](x=q.x, y=q.y, z=q.z, w=q.w)))
        return self.serialize(out, POSE_STAMPED)

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close on success; abort and remove the bag on failure."""
        if exc_type is not None:
            self._discard()
            return
        try:
            self._writer.close()
            self._writer = None
        except (OSError, ValueError, WriterError) as err:
            self._discard()
            raise BagError(f'{self.path}: cannot write ({err})') from None
        except BaseException:
            self._discard()
            raise

    def _discard(self) -> None:
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.abort()
            except Exception:  # already failing: the bag is removed below
                pass
        if self._created:
            shutil.rmtree(self.path, ignore_errors=True)
            self._created = False
