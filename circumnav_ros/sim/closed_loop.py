"""
The scalar sampled-data closed loop: the controller and the simulated robots, as on hardware.

The range is sampled at ``range_rate_hz`` (with the scenario's noise, dropouts and
latency), each command is held until the next, and the unicycle is integrated exactly over
each hold: the closed-loop step of ``sim.world.World``, which the simulator nodes step too.
``simulate_world`` steps one robot (``simulate``) or a fleet (``sim.fleet.simulate_fleet``).
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from circumnav_ros.core.barrier import inside
from circumnav_ros.core.kinematics import peak_wheel_speed
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.range_controller import Command, RangeController
from circumnav_ros.core.ring import namespace, spaced, Spacing
from circumnav_ros.core.target_speed import speed_over_last_turn
from circumnav_ros.sim import plant
from circumnav_ros.sim.robot import Reading
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.sim.sensing import EXACT_NOISE
from circumnav_ros.sim.world import World

CONVERGED_TOLERANCE = 0.01  # m: |r - d| below this ...
CONVERGED_HOLD = 5.0        # s: ... for the last this long counts as converged
RADIAL_ERROR_WINDOW = 20.0  # s: the steady radial error is |r - d| over the last this long
SETTLED_TOLERANCE = 0.02  # m: settled when |r - d| stays below this over that window
NEAR_TOLERANCE = 0.10  # m: near the circle when that window's p95 of |r - d| is below this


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


def simulate(params: ControllerParams, scenario: Scenario) -> Trajectory:
    """
    Run the sampled-data closed loop of one robot and return its samples.

    Row k holds the state at t_k = k / range_rate_hz, the range measured then (of the pose
    ``measurement_latency`` before), and the command the controller had sent by then (it
    takes effect as the link delivers it): the world of ``World.single(scenario)``, stepped
    by ``simulate_world`` as every simulator steps it.
    """
    return simulate_world(params, World.single(scenario), scenario.steps)[0]


def simulate_world(params: ControllerParams, world: World, steps: int,
                   spacing: bool = False) -> list[Trajectory]:
    """
    Run the closed loop on ``world`` for ``steps`` samples; return one Trajectory per robot.

    One step: every robot's reading (``World.sense``); with ``spacing``, each robot's
    ``core.ring.Spacing`` takes its neighbours' (or with all pairs its peers') published
    target ranges and its radio's ranges to them (``World.distances``) and gives the speed
    factor and the law's set (``core.ring.spaced``: making way); each controller
    (``RangeController``) answers its range, and the robot takes the command. A robot out
    of the ring (``World.ringed``: it left, or is not yet set down) runs no controller. A
    controller whose ranges stop sends a zero twist once none was accepted for
    ``range_timeout`` (its watchdog, as the node's); between, it sends nothing and the
    robot keeps the last command. Then the world advances one period.
    """
    n_rob = len(world.robots)
    controllers = [RangeController(params) for _ in range(n_rob)]
    rings = [spacing_of(params, world, i) for i in range(n_rob)] if spacing else []
    last_ok = [0.0] * n_rob
    timeout = params.range_timeout
    out = np.empty((n_rob, steps, len(Trajectory._fields)))
    for k in range(steps):
        t = world.t
        readings = world.sense()
        ringed = world.ringed
        if rings:
            hear(rings, readings, world.distances(), t, world.radio.links, ringed)
        tx, ty = world.target[:2]
        for i, (robot, reading, ctrl) in enumerate(zip(world.robots, readings, controllers)):
            cmd = None
            if not ringed[i]:  # left or not yet set down: no controller runs
                pass
            elif reading.measured is not None:
                speed = spaced(rings[i], ctrl, reading.measured, t) if rings else 1.0
                result = ctrl.update(reading.stamp, reading.measured, reading.rate,
                                     speed=speed)
                if isinstance(result, Command):
                    cmd, last_ok[i] = result, t
            if cmd is not None:
                world.command(i, cmd.linear, cmd.angular)
            elif ringed[i] and t - last_ok[i] > timeout:
                world.command(i, 0.0, 0.0)  # the controller's watchdog
            out[i, k] = sample_row(t, robot.pose, reading, robot.commanded(t), ctrl, cmd, tx,
                                   ty)
        world.advance()
    return [Trajectory(*out[i].T) for i in range(n_rob)]


def spacing_of(params: ControllerParams, world: World, i: int) -> Spacing:
    """
    Return robot ``i``'s spacing: over its ring neighbours, or with all pairs its peers.

    With all pairs (``World.radio``: a link to every other robot) the peers are
    named as the fleet's topics are (``core.ring.namespace``), in ring order.
    """
    radio = world.radio
    if radio is not None and radio.all_pairs:
        return Spacing(params, [namespace(j) for j in radio.links[i]], namespace(i))
    return Spacing(params)


def hear(rings: list[Spacing], readings: list[Reading], distances: list[list[float]],
         t: float, links: list[list[int]], ringed: list[bool]) -> None:
    """
    Give each robot's spacing what it hears at ``t`` (s).

    Over each of its ``links`` (in ring order: ``Spacing.SIDES`` for ring neighbours,
    else its peers), the other robot's published target range (a dropped one is not
    heard, nor one of a robot out of the ring) and its radio's range to it (NaN: lost), m.
    """
    for i, ring in enumerate(rings):
        keys = ring.peers or Spacing.SIDES
        for key, j, d in zip(keys, links[i], distances[i]):
            heard = readings[j].measured
            if heard is not None and ringed[j]:
                ring.neighbour_range(key, t, heard)
            if d == d:
                ring.inter_range(key, t, d)


def sample_row(t: float, pose: tuple[float, float, float, float], reading: Reading,
               in_force: tuple[float, float], ctrl: RangeController, cmd: Command | None,
               tx: float, ty: float) -> tuple[float, ...]:
    """Return one ``Trajectory`` row: the state at t, the range, the command in force."""
    x, y, c, s = pose
    measured = math.nan if reading.measured is None else reading.measured
    return (t, x, y, plant.heading(c, s), reading.range, measured, *in_force,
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
        'radial_error_max': radial_error_max(traj.t, traj.range, d),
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
    tail = _tail(t, r, d)
    return float(np.percentile(tail, 95.0)) if tail.size else math.nan


def radial_error_max(t: np.ndarray, r: np.ndarray, d: float) -> float:
    """Return the largest |r - d| over the last ``RADIAL_ERROR_WINDOW`` s (m)."""
    tail = _tail(t, r, d)
    return float(tail.max()) if tail.size else math.nan


def goal(noise_std: float) -> str:
    """
    Return what a run with this range noise (m) is judged by (``judge``).

    ``converged`` (|r - d| < CONVERGED_TOLERANCE for CONVERGED_HOLD s) up to
    ``sensing.EXACT_NOISE``; ``settled`` (|r - d| <= SETTLED_TOLERANCE over the last
    RADIAL_ERROR_WINDOW s) while the noise's 2 sigma fit in SETTLED_TOLERANCE (1 cm, a
    motion-capture sensor); beyond, ``near`` (that window's p95 of |r - d| <=
    NEAR_TOLERANCE), the preflight's columns of the same names.
    """
    if noise_std <= EXACT_NOISE:
        return 'converged'
    return 'settled' if 2.0 * noise_std <= SETTLED_TOLERANCE else 'near'


def judge(summary: dict[str, Any], noise_std: float) -> tuple[bool, str]:
    """Return (met, what) for a run's summary by its ``goal``."""
    kind = goal(noise_std)
    if kind == 'converged':
        met = bool(summary['converged'])
        return met, (f'|r - d| {"" if met else "not "}below {CONVERGED_TOLERANCE:g} m for '
                     f'the last {CONVERGED_HOLD:g} s')
    if kind == 'settled':
        value, limit, what = summary['radial_error_max'], SETTLED_TOLERANCE, 'max'
    else:
        value, limit, what = summary['radial_error_p95'], NEAR_TOLERANCE, 'p95'
    met = math.isfinite(value) and value <= limit
    return met, (f'{what} |r - d| {value * 100:.1f} cm over the last {RADIAL_ERROR_WINDOW:g} s'
                 f' (goal for {noise_std * 100:g} cm noise: <= {limit * 100:g} cm)')


def _tail(t: np.ndarray, r: np.ndarray, d: float) -> np.ndarray:
    return np.abs(r[max(len(t) - int(round(RADIAL_ERROR_WINDOW / _period(t))), 0):] - d)


def _period(t: np.ndarray) -> float:
    return float(t[1] - t[0]) if len(t) > 1 else math.inf
