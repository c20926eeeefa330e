"""
A ring of robots on one circle, from ranges alone: the angular gaps and the spacing speed.

Robots have ids 0..N-1 in ring order (counter-clockwise); robot i's neighbours are i + 1
(ahead) and i - 1 (behind), mod N (``neighbours``), and its topics live in the namespace
``robot{i}`` (``namespace``): the fleet's nodes, its launch file and the demo share these.

Robot i measures its range r_i to the target and its range d_ij to a ring neighbour j, and
hears j's own target range r_j. The three ranges are a triangle (target, i, j), so the law
of cosines gives the angle at the target between the two robots, with no position and no
bearing:

    cos(gamma_ij) = (r_i^2 + r_j^2 - d_ij^2) / (2 r_i r_j),    gamma_ij in [0, pi].

A triangle gives the angle only up to pi: a gap beyond half a turn reads as 2 pi minus it
(on an evenly spaced ring of three or more robots every gap is below pi).

The spacing law changes only the forward speed: v_i = v (1 + k_s (gap_ahead - gap_behind)),
clipped to [min_speed_factor v, max_speed_factor v]. The turn law is the single robot's,
time-rescaled with v_i, so each robot's barrier argument carries over (docs/design.md,
section 1: V2 does not increase under any time rescaling). Every function takes floats or
numpy arrays (``xp``).
"""
from __future__ import annotations

import math
from typing import Any

from circumnav_ros.core.xp import SCALAR


def namespace(i: int) -> str:
    """Return the topic namespace of robot ``i`` (``robot0``, ``robot1``, ...)."""
    return f'robot{i}'


def neighbours(i: int, robots: int) -> tuple[int, int]:
    """Return the ids of robot i's ring neighbours: (the one ahead, the one behind)."""
    return (i + 1) % robots, (i - 1) % robots


def gap(r_i: Any, r_j: Any, d_ij: Any, xp: Any = SCALAR) -> Any:
    """
    Return the angle at the target between robots i and j (rad, in [0, pi]).

    ``r_i``, ``r_j``: their ranges to the target (m, > 0); ``d_ij``: their range to each
    other (m). Inconsistent ranges (noise: no such triangle) are clipped to the nearest
    triangle, a collinear one (0 or pi).
    """
    cos_gap = (r_i * r_i + r_j * r_j - d_ij * d_ij) / (2.0 * r_i * r_j)
    return xp.arccos(xp.clip(cos_gap, -1.0, 1.0))


def spacing_factor(gap_ahead: Any, gap_behind: Any, gain: float, low: float, high: float,
                   xp: Any = SCALAR) -> Any:
    """
    Return the speed factor 1 + k_s (gap_ahead - gap_behind), clipped to [low, high].

    A robot with more room ahead than behind speeds up (closing the gap ahead, opening
    the one behind) and one with less slows down, so the gaps equalise; ``low`` > 0 keeps
    every robot moving (the time rescaling needs a positive factor).
    """
    return xp.clip(1.0 + gain * (gap_ahead - gap_behind), low, high)


class Spacing:
    """
    One robot's spacing factor from its neighbours' data, with a timeout (scalar).

    Four inputs, each with its stamp (s): the neighbours' target ranges
    (``neighbour_range``: ahead, behind; m) and the ranges to them (``inter_range``; m).
    ``factor`` returns the speed factor at a time: 1 while any of the four is older than
    ``spacing_timeout`` (the robot circles alone), else ``spacing_factor`` of the two
    gaps, and at most ``min_speed_factor`` while the robot ahead is closer than the
    parameter ``clearance`` (m): it does not run into it (docs/design.md, section 6).
    """

    SIDES = ('ahead', 'behind')

    def __init__(self, params: Any) -> None:
        self.params = params
        nothing = (math.nan, math.nan)  # (stamp, value)
        self.target_ranges = {side: nothing for side in self.SIDES}
        self.distances = {side: nothing for side in self.SIDES}

    def neighbour_range(self, side: str, stamp: float, r: float) -> None:
        """Take the target range of the neighbour ``ahead`` or ``behind`` (m)."""
        self.target_ranges[side] = (stamp, r)

    def inter_range(self, side: str, stamp: float, d: float) -> None:
        """Take the range to the neighbour ``ahead`` or ``behind`` (m)."""
        self.distances[side] = (stamp, d)

    def gaps(self, r: float, now: float) -> tuple[float, float]:
        """Return (gap ahead, gap behind) in rad for own range ``r``; NaN where stale or 0."""
        timeout = self.params.spacing_timeout
        out = []
        for side in self.SIDES:
            (t_r, r_j), (t_d, d_ij) = self.target_ranges[side], self.distances[side]
            fresh = now - t_r <= timeout and now - t_d <= timeout  # False for NaN
            # a target range of 0 is no triangle (the law of cosines divides by it)
            usable = fresh and r > 0.0 and r_j > 0.0
            out.append(gap(r, r_j, d_ij) if usable else math.nan)
        return out[0], out[1]

    def factor(self, r: float, now: float) -> float:
        """Return the speed factor for own range ``r`` at ``now``."""
        p = self.params
        if p.spacing_gain == 0.0:
            return 1.0
        ahead, behind = self.gaps(r, now)
        if ahead != ahead or behind != behind:
            return 1.0
        f = spacing_factor(ahead, behind, p.spacing_gain, p.min_speed_factor,
                           p.max_speed_factor)
        if self.distances['ahead'][1] < p.clearance:
            f = min(f, p.min_speed_factor)
        return f
