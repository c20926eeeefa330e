"""
Post-design bounds of Theorems 3 and 4: Upsilon, the range envelope, the beta and z bounds.

``worst_case`` evaluates them for an unknown initial heading from the first range alone,
using |ebar|^2 <= (r + d)^2 for every heading.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from circumnav_ros.core import law
from circumnav_ros.core.barrier import potential
from circumnav_ros.core.design_function import design_function
from circumnav_ros.core.lyapunov import storage
from circumnav_ros.core.params import ControllerParams


class Certificate(NamedTuple):
    """Bounds that hold for all t >= 0 given V(0) (Theorems 3 and 4); SI units."""

    v0: float
    upsilon: float
    e_r_low: float
    e_r_high: float
    range_low: float
    range_high: float
    beta_bound: float
    z_low: float
    z_high: float

    @property
    def covers(self) -> bool:
        """Tell whether the envelope is finite and strictly inside the law's barriers."""
        return math.isfinite(self.v0) and self.upsilon < 1.0


def upsilon(v0: float, p: ControllerParams) -> float:
    """Upsilon = sqrt(1 - exp(-(2 / (d k2)) V(0))) of Theorems 3 (b) and 4 (b)."""
    if not v0 >= 0.0:
        return math.nan
    return math.sqrt(-math.expm1(-2.0 * v0 / (p.desired_radius * p.k2)))


def certificate(v0: float, p: ControllerParams) -> Certificate:
    """
    Bounds from V(0) (V1 for control_1, V2 for control_2).

    e_r in [-delta_a Upsilon, delta_b Upsilon] (eq. range_error_bound_2), the range
    envelope [r_i + delta_a (1 - Upsilon), r_o - delta_b (1 - Upsilon)] (eq. range_bound_2)
    with the law's barriers (barrier_margin included), |beta| <= alpha1^-1(V(0) / (d k1))
    (eq. beta_bound) and chi_low <= |z| <= chi_high (eq. chi_bounds).
    """
    ups = upsilon(v0, p)
    da, db, d = p.delta_a, p.delta_b, p.desired_radius
    low, high = d - da, d + db
    r_low, r_high = low + da * (1.0 - ups), high - db * (1.0 - ups)
    fn = design_function(p.design_function, p.design_power)
    if p.law == 'range_only':
        b = fn.inverse_integral(v0 / (d * p.k1))
        z_low = (0.5 * r_low ** 2 - b) / p.kappa
        z_high = (0.5 * r_high ** 2 + b) / p.kappa
    else:
        b, z_low, z_high = math.nan, math.nan, math.nan
    return Certificate(v0, ups, -da * ups, db * ups, r_low, r_high, b, z_low, z_high)


def initial_v(ebar_sq: float, r0: float, beta0: float, p: ControllerParams) -> float:
    """
    V(0) from |ebar(0)|^2, r(0) and beta(0): V2 for range_only, V1 for range_rate.

    With the damping boost the z part is (d k1 / lambda0) I(lambda0 beta0), lambda0 the
    boost at r(0) (the filtered range starts there).
    """
    d = p.desired_radius
    v = 0.5 * ebar_sq + d * p.k2 * potential(r0 - d, p.delta_a, p.delta_b)
    if p.law == 'range_only':
        integral = design_function(p.design_function, p.design_power).integral
        v += d * p.k1 * storage(beta0, law.Law(p).boost(r0), integral)
    return v


def worst_case(r0: float, z0: float, p: ControllerParams) -> Certificate:
    """
    Certificate for an unknown heading from the first range r0 (m) and z(0).

    Uses |ebar(0)|^2 <= (r0 + d)^2 and beta(0) = -kappa z0 + r0^2 / 2 (range_only).
    """
    d = p.desired_radius
    beta0 = -p.kappa * z0 + 0.5 * r0 * r0
    return certificate(initial_v((r0 + d) ** 2, r0, beta0, p), p)
