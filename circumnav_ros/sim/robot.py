"""
One simulated robot: its pose, the commands in flight and in force, what its sensor gives.

A command is wheel-limited as motor hardware does (``plant.executed``); a non-finite one is
refused. It travels the link (``sim.sensing``: ``latency + actuation_delay``, a spike now
and then) and takes effect when it arrives, within the step (``plant.advance``); of
commands that arrive out of order the last to arrive is applied. The robot stops once no
command arrived for ``cmd_timeout``. The sensor gives the true range and range rate to the
target and the measured range of the pose ``measurement_latency`` before (bias, AR(1)
noise, NLOS outliers, dropouts in bursts; None when lost), from the robot's own streams
(``sim.streams``). ``sim.world.World`` steps one robot (the scalar loop, ``sim_robot``) or
several (the fleet, ``fleet_sim``) around one target; ``sim.batch`` is its vector form.
"""
from __future__ import annotations

from collections import deque
import math
from typing import NamedTuple

from circumnav_ros.sim import plant, sensing
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.sim.streams import (DELAY, Draws, DROPOUT, NOISE, OUTLIER, OUTLIER_SIZE,
                                       stream)

Pose = tuple[float, float, float, float]  # (x, y, cos yaw, sin yaw)
_new = tuple.__new__  # builds a Reading without NamedTuple's argument parsing (each step)


class Reading(NamedTuple):
    """What a robot's range sensor gives at one step (m, m/s, s)."""

    range: float  # the true range to the target now
    measured: float | None  # the range it publishes; None: lost (or not yet measured)
    rate: float  # the true range rate at the measurement (the robot at its command in force)
    stamp: float  # when the published range was taken (the step's time minus the latency)


class Robot:
    """
    A simulated unicycle: its pose, the commands in flight and in force, its sensor.

    Parameters
    ----------
    scenario : Scenario
        The sensor and the link (``sim.sensing``), the wheels and ``cmd_timeout``.
    pose : Pose
        Start pose (x, y, cos yaw, sin yaw), m.
    seed : int
        Seed of the robot's streams (noise, dropout, outliers, delays).

    """

    def __init__(self, scenario: Scenario, pose: Pose, seed: int) -> None:
        s = scenario
        self.scenario = s
        self.pose = pose
        self.dt = 1.0 / s.range_rate_hz
        self.k = 0  # the robot's step
        self.v_held = self.w_held = 0.0  # in force at the start of the current step
        self.v_cmd = self.w_cmd = 0.0    # the latest command taken (wheel-limited)
        self.commands = 0
        self.last_arrival = 0.0  # when the last command took effect (cmd_timeout)
        self._in_flight: list[tuple[int, float, int, float, float]] = []
        self._sent = 0  # commands sent: ties of arrival go to the later one
        self._noise = Draws(stream(seed, NOISE), 'standard_normal', scale=s.noise_std)
        self._drop = Draws(stream(seed, DROPOUT), 'random')
        self._noise_state = 0.0
        self._lost = False
        self._gain = sensing.innovation_gain(s.noise_correlation)
        self._stay, self._enter = sensing.burst_chances(s.dropout, s.dropout_burst)
        self._outliers = s.outlier_probability > 0.0
        if self._outliers:
            self._outlier = Draws(stream(seed, OUTLIER), 'random')
            self._outlier_size = Draws(stream(seed, OUTLIER_SIZE), 'standard_exponential')
        self._spikes = s.delay_spike_probability > 0.0
        if self._spikes:
            self._delay_draw = Draws(stream(seed, DELAY), 'random')
        self._arrival = sensing.arrival(s.command_delay, self.dt)
        self._spiked = sensing.arrival(s.command_delay + s.delay_spike_size, self.dt)
        self._step_arrival = self._arrival  # of a command sent in the current step
        self._late, self._offset = sensing.sensing_offset(s.measurement_latency, self.dt)
        # with a latency, the ranges measured on the way, not yet delivered (oldest first)
        self._record = None if s.measurement_latency == 0.0 else self._offset
        self._measured: deque[tuple[float, float]] = deque()
        self._taken: tuple[float, float] | None = None  # (range, rate) of the step's reading
        self._extra = 0.0

    def command(self, v: float, w: float, t: float) -> bool:
        """Take a command at simulated time ``t`` (m/s, rad/s, s); False if non-finite: ignored."""
        if not (math.isfinite(v) and math.isfinite(w)):
            return False
        s = self.scenario
        self.v_cmd, self.w_cmd = plant.executed(v, w, s.limit_wheels, s.wheel_base,
                                                s.max_wheel_speed)
        periods, offset = self._step_arrival
        self._in_flight.append((self.k + periods, offset, self._sent, self.v_cmd, self.w_cmd))
        self._sent += 1
        self.commands += 1
        return True

    def stale(self, t: float) -> bool:
        """Tell whether no command took effect for longer than ``cmd_timeout`` at ``t``."""
        return t - self.last_arrival > self.scenario.cmd_timeout

    def stop(self) -> None:
        """Stop where it is, now: no command in force, none in flight."""
        self.v_held = self.w_held = self.v_cmd = self.w_cmd = 0.0
        self._in_flight = []

    def place(self, pose: Pose) -> None:
        """Set the robot down at ``pose``, stopped; ranges taken before are forgotten."""
        self.stop()
        self.pose = pose
        self._measured.clear()
        self._taken = None

    def commanded(self, t: float) -> tuple[float, float]:
        """Return the latest command taken (wheel-limited), zero once the robot is stale."""
        return (0.0, 0.0) if self.stale(t) else (self.v_cmd, self.w_cmd)

    def advance(self, t: float, dt: float, target: Pose, target_speed: float,
                move_target=None) -> None:
        """
        Integrate one step from ``t`` (s): each command that arrives on the way takes over.

        The robot starts the step with the command in force (zero once stale). With a
        measurement latency, the range of a later step is taken on the way, to ``target``
        moved there by ``move_target(target, seconds)`` (None: a static target).
        """
        if self.stale(t):
            self.v_held = self.w_held = self.v_cmd = self.w_cmd = 0.0
        k = self.k
        due = sorted((c for c in self._in_flight if c[0] == k), key=lambda c: (c[1], c[2]))
        if due:
            self._in_flight = [c for c in self._in_flight if c[0] != k]
            self.last_arrival = t + due[-1][1]
        events = [(c[1], True, c[3], c[4]) for c in due]
        self.pose, (self.v_held, self.w_held), seen = plant.advance(
            self.pose, (self.v_held, self.w_held), events, dt, self._record)
        if seen is not None:
            goal = target if move_target is None else move_target(target, self._offset)
            self._measured.append(measure(seen[0], seen[1][0], goal, target_speed))
        self.k = k + 1

    def sense(self, target: Pose, target_speed: float, redraw: bool = True) -> Reading:
        """
        Return the step's reading of the range to ``target`` (moving at ``target_speed``).

        Each step draws the sensor's noise, loss and outlier and the link's delay of a
        command sent in the step; ``redraw=False`` reuses them (a step sent again).
        """
        s = self.scenario
        if redraw or not self._noise.drawn:
            draw, u = self._noise.next_value(), self._drop.next_value()
            o, size = (self._outlier.next_value(), self._outlier_size.next_value()) \
                if self._outliers else (None, None)
            self._noise_state, self._lost, self._extra = sensing.errors(
                self._noise_state, self._lost, draw, u, o, size, s, self._gain, self._stay,
                self._enter)
            if self._spikes:
                spiked = self._delay_draw.next_value() < s.delay_spike_probability
                self._step_arrival = self._spiked if spiked else self._arrival
            if self._record is None:  # no latency: the pose now
                self._taken = measure(self.pose, self.v_held, target, target_speed)
            elif len(self._measured) >= self._late:
                self._taken = self._measured.popleft()
            else:  # nothing measured that long ago yet
                self._taken = None
        r = plant.sensed_range(self.pose[0], self.pose[1], target[0], target[1])
        stamp = self.k * self.dt - s.measurement_latency
        if self._taken is None:
            return _new(Reading, (r, None, 0.0, stamp))
        taken, rate = self._taken
        if self._lost:
            return _new(Reading, (r, None, rate, stamp))
        measured = sensing.measured(taken, s, self._noise_state, self._extra)
        return _new(Reading, (r, measured, rate, stamp))


def measure(pose: Pose, v: float, target: Pose, target_speed: float) -> tuple[float, float]:
    """Return the true (range, range rate) from ``pose`` moving at ``v`` to ``target``."""
    x, y, c, s = pose
    tx, ty, tc, ts = target
    r = plant.sensed_range(x, y, tx, ty)
    rate = plant.range_rate(x, y, c, s, v, tx, ty, r, target_speed * tc,
                            target_speed * ts) if r > 0.0 else 0.0
    return r, rate
