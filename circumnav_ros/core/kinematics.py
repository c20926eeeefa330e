"""Differential-drive kinematics and the ceilings no command exceeds (SI units)."""
from __future__ import annotations

from typing import Any

from circumnav_ros.core.xp import SCALAR

# rad/s: no command turns faster, whatever the saturation (``none`` is the law as written, for
# simulation); far above what the law asks inside the annulus, below what would overflow
# downstream (wheel speeds, joint velocities in rad/s)
TURN_RATE_CEILING = 1.0e4
# m/s: no simulated robot moves faster (the controller's speed is at most 5 m/s)
SPEED_CEILING = 100.0


def wheel_speeds(v: Any, omega: Any, wheel_base: float) -> tuple[Any, Any]:
    """Return (v_left, v_right) = (v - (L/2) omega, v + (L/2) omega) in m/s."""
    half = 0.5 * wheel_base * omega
    return v - half, v + half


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
