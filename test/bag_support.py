"""Small bags for the bag tests, written with rosbags into tmp_path."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

RANGE = 'sensor_msgs/msg/Range'
TWIST = 'geometry_msgs/msg/Twist'


def range_msg(store, stamp_ns: int, r: float, low: float = 0.0, high: float = 0.0):
    """Build a Range of ``store``'s distro (with variance where it has one)."""
    types = store.types
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    extra = {'seq': 0} if 'seq' in [f[0] for f in store.fielddefs['std_msgs/msg/Header'][1]] \
        else {}
    head = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id='uwb',
        **extra)
    fields = dict(header=head, radiation_type=1, field_of_view=0.1, min_range=low,
                  max_range=high, range=r)
    if 'variance' in [f[0] for f in store.fielddefs[RANGE][1]]:
        fields['variance'] = 0.0
    return types[RANGE](**fields)


def twist_msg(store, v: float, w: float):
    """Build a Twist."""
    vec = store.types['geometry_msgs/msg/Vector3']
    return store.types[TWIST](linear=vec(x=v, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=w))


def write_bag(path: Path, topics: dict[str, Sequence[tuple[int, float]]],
              storage: str = 'mcap', store: Stores = Stores.ROS2_JAZZY,
              commands: Sequence[tuple[int, float, float]] = (), version: int = 9) -> Path:
    """
    Write Range topics {name: [(log ns, range)]} (+ /cmd_vel commands) into a bag.

    ``storage``: 'mcap', 'sqlite3' (rosbag2 ``version``) or 'ros1'. Header stamps = log times.
    """
    ts = get_typestore(Stores.ROS1_NOETIC if storage == 'ros1' else store)
    if storage == 'ros1':
        with Writer1(path) as w:
            for name, samples in topics.items():
                conn = w.add_connection(name, RANGE, typestore=ts)
                for ns, r in samples:
                    w.write(conn, ns, ts.serialize_ros1(range_msg(ts, ns, r), RANGE))
        return path
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=version, storage_plugin=plugin) as w:
        for name, samples in topics.items():
            conn = w.add_connection(name, RANGE, typestore=ts)
            for ns, r in samples:
                w.write(conn, ns, ts.serialize_cdr(range_msg(ts, ns, r), RANGE))
        if commands:
            conn = w.add_connection('/cmd_vel', TWIST, typestore=ts)
            for ns, v, omega in commands:
                w.write(conn, ns, ts.serialize_cdr(twist_msg(ts, v, omega), TWIST))
    return path


def write_raw_bag(path: Path, topic: str, msgtype: str, messages: Sequence[tuple[int, bytes]],
                  store: Stores = Stores.ROS2_JAZZY) -> Path:
    """Write raw CDR ``messages`` [(log ns, bytes)] on one topic into an MCAP bag, as given."""
    ts = get_typestore(store)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection(topic, msgtype, typestore=ts)
        for ns, raw in messages:
            w.write(conn, ns, raw)
    return path


def range_raw(ns: int, r: float, store: Stores = Stores.ROS2_JAZZY) -> bytes:
    """Return the CDR bytes of a Range at ``ns`` (header stamp = ``ns``)."""
    ts = get_typestore(store)
    return bytes(ts.serialize_cdr(range_msg(ts, ns, r), RANGE))


def ramp(n: int = 50, r0: float = 0.9, step: float = -0.002, dt_ns: int = 10_000_000,
         t0_ns: int = 1_700_000_000_000_000_000) -> list[tuple[int, float]]:
    """Return n samples of a slowly changing range, 100 Hz."""
    return [(t0_ns + k * dt_ns, r0 + step * k) for k in range(n)]


def tree(path: Path) -> dict[str, bytes]:
    """Return relative file name -> content of everything under ``path``."""
    if path.is_file():
        return {path.name: path.read_bytes()}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob('*'))
            if p.is_file()}
