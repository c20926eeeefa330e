"""
Scalar sampled-data closed loop: the controller and a unicycle robot, as on hardware.

The range is sampled at ``range_rate_hz`` (with optional Gaussian noise, dropouts and latency),
each command is held until the next, and the unicycle is integrated exactly over each hold.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from circumnav_ros.core import law
from circumnav_ros.core.barrier import inside
from circumnav_ros.core.kinematics import peak_wheel_speed
from circumnav_ros.sim import plant, target
from circumnav_ros.core.range_controller import Command, RangeController
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.target_speed import speed_over_last_turn
from circumnav_ros.sim.scenario import Scenario

CONVERGED_TOLERANCE = 0.01  # m: |r - d| below this ...
CONVERGED_HOLD = 5.0        # s: ... for the last this long counts as converged
RADIAL_ERROR_WINDOW = 20.0  # s: the steady radial error is |r - d| over the last this long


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
    target_x: np.ndarray
    target_y: np.ndarray


def steps(scenario: Scenario) -> int:
    """Return the number of samples of a run (t = 0 to ``duration`` at ``range_rate_hz``)."""
    return int(round(scenario.duration * scenario.range_rate_hz)) + 1


def simulate(params: ControllerParams, scenario: Scenario) -> Trajectory:
    """
    Run the sampled-data closed loop and return its samples.

    Row k holds the state at t_k = k / range_rate_hz, the range measured then, and the command the
    controller computed from it (held over [t_k + latency, t_{k+1} + latency)). Noise and
    dropouts come from the two streams of ``plant.noise_streams(seed)``; the robot is
    ``plant``'s, as in the batch simulator and the ``sim_robot`` node.
    """
    n = steps(scenario)
    dt = 1.0 / scenario.range_rate_hz
    noise_rng, drop_rng = plant.noise_streams(scenario.seed)
    noise = noise_rng.standard_normal(n) * scenario.noise_std
    dropped = drop_rng.random(n) < scenario.dropout
    mover = target.motion(scenario)
    turns = target.target_stream(scenario.seed).standard_normal(n) \
        if mover.kind == 'random' else None
    ctrl = RangeController(params)
    out = np.empty((n, 14))
    pose = plant.pose(scenario.initial_x, scenario.initial_y, scenario.initial_yaw)
    goal = mover.pose
    held = (0.0, 0.0)
    last_ok = 0.0
    for k in range(n):
        t = k * dt
        x, y, c, s = pose
        tx, ty, tc, ts = goal
        r = plant.sensed_range(x, y, tx, ty)
        meas = r + float(noise[k])  # a Python float, as from a ROS message
        cmd = None
        if not dropped[k]:
            rdot = plant.range_rate(x, y, c, s, params.linear_speed, tx, ty, r,
                                    mover.speed * tc, mover.speed * ts)
            result = ctrl.update(t, meas, rdot)
            if isinstance(result, Command):
                cmd = result
                last_ok = t
        new = in_force(cmd, held, t - last_ok, params, scenario)
        out[k] = sample_row(t, pose, r, meas, new, ctrl, cmd, tx, ty)
        pose = plant.step(pose, held, new, dt, scenario.latency)
        goal = target.step(mover, goal, dt, 0.0 if turns is None else float(turns[k]))
        held = new
    return Trajectory(*out.T)


def in_force(cmd: Command | None, held: tuple[float, float], silent: float,
             params: ControllerParams, scenario: Scenario) -> tuple[float, float]:
    """
    Return the (v, omega) the robot executes over the next period (m/s, rad/s).

    The new command, or the held one until the watchdog (``law.hold``) zeroes it ``silent``
    s after the last accepted range; then the hardware's wheel limit (``plant.executed``).
    """
    if cmd is not None:
        new = (cmd.linear, cmd.angular)
    else:
        new = tuple(law.hold(False, 0.0, h, silent, params.range_timeout) for h in held)
    return plant.executed(*new, scenario.limit_wheels, scenario.wheel_base,
                          scenario.max_wheel_speed)


def sample_row(t: float, pose: tuple[float, float, float, float], r: float, meas: float,
               new: tuple[float, float], ctrl: RangeController, cmd: Command | None,
               tx: float, ty: float) -> tuple[float, ...]:
    """Return one ``Trajectory`` row: the state at t, the range, the command in force."""
    x, y, c, s = pose
    return (t, x, y, plant.heading(c, s), r, meas, *new,
            ctrl.z if cmd is None else cmd.z,
            math.nan if cmd is None else cmd.beta,
            math.nan if cmd is None else cmd.factor,
            math.nan if cmd is None else cmd.boost, tx, ty)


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
    wheels = peak_wheel_speed(traj.linear, traj.angular, params.wheel_base)
    t_conv = converged_time(traj.t, traj.range, d)
    converged = bool(math.isfinite(t_conv) and traj.t[-1] - t_conv >= CONVERGED_HOLD)
    return {
        'final_range': float(traj.range[-1]),
        'final_omega': float(traj.angular[-1]),
        'min_range': float(traj.range.min()),
        'max_range': float(traj.range.max()),
        'max_abs_omega': float(np.abs(traj.angular).max()),
        'max_wheel_speed': float(wheels.max()),
        'barrier_held': bool(np.all(inside(traj.range, params.safe_radius,
                                           params.sensing_radius))),
        'converged': converged,
        'converged_time': t_conv if converged else None,
        'samples': int(len(traj.t)),
        'radial_error_p95': radial_error_p95(traj.t, traj.range, d),
        'target_speed_estimate': target_speed_estimate(traj),
    }


def target_speed_estimate(traj: Trajectory) -> float | None:
    """
    Return the controller's target speed estimate at the end of a run (m/s; None if none).

    ``core.target_speed`` over the samples the controller used, as the node reports it.
    """
    used = np.isfinite(traj.factor)
    speed = speed_over_last_turn(traj.t[used], traj.measured[used], traj.linear[used],
                                 traj.angular[used])
    return speed if math.isfinite(speed) else None


def radial_error_p95(t: np.ndarray, r: np.ndarray, d: float) -> float:
    """Return the 95th percentile of |r - d| over the last ``RADIAL_ERROR_WINDOW`` s (m)."""
    tail = np.abs(r[max(len(t) - int(round(RADIAL_ERROR_WINDOW / _period(t))), 0):] - d)
    return float(np.percentile(tail, 95.0)) if tail.size else math.nan


def _period(t: np.ndarray) -> float:
    return float(t[1] - t[0]) if len(t) > 1 else math.inf
