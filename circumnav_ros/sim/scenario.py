"""The simulated robot's scenario: start pose, target, sensing and wheels (``sim_robot``'s)."""
from __future__ import annotations

from dataclasses import dataclass
import math

from circumnav_ros.core.params import ControllerParams, parameter, Parameters, same_as
from circumnav_ros.sim.sensing import DEFAULT_PROFILE, PROFILE_NAMES, PROFILES
from circumnav_ros.sim.target import MOTIONS, motion


@dataclass(frozen=True)
class Scenario(Parameters):
    """
    Start pose, target, sensing and wheels of one closed-loop run (SI units, radians).

    Field names are the ``sim_robot`` node's parameter names (``duration`` is offline only);
    the robot's hardware (``wheel_base``, ``max_wheel_speed``) is declared once, as the
    controller's parameters. The sensor and the link (``sim.sensing``): ``sensor_profile``
    and the fields it sets (``with_profile``).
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
    sensor_profile: str = parameter(DEFAULT_PROFILE, 'the sensor-and-link model the fields below '
                                    'start from (sim.sensing; a field given beside it '
                                    'overrides it)', choices=PROFILE_NAMES)
    range_rate_hz: float = parameter(100.0, 'range sample rate (one simulation step per '
                                     'sample)', 'Hz', 0.1, 1e4)
    noise_std: float = parameter(0.0, 'Gaussian range noise sigma', 'm', 0.0, 10.0)
    noise_correlation: float = parameter(0.0, 'lag-1 autocorrelation of the range noise from '
                                         'one range to the next (an AR(1) process)', '', 0.0,
                                         0.99)
    range_bias: float = parameter(0.0, 'constant error added to every range (UWB: before '
                                  'antenna-delay calibration)', 'm', -10.0, 10.0)
    outlier_probability: float = parameter(0.0, 'probability that a range is an NLOS outlier '
                                           '(always longer)', '', 0.0, 0.5)
    outlier_scale: float = parameter(0.3, 'mean extra range of an outlier (exponential)', 'm',
                                     0.0, 10.0)
    dropout: float = parameter(0.0, 'probability that a range sample is not published', '',
                               0.0, 0.99)
    dropout_burst: float = parameter(1.0, 'mean length of a burst of lost ranges (1: '
                                     'independent losses)', 'samples', 1.0, 1e4)
    measurement_latency: float = parameter(0.0, 'a range is of the pose this long before it '
                                           'is published, and stamped then', 's', 0.0, 10.0)
    latency: float = parameter(0.0, 'delay before a command takes effect within a step '
                               '(< 1/range_rate_hz; adds to actuation_delay)', 's', 0.0, 1.0)
    actuation_delay: float = parameter(0.0, 'delay before a command takes effect', 's', 0.0,
                                       10.0)
    delay_spike_probability: float = parameter(0.0, 'probability that a command is delayed by '
                                               'delay_spike_size more (WiFi)', '', 0.0, 1.0)
    delay_spike_size: float = parameter(0.06, 'the extra delay of a spike', 's', 0.0, 10.0)
    cmd_timeout: float = parameter(1.0, 'stop when no command arrives for this long', 's',
                                   0.001, 60.0)
    limit_wheels: bool = parameter(True, 'clip each wheel to max_wheel_speed as hardware '
                                   'does')
    wheel_base: float = same_as(ControllerParams, 'wheel_base')
    max_wheel_speed: float = same_as(ControllerParams, 'max_wheel_speed')
    seed: int = parameter(0, 'seed of the noise, dropout, outlier and delay streams', '', 0,
                          2 ** 31 - 1)
    duration: float = parameter(60.0, 'simulated time of an offline run', 's', 1e-3, 1e7,
                                ros=False)

    def rules(self) -> list[str]:
        """Return the cross-field rules this scenario breaks."""
        errs = []
        if not self.latency < 1.0 / self.range_rate_hz:
            errs.append(f'latency: must be < 1/range_rate_hz ({1.0 / self.range_rate_hz:g} s) '
                        f'(got {self.latency!r})')
        if self.dropout_burst != 1.0 and self.dropout_burst * (1.0 - self.dropout) < self.dropout:
            errs.append(f'dropout_burst: must be >= dropout / (1 - dropout) '
                        f'({self.dropout / (1.0 - self.dropout):g}) for losses of that '
                        f'probability (got {self.dropout_burst!r})')
        return errs

    PROFILE_FIELD = 'sensor_profile'  # the ROS parameters declare it first (ros.parameters)

    @staticmethod
    def profile(name: str) -> dict[str, object]:
        """Return the fields profile ``name`` sets ({} for an unknown name: the rules say so)."""
        return dict(PROFILES.get(name, {}))

    def with_profile(self, name: str) -> 'Scenario':
        """Return this scenario with the sensor-and-link model of profile ``name``."""
        if name not in PROFILES:
            raise ValueError(f'sensor_profile: must be one of {", ".join(PROFILE_NAMES)} '
                             f'(got {name!r})')
        return self.with_changes(sensor_profile=name, **PROFILES[name])

    @property
    def command_delay(self) -> float:
        """Return the delay of a command without a spike (s): latency + actuation_delay."""
        return self.latency + self.actuation_delay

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
