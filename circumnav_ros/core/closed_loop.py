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
from circumnav_ros.core.kinematics import arc_step, wheel_limit
from circumnav_ros.core.params import ControllerParams

CONVERGED_TOLERANCE = 0.01  # m: |r - d| below this ...
CONVERGED_HOLD = 5.0        # s: ... for the last this long counts as converged


@dataclass(frozen=True)
class Scenario:
    """
    Start pose, target, sensing and wheels of one closed-loop run (SI units, radians).

    Field names are the ``sim_robot`` node's parameter names (plus ``duration``).
    """

    initial_x: float = 1.3
    initial_y: float = 0.25
    initial_yaw: float = math.radians(25.0)
    target_x: float = 0.0
    target_y: float = 0.0
    range_rate_hz: float = 100.0
    noise_std: float = 0.0
    dropout: float = 0.0
    latency: float = 0.0
    limit_wheels: bool = True
    wheel_base: float = 0.1054
    max_wheel_speed: float = 0.814
    seed: int = 0
    duration: float = 60.0

    def __post_init__(self) -> None:
        """Reject a scenario that cannot be simulated."""
        for name in ('initial_x', 'initial_y', 'initial_yaw', 'target_x', 'target_y'):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f'{name}: must be finite (got {getattr(self, name)!r})')
        if not (self.duration > 0.0 and math.isfinite(self.duration)):
            raise ValueError(f'duration: must be > 0 s (got {self.duration!r})')
        if not (self.range_rate_hz > 0.0 and math.isfinite(self.range_rate_hz)):
            raise ValueError(f'range_rate_hz: must be > 0 Hz (got {self.range_rate_hz!r})')
        if not (self.noise_std >= 0.0 and math.isfinite(self.noise_std)):
            raise ValueError(f'noise_std: must be >= 0 m (got {self.noise_std!r})')
        if not (self.wheel_base > 0.0 and self.max_wheel_speed > 0.0):
            raise ValueError('wheel_base and max_wheel_speed: must be > 0')
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f'dropout: must be in [0, 1) (got {self.dropout!r})')
        if not 0.0 <= self.latency < 1.0 / self.range_rate_hz:
            raise ValueError(f'latency: must be in [0, 1/range_rate_hz) s '
                             f'(got {self.latency!r})')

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
    L, vmax, limit = scenario.wheel_base, scenario.max_wheel_speed, scenario.limit_wheels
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
        if limit:
            v_new, w_new = wheel_limit(v_new, w_new, L, vmax)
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
