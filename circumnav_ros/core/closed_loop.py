"""
Scalar sampled-data closed loop: the controller and a unicycle robot, as on hardware.

The range is sampled at ``range_rate_hz`` (with optional Gaussian noise, dropouts and latency),
each command is held until the next, and the unicycle is integrated exactly over each hold.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, NamedTuple

import numpy as np

from circumnav_ros.core.controller import Command, RangeController
from circumnav_ros.core.kinematics import arc_step, SPEED_CEILING, TURN_RATE_CEILING, wheel_limit
from circumnav_ros.core.params import ControllerParams, parameter, Parameters

CONVERGED_TOLERANCE = 0.01  # m: |r - d| below this ...
CONVERGED_HOLD = 5.0        # s: ... for the last this long counts as converged


@dataclass(frozen=True)
class Scenario(Parameters):
    """
    Start pose, target, sensing and wheels of one closed-loop run (SI units, radians).

    Field names are the ``sim_robot`` node's parameter names (``duration`` is offline only).
    """

    initial_x: float = parameter(1.3, 'initial x position', 'm', -1e3, 1e3)
    initial_y: float = parameter(0.25, 'initial y position', 'm', -1e3, 1e3)
    initial_yaw: float = parameter(math.radians(25.0), 'initial heading', 'rad', -10.0, 10.0)
    target_x: float = parameter(0.0, 'target x position', 'm', -1e3, 1e3)
    target_y: float = parameter(0.0, 'target y position', 'm', -1e3, 1e3)
    range_rate_hz: float = parameter(100.0, 'range sample rate (one simulation step per '
                                     'sample)', 'Hz', 0.1, 1e4)
    noise_std: float = parameter(0.0, 'Gaussian range noise sigma', 'm', 0.0, 10.0)
    dropout: float = parameter(0.0, 'probability that a range sample is not published', '',
                               0.0, 0.99)
    latency: float = parameter(0.0, 'delay before a command takes effect within a step '
                               '(< 1/range_rate_hz)', 's', 0.0, 1.0)
    limit_wheels: bool = parameter(True, 'clip each wheel to max_wheel_speed as hardware '
                                   'does')
    wheel_base: float = parameter(0.1054, 'distance between the wheels', 'm', 1e-3, 10.0)
    max_wheel_speed: float = parameter(0.814, 'wheel speed limit', 'm/s', 1e-3, 100.0)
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
    def initial_range(self) -> float:
        """Return the true range at t = 0 (m)."""
        return math.hypot(self.initial_x - self.target_x, self.initial_y - self.target_y)


class Trajectory(NamedTuple):
    """Samples of one run, one row per sensor sample (arrays of equal length)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    range: np.ndarray
    measured: np.ndarray
    linear: np.ndarray
    angular: np.ndarray
    z: np.ndarray
    beta: np.ndarray
    factor: np.ndarray
    boost: np.ndarray


def hardware_command(v: float, omega: float, s: Scenario) -> tuple[float, float]:
    """
    Return the (v, omega) the simulated robot executes for a command (m/s, rad/s).

    Each wheel is clipped to ``max_wheel_speed`` when ``limit_wheels`` (as motor hardware
    does); in any case speed and turn rate are clipped to the plant's ceilings
    (``kinematics.SPEED_CEILING``, ``TURN_RATE_CEILING``), so that no command, however
    absurd, makes the pose non-finite.
    """
    if s.limit_wheels:
        v, omega = wheel_limit(v, omega, s.wheel_base, s.max_wheel_speed)
    return (min(max(v, -SPEED_CEILING), SPEED_CEILING),
            min(max(omega, -TURN_RATE_CEILING), TURN_RATE_CEILING))


def noise_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Return the independent (noise, dropout) generators of a run's seed."""
    a, b = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(a), np.random.default_rng(b)


def simulate(params: ControllerParams, scenario: Scenario) -> Trajectory:
    """
    Run the sampled-data closed loop and return its samples.

    Row k holds the state at t_k = k / range_rate_hz, the range measured then, and the command the
    controller computed from it (held over [t_k + latency, t_{k+1} + latency)). Noise and
    dropouts come from the two streams of ``noise_streams(seed)``.
    """
    n = int(round(scenario.duration * scenario.range_rate_hz)) + 1
    dt = 1.0 / scenario.range_rate_hz
    noise_rng, drop_rng = noise_streams(scenario.seed)
    noise = noise_rng.standard_normal(n) * scenario.noise_std
    dropped = drop_rng.random(n) < scenario.dropout
    ctrl = RangeController(params)
    out = np.empty((n, 12))
    x, y, yaw = scenario.initial_x, scenario.initial_y, scenario.initial_yaw
    tx, ty = scenario.target_x, scenario.target_y
    v_held, w_held = 0.0, 0.0
    last_ok = 0.0
    for k in range(n):
        t = k * dt
        ex, ey = x - tx, y - ty
        r = math.hypot(ex, ey)
        meas = r + float(noise[k])  # a Python float, as from a ROS message
        cmd = None
        if not dropped[k]:
            rdot = params.linear_speed * (ex * math.cos(yaw) + ey * math.sin(yaw)) / r
            result = ctrl.update(t, meas, rdot)
            if isinstance(result, Command):
                cmd = result
                last_ok = t
        if cmd is None and t - last_ok > params.range_timeout:
            v_new, w_new = 0.0, 0.0
        elif cmd is None:
            v_new, w_new = v_held, w_held
        else:
            v_new, w_new = cmd.linear, cmd.angular
        v_new, w_new = hardware_command(v_new, w_new, scenario)
        out[k] = (t, x, y, yaw, r, meas, v_new, w_new,
                  ctrl.z if cmd is None else cmd.z,
                  math.nan if cmd is None else cmd.beta,
                  math.nan if cmd is None else cmd.factor,
                  math.nan if cmd is None else cmd.boost)
        if scenario.latency > 0.0:
            x, y, yaw = arc_step(x, y, yaw, v_held, w_held, scenario.latency)
            x, y, yaw = arc_step(x, y, yaw, v_new, w_new, dt - scenario.latency)
        else:
            x, y, yaw = arc_step(x, y, yaw, v_new, w_new, dt)
        v_held, w_held = v_new, w_new
    return Trajectory(*out.T)


def converged_time(t: np.ndarray, r: np.ndarray, d: float,
                   tolerance: float = CONVERGED_TOLERANCE) -> float:
    """Return the time from which |r - d| < tolerance holds to the end (nan if never)."""
    outside = np.flatnonzero(np.abs(r - d) >= tolerance)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return math.nan
    return float(t[outside[-1] + 1])


def summarize(traj: Trajectory, params: ControllerParams) -> dict[str, Any]:
    """Summary of a run: the keys of ``circumnav sim --json``."""
    d = params.desired_radius
    L = params.wheel_base
    wheels = np.abs(traj.linear) + 0.5 * L * np.abs(traj.angular)
    t_conv = converged_time(traj.t, traj.range, d)
    converged = bool(math.isfinite(t_conv) and traj.t[-1] - t_conv >= CONVERGED_HOLD)
    return {
        'final_range': float(traj.range[-1]),
        'final_omega': float(traj.angular[-1]),
        'min_range': float(traj.range.min()),
        'max_range': float(traj.range.max()),
        'max_abs_omega': float(np.abs(traj.angular).max()),
        'max_wheel_speed': float(wheels.max()),
        'barrier_held': bool(np.all((traj.range > params.safe_radius)
                                    & (traj.range < params.sensing_radius))),
        'converged': converged,
        'converged_time': t_conv if converged else None,
        'samples': int(len(traj.t)),
    }
