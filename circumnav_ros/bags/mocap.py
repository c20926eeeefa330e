"""
MoCap range from a bag: recorded PoseStamped -> sensor_msgs/Range, as the ``mocap_range`` node.

Each robot pose, with the latest target pose (or a fixed target), gives one range through
``core.pose_range.range_from_poses``; the Range is written at the robot pose's log time with
the pose's header stamp and ``frame_id`` (default base_link, as the node), radiation type
INFRARED, min_range = max_range = 0 (limits not filled).

Beside the Range topic (in its namespace: ``/range`` -> ``/robot_pose``, ``/target_pose``)
the output holds the poses the ranges were computed from, as geometry_msgs/msg/PoseStamped
at their recorded log times and stamps: ``robot_pose``, one per Range (the same log time),
and, with a target topic, ``target_pose``, each target pose that gave at least one range,
once (a fixed target has none).
"""
from __future__ import annotations

from array import array
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np

from circumnav_ros.bags.errors import BagError
from circumnav_ros.bags.reader import Bag, POSE_STAMPED, RANGE
from circumnav_ros.bags.outputs import Kind, Output, Outputs
from circumnav_ros.bags.writer import BagWriter
from circumnav_ros.core.pose_range import pose_sample, PoseSample, range_from_poses


def match_nearest(t_ref: np.ndarray, t: np.ndarray, window: float) -> np.ndarray:
    """Return, for each ``t``, the index of the nearest ``t_ref`` (sorted), -1 beyond window."""
    if not len(t_ref):
        return np.full(len(t), -1)
    idx = np.clip(np.searchsorted(t_ref, t), 0, len(t_ref) - 1)
    left = np.clip(idx - 1, 0, len(t_ref) - 1)
    idx = np.where(np.abs(t - t_ref[left]) < np.abs(t_ref[idx] - t), left, idx)
    return np.where(np.abs(t_ref[idx] - t) <= window, idx, -1)


def sibling(topic: str, name: str) -> str:
    """Return the topic ``name`` in the namespace of ``topic`` (``/a/range`` -> ``/a/name``)."""
    head, slash, _ = topic.rpartition('/')
    return f'{head}{slash}{name}'


def mocap_range_bag(bag_path: str | Path, out: str | Path, robot_topic: str,
                    target_topic: str | None = None,
                    target_xy: tuple[float, float] | None = None,
                    max_target_age: float = 0.5, out_topic: str = '/range',
                    compare_topic: str | None = None, window: float = 0.02,
                    frame_id: str = 'base_link', force: bool = False) -> dict[str, Any]:
    """
    Write the MoCap range of ``bag_path`` into the MCAP bag ``out``; return the summary.

    With ``compare_topic`` (a recorded Range topic), each recorded sample is matched to the
    MoCap range nearest in log time (within ``window`` s) and ``bias`` / ``std`` of
    recorded minus MoCap range are reported (population std). ``out`` follows
    ``outputs.Outputs`` (replaced only with ``force``).
    """
    if (target_topic is None) == (target_xy is None):
        raise BagError('give exactly one of --target-topic and --target-xy')
    robot_out, target_out = sibling(out_topic, 'robot_pose'), sibling(out_topic, 'target_pose')
    if out_topic in (robot_out, target_out):
        raise BagError(f'--out-topic {out_topic}: that name is kept for the poses written '
                       'beside the range')
    bag_path, out = Path(bag_path), Path(out)
    outputs = Outputs([Output('--out', out, Kind.BAG)], [('input bag', bag_path)], force)
    with outputs as staged, ExitStack() as stack:
        bag = stack.enter_context(Bag(bag_path))
        bag.pick([POSE_STAMPED], robot_topic, '--robot-topic')
        topics = [robot_topic]
        if target_topic is not None:
            bag.pick([POSE_STAMPED], target_topic, '--target-topic')
            topics.append(target_topic)
        if compare_topic is not None:
            bag.pick([RANGE], compare_topic, '--compare-topic')
            topics.append(compare_topic)
        out_topics = [(out_topic, RANGE), (robot_out, POSE_STAMPED)]
        if target_topic is not None:
            out_topics.append((target_out, POSE_STAMPED))
        writer = stack.enter_context(BagWriter(staged['--out'], out_topics))
        types = writer.typestore.types
        Range, Header, Time = (types[n] for n in (
            RANGE, 'std_msgs/msg/Header', 'builtin_interfaces/msg/Time'))
        fixed = target_xy is not None
        target: PoseSample | None = None
        target_msg: tuple[int, Any] | None = None  # (log ns, message) until written
        target_poses = 0
        age = 0.0 if fixed else max_target_age
        skipped: dict[str, int] = {}
        mocap_t, mocap_r, rec_t, rec_r = array('d'), array('d'), array('d'), array('d')
        for topic, log_ns, msg in bag.messages(topics):
            if topic == compare_topic:
                rec_t.append(log_ns * 1e-9)
                rec_r.append(float(msg.range))
                continue
            sample = pose_sample(msg)
            if topic == target_topic:
                target, target_msg = sample, (log_ns, msg)
                continue
            if fixed:
                target = PoseSample(0.0, *target_xy)  # type: ignore[misc]
            r, reason = range_from_poses(sample, target, age)
            if r is None:
                skipped[reason] = skipped.get(reason, 0) + 1  # type: ignore[index]
                continue
            if target_msg is not None:  # the target pose of this range, first used now
                writer.write(2, target_msg[0], writer.serialize_pose(target_msg[1]))
                target_msg = None
                target_poses += 1
            head = Header(stamp=Time(sec=msg.header.stamp.sec,
                                     nanosec=msg.header.stamp.nanosec),
                          frame_id=frame_id)
            writer.write(0, log_ns, writer.serialize(
                Range(header=head, radiation_type=1, field_of_view=0.0, min_range=0.0,
                      max_range=0.0, range=r, variance=0.0), RANGE))
            writer.write(1, log_ns, writer.serialize_pose(msg))
            mocap_t.append(log_ns * 1e-9)
            mocap_r.append(r)
        ranges = np.frombuffer(mocap_r) if len(mocap_r) else np.zeros(0)
        summary: dict[str, Any] = {
            'written': len(mocap_r),
            'skipped': dict(sorted(skipped.items())),
            'min_range': float(ranges.min()) if len(ranges) else None,
            'max_range': float(ranges.max()) if len(ranges) else None,
            'out_topic': out_topic, 'out': str(out),
            'robot_pose_topic': robot_out, 'robot_poses': len(mocap_r),
            'target_pose_topic': target_out if target_topic is not None else None,
            'target_poses': target_poses}
        if compare_topic is not None:
            idx = match_nearest(np.frombuffer(mocap_t) if len(mocap_t) else np.zeros(0),
                                np.frombuffer(rec_t) if len(rec_t) else np.zeros(0), window)
            ok = idx >= 0
            diff = np.frombuffer(rec_r)[ok] - ranges[idx[ok]] if ok.any() else np.zeros(0)
            summary.update(compare_topic=compare_topic, matched=int(ok.sum()),
                           unmatched=int((~ok).sum()),
                           bias=float(diff.mean()) if len(diff) else None,
                           std=float(diff.std()) if len(diff) else None)
    return summary
