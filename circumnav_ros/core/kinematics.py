"""Differential-drive kinematics, wheel-speed saturation and the exact unicycle step."""
from __future__ import annotations

import math

# rad/s: no command turns faster, whatever the saturation (``none`` is the law as written, for
# simulation); far above what the law asks inside the annulus, below what would overflow
# downstream (wheel speeds, joint velocities in rad/s)
TURN_RATE_CEILING = 1.0e4
# m/s: no simulated robot moves faster (the controller's speed is at most 5 m/s)
SPEED_CEILING = 100.0


def wheel_speeds(v: float, omega: float, wheel_base: float) -> tuple[float, float]:
    """Return (v_left, v_right) = (v - (L/2) omega, v + (L/2) omega) in m/s."""
    half = 0.5 * wheel_base * omega
    return v - half, v + half


def body_speeds(v_left: float, v_right: float, wheel_base: float) -> tuple[float, float]:
    """Return (v, omega) from the wheel speeds (inverse of ``wheel_speeds``)."""
    return 0.5 * (v_left + v_right), (v_right - v_left) / wheel_base


def saturate(v: float, omega: float, wheel_base: float, max_wheel_speed: float,
             policy: str) -> tuple[float, float, float]:
    """
    Fit a command (v, omega) within the wheel limit.

    Parameters
    ----------
    v, omega : float
        Requested speed (m/s) and turn rate (rad/s).
    wheel_base, max_wheel_speed : float
        L (m) and the per-wheel limit (m/s).
    policy : str
        ``scale``: v and omega multiplied by one factor so that the faster wheel is at the
        limit (keeps the path's curvature, hence V2 non-increasing); ``clip``: omega clipped,
        v kept; ``none``: unchanged. In every case omega is clipped to
        +-``TURN_RATE_CEILING`` (an infinite omega gives the ceiling).

    Returns
    -------
    v, omega, factor : float
        The command and the factor applied (1 unless ``scale`` had to scale).

    """
    if policy == 'none':
        return v, min(max(omega, -TURN_RATE_CEILING), TURN_RATE_CEILING), 1.0
    half_l = 0.5 * wheel_base
    if policy == 'scale':
        if math.isinf(omega):
            spin = min(max_wheel_speed / half_l, TURN_RATE_CEILING)
            return 0.0, math.copysign(spin, omega), 0.0
        factor = min(1.0, max_wheel_speed / (abs(v) + half_l * abs(omega)))
        if abs(omega) * factor > TURN_RATE_CEILING:
            factor = TURN_RATE_CEILING / abs(omega)
        if factor == 1.0:
            return v, omega, 1.0
        return v * factor, omega * factor, factor
    if policy == 'clip':
        limit = min(max(max_wheel_speed - abs(v), 0.0) / half_l, TURN_RATE_CEILING)
        return v, min(max(omega, -limit), limit), 1.0
    raise ValueError(f'saturation: must be one of scale, clip, none (got {policy!r})')


def wheel_limit(v: float, omega: float, wheel_base: float,
                max_wheel_speed: float) -> tuple[float, float]:
    """Clip each wheel to +-max_wheel_speed as motor hardware does; return (v, omega)."""
    v_left, v_right = wheel_speeds(v, omega, wheel_base)
    v_left = min(max(v_left, -max_wheel_speed), max_wheel_speed)
    v_right = min(max(v_right, -max_wheel_speed), max_wheel_speed)
    return body_speeds(v_left, v_right, wheel_base)


def arc_step(x: float, y: float, theta: float, v: float, omega: float,
             dt: float) -> tuple[float, float, float]:
    """
    Integrate the unicycle (eq. system_model) exactly over ``dt`` with (v, omega) held.

    The path is a circular arc of radius v/omega, a straight line as omega -> 0 (a series
    expansion keeps the step accurate for tiny omega dt). Heading is wrapped to (-pi, pi].
    """
    dtheta = omega * dt
    if abs(dtheta) < 1e-6:
        # sin(dth)/dth and (1 - cos(dth))/dth to O(dth^3)
        sinc = 1.0 - dtheta * dtheta / 6.0
        cosc = 0.5 * dtheta * (1.0 - dtheta * dtheta / 12.0)
    else:
        sinc = math.sin(dtheta) / dtheta
        cosc = (1.0 - math.cos(dtheta)) / dtheta
    c, s = math.cos(theta), math.sin(theta)
    dist = v * dt
    x += dist * (sinc * c - cosc * s)
    y += dist * (sinc * s + cosc * c)
    theta = math.remainder(theta + dtheta, math.tau)
    return x, y, theta
