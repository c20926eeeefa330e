"""The simulated robot's scenario: start pose, target, sensing and wheels (``sim_robot``'s)."""
from __future__ import annotations

from dataclasses import dataclass
import math

from circumnav_ros.core.params import ControllerParams, parameter, Parameters, same_as
from circumnav_ros.sim.target import MOTIONS, motion


@dataclass(frozen=True)
class Scenario(Parameters):
    """
    Start pose, target, sensing and wheels of one closed-loop run (SI units, radians).

    Field names are the ``sim_robot`` node's parameter names (``duration`` is offline only);
    the robot's hardware (``wheel_base``, ``max_wheel_speed``) is declared once, as the
    controller's parameters.
    """

    initial_x: float = parameter(1.3, 'initial x position', 'm', -1e3, 1e3)
    initial_y: float = parameter(0.25, 'initial y position', 'm', -1e3, 1e3)
    initial_yaw: float = parameter(math.radians(25.0), 'initial heading', 'rad', -10.0, 10.0)
    target_x: float = parameter(0.0, 'target x position at t = 0 (circle: the centre)', 'm',
                                -1e3, 1e3)
    target_y: float = parameter(0.0, 'target y position at t = 0 (circle: the centre)', 'm',
                                -1e3, 1e3)
    target_motion: str = parameter('static', 'how the target moves (sim.target)', '',
                                   choices=MOTIONS)
    target_vx: float = parameter(0.0, 'constant: target velocity, x', 'm/s', -10.0, 10.0)
    target_vy: float = parameter(0.0, 'constant: target velocity, y', 'm/s', -10.0, 10.0)
    target_orbit_radius: float = parameter(0.5, 'circle: radius of the target\'s circle', 'm',
                                           1e-3, 1e3)
    target_speed: float = parameter(0.0, 'circle, random: target speed (random: its bound)',
                                    'm/s', 0.0, 10.0)
    range_rate_hz: float = parameter(100.0, 'range sample rate (one simulation step per '
                                     'sample)', 'Hz', 0.1, 1e4)
    noise_std: float = parameter(0.0, 'Gaussian range noise sigma', 'm', 0.0, 10.0)
    dropout: float = parameter(0.0, 'probability that a range sample is not published', '',
                               0.0, 0.99)
    latency: float = parameter(0.0, 'delay before a command takes effect within a step '
                               '(< 1/range_rate_hz)', 's', 0.0, 1.0)
    cmd_timeout: float = parameter(1.0, 'stop when no command arrives for this long', 's',
                                   0.001, 60.0)
    limit_wheels: bool = parameter(True, 'clip each wheel to max_wheel_speed as hardware '
                                   'does')
    wheel_base: float = same_as(ControllerParams, 'wheel_base')
    max_wheel_speed: float = same_as(ControllerParams, 'max_wheel_speed')
    seed: int = parameter(0, 'seed of the noise and dropout streams', '', 0, 2 ** 31 - 1)
    duration: float = parameter(60.0, 'simulated time of an offline run', 's', 1e-3, 1e7,
                                ros=False)

    def rules(self) -> list[str]:
        """Return the cross-field rules this scenario breaks."""
        if not self.latency < 1.0 / self.range_rate_hz:
            return [f'latency: must be < 1/range_rate_hz ({1.0 / self.range_rate_hz:g} s) '
                    f'(got {self.latency!r})']
        return []

    @property
    def steps(self) -> int:
        """Return the samples of a run: t = 0 to ``duration`` at ``range_rate_hz``, both ends."""
        return int(round(self.duration * self.range_rate_hz)) + 1

    @property
    def initial_range(self) -> float:
        """Return the true range at t = 0 (m), to the target's start (``target_start``)."""
        tx, ty = self.target_start
        return math.hypot(self.initial_x - tx, self.initial_y - ty)

    @property
    def target_start(self) -> tuple[float, float]:
        """Return the target's position at t = 0 (m)."""
        pose = motion(self).pose
        return pose[0], pose[1]
