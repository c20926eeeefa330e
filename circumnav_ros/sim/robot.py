"""
One simulated robot: its pose, the command in force, what its range sensor gives.

A command is wheel-limited as motor hardware does (``plant.executed``); a non-finite one is
refused. It takes effect ``latency`` after it arrives within the step (``plant.step``), and
the robot stops once no command arrived for ``cmd_timeout``. The sensor gives the true range
and range rate to the target and the measured range (noise and dropout from the robot's own
streams, ``sim.streams``; None when dropped). ``sim.world.World`` steps one robot (the scalar
loop, ``sim_robot``) or several (the fleet, ``fleet_sim``) around one target.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from circumnav_ros.sim import plant
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.sim.streams import Draws, DROPOUT, NOISE, stream

Pose = tuple[float, float, float, float]  # (x, y, cos yaw, sin yaw)
_new = tuple.__new__  # builds a Reading without NamedTuple's argument parsing (each step)


class Reading(NamedTuple):
    """What a robot's range sensor gives at one step (m, m/s)."""

    range: float  # the true range to the target
    measured: float | None  # the range it publishes; None: dropped
    rate: float  # the true range rate (the robot moving at its command in force)


class Robot:
    """
    A simulated unicycle: its pose, the command in force, its range draws.

    Parameters
    ----------
    scenario : Scenario
        Sensing (noise, dropout), latency, wheels and ``cmd_timeout``.
    pose : Pose
        Start pose (x, y, cos yaw, sin yaw), m.
    seed : int
        Seed of the robot's noise and dropout streams.

    """

    def __init__(self, scenario: Scenario, pose: Pose, seed: int) -> None:
        self.scenario = scenario
        self.pose = pose
        self.v_held = self.w_held = 0.0  # in force at the start of the current step
        self.v_cmd = self.w_cmd = 0.0    # the latest command (wheel-limited)
        self.commands = 0
        self.last_cmd_t = 0.0
        self._noise = Draws([stream(seed, NOISE)], 'standard_normal', scale=scenario.noise_std)
        self._drop = Draws([stream(seed, DROPOUT)], 'random')

    def command(self, v: float, w: float, t: float) -> bool:
        """Take a command at simulated time ``t`` (m/s, rad/s, s); False if non-finite: ignored."""
        if not (math.isfinite(v) and math.isfinite(w)):
            return False
        s = self.scenario
        self.v_cmd, self.w_cmd = plant.executed(v, w, s.limit_wheels, s.wheel_base,
                                                s.max_wheel_speed)
        self.commands += 1
        self.last_cmd_t = t
        return True

    def executing(self, t: float) -> tuple[float, float]:
        """Return the command the robot executes from ``t`` on: zero once it is stale."""
        if t - self.last_cmd_t > self.scenario.cmd_timeout:
            return 0.0, 0.0
        return self.v_cmd, self.w_cmd

    def advance(self, t: float, dt: float) -> None:
        """Integrate one step from ``t`` (s): the held command for the latency, then the new."""
        new = self.v_cmd, self.w_cmd = self.executing(t)
        self.pose = plant.step(self.pose, (self.v_held, self.w_held), new, dt,
                               self.scenario.latency)
        self.v_held, self.w_held = new

    def sense(self, target: Pose, target_speed: float, redraw: bool = True) -> Reading:
        """
        Return the reading of the range to ``target`` (moving at ``target_speed``, m/s).

        ``redraw=False`` reuses the step's noise and dropout (a step sent again).
        """
        x, y, c, s = self.pose
        tx, ty, tc, ts = target
        r = plant.sensed_range(x, y, tx, ty)
        if redraw or not self._noise.drawn:
            noise, drop = self._noise.next_value(), self._drop.next_value()
        else:
            noise, drop = self._noise.last_value(), self._drop.last_value()
        rate = plant.range_rate(x, y, c, s, self.v_held, tx, ty, r, target_speed * tc,
                                target_speed * ts) if r > 0.0 else 0.0
        measured = None if drop < self.scenario.dropout else r + noise
        return _new(Reading, (r, measured, rate))
