"""
Replay a bag's range messages through the controller into a new MCAP bag.

Output topics (one message each per accepted range, at that range's time):

- ``/cmd_vel``: geometry_msgs/msg/Twist (linear.x = v, angular.z = omega);
- ``/wheel_speeds``: std_msgs/msg/Float64MultiArray ``[left, right]`` (m/s);
- ``/controller_state``: std_msgs/msg/Float64MultiArray with ``STATE_LABELS``.

The label of the single layout dimension is the comma-joined field names. The pose context
of the input, its PoseStamped topics named ``robot_pose`` and ``target_pose`` (in any
namespace; ``COPIED``), is copied too, message by message at its log time, so that a plot of
the output shows where the robot and the target were; no other topic is copied.
"""
from __future__ import annotations

from array import array
import csv
from contextlib import ExitStack
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from circumnav_ros.bags import cdr
from circumnav_ros.bags.errors import BagError
from circumnav_ros.bags.reader import (
    Bag, FLOAT64_ARRAY, POSE_STAMPED, RANGE, stamp_ns, TWIST, TWIST_STAMPED)
from circumnav_ros.bags.outputs import Kind, Output, Outputs
from circumnav_ros.bags.writer import BagWriter
from circumnav_ros.core.range_controller import Command, Rejection, RangeController
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.samples import RangeSample, stamp_seconds, Tally

WHEEL_LABELS = ('left', 'right')
STATE_LABELS = ('range', 'z', 'beta', 'e_r', 'factor', 'angular_nominal', 'stopped', 'boost')
OUTPUT_TOPICS = (('/cmd_vel', TWIST), ('/wheel_speeds', FLOAT64_ARRAY),
                 ('/controller_state', FLOAT64_ARRAY))
TIMES = ('log', 'header')
COPIED = ('robot_pose', 'target_pose')
_COLUMN = {name: k for k, name in enumerate(Command._fields)}
_LINEAR, _ANGULAR = _COLUMN['linear'], _COLUMN['angular']
_WHEELS = [_COLUMN['wheel_left'], _COLUMN['wheel_right']]
_STATE = [_COLUMN[name] for name in STATE_LABELS]
BLOCK = 2048  # commands encoded and written at once (bounded memory)


def range_stream(bag: Bag, topic: str, time: str = 'log', extra: tuple[str, ...] = ()
                 ) -> Iterator[tuple[str, int, int, int, Any]]:
    """
    Yield (topic, log ns, stamp ns, header ns, item) in log-time order.

    For ``topic`` the item is a RangeSample; the stamp is the log time, or the header
    stamp with ``time='header'``, and the sample's stamp is ``seconds`` of it. Messages of
    the ``extra`` topics are yielded decoded (header ns: their log time).
    """
    if time not in TIMES:
        raise BagError(f'--time {time!r}: expected log or header')
    header = time == 'header'
    fast = not bag.is_ros1
    for name, log_ns, raw in bag.raw([topic, *extra]):
        if name != topic:
            yield name, log_ns, log_ns, log_ns, bag.decode(raw, bag.topics[name])
            continue
        if fast:
            try:
                head_ns, frame, low, high, r = cdr.range_fields(raw)
            except ValueError as exc:
                raise BagError(f'{bag.path}: cannot decode {RANGE} on {topic} ({exc})') \
                    from None
        else:
            msg = bag.decode(raw, RANGE)
            head_ns, frame, low, high, r = stamp_ns(msg.header), msg.header.frame_id, \
                msg.min_range, msg.max_range, msg.range
        ns = head_ns if header else log_ns
        yield name, log_ns, ns, head_ns, RangeSample(seconds(ns), r, low, high, frame)


def seconds(ns: int) -> float:
    """Return ns as seconds the way the node reads a stamp (``core.samples.stamp_seconds``)."""
    return stamp_seconds(*divmod(ns, 1_000_000_000))


def recorded_omega(msg: Any) -> float:
    """Return angular.z of a recorded Twist or TwistStamped."""
    twist = getattr(msg, 'twist', msg)
    return float(twist.angular.z)


def match_recorded(t_rec: Sequence[int], t_out: Sequence[int]) -> list[int]:
    """
    Return, for each replayed command, the index of its recorded command (-1: none).

    Both sequences are log times in order. A replayed command is matched with the first
    unused recorded command logged at or after its range and no later than the next range
    (the live node's answer to that range); when there is none, with the recorded command in
    force (the last one logged before the range); -1 before the first recorded command.
    """
    out: list[int] = []
    j, m, n = 0, len(t_rec), len(t_out)
    for k in range(n):
        t = t_out[k]
        while j < m and t_rec[j] < t:
            j += 1
        nxt = t_out[k + 1] if k + 1 < n else t
        if j < m and (t_rec[j] <= nxt or k + 1 == n):
            out.append(j)
            j += 1
        else:
            out.append(j - 1)
    return out


def replay_bag(bag_path: str | Path, out: str | Path, params: ControllerParams,
               range_topic: str | None = None, time: str = 'log',
               csv_path: str | Path | None = None, plot_path: str | Path | None = None,
               title: str = '', force: bool = False,
               inputs: Sequence[tuple[str, str | Path | None]] = (),
               fast_writer: bool | None = None) -> dict[str, Any]:
    """
    Replay ``bag_path`` into the MCAP bag ``out`` and return the JSON summary.

    The outputs (``out``, ``csv_path``, ``plot_path``) follow ``outputs.Outputs``: checked
    against the input bag and ``inputs`` first, replaced only with ``force``, put in place
    together at the end. ``fast_writer`` is ``BagWriter``'s ``fast``. Raises BagError for
    any bag problem, OutputError for an output that cannot be written; then no output is
    left behind.
    """
    bag_path = Path(bag_path)
    outputs = Outputs([Output('--out', Path(out), Kind.BAG), Output('--csv', csv_path),
                       Output('--plot', plot_path)], [('input bag', bag_path), *inputs],
                      force)
    if plot_path:
        from circumnav_ros.figures import image_format
        image_format(plot_path)
    with outputs as staged, ExitStack() as stack:
        bag = stack.enter_context(Bag(bag_path))
        topic = bag.pick([RANGE], range_topic, '--range-topic')
        recorded = [t for t in bag.of_type(TWIST, TWIST_STAMPED) if t.endswith('cmd_vel')]
        copied = {t: len(OUTPUT_TOPICS) + k for k, t in enumerate(
            t for name in COPIED for t in bag.named(POSE_STAMPED, name))}
        writer = stack.enter_context(BagWriter(
            staged['--out'], [*OUTPUT_TOPICS, *((t, POSE_STAMPED) for t in copied)],
            fast_writer))
        copies = dict.fromkeys(copied, 0)
        rows = None
        if '--csv' in staged:
            fh = stack.enter_context(open(staged['--csv'], 'w', newline=''))
            rows = csv.writer(fh)
            rows.writerow(Command._fields)
        tmp_png = staged.get('--plot')
        layouts = (cdr.TWIST, cdr.float64_array_layout(writer.typestore, WHEEL_LABELS),
                   cdr.float64_array_layout(writer.typestore, STATE_LABELS))
        update = RangeController(params).update
        tally = Tally()
        add = tally.add
        keep = bool(recorded) or tmp_png is not None
        rec_t, rec_w = array('q'), array('d')
        out_t, out_r, out_w = array('q'), array('d'), array('d')
        stamps: list[int] = []
        commands: list[Command] = []

        def flush() -> None:
            if not commands:
                return
            c = np.array(commands, dtype=float)  # columns: Command._fields
            zero = np.zeros(len(c))
            writer.write_frames(stamps, layouts, (
                np.column_stack((c[:, _LINEAR], zero, zero, zero, zero, c[:, _ANGULAR])),
                c[:, _WHEELS], c[:, _STATE]))
            if rows is not None:
                rows.writerows(commands)
            stamps.clear()
            commands.clear()

        # a TwistStamped answer carries its range's stamp: pair by it, exactly; a Twist by
        # log time (``match_recorded``)
        stamped = bool(recorded) and bag.topics[recorded[0]] == TWIST_STAMPED
        out_key = array('q')
        for name, log_ns, ns, head_ns, item in range_stream(
                bag, topic, time, (*recorded[:1], *copied)):
            if name in copied:
                flush()  # the output stays in log-time order
                writer.write(copied[name], log_ns, writer.serialize_pose(item))
                copies[name] += 1
                continue
            if name != topic:
                rec_t.append(stamp_ns(item.header) if stamped else log_ns)
                rec_w.append(recorded_omega(item))
                continue
            res = update(item.stamp, item.range, None, item.min_range, item.max_range,
                         item.frame_id)
            add(res)
            if type(res) is Rejection:
                continue
            stamps.append(ns)
            commands.append(res)
            if len(commands) >= BLOCK:
                flush()
            if keep:
                out_t.append(log_ns)
                out_key.append(head_ns if stamped else log_ns)
                out_r.append(res.range)
                out_w.append(res.angular)
        flush()
        summary = tally.summary()
        summary.update(range_topic=topic, time=time, typestore=bag.store, out=str(out),
                       written=writer.written, copied=copies)
        if recorded:
            if stamped:
                first = {t: k for k, t in reversed(list(enumerate(rec_t)))}
                idx = np.array([first.get(t, -1) for t in out_key], dtype=int)
            else:
                idx = np.array(match_recorded(rec_t, out_key), dtype=int)
            ok = idx >= 0
            diff = np.frombuffer(rec_w)[idx[ok]] - np.frombuffer(out_w)[ok] if ok.any() \
                else np.zeros(0)
            summary['recorded_topic'] = recorded[0]
            summary['recorded_matched'] = int(ok.sum())
            summary['recorded_omega_rms_diff'] = float(np.sqrt(np.mean(diff ** 2))) \
                if len(diff) else None
        if tmp_png is not None:
            from circumnav_ros.figures import four_panels
            t = np.frombuffer(out_t, dtype=np.int64)
            four_panels(tmp_png, (t - (t[0] if len(t) else 0)) * 1e-9,
                        np.frombuffer(out_r), np.frombuffer(out_w), params,
                        title=title or f'replay of {bag_path.name}')
    return summary
