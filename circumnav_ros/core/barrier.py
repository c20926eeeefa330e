"""The asymmetric barrier of the paper: eq. (barriers), (eta) and the ABLF (Vr)."""
from __future__ import annotations

import math


def barriers(desired_radius: float, safe_radius: float, sensing_radius: float,
             margin: float = 0.0) -> tuple[float, float]:
    """Return (delta_a, delta_b) = (d - r_i - margin, r_o - d - margin), eq. (barriers)."""
    return (desired_radius - safe_radius - margin, sensing_radius - desired_radius - margin)


def eta(e_r: float, delta_a: float, delta_b: float) -> float:
    """
    Return the barrier gain of eq. (eta).

    1 / (delta_b^2 - e_r^2) for e_r > 0, 1 / (delta_a^2 - e_r^2) for e_r <= 0;
    +inf at or beyond a barrier (outside (-delta_a, delta_b)).
    """
    delta = delta_b if e_r > 0.0 else delta_a
    gap = delta * delta - e_r * e_r
    return 1.0 / gap if gap > 0.0 else math.inf


def potential(e_r: float, delta_a: float, delta_b: float) -> float:
    """ABLF Vr(e_r) = (1/2) ln(delta^2 / (delta^2 - e_r^2)), eq. (Vr); +inf at the barrier."""
    delta = delta_b if e_r > 0.0 else delta_a
    gap = delta * delta - e_r * e_r
    if gap <= 0.0:
        return math.inf
    return -0.5 * math.log1p(-(e_r * e_r) / (delta * delta))


def inside(r: float, safe_radius: float, sensing_radius: float) -> bool:
    """Return True when r_i < r < r_o (the set Z_r of Assumption 1)."""
    return safe_radius < r < sensing_radius
