"""Small bags for the bag tests, written with rosbags into tmp_path."""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping, Sequence

from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

# one typestore per store: a new one compiles its serializers again (8 ms a Range)
_typestore = lru_cache(maxsize=None)(get_typestore)

RANGE = 'sensor_msgs/msg/Range'
TWIST = 'geometry_msgs/msg/Twist'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'


def range_msg(store, stamp_ns: int, r: float, low: float = 0.0, high: float = 0.0,
              frame_id: str = 'uwb'):
    """Build a Range of ``store``'s distro (with variance where it has one)."""
    types = store.types
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    extra = {'seq': 0} if 'seq' in [f[0] for f in store.fielddefs['std_msgs/msg/Header'][1]] \
        else {}
    head = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id=frame_id,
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
              commands: Sequence[tuple[int, float, float]] = (), version: int = 9,
              poses: Mapping[str, Sequence[tuple[int, float, float]]] = {}) -> Path:
    """
    Write Range topics {name: [(log ns, range)]} (+ /cmd_vel commands) into a bag.

    ``storage``: 'mcap', 'sqlite3' (rosbag2 ``version``) or 'ros1'. Header stamps = log times.
    ``poses`` (rosbag2 only): PoseStamped topics {name: [(log ns, x, y)]}.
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
        for name, samples in poses.items():
            conn = w.add_connection(name, POSE_STAMPED, typestore=ts)
            for ns, x, y in samples:
                w.write(conn, ns, ts.serialize_cdr(pose_msg(ts, ns, x, y), POSE_STAMPED))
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


def range_raw(ns: int, r: float, store: Stores = Stores.ROS2_JAZZY,
              frame_id: str = 'uwb') -> bytes:
    """Return the CDR bytes of a Range at ``ns`` (header stamp = ``ns``)."""
    ts = _typestore(store)
    return bytes(ts.serialize_cdr(range_msg(ts, ns, r, frame_id=frame_id), RANGE))


def pose_msg(store, stamp_ns: int, x: float, y: float, z: float = 0.0, frame_id: str = 'w'):
    """Build a PoseStamped at (x, y, z), identity orientation, header stamp ``stamp_ns``."""
    t = store.types
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return t[POSE_STAMPED](
        header=t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id=frame_id),
        pose=t['geometry_msgs/msg/Pose'](
            position=t['geometry_msgs/msg/Point'](x=x, y=y, z=z),
            orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)))


def write_pose_bag(path: Path, positions: Sequence[tuple[float, float, float]],
                   topic: str = '/pose') -> Path:
    """Write one PoseStamped per position (x, y, z) on ``topic``, the k-th at k s."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(path, version=9) as w:
        c = w.add_connection(topic, POSE_STAMPED, typestore=ts)
        for k, (x, y, z) in enumerate(positions):
            w.write(c, k * 10**9,
                    ts.serialize_cdr(pose_msg(ts, k * 10**9, x, y, z), POSE_STAMPED))
    return path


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


REPLAY_TOPICS = {'/cmd_vel': 'geometry_msgs/msg/Twist',
                 '/wheel_speeds': 'std_msgs/msg/Float64MultiArray',
                 '/controller_state': 'std_msgs/msg/Float64MultiArray'}


def read_replay_with_mcap(out: Path, accepted: int, copied: Mapping[str, int] = {}
                          ) -> dict[str, list[tuple[int, Any]]]:
    """
    Check a replay output with ``read_with_mcap``: ``accepted`` messages on each topic.

    ``copied``: the PoseStamped topics the replay copied (its ``copied``), topic -> count.
    """
    return read_with_mcap(out, {**{t: accepted for t in REPLAY_TOPICS}, **copied},
                          {**REPLAY_TOPICS, **dict.fromkeys(copied, POSE_STAMPED)})


def read_with_mcap(path: Path, counts: Mapping[str, int],
                   schemas: Mapping[str, str]) -> dict[str, list[tuple[int, Any]]]:
    """
    Read an MCAP bag with the official ``mcap`` library (not rosbags); check its summary.

    ``counts`` (topic -> messages) and ``schemas`` (topic -> message type) must be exactly
    the summary's, every message must decode with ``mcap_ros2``, and the counts must match
    the messages read; return topic -> [(log time ns, decoded message)].
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    files = sorted(path.glob('*.mcap')) if path.is_dir() else [path]
    assert len(files) == 1, files
    with open(files[0], 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        stats = summary.statistics
        channels = summary.channels.values()
        assert {c.topic: stats.channel_message_counts.get(c.id, 0) for c in channels} \
            == dict(counts)
        assert {c.topic: summary.schemas[c.schema_id].name for c in channels} == dict(schemas)
        assert stats.message_count == sum(counts.values())
        messages: dict[str, list[tuple[int, Any]]] = {topic: [] for topic in counts}
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            messages[channel.topic].append((message.log_time, decoded))
    assert {t: len(m) for t, m in messages.items()} == dict(counts)
    return messages
