"""
The target's speed, estimated from range alone and the robot's own commands.

While the controller circles the target, the robot's position relative to the target comes
back to the same place each time the robot has turned a full circle (its heading tangent
to the circle, at the same range). Over that turn the robot's own displacement is then the
target's: the estimate is |p(t) - p(t - T)| / T, with T the time of the last full turn and
p the robot's position dead-reckoned from the commands it sent (``kinematics.arc``). No
range rate, no odometry, no bearing: what the controller has. The ranges at both ends of
the turn must agree to within ``RANGE_TOLERANCE`` (the robot is circling, not converging);
otherwise there is no estimate. It is the target's mean velocity over the turn: a target
that turns meanwhile (on a circle, at random) reads slower than its speed.
"""
from __future__ import annotations

from collections import deque
import math

import numpy as np

from circumnav_ros.core.kinematics import arc

WINDOW = 40.0          # s of samples kept: a full turn must fit (an orbit is 2 pi d / v)
RANGE_TOLERANCE = 0.05  # m: the ranges a full turn apart must agree this well
TURN = 2.0 * math.pi


class TargetSpeedEstimator:
    """
    The target speed (m/s) from the robot's displacement over its last full turn.

    Feed every accepted sample with ``add`` (stamp s, range m, and the command sent then,
    held to the next sample: m/s, rad/s); ``estimate`` dead-reckons the window (call it at
    a low rate, e.g. with the diagnostics: it is vectorised over the window).
    """

    def __init__(self, window: float = WINDOW) -> None:
        self.window = window
        self._samples: deque[tuple[float, float, float, float]] = deque()

    def reset(self) -> None:
        """Forget the window (after a gap in the ranges: the dead reckoning is lost)."""
        self._samples.clear()

    def add(self, stamp: float, r: float, linear: float, angular: float) -> None:
        """Take one sample and the command held from it to the next."""
        samples = self._samples
        samples.append((stamp, r, linear, angular))
        while stamp - samples[0][0] > self.window:
            samples.popleft()

    def estimate(self) -> float:
        """Return the target speed (m/s); NaN before a full turn at a steady range."""
        if len(self._samples) < 3:
            return math.nan
        return speed_over_last_turn(*np.array(self._samples).T)


def speed_over_last_turn(t: np.ndarray, r: np.ndarray, v: np.ndarray,
                         w: np.ndarray) -> float:
    """
    Return the robot's mean speed of displacement over its last full turn (m/s).

    ``t``, ``r``, ``v``, ``w``: stamps (s), ranges (m) and the commands held from each
    sample to the next (m/s, rad/s). NaN when the samples hold no full turn, or when the
    ranges at its ends differ by more than ``RANGE_TOLERANCE``.
    """
    if len(t) < 3:
        return math.nan
    dt = np.diff(t)
    heading = np.concatenate(([0.0], np.cumsum(w[:-1] * dt)))
    full = np.flatnonzero(np.abs(heading[-1] - heading) >= TURN)
    if full.size == 0:
        return math.nan
    j = int(full[-1])  # the latest sample a full turn ago
    if not abs(r[-1] - r[j]) <= RANGE_TOLERANCE:
        return math.nan
    zero = np.zeros(len(dt) - j)
    dx, dy, _, _ = arc(zero, zero, np.cos(heading[j:-1]), np.sin(heading[j:-1]), v[j:-1],
                       w[j:-1], dt[j:], np)
    return math.hypot(dx.sum(), dy.sum()) / (t[-1] - t[j])
