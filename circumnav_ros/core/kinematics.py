"""Differential-drive kinematics and the ceilings no command exceeds (SI units)."""
from __future__ import annotations

from typing import Any

import numpy as np

from circumnav_ros.core.xp import SCALAR

# rad/s: no command turns faster, whatever the saturation (``none`` is the law as written, for
# simulation); far above what the law asks inside the annulus, below what would overflow
# downstream (wheel speeds, joint velocities in rad/s)
TURN_RATE_CEILING = 1.0e4
# m/s: no simulated robot moves faster (the controller's speed is at most 5 m/s)
SPEED_CEILING = 100.0
SERIES = 1e-6  # |omega dt| below this: the arc's series expansion (no 0 / 0)
COS_FROM_SIN = 1.5  # |omega dt| up to this: cos from sin, sqrt(1 - sin^2) (cos >= 0 there)


def wheel_speeds(v: Any, omega: Any, wheel_base: float) -> tuple[Any, Any]:
    """Return (v_left, v_right) = (v - (L/2) omega, v + (L/2) omega) in m/s."""
    half = 0.5 * wheel_base * omega
    return v - half, v + half


def peak_wheel_speed(v: Any, omega: Any, wheel_base: float) -> Any:
    """Return the faster wheel's speed |v| + (L/2)|omega| (m/s) of the command (v, omega)."""
    return abs(v) + 0.5 * wheel_base * abs(omega)


def body_speeds(v_left: Any, v_right: Any, wheel_base: float) -> tuple[Any, Any]:
    """Return (v, omega) from the wheel speeds (inverse of ``wheel_speeds``)."""
    return 0.5 * (v_left + v_right), (v_right - v_left) / wheel_base


def wheel_limit(v: Any, omega: Any, wheel_base: float, max_wheel_speed: float,
                xp: Any = SCALAR) -> tuple[Any, Any]:
    """Clip each wheel to +-max_wheel_speed as motor hardware does; return (v, omega)."""
    left, right = wheel_speeds(v, omega, wheel_base)
    left = xp.clip(left, -max_wheel_speed, max_wheel_speed)
    right = xp.clip(right, -max_wheel_speed, max_wheel_speed)
    return body_speeds(left, right, wheel_base)


def arc(x: Any, y: Any, c: Any, s: Any, v: Any, omega: Any, dt: float,
        xp: Any = SCALAR) -> tuple[Any, Any, Any, Any]:
    """
    Integrate the unicycle exactly over ``dt`` with (v, omega) held; return (x, y, c, s).

    The path is a circular arc: x += v dt (sinc c - cosc s), y += v dt (sinc s + cosc c)
    with sinc = sin(omega dt) / (omega dt), cosc = (1 - cos(omega dt)) / (omega dt) (their
    series to O(dth^3) for tiny turns, so the step is continuous as omega -> 0), and the
    heading (c, s) rotated by omega dt.
    """
    dth = omega * dt
    sin_d = xp.sin(dth)
    size = abs(dth)
    if xp.all(size <= COS_FROM_SIN):
        cos_d = xp.sqrt(1.0 - sin_d * sin_d)
    else:
        cos_d = xp.where(size <= COS_FROM_SIN, xp.sqrt(xp.maximum(1.0 - sin_d * sin_d, 0.0)),
                         xp.cos(dth))
    small = size < SERIES
    if xp.any(small):
        if np.ndim(dth):  # arrays: the few tiny turns (a robot standing still) by index
            tiny = np.flatnonzero(small)
            safe = np.array(dth)
            safe[tiny] = 1.0
            sinc, cosc = sin_d / safe, (1.0 - cos_d) / safe
            d = dth[tiny]
            sinc[tiny] = 1.0 - d * d / 6.0
            cosc[tiny] = 0.5 * d * (1.0 - d * d / 12.0)
        else:
            sinc = 1.0 - dth * dth / 6.0
            cosc = 0.5 * dth * (1.0 - dth * dth / 12.0)
    else:
        sinc, cosc = sin_d / dth, (1.0 - cos_d) / dth
    dist = v * dt
    return (x + dist * (sinc * c - cosc * s), y + dist * (sinc * s + cosc * c),
            c * cos_d - s * sin_d, s * cos_d + c * sin_d)
