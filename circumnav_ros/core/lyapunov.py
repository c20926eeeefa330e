"""Transformed errors and the Lyapunov functions V1, V2 of the paper (for analysis and tests)."""
from __future__ import annotations

import math

from circumnav_ros.core.barrier import potential
from circumnav_ros.core.design_function import design_function
from circumnav_ros.core.params import ControllerParams


def storage(b: float, lam: float, integral) -> float:
    """Return (1 / lambda) I(lambda beta): the z part of V2 with the boost, divided by d k1."""
    return integral(lam * b) / lam


def transformed_errors(x: float, y: float, theta: float, target_x: float, target_y: float,
                       d: float) -> tuple[float, float]:
    """Return (ebar_x, ebar_y) of eq. (transformation): the rotated error plus d along y."""
    ex, ey = x - target_x, y - target_y
    c, s = math.cos(theta), math.sin(theta)
    return c * ex + s * ey, -s * ex + c * ey + d


def v1(ebar_x: float, ebar_y: float, r: float, p: ControllerParams) -> float:
    """V1 = Ve + d k2 Vr(e_r), eq. (V1) with (Ve) and (Vr); +inf at a barrier."""
    d = p.desired_radius
    return (0.5 * (ebar_x ** 2 + ebar_y ** 2)
            + d * p.k2 * potential(r - d, p.delta_a, p.delta_b))


def v2(ebar_x: float, ebar_y: float, r: float, beta: float, p: ControllerParams,
       boost: float = 1.0) -> float:
    """
    V2 = V1 + d k1 int_0^beta Omega, eq. (V2).

    With the damping boost lambda (``Law.boost``, docs/design.md section 4) the last term is
    (d k1 / lambda) int_0^(lambda beta) Omega; lambda = 1 gives the paper's V2.
    """
    integral = design_function(p.design_function, p.design_power).integral
    return v1(ebar_x, ebar_y, r, p) + p.desired_radius * p.k1 * storage(beta, boost, integral)
