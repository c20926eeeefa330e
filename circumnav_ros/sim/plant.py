"""
The simulated robot, each equation once.

The exact unicycle arc (eq. system_model; ``core.kinematics.arc``, which the target speed
estimate's dead reckoning shares), the hardware's wheel limit, and what the robot senses
(range, range rate).

The pose is (x, y, c, s) with (c, s) = (cos, sin) of the heading, rotated by each step (one
transcendental per step fewer than carrying the angle). Every function takes floats
(``xp = core.xp.SCALAR``) or numpy arrays (``xp = numpy``); the scalar closed loop, the
batch simulator and the simulator nodes all step with ``advance``.
"""
from __future__ import annotations

import math
from typing import Any, Sequence


from circumnav_ros.core.kinematics import (arc, peak_wheel_speed, SPEED_CEILING,
                                           TURN_RATE_CEILING, wheel_limit)
from circumnav_ros.core.xp import SCALAR

__all__ = ['advance', 'arc', 'executed', 'heading', 'pose', 'range_rate', 'sensed_range']


def advance(pose: tuple[Any, Any, Any, Any], held: tuple[Any, Any],
            events: Sequence[tuple[float, Any, Any, Any]], dt: float,
            record: float | None = None, xp: Any = SCALAR
            ) -> tuple[tuple[Any, Any, Any, Any], tuple[Any, Any], Any]:
    """
    Integrate one sample period exactly, the command in force switching as commands arrive.

    Parameters
    ----------
    pose : (x, y, c, s)
        The pose at the start of the period.
    held : (v, omega)
        The command in force at the start (m/s, rad/s).
    events : sequence of (offset, arrived, v, omega)
        The commands that may arrive, in time order (``offset`` s into the period, 0 <=
        offset < dt; of equal offsets the later takes over); ``arrived`` says whether it
        arrives (a bool, or an array of them: one per run).
    dt : float
        The period (s).
    record : float, optional
        An offset (0 < record <= dt) at which to return the pose and the command in force
        too (a range measured then: the measurement latency).
    xp : namespace
        ``core.xp.SCALAR`` for one robot, ``numpy`` for arrays of runs.

    Returns
    -------
    pose, in_force, seen
        The pose and the command in force at the end; ``seen`` is (pose, (v, omega)) at
        ``record``, or None.

    """
    v, w = held
    elapsed = 0.0
    seen = None
    # the end of the period as a last event that brings no command (record <= dt is met)
    for offset, arrived, cv, cw in (*events, (dt, None, None, None)):
        if record is not None and seen is None and record <= offset:
            if record > elapsed:
                pose = arc(*pose, v, w, record - elapsed, xp)
                elapsed = record
            seen = (pose, (v, w))
        if offset > elapsed:
            pose = arc(*pose, v, w, offset - elapsed, xp)
            elapsed = offset
        if arrived is not None:
            v, w = xp.where(arrived, cv, v), xp.where(arrived, cw, w)
    return pose, (v, w), seen


def executed(v: Any, omega: Any, limit_wheels: bool, wheel_base: float,
             max_wheel_speed: float, xp: Any = SCALAR) -> tuple[Any, Any]:
    """
    Return the (v, omega) the robot executes for a command (m/s, rad/s).

    Each wheel is clipped to ``max_wheel_speed`` when ``limit_wheels`` (as motor hardware
    does); in any case speed and turn rate are clipped to the plant's ceilings
    (``kinematics.SPEED_CEILING``, ``TURN_RATE_CEILING``), so that no command, however
    absurd, makes the pose non-finite.
    """
    if limit_wheels:
        over = peak_wheel_speed(v, omega, wheel_base) > max_wheel_speed
        if xp.any(over):
            lv, lw = wheel_limit(v, omega, wheel_base, max_wheel_speed, xp)
            v, omega = xp.where(over, lv, v), xp.where(over, lw, omega)
    return (xp.clip(v, -SPEED_CEILING, SPEED_CEILING),
            xp.clip(omega, -TURN_RATE_CEILING, TURN_RATE_CEILING))


def sensed_range(x: Any, y: Any, target_x: Any, target_y: Any, xp: Any = SCALAR) -> Any:
    """Return the true range r = |p - p_T| (m)."""
    ex, ey = x - target_x, y - target_y
    return xp.sqrt(ex * ex + ey * ey)


def range_rate(x: Any, y: Any, c: Any, s: Any, v: Any, target_x: Any, target_y: Any,
               r: Any, target_vx: Any = 0.0, target_vy: Any = 0.0) -> Any:
    """
    Return the true range rate (m/s): rdot = (v heading - u) . e / r, e = p - p_T.

    Eq. (range_dynamics) for a static target (u = 0); ``target_vx``, ``target_vy`` are the
    target's velocity u.
    """
    return ((v * c - target_vx) * (x - target_x) + (v * s - target_vy) * (y - target_y)) / r


def heading(c: Any, s: Any, xp: Any = SCALAR) -> Any:
    """Return the heading angle atan2(s, c) in (-pi, pi]."""
    return xp.arctan2(s, c)


def pose(x: float, y: float, yaw: float) -> tuple[float, float, float, float]:
    """Return (x, y, cos yaw, sin yaw), the plant pose of a start pose."""
    return x, y, math.cos(yaw), math.sin(yaw)
