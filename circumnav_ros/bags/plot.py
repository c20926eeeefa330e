"""
The paper's four panels from a bag: demo recordings and replay outputs alike.

Range comes from the Range topic (``range_topic``, or the only one), else from
``/controller_state`` (a replay output); omega from the ``cmd_vel`` Twist/TwistStamped topic,
held (zero-order) at each range time; the trajectory from the first Odometry topic, else the
first PoseStamped topic named ``robot_pose``, else the first other PoseStamped topic. The
target's path comes from the PoseStamped ``target_topic``, else from the one named
``target_pose`` (any namespace); without one the target is at the origin. Times are log times
from the first range.
"""
from __future__ import annotations

from array import array
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from circumnav_ros.bags.errors import BagError
from circumnav_ros.bags.reader import (
    Bag, FLOAT64_ARRAY, ODOMETRY, POSE_STAMPED, RANGE, TWIST, TWIST_STAMPED)
from circumnav_ros.bags.replay import recorded_omega
from circumnav_ros.bags.outputs import Output, Outputs
from circumnav_ros.core.params import ControllerParams

STATE_TOPIC = '/controller_state'


def _position(msg: Any) -> tuple[float, float]:
    pose = msg.pose.pose if hasattr(msg, 'child_frame_id') else msg.pose
    return float(pose.position.x), float(pose.position.y)


def plot_bag(bag_path: str | Path, out: str | Path, params: ControllerParams,
             range_topic: str | None = None, title: str = '', force: bool = False,
             inputs: Sequence[tuple[str, str | Path | None]] = (),
             target_topic: str | None = None) -> dict[str, Any]:
    """
    Write the four-panel PNG of ``bag_path`` to ``out``; return what was plotted.

    ``out`` follows ``outputs.Outputs``: checked against the bag and ``inputs`` before the
    bag is read, replaced only with ``force``.
    """
    from circumnav_ros.figures import four_panels, image_format
    bag_path, out = Path(bag_path), Path(out)
    outputs = Outputs([Output('--out', out)], [('input bag', bag_path), *inputs], force)
    image_format(out)
    with Bag(bag_path) as bag:
        if range_topic is None and not bag.of_type(RANGE) \
                and bag.topics.get(STATE_TOPIC) == FLOAT64_ARRAY:
            source = STATE_TOPIC
        else:
            source = bag.pick([RANGE], range_topic, '--range-topic')
        cmds = [t for t in bag.of_type(TWIST, TWIST_STAMPED) if t.endswith('cmd_vel')]
        if not cmds:
            raise BagError(f'{bag_path}: no cmd_vel Twist or TwistStamped topic to plot')
        target = _target_topic(bag, target_topic)
        poses = bag.of_type(ODOMETRY) or bag.named(POSE_STAMPED, 'robot_pose') \
            or [t for t in bag.of_type(POSE_STAMPED) if t != target]
        topics = [source, cmds[0], *poses[:1], *([target] if target else [])]
        t_r, r, t_w, w, x, y, tx, ty = (array('d') for _ in range(8))
        for topic, ns, msg in bag.messages(topics):
            if topic == source:
                t_r.append(ns * 1e-9)
                r.append(float(msg.range) if source != STATE_TOPIC else float(msg.data[0]))
            elif topic == cmds[0]:
                t_w.append(ns * 1e-9)
                w.append(recorded_omega(msg))
            elif topic == target:
                px, py = _position(msg)
                tx.append(px)
                ty.append(py)
            else:
                px, py = _position(msg)
                x.append(px)
                y.append(py)
    if not len(t_r):
        raise BagError(f'{bag_path}: no messages on {source}')
    tr, tw = np.frombuffer(t_r), np.frombuffer(t_w) if len(t_w) else np.zeros(0)
    if len(tw):
        held = np.clip(np.searchsorted(tw, tr, side='right') - 1, 0, len(tw) - 1)
        omega = np.where(tr >= tw[0], np.frombuffer(w)[held], 0.0)
    else:
        omega = np.zeros(len(tr))
    xy = (np.frombuffer(x), np.frombuffer(y)) if len(x) else None
    with outputs as staged:
        four_panels(staged['--out'], tr - tr[0], np.frombuffer(r), omega, params, xy=xy,
                    target=(np.frombuffer(tx), np.frombuffer(ty)) if len(tx) else (0.0, 0.0),
                    title=title or bag_path.name)
    return {'range_topic': source, 'cmd_topic': cmds[0],
            'pose_topic': poses[0] if poses else None, 'ranges': len(t_r),
            'commands': len(t_w), 'out': str(out), 'target_topic': target,
            'target_poses': len(tx)}


def _target_topic(bag: Bag, topic: str | None) -> str | None:
    """Return the target's PoseStamped topic: ``topic``, else the only ``*target_pose``."""
    if topic is not None:
        return bag.pick([POSE_STAMPED], topic, '--target-topic')
    found = bag.named(POSE_STAMPED, 'target_pose')
    if len(found) > 1:
        raise BagError(f'{bag.path}: {len(found)} target_pose topics, choose one with '
                       f'--target-topic: {", ".join(found)}')
    return found[0] if found else None
