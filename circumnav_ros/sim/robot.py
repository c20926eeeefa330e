"""
One simulated robot of a node: the held command, the command timeout, the step, the range.

Shared by the ``sim_robot`` node (one robot) and the ``fleet_sim`` node (N robots around one
target): each command is wheel-limited as motor hardware does (``plant.executed``), a
non-finite one is refused, the robot stops after ``cmd_timeout`` without a command, steps
with ``plant.step`` (the scenario's latency), and draws one noise and one dropout value per
published step from its own streams (``plant.noise_streams``), as ``sim.closed_loop`` does.
"""
from __future__ import annotations

import math

from circumnav_ros.sim import plant
from circumnav_ros.sim.scenario import Scenario

Pose = tuple[float, float, float, float]  # (x, y, cos yaw, sin yaw)


class Robot:
    """
    A simulated unicycle: its pose, the command in force, its range draws.

    Parameters
    ----------
    scenario : Scenario
        Sensing (noise, dropout), latency and wheels; the start pose is ``pose``.
    cmd_timeout : float
        Stop when no command arrived for this long (s, simulated).
    pose : Pose
        Start pose (x, y, cos yaw, sin yaw), m.
    seed : int
        Seed of the robot's noise and dropout streams.

    """

    def __init__(self, scenario: Scenario, cmd_timeout: float, pose: Pose, seed: int) -> None:
        self.scenario = scenario
        self.cmd_timeout = cmd_timeout
        self.pose = pose
        self.noise_rng, self.drop_rng = plant.noise_streams(seed)
        self.v_held = self.w_held = 0.0  # applied over the current step
        self.v_cmd = self.w_cmd = 0.0    # latest command (wheel-limited)
        self.commands = 0
        self.last_cmd_t = 0.0
        self._draw: tuple[float, float] | None = None  # (noise, dropout) of the step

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

    def step(self, t: float, dt: float) -> None:
        """Integrate over one step from ``t`` (s) with the command in force (stopped if stale)."""
        if t - self.last_cmd_t > self.cmd_timeout:
            self.v_cmd = self.w_cmd = 0.0
        new = (self.v_cmd, self.w_cmd)
        self.pose = plant.step(self.pose, (self.v_held, self.w_held), new, dt,
                               self.scenario.latency)
        self.v_held, self.w_held = new

    def sense(self, target_x: float, target_y: float, redraw: bool = True
              ) -> tuple[float, float | None]:
        """
        Return (true range, measured range or None when dropped) to the target (m).

        ``redraw=False`` reuses the step's noise and dropout (a step sent again).
        """
        x, y = self.pose[:2]
        r = plant.sensed_range(x, y, target_x, target_y)
        if redraw or self._draw is None:
            self._draw = (self.noise_rng.standard_normal() * self.scenario.noise_std,
                          self.drop_rng.random())
        noise, u = self._draw
        return r, (None if u < self.scenario.dropout else r + noise)

    def range_rate(self, target: Pose, target_speed: float, r: float) -> float:
        """Return the true range rate (m/s) to a target moving at ``target_speed`` (m/s)."""
        if not r > 0.0:
            return 0.0
        x, y, c, s = self.pose
        tx, ty, tc, ts = target
        return plant.range_rate(x, y, c, s, self.v_held, tx, ty, r, target_speed * tc,
                                target_speed * ts)
