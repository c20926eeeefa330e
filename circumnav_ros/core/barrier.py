"""
The asymmetric barrier of the paper: eq. (barriers), (eta) and the ABLF (Vr).

The law (``core.law``) evaluates ``eta`` on the clamped radial error, the parameters
(``ControllerParams.delta_a``, ``delta_b``) come from ``barriers``, and every simulator and
the controller ask ``inside`` whether a range lies in the open annulus. ``eta``, ``inside``
and ``width_sq`` take a float or a numpy array (``xp``: ``core.xp.SCALAR`` or ``numpy``).
"""
from __future__ import annotations

import math
from typing import Any

from circumnav_ros.core.xp import SCALAR


def barriers(desired_radius: float, safe_radius: float, sensing_radius: float,
             margin: float = 0.0) -> tuple[float, float]:
    """Return (delta_a, delta_b) = (d - r_i - margin, r_o - d - margin), eq. (barriers)."""
    return (desired_radius - safe_radius - margin, sensing_radius - desired_radius - margin)


def width_sq(e_r: Any, delta_a: float, delta_b: float) -> Any:
    """
    Return delta^2 of e_r's side: delta_b^2 for e_r > 0, delta_a^2 otherwise.

    The logic parameter sigma of eq. (Vr): e_r exactly 0 takes the inner side.
    """
    low = delta_a * delta_a
    return low + (delta_b * delta_b - low) * (e_r > 0.0)


def eta(e_r: Any, delta_a: float, delta_b: float, xp: Any = SCALAR) -> Any:
    """
    Return the barrier gain of eq. (eta).

    1 / (delta_b^2 - e_r^2) for e_r > 0, 1 / (delta_a^2 - e_r^2) for e_r <= 0;
    +inf at or beyond a barrier (outside (-delta_a, delta_b)).
    """
    gap = width_sq(e_r, delta_a, delta_b) - e_r * e_r
    if isinstance(gap, float):
        return 1.0 / gap if gap > 0.0 else math.inf
    return xp.where(gap > 0.0, 1.0 / gap, math.inf)


def potential(e_r: float, delta_a: float, delta_b: float) -> float:
    """ABLF Vr(e_r) = (1/2) ln(delta^2 / (delta^2 - e_r^2)), eq. (Vr); +inf at the barrier."""
    delta_sq = width_sq(e_r, delta_a, delta_b)
    if delta_sq - e_r * e_r <= 0.0:
        return math.inf
    return -0.5 * math.log1p(-(e_r * e_r) / delta_sq)


def inside(r: Any, safe_radius: float, sensing_radius: float) -> Any:
    """Return r_i < r < r_o (the set Z_r of Assumption 1): a bool, or an array of them."""
    return (r > safe_radius) & (r < sensing_radius)
