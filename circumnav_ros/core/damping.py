"""
Damping boost near the barriers: a state-dependent gain lambda on the argument of Omega.

The range-only law (eq. control_2a) becomes

    omega = v/d + v k1 Omega(lambda beta) + v k2 ((r - d)/r) eta(r),

with beta = -kappa z + y as in the paper and lambda >= 1 a function of a low-passed range
r_f (the controller's own state):

    lambda(r_f) = min(limit, 1 + B (kappa k2 / k1) e^2 / (delta^2 - e^2)),  e = r_f - d,

so lambda = 1 (the paper's law) on the circle and grows towards the barriers, where the
barrier term would otherwise swamp k1 Omega(beta) and trap the robot in tight loops.

The Lyapunov function becomes V2 = V1 + (d k1 / lambda) I(lambda beta) with I = int Omega
(``storage``). When lambda rises, beta is scaled down so that lambda beta is unchanged
(``ratchet``: z moves towards y / kappa); the storage then falls, and it falls as well when
lambda decreases at fixed beta. So dV2/dt <= -d kappa k1 rho beta Omega(lambda beta) <= 0
(docs/design.md, section 4).
"""
from __future__ import annotations

import math

import numpy as np

from circumnav_ros.core.barrier import array_clamped, clamped
from circumnav_ros.core.params import ControllerParams


def boost_scale(p: ControllerParams) -> float:
    """Return B kappa k2 / k1: the coefficient of e^2 / (delta^2 - e^2) in lambda."""
    return p.damping_boost * p.kappa * p.k2 / p.k1


def gain(r_f: float, p: ControllerParams) -> float:
    """
    Return lambda(r_f) for the filtered range ``r_f`` (m).

    e = r_f - d is clamped inside the law's barriers (``barrier.clamped``), so lambda reaches
    ``damping_boost_limit`` at and beyond a barrier.
    """
    b = boost_scale(p)
    if b == 0.0:
        return 1.0
    e, delta = clamped(r_f - p.desired_radius, p.delta_a, p.delta_b)
    return min(p.damping_boost_limit, 1.0 + b * e * e / (delta * delta - e * e))


def array_gain(r_f: np.ndarray, p: ControllerParams) -> np.ndarray:
    """Return ``gain`` for an array of filtered ranges."""
    b = boost_scale(p)
    if b == 0.0:
        return np.ones_like(r_f)
    e, delta_sq = array_clamped(r_f - p.desired_radius, p.delta_a, p.delta_b)
    e2 = e * e
    return np.minimum(p.damping_boost_limit, 1.0 + b * e2 / (delta_sq - e2))


def filter_weight(dt: float, tau: float) -> float:
    """Return the weight 1 - exp(-dt / tau) of a new range in r_f (1 when tau = 0)."""
    return 1.0 if tau <= 0.0 else -math.expm1(-dt / tau)


def ratchet(beta: float, previous: float, current: float) -> float:
    """Return beta scaled by previous / current when lambda rose, so lambda beta is kept."""
    return beta * (previous / current) if current > previous else beta


def storage(beta: float, lam: float, integral) -> float:
    """Return (1 / lambda) I(lambda beta): the z part of V2 with the boost, divided by d k1."""
    return integral(lam * beta) / lam
