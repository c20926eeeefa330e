"""
The replay's fast MCAP storage: rosbags 0.11.9's MCAP writer with packed records.

Only for rosbags 0.11.9 (``writer.FAST_ROSBAGS``; ``writer.BagWriter`` checks the installed
version): it subclasses ``McapWriter`` and ``PendingChunk``, which are not rosbags' public API,
and writes the same records and index (one chunk per MiB or so) with numpy, a block of
frames at once, instead of one ``BytesIO`` per message.
"""
from __future__ import annotations

from collections import defaultdict
from io import BytesIO
import struct
from typing import Any, Sequence

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter, PendingChunk

from circumnav_ros.bags.cdr import FixedLayout

_RECORD = struct.Struct('<BQHIQQ')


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


class FastWriter(Writer):
    """rosbags' ``Writer`` with the packed MCAP storage and ``write_frames``."""

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _FastMcap}

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._dtypes: dict[tuple[FixedLayout, ...], np.dtype] = {}

    def write_frames(self, conns: Sequence[Connection], stamps: Sequence[int],
                     layouts: Sequence[FixedLayout], values: Sequence[np.ndarray]) -> None:
        """Write one message per connection and stamp (as ``BagWriter.write_frames``)."""
        n = len(stamps)
        key = tuple(layouts)
        if key not in self._dtypes:
            fields = [f for i, lay in enumerate(layouts)
                      for f in _record_fields(f'm{i}', lay.prefix, lay.count)]
            self._dtypes[key] = np.dtype(fields)
        dtype = self._dtypes[key]
        frames = np.zeros(n, dtype=dtype)
        t = np.asarray(stamps, dtype=np.uint64)
        offsets = []
        for i, (lay, conn) in enumerate(zip(layouts, conns)):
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
        storage: Any = self.storage
        storage.write_block(t, [c.id for c in conns], frames.tobytes(), dtype.itemsize,
                            offsets)
        for conn in conns:
            self.counts[conn.id] += n
        self.min_timestamp = min(self.min_timestamp, int(t.min()))
        self.max_timestamp = max(self.max_timestamp, int(t.max()))
