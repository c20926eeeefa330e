"""The two control laws of the paper: eq. (control_1) and eq. (control_2a, control_2b)."""
from __future__ import annotations

import math
from typing import Callable

from circumnav_ros.core.barrier import eta


def turn_rate(r: float, s: float, v: float, d: float, k1: float, k2: float,
              omega_fn: Callable[[float], float], delta_a: float, delta_b: float) -> float:
    """
    Turn rate omega of eq. (control_1) / (control_2a).

    omega = v/d + v k1 Omega(s) + v k2 ((r - d)/r) eta(r), with s = r rdot for
    eq. (control_1) and s = beta = -kappa z + y for eq. (control_2a). Units: r, d in m,
    v in m/s, result in rad/s; +-inf at or beyond a barrier.
    """
    e_r = r - d
    return v / d + v * k1 * omega_fn(s) + v * k2 * (e_r / r) * eta(e_r, delta_a, delta_b)


def output(r: float) -> float:
    """Output y = r^2 / 2 of the dynamic output feedback (section III-B)."""
    return 0.5 * r * r


def beta(z: float, r: float, kappa: float) -> float:
    """Signal beta = -kappa z + y (eq. beta_dynamics), the range-only stand-in for r rdot."""
    return -kappa * z + 0.5 * r * r


def z_step(z: float, y: float, kappa: float, dt: float) -> float:
    """
    Advance z' = -kappa z + y (eq. control_2b) exactly over ``dt`` with y held (zero-order hold).

    z(t + dt) = exp(-kappa dt) z(t) + (1 - exp(-kappa dt)) y / kappa.

    Raises
    ------
    ValueError
        When dt <= 0 or any input is not finite: such a step is never integrated.

    """
    if not (dt > 0.0 and math.isfinite(dt) and math.isfinite(z) and math.isfinite(y)
            and kappa > 0.0 and math.isfinite(kappa)):
        raise ValueError(f'z_step needs finite z, y, kappa > 0 and dt > 0 '
                         f'(got z={z}, y={y}, kappa={kappa}, dt={dt})')
    decay = math.exp(-kappa * dt)
    return decay * z + (1.0 - decay) * y / kappa
