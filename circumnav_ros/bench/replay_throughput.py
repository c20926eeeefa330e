"""
``circumnav replay`` end to end (read, decode, control, encode, write) against rosbags.

Rows: replay throughput in Range messages per second beside rosbags' own read +
deserialize rate of the same bag in the same run (goal: ratio >= 0.5), once with the
default writer (the packed-records MCAP storage on rosbags 0.11.9) and once through rosbags'
public ``Writer.write`` (what any other rosbags release gets); and the peak resident memory
of a process replaying 1,000,000 Range messages beside one replaying 100,000 (goal:
<= 300 MB, i.e. streaming).
"""
from __future__ import annotations

from pathlib import Path
import struct
import subprocess
import sys
import tempfile
import time

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from circumnav_ros.bags.reader import RANGE
from circumnav_ros.bags.replay import replay_bag
from circumnav_ros.bags.writer import fast_available, typestore
from circumnav_ros.bench import Row
from circumnav_ros.core.params import ControllerParams

T0_NS = 1_700_000_000 * 10**9
_CHILD = '''
import resource, sys
from circumnav_ros.bags.replay import replay_bag
from circumnav_ros.core.params import ControllerParams
s = replay_bag(sys.argv[1], sys.argv[2], ControllerParams())
assert s['read'] == int(sys.argv[3]), s
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
'''


def write_range_bag(path: Path, n: int, rate_hz: float = 100.0) -> Path:
    """Write ``n`` Range messages (range 0.75 +- 0.2 m, header = log time) as MCAP."""
    ts = typestore()
    types = ts.types
    head = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id='uwb')
    template = bytearray(ts.serialize_cdr(types[RANGE](
        header=head, radiation_type=1, field_of_view=0.1, min_range=0.0, max_range=0.0,
        range=0.0, variance=0.0), RANGE))
    offset = len(template) - 8  # range, variance are the last two float32
    dt = int(1e9 / rate_hz)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/range', RANGE, typestore=ts)
        for k in range(n):
            ns = T0_NS + k * dt
            struct.pack_into('<iI', template, 4, *divmod(ns, 10**9))
            struct.pack_into('<f', template, offset, 0.75 + 0.2 * ((k % 2000) / 1000.0 - 1.0))
            w.write(conn, ns, bytes(template))
    return path


def rosbags_rate(path: Path) -> float:
    """Return rosbags' read + deserialize rate of every message of ``path`` (msg/s)."""
    start = time.perf_counter()
    count = 0
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            count += 1
    return count / (time.perf_counter() - start)


def replay_rate(path: Path, out: Path, n: int, fast_writer: bool | None = None) -> float:
    """Return ``replay_bag``'s end-to-end rate over ``path`` (Range msg/s)."""
    start = time.perf_counter()
    summary = replay_bag(path, out, ControllerParams(), fast_writer=fast_writer)
    elapsed = time.perf_counter() - start
    assert summary['read'] == n
    return n / elapsed


def peak_rss_mb(path: Path, out: Path, n: int) -> float:
    """Replay ``path`` in a fresh process and return its peak resident memory (MB)."""
    done = subprocess.run([sys.executable, '-c', _CHILD, str(path), str(out), str(n)],
                          capture_output=True, text=True, check=True, timeout=1800)
    return float(done.stdout.strip().splitlines()[-1])


def rows(quick: bool) -> list[Row]:
    """Median of 3 alternating runs of rosbags and each replay path; two replays' memory."""
    n = 50_000 if quick else 200_000
    big = 200_000 if quick else 1_000_000
    paths = [(None, 'replay end to end (Range msg/s)')]
    if fast_available():
        paths.append((False, 'replay, rosbags public Writer.write (Range msg/s)'))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        bag = write_range_bag(root / 'in', n)
        base: list[float] = []
        rates: list[list[float]] = [[] for _ in paths]
        for k in range(3):
            base.append(rosbags_rate(bag))
            for (fast, _), rate in zip(paths, rates):
                rate.append(replay_rate(bag, root / f'out{k}{fast}', n, fast))
        b = sorted(base)[1]
        medians = [sorted(r)[1] for r in rates]
        small = peak_rss_mb(bag if quick else write_range_bag(root / 'small', 100_000),
                            root / 'mem_small', n if quick else 100_000)
        large = peak_rss_mb(write_range_bag(root / 'big', big), root / 'mem_big', big)
    return [
        *(Row(name, c, 'msg/s', b, 'rosbags AnyReader read + deserialize, same bag',
              'ratio >= 0.5', c >= 0.5 * b) for (_, name), c in zip(paths, medians)),
        Row(f'replay peak RSS, {big:,} Range msgs', large, 'MB', small,
            f'peak RSS replaying {n if quick else 100_000:,} msgs', '<= 300 MB',
            large <= 300.0),
    ]
