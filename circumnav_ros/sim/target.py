"""
The target's motion, one model for the scalar loop, the batch simulator and ``sim_robot``.

The target is a unicycle driven by (speed, turn rate), so it moves by ``plant.arc``, the
robot's own exact step:

- ``static``: speed 0, at (target_x, target_y);
- ``constant``: from (target_x, target_y) at the velocity (target_vx, target_vy);
- ``circle``: around the centre (target_x, target_y) on a circle of radius
  ``target_orbit_radius`` at ``target_speed``, counter-clockwise, from the point
  (target_x + target_orbit_radius, target_y);
- ``random``: from (target_x, target_y) at ``target_speed`` with a heading that walks at
  random (diffusion ``RANDOM_TURN_DIFFUSION``; a fresh turn rate each sample period from
  the run's target stream), so its speed never exceeds ``target_speed``.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from circumnav_ros.core.xp import SCALAR
from circumnav_ros.sim import plant

MOTIONS = ('static', 'constant', 'circle', 'random')
RANDOM_TURN_DIFFUSION = 1.0  # rad^2/s: the random walk's heading variance grows this fast


class Motion(NamedTuple):
    """A target motion: start pose (plant form), speed (m/s), turn rate (rad/s), kind."""

    pose: tuple[Any, Any, Any, Any]
    speed: float
    turn: float
    kind: str


def motion(scenario: Any, heading: Any = None, xp: Any = SCALAR) -> Motion:
    """
    Return the target motion of a scenario (a ``Scenario``: its ``target_*`` fields).

    ``heading`` (rad, a float or an array, one per run) replaces the direction of a
    ``constant`` velocity at the same speed (the preflight's spread of directions).
    """
    kind = scenario.target_motion
    x, y = scenario.target_x, scenario.target_y
    if kind == 'constant':
        speed = math.hypot(scenario.target_vx, scenario.target_vy)
        if heading is None:
            heading = math.atan2(scenario.target_vy, scenario.target_vx)
        return Motion((x, y, xp.cos(heading), xp.sin(heading)), speed, 0.0, kind)
    if kind == 'circle':
        radius = scenario.target_orbit_radius
        return Motion((x + radius, y, 0.0, 1.0), scenario.target_speed,
                      scenario.target_speed / radius, kind)
    if kind == 'random':
        return Motion((x, y, 1.0, 0.0), scenario.target_speed, 0.0, kind)
    return Motion((x, y, 1.0, 0.0), 0.0, 0.0, kind)


def turn_scale(dt: float) -> float:
    """Return the standard deviation of the random walk's turn rate over a period ``dt``."""
    return math.sqrt(RANDOM_TURN_DIFFUSION / dt)


def step(m: Motion, pose: tuple[Any, Any, Any, Any], dt: float, draw: Any = 0.0,
         xp: Any = SCALAR, period: float | None = None) -> tuple[Any, Any, Any, Any]:
    """
    Return the target pose ``dt`` s later, within one sample ``period`` (``dt`` itself).

    ``draw`` is the standard normal draw of the period (``random`` only: its turn rate is
    ``draw * turn_scale(period)`` for the whole period; a part of a period, ``dt`` <
    ``period``, moves the target part of the way: a range measured within the period).
    """
    if m.speed == 0.0:
        return pose
    turn = draw * turn_scale(dt if period is None else period) if m.kind == 'random' \
        else m.turn
    return plant.arc(*pose, m.speed, turn, dt, xp)


def path(m: Motion, n: int, dt: float, draws: np.ndarray | None = None
         ) -> tuple[np.ndarray, np.ndarray]:
    """Return the target's (x, y) at t = k dt for k < n (the scalar loops' whole run)."""
    xs, ys = np.empty(n), np.empty(n)
    pose = m.pose
    for k in range(n):
        xs[k], ys[k] = pose[0], pose[1]
        pose = step(m, pose, dt, 0.0 if draws is None else float(draws[k]))
    return xs, ys
