"""
The demo's recording read back (``bags.reader``): each robot's steps, the target, diagnostics.

The simulator may send a step again (lockstep), so a step counts once, at its first stamp
(``distinct_steps``); ``trajectory`` pairs each step's odometry with the command that
answered its range and the target pose of the same stamp.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence, TYPE_CHECKING

from circumnav_ros.demo.children import DemoError

if TYPE_CHECKING:
    import numpy as np

    from circumnav_ros.sim.closed_loop import Trajectory


def read_run(bag: Path) -> dict[str, Any]:
    """Read a single robot's recorded topics back as arrays (``read_runs``)."""
    return read_runs(bag, ('',))[0]


def read_runs(bag: Path, prefixes: Sequence[str], target: str = '/target_pose'
              ) -> list[dict[str, Any]]:
    """
    Read the recorded topics of each robot (topic prefix, e.g. 'robot0/') back, one pass.

    Every robot's run has the target's poses of the topic ``target`` and every
    /diagnostics status (one list for all).
    """
    import numpy as np

    from circumnav_ros.bags.reader import Bag
    from circumnav_ros.core.samples import stamp_seconds

    def seconds(msg: Any) -> float:
        return stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)

    rows: dict[str, list[Any]] = {'target': [], 'diagnostics': []}
    route = {target: 'target', '/diagnostics': 'diagnostics'}
    for prefix in prefixes:
        for kind in ('odom', 'cmd_vel', 'range'):
            route[f'/{prefix}{kind}'] = f'{prefix}{kind}'
            rows[f'{prefix}{kind}'] = []
    with Bag(bag) as recorded:
        for topic, _, msg in recorded.messages([t for t in route if t in recorded.topics]):
            kind = route[topic]
            if kind.endswith('odom'):
                q = msg.pose.pose.orientation
                rows[kind].append((seconds(msg), msg.pose.pose.position.x,
                                   msg.pose.pose.position.y, 2.0 * math.atan2(q.z, q.w)))
            elif kind == 'target':
                rows[kind].append((seconds(msg), msg.pose.position.x, msg.pose.position.y))
            elif kind.endswith('cmd_vel'):
                # a TwistStamped carries the stamp of the range it answers; a Twist none
                stamped = hasattr(msg, 'twist')
                twist = msg.twist if stamped else msg
                rows[kind].append((seconds(msg) if stamped else math.nan, twist.linear.x,
                                   twist.angular.z))
            elif kind.endswith('range'):
                rows[kind].append((seconds(msg), msg.range))
            else:
                rows[kind].extend({kv.key: kv.value for kv in s.values} for s in msg.status)
    return [{'odom': np.array(rows[f'{p}odom']).reshape(-1, 4),
             'target': np.array(rows['target']).reshape(-1, 3),
             'cmd': np.array(rows[f'{p}cmd_vel']).reshape(-1, 3),
             'range': np.array(rows[f'{p}range']).reshape(-1, 2),
             'diagnostics': rows['diagnostics']}
            for p in prefixes]


def distinct_steps(rows: np.ndarray) -> np.ndarray:
    """Return the rows (stamp first) of distinct stamps, in order (sim_robot re-sends a step)."""
    import numpy as np

    _, first = np.unique(rows[:, 0], return_index=True)
    return rows[np.sort(first)]


def trajectory(run: dict[str, Any]) -> Trajectory:
    """
    Pair each odom step with the command in force and the target pose of the same stamp.

    The command in force at a step is the last one answering a range stamped at or before
    it (a lost range leaves the previous command in force, as the robot holds it; none
    before the first: 0); without stamps (plain Twist) the commands pair with the steps in
    lockstep order. The range is the distance to the target (DemoError when a target pose
    is missing); ``measured`` the range that the command in force answered (the commands
    carry its stamp), NaN where there is none.
    """
    import numpy as np

    from circumnav_ros.sim.closed_loop import Trajectory

    odom = distinct_steps(run['odom'])
    cmd = run['cmd']
    if len(cmd) and np.all(np.isfinite(cmd[:, 0])):
        order = np.argsort(cmd[:, 0], kind='stable')
        cmd = cmd[order]
        at = np.searchsorted(cmd[:, 0], odom[:, 0], side='right') - 1
        v, w = np.where(at[:, None] >= 0, cmd[np.maximum(at, 0), 1:], 0.0).T  # 0: none yet
        answered = np.where(at >= 0, cmd[np.maximum(at, 0), 0], math.nan)
        n = len(odom)
    else:
        n = min(len(odom), len(cmd))
        v, w = cmd[:n, 1:].T
        answered = np.full(n, math.nan)
    t, x, y, yaw = odom[:n].T
    targets = distinct_steps(run['target'])
    where = dict(zip(targets[:, 0], range(len(targets))))
    missing = [stamp for stamp in t if stamp not in where]
    if missing:
        raise DemoError(f'the recording has no target_pose at {len(missing)} of its {n} steps '
                        f'(the first at t = {missing[0]:.2f} s): the recorder missed messages')
    tx, ty = targets[[where[stamp] for stamp in t], 1:].T
    r = np.hypot(x - tx, y - ty)
    nan = np.full(n, math.nan)
    ranges = run['range']
    received = dict(zip(ranges[:, 0], ranges[:, 1])) if len(ranges) else {}
    measured = np.array([received.get(stamp, math.nan) for stamp in answered])
    return Trajectory(t, x, y, yaw, r, measured, v, w, nan, nan, nan, nan, tx, ty)
