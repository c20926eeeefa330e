"""
A ring of robots on one circle, from ranges alone: the angular gaps and the spacing speed.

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

from typing import Any

from circumnav_ros.core.xp import SCALAR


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
