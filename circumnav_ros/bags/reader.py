"""
Open any bag (rosbag2 sqlite3 or MCAP, metadata v4-v9; ROS 1) with a matching typestore.

Bags without embedded message definitions decode only with the definitions of the distro
that recorded them (a Galactic/Humble ``sensor_msgs/msg/Range`` has no ``variance``): the
typestore is guessed from the metadata (``ros_distro``, else the metadata version) and
checked by decoding the first message of each Range topic, falling back to the other
generation. Every failure is a ``BagError`` with one line naming the bag.
"""
from __future__ import annotations

from contextlib import suppress
from pathlib import Path
from types import TracebackType
from typing import Any, Iterator, Sequence

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.typesys import get_typestore, Stores

from circumnav_ros.bags.errors import BagError, one_line

RANGE = 'sensor_msgs/msg/Range'
TWIST = 'geometry_msgs/msg/Twist'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
ODOMETRY = 'nav_msgs/msg/Odometry'
FLOAT64_ARRAY = 'std_msgs/msg/Float64MultiArray'

_NEW = ('jazzy', 'kilted', 'rolling')


class Bag:
    """
    An open bag: topics, raw messages in log-time order and decoding.

    Use as a context manager: ``with Bag(path) as bag: ...``.

    Attributes
    ----------
    path : Path
        The bag (rosbag2 directory, ``.mcap``/``.db3`` file, or ROS 1 ``.bag`` file).
    is_ros1 : bool
        True for a ROS 1 bag (messages are not CDR).
    store : str
        Name of the typestore used for bags without embedded definitions ('embedded' when
        the bag carries its own).
    topics : dict
        Topic -> message type (ROS 2 spelling), for the topics whose type can be decoded.

    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.is_ros1 = self.path.suffix == '.bag'
        self.store = ''
        self.topics: dict[str, str] = {}
        self._reader: Any = None
        self._connections: dict[str, list[Connection]] = {}
        self._counts: dict[str, int] = {}

    # --- opening -------------------------------------------------------------------------
    def __enter__(self) -> 'Bag':
        """Open the bag; raise BagError when it cannot be used."""
        if not self.path.exists():
            raise BagError(f'{self.path}: no such file or directory')
        if self.path.is_dir() and not (self.path / 'metadata.yaml').exists():
            raise BagError(f'{self.path}: not a bag (no metadata.yaml)')
        if self.path.is_file() and self.path.suffix not in ('.bag', '.mcap', '.db3'):
            raise BagError(f'{self.path}: not a bag (expected a rosbag2 directory, '
                           '.mcap, .db3 or ROS 1 .bag)')
        for store in self._candidates():
            self._open(store)
            bad = self._undecodable_range_topic()
            if bad is None:
                break
            self.close()
        else:
            raise BagError(f'{self.path}: cannot decode {bad} with any known typestore')
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close the bag."""
        self.close()

    def close(self) -> None:
        """Close the bag (idempotent)."""
        reader, self._reader = self._reader, None
        if reader is not None:
            with suppress(Exception):
                reader.close()

    def _candidates(self) -> list[Stores]:
        if self.is_ros1:
            return [Stores.ROS1_NOETIC]
        distro, version = self._metadata_hint()
        if distro in _NEW or (distro is None and version >= 8):
            return [Stores.ROS2_JAZZY, Stores.ROS2_HUMBLE]
        first = Stores.ROS2_GALACTIC if distro == 'galactic' or version == 4 \
            else Stores.ROS2_HUMBLE
        return [first, Stores.ROS2_JAZZY]

    def _metadata_hint(self) -> tuple[str | None, int]:
        meta = self.path / 'metadata.yaml'
        if not meta.exists():
            return None, 9
        import yaml
        try:
            info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
            distro = info.get('ros_distro')
            return (str(distro).lower() if distro else None), int(info.get('version', 9))
        except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
            raise BagError(f'{self.path}: unreadable metadata.yaml ({one_line(exc)})') \
                from None

    def _open(self, store: Stores) -> None:
        try:
            reader = AnyReader([self.path], default_typestore=get_typestore(store))
            reader.open()
        except Exception as exc:  # AnyReaderError, sqlite/apsw errors, KeyError, ...
            raise BagError(f'{self.path}: not a readable bag ({one_line(exc)})') from None
        self._reader = reader
        self.store = 'embedded' if any(c.msgdef.data for c in reader.connections) \
            else store.value
        self._check_metadata()
        known = reader.typestore.fielddefs
        self._connections = {}
        self._counts = {}
        for conn in reader.connections:
            msgtype = conn.msgtype
            if msgtype not in known:
                continue  # unknown type: skipped, never decoded
            self._connections.setdefault(conn.topic, []).append(conn)
            self._counts[conn.topic] = self._counts.get(conn.topic, 0) + conn.msgcount
        self.topics = {t: cs[0].msgtype for t, cs in sorted(self._connections.items())}
        if reader.message_count == 0:
            self.close()
            raise BagError(f'{self.path}: empty bag (no messages)')

    def _check_metadata(self) -> None:
        """Fail when metadata.yaml names topics its storage files do not hold as such."""
        storage = getattr(self._reader.readers[0], 'storage', None)
        storages = getattr(storage, 'storages', None)
        if storages is None:
            return
        stored = [c for s in storages for c in s.connections]
        for conn in self._reader.connections:
            if conn.msgcount and not any(
                    s.topic == conn.topic and s.msgtype == conn.msgtype and s.ext == conn.ext
                    for s in stored):
                self.close()
                raise BagError(
                    f'{self.path}: metadata.yaml disagrees with its database on topic '
                    f'{conn.topic} (type or QoS differ; messages would be lost)')

    def _undecodable_range_topic(self) -> str | None:
        for topic, msgtype in self.topics.items():
            if msgtype != RANGE:
                continue
            for _, _, raw in self.raw([topic]):
                try:
                    self.decode(raw, msgtype)
                except BagError:
                    return topic
                break
        return None

    # --- topics --------------------------------------------------------------------------
    def count(self, topic: str) -> int:
        """Return the number of messages on ``topic``."""
        return self._counts.get(topic, 0)

    def of_type(self, *msgtypes: str) -> list[str]:
        """Return the topics (with messages) whose type is one of ``msgtypes``."""
        return [t for t, m in self.topics.items() if m in msgtypes and self.count(t)]

    def named(self, msgtype: str, name: str) -> list[str]:
        """Return the topics (with messages) of ``msgtype`` whose last name is ``name``."""
        return [t for t in self.of_type(msgtype) if t.rsplit('/', 1)[-1] == name]

    def pick(self, msgtypes: Sequence[str], topic: str | None, option: str) -> str:
        """
        Return ``topic`` after checking it, or the only topic of one of ``msgtypes``.

        Raises BagError for a topic that does not exist or has another type, for no topic
        of these types, and for several (listing them, asking for ``option``).
        """
        kinds = ' or '.join(m.rsplit('/', 1)[-1] for m in msgtypes)
        if topic is not None:
            if topic not in self.topics:
                have = ', '.join(self.topics) or 'none'
                raise BagError(f'{self.path}: no topic {topic} (topics: {have})')
            if self.topics[topic] not in msgtypes:
                raise BagError(f'{self.path}: topic {topic} is {self.topics[topic]}, '
                               f'not {kinds}')
            return topic
        found = self.of_type(*msgtypes)
        if not found:
            raise BagError(f'{self.path}: no {kinds} topic with messages')
        if len(found) > 1:
            raise BagError(f'{self.path}: {len(found)} {kinds} topics, choose one with '
                           f'{option}: {", ".join(found)}')
        return found[0]

    # --- messages ------------------------------------------------------------------------
    def raw(self, topics: Sequence[str]) -> Iterator[tuple[str, int, bytes]]:
        """Yield (topic, log time in ns, raw bytes) of ``topics`` in log-time order."""
        conns = [c for t in topics for c in self._connections.get(t, ())]
        if not conns:
            return
        readers = self._reader.readers
        # one reader (every rosbag2 bag): skip AnyReader's merge of per-file generators
        source = readers[0].messages(connections=conns) if len(readers) == 1 \
            else self._reader.messages(connections=conns)
        try:
            for conn, stamp, data in source:
                yield conn.topic, stamp, data
        except Exception as exc:  # a truncated or corrupt file, from any back end
            raise BagError(f'{self.path}: corrupt bag ({one_line(exc)})') from None

    def decode(self, raw: bytes, msgtype: str) -> Any:
        """Decode one message of ``msgtype`` (CDR or ROS 1) with the bag's typestore."""
        try:
            if self.is_ros1:
                return self._reader.typestore.deserialize_ros1(raw, msgtype)
            return self._reader.typestore.deserialize_cdr(raw, msgtype)
        except Exception as exc:  # rosbags' SerdeError and the struct errors under it
            raise BagError(f'{self.path}: cannot decode {msgtype} ({one_line(exc)})') \
                from None

    def messages(self, topics: Sequence[str]) -> Iterator[tuple[str, int, Any]]:
        """Yield (topic, log time in ns, decoded message) of ``topics`` in log-time order."""
        for topic, stamp, data in self.raw(topics):
            yield topic, stamp, self.decode(data, self.topics[topic])


def stamp_ns(header: Any) -> int:
    """Return a std_msgs/Header stamp in ns."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
