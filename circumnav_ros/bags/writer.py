"""
MCAP bag writer (rosbag2 metadata v9, Jazzy typestore).

The bag is created at a path that must not exist and removed again when the ``with`` block
ends with an exception. The commands write it inside ``outputs.Outputs``, which puts it in
place atomically.
"""
from __future__ import annotations

from collections import defaultdict
from io import BytesIO
import os
from pathlib import Path
import shutil
import struct
from types import TracebackType
from typing import Any, Sequence

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter, PendingChunk
from rosbags.typesys import get_typestore, Stores
from rosbags.typesys.store import Typestore

from circumnav_ros.bags.cdr import FixedLayout
from circumnav_ros.bags.errors import BagError

_RECORD = struct.Struct('<BQHIQQ')
_RECORD_HEAD = 31  # opcode, length, channel, sequence, log time, publish time


def _record_fields(name: str, prefix: bytes, count: int) -> list[tuple[Any, ...]]:
    fields: list[tuple[Any, ...]] = [
        (f'{name}op', 'u1'), (f'{name}len', '<u8'), (f'{name}ch', '<u2'),
        (f'{name}seq', '<u4'), (f'{name}t', '<u8'), (f'{name}tp', '<u8')]
    if prefix:
        fields.append((f'{name}pre', f'V{len(prefix)}'))
    fields.append((f'{name}v', '<f8', (count,)))
    return fields


class _FastMcap(McapWriter):
    """rosbags' MCAP storage with packed records and whole blocks (the same file layout)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.blocks: dict[int, list[np.ndarray]] = defaultdict(list)

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Append one message record to the open chunk."""
        chunk = self.chunk
        self.message_start_time = min(self.message_start_time, timestamp)
        self.message_end_time = max(self.message_end_time, timestamp)
        chunk.message_start_time = min(chunk.message_start_time, timestamp)
        chunk.message_end_time = max(chunk.message_end_time, timestamp)
        cid = connection.id
        self.channel_stats[cid] += 1
        bio = chunk.bio
        chunk.msgs[cid].append((timestamp, bio.tell()))
        bio.write(_RECORD.pack(0x05, 22 + len(data), cid, 0, timestamp, timestamp))
        bio.write(data)
        if bio.tell() > 1 << 20:
            self.close_chunk()

    def write_block(self, stamps: np.ndarray, cids: Sequence[int], body: bytes,
                    frame: int, offsets: Sequence[int]) -> None:
        """
        Append ``len(stamps)`` frames of one record per channel, already encoded.

        Frame k starts at ``k * frame`` in ``body``; its record of channel ``cids[i]``
        at ``offsets[i]`` within the frame; all records of frame k have stamp k.
        """
        chunk = self.chunk
        low, high = int(stamps.min()), int(stamps.max())
        self.message_start_time = min(self.message_start_time, low)
        self.message_end_time = max(self.message_end_time, high)
        chunk.message_start_time = min(chunk.message_start_time, low)
        chunk.message_end_time = max(chunk.message_end_time, high)
        base = chunk.bio.tell()
        chunk.bio.write(body)
        starts = base + np.arange(len(stamps), dtype=np.uint64) * np.uint64(frame)
        for cid, offset in zip(cids, offsets):
            self.channel_stats[cid] += len(stamps)
            self.blocks[cid].append(np.column_stack((stamps, starts + np.uint64(offset))))
        if chunk.bio.tell() > 1 << 20:
            self.close_chunk()

    def _index(self, cid: int) -> bytes:
        parts = list(self.blocks.get(cid, ()))
        if self.chunk.msgs.get(cid):
            parts.append(np.array(self.chunk.msgs[cid], dtype=np.uint64))
        pairs = np.concatenate(parts).astype('<u8')
        pairs = pairs[np.argsort(pairs[:, 1], kind='stable')]
        return pairs.tobytes()

    def close_chunk(self) -> None:
        """Close the pending chunk (rosbags' layout, message indexes packed at once)."""
        chunk = self.chunk
        body = chunk.bio.getvalue()
        compressed = self.compressor(body)
        comp = self.compression.encode()
        rec = struct.pack('<QQQI', chunk.message_start_time, chunk.message_end_time,
                          len(body), 0)
        rec += struct.pack('<I', len(comp)) + comp + struct.pack('<Q', len(compressed))
        out = self.bio
        chunk_start = out.tell()
        out.write(struct.pack('<BQ', 0x06, len(rec) + len(compressed)))
        out.write(rec)
        out.write(compressed)
        chunk_end = out.tell()
        offsets: list[tuple[int, int]] = []
        for cid in sorted(set(chunk.msgs) | set(self.blocks)):
            offsets.append((cid, out.tell()))
            index = self._index(cid)
            out.write(struct.pack('<BQHI', 0x07, 6 + len(index), cid, len(index)))
            out.write(index)
        summary = BytesIO()
        summary.write(struct.pack('<QQQQI', chunk.message_start_time, chunk.message_end_time,
                                  chunk_start, chunk_end - chunk_start, len(offsets) * 10))
        for cid, offset in offsets:
            summary.write(struct.pack('<HQ', cid, offset))
        summary.write(struct.pack('<Q', out.tell() - chunk_end))
        summary.write(struct.pack('<I', len(comp)) + comp)
        summary.write(struct.pack('<QQ', len(compressed), len(body)))
        self.chunks.append(summary)
        self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))
        self.blocks = defaultdict(list)


class _Writer(Writer):
    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _FastMcap}


def typestore() -> Typestore:
    """Return the Jazzy typestore the output bags are written with."""
    return get_typestore(Stores.ROS2_JAZZY)


class BagWriter:
    """
    Write an MCAP bag; on failure it is removed again.

    Parameters
    ----------
    path : path
        The bag directory to create; must not exist.
    topics : sequence of (topic, msgtype)
        The connections, in order; ``write(index, ...)`` refers to them by position.

    """

    def __init__(self, path: str | Path, topics: Sequence[tuple[str, str]]) -> None:
        self.path = Path(path)
        self.topics = list(topics)
        self.typestore = typestore()
        self.written = 0
        self._created = False
        self._writer: Writer | None = None
        self._conns: list[Connection] = []
        self._dtypes: dict[tuple[FixedLayout, ...], np.dtype] = {}

    def __enter__(self) -> 'BagWriter':
        """Create the bag; raise BagError when ``path`` exists or cannot be written."""
        if os.path.lexists(self.path):
            raise BagError(f'{self.path}: exists already, not overwriting')
        try:
            self._writer = _Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
            self._created = True
            self._conns = [self._writer.add_connection(t, m, typestore=self.typestore)
                           for t, m in self.topics]
        except (OSError, ValueError, WriterError) as exc:
            self._discard()
            raise BagError(f'{self.path}: cannot write ({exc})') from None
        return self

    def write(self, index: int, stamp_ns: int, data: bytes) -> None:
        """Write serialized ``data`` on topic number ``index`` at log time ``stamp_ns``."""
        writer: Any = self._writer
        conn = self._conns[index]
        writer.storage.write(conn, stamp_ns, data)
        writer.counts[conn.id] += 1
        writer.min_timestamp = min(writer.min_timestamp, stamp_ns)
        writer.max_timestamp = max(writer.max_timestamp, stamp_ns)
        self.written += 1

    def write_frames(self, stamps: Sequence[int], layouts: Sequence[FixedLayout],
                     values: Sequence[np.ndarray]) -> None:
        """
        Write one message on every topic per stamp, from fixed-layout values.

        ``values[i]`` has shape (len(stamps), layouts[i].count): the float64 fields of
        topic i's messages; the records are built with numpy, not one by one.
        """
        n = len(stamps)
        if not n:
            return
        key = tuple(layouts)
        if key not in self._dtypes:
            fields = [f for i, lay in enumerate(layouts)
                      for f in _record_fields(f'm{i}', lay.prefix, lay.count)]
            self._dtypes[key] = np.dtype(fields)
        dtype = self._dtypes[key]
        frames = np.zeros(n, dtype=dtype)
        t = np.asarray(stamps, dtype=np.uint64)
        offsets = []
        for i, (lay, conn) in enumerate(zip(layouts, self._conns)):
            name = f'm{i}'
            offsets.append(dtype.fields[f'{name}op'][1])
            frames[f'{name}op'] = 0x05
            frames[f'{name}len'] = 22 + len(lay.prefix) + 8 * lay.count
            frames[f'{name}ch'] = conn.id
            frames[f'{name}t'] = t
            frames[f'{name}tp'] = t
            if lay.prefix:
                frames[f'{name}pre'] = np.void(lay.prefix)
            frames[f'{name}v'] = values[i]
        writer: Any = self._writer
        writer.storage.write_block(t, [c.id for c in self._conns[:len(layouts)]],
                                   frames.tobytes(), dtype.itemsize, offsets)
        for conn in self._conns[:len(layouts)]:
            writer.counts[conn.id] += n
        writer.min_timestamp = min(writer.min_timestamp, int(t.min()))
        writer.max_timestamp = max(writer.max_timestamp, int(t.max()))
        self.written += n * len(layouts)

    def serialize(self, msg: object, msgtype: str) -> bytes:
        """Serialize a message with the output typestore."""
        return bytes(self.typestore.serialize_cdr(msg, msgtype))

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close on success; remove the bag on failure."""
        if exc_type is not None:
            self._discard()
            return
        try:
            self._writer.close()  # type: ignore[union-attr]
            self._writer = None
        except OSError as err:
            self._discard()
            raise BagError(f'{self.path}: cannot write ({err})') from None

    def _discard(self) -> None:
        if self._writer is not None:
            try:
                self._writer.close()
            except Exception:  # already failing: the bag is removed below
                pass
            self._writer = None
        if self._created:
            shutil.rmtree(self.path, ignore_errors=True)
            self._created = False
