"""
The annulus around a target as closed point lists: the circles r_i, d and r_o.

What the markers draw (``ros.markers``): the safe radius r_i, the desired radius d and the
sensing radius r_o of eq. (barriers) around the target, each as a polygon of ``POINTS``
vertices whose last point is its first.
"""
from __future__ import annotations

import math

POINTS = 72  # vertices per circle: 5 degrees, under 0.05 % of the radius off the circle


def circle(cx: float, cy: float, radius: float, points: int = POINTS
           ) -> list[tuple[float, float]]:
    """Return ``points`` + 1 points on the circle of ``radius`` about (cx, cy), closed."""
    step = 2.0 * math.pi / points
    return [(cx + radius * math.cos(k * step), cy + radius * math.sin(k * step))
            for k in range(points)] + [(cx + radius, cy)]


def annulus(cx: float, cy: float, safe_radius: float, desired_radius: float,
            sensing_radius: float, points: int = POINTS) -> list[list[tuple[float, float]]]:
    """Return the circles r_i, d and r_o about the target (cx, cy), in that order."""
    return [circle(cx, cy, r, points) for r in (safe_radius, desired_radius, sensing_radius)]
