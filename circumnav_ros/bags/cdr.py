"""
Fast CDR (little-endian) codecs for the few fixed messages of the replay hot path.

``typestore.serialize_cdr`` / ``deserialize_cdr`` give the same bytes and values (a test
keeps them equal); these skip the generic machinery, which costs more than the control step.
"""
from __future__ import annotations

import struct
from typing import NamedTuple, Sequence

import numpy as np
from rosbags.typesys.store import Typestore

CDR_LE = b'\x00\x01\x00\x00'
_TIME = struct.Struct('<iII')
_FLOATS = struct.Struct('<4f')


class FixedLayout(NamedTuple):
    """A message whose CDR bytes are a constant prefix and then ``count`` float64 values."""

    prefix: bytes
    count: int

    def encode(self, values: Sequence[float]) -> bytes:
        """Return the CDR bytes of the message with these values."""
        return self.prefix + struct.pack(f'<{self.count}d', *values)


# geometry_msgs/msg/Twist: linear x, y, z, angular x, y, z
TWIST = FixedLayout(CDR_LE, 6)


def range_fields(raw: bytes | memoryview) -> tuple[int, str, float, float, float]:
    """
    Return (header stamp in ns, frame_id, min_range, max_range, range) of a CDR Range.

    A sensor_msgs/Range of any distro: the Jazzy ``variance`` field comes last and is not
    read. Raises ValueError on big-endian or short data. A frame_id that is not UTF-8 is
    read with replacement characters (it only names the sensor).
    """
    try:
        if raw[1] != 1:
            raise ValueError('only little-endian CDR is supported')
        sec, nsec, strlen = _TIME.unpack_from(raw, 4)
        offset = (12 + strlen + 1 + 3) & ~3
        _fov, low, high, value = _FLOATS.unpack_from(raw, 4 + offset)
        frame = bytes(raw[16:15 + strlen]).decode(errors='replace') if strlen > 1 else ''
    except (IndexError, struct.error):
        raise ValueError(f'sensor_msgs/msg/Range: message too short ({len(raw)} bytes)') \
            from None
    return sec * 1_000_000_000 + nsec, frame, low, high, value


def float64_array_layout(typestore: Typestore, labels: Sequence[str]) -> FixedLayout:
    """
    Return the layout of a std_msgs/msg/Float64MultiArray of ``len(labels)`` values.

    The message layout is one ``MultiArrayDimension(label, size, stride)`` whose label is
    the labels joined by commas, and data_offset 0.
    """
    name = 'std_msgs/msg/Float64MultiArray'
    types = typestore.types
    layout = types['std_msgs/msg/MultiArrayLayout'](
        dim=[types['std_msgs/msg/MultiArrayDimension'](
            label=','.join(labels), size=len(labels), stride=len(labels))],
        data_offset=0)
    empty = typestore.serialize_cdr(types[name](layout=layout, data=np.zeros(0)), name)
    prefix = bytes(empty[:-4]) + struct.pack('<I', len(labels))
    prefix += b'\x00' * ((-(len(prefix) - 4)) % 8)
    return FixedLayout(prefix, len(labels))
