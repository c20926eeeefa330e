"""
Batch closed loop: N sampled-data runs at once, vectorised over runs with numpy.

Each run is exactly ``closed_loop.simulate`` (same controller rules, same noise and
dropout draws from its own seed, same exact unicycle arcs, same hardware wheel limit), but
only per-run outcomes are kept, so 10,000 runs fit in a few MB per chunk.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from circumnav_ros.core import law
from circumnav_ros.core.barrier import inside
from circumnav_ros.core.kinematics import peak_wheel_speed
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.sim import plant, target
from circumnav_ros.sim.closed_loop import (CONVERGED_HOLD, CONVERGED_TOLERANCE,
                                           RADIAL_ERROR_WINDOW)
from circumnav_ros.sim.processes import map_processes
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.sim.streams import Draws, DROPOUT, NOISE, stream, target_stream


class Starts(NamedTuple):
    """
    Start poses (m, rad) and noise seeds of N runs, relative to the target's start.

    ``target_heading`` (rad, optional) gives each run's direction of a ``constant``
    target velocity (at the scenario's speed).
    """

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    seed: np.ndarray
    target_heading: np.ndarray | None = None


class Outcomes(NamedTuple):
    """Per-run results (arrays of length N)."""

    barrier_held: np.ndarray
    inner_margin: np.ndarray
    outer_margin: np.ndarray
    converged: np.ndarray
    converged_time: np.ndarray
    max_wheel_speed: np.ndarray
    max_abs_omega: np.ndarray
    final_range: np.ndarray
    radial_error_p95: np.ndarray
    steps: int

    @property
    def margin(self) -> np.ndarray:
        """Return the smaller margin to either barrier per run (m; negative: crossed)."""
        return np.minimum(self.inner_margin, self.outer_margin)


def grid_starts(r_low: float, r_high: float, n_ranges: int, n_headings: int,
                seed: int = 0) -> Starts:
    """Return starts on (range x heading): ranges linspace(r_low, r_high), headings [0, 2 pi)."""
    ranges = np.linspace(r_low, r_high, n_ranges)
    headings = np.linspace(0.0, 2.0 * np.pi, n_headings, endpoint=False)
    rr, hh = np.meshgrid(ranges, headings, indexing='ij')
    n = rr.size
    return Starts(rr.ravel(), np.zeros(n), hh.ravel(), seed + np.arange(n))


def simulate_batch(params: ControllerParams, starts: Starts, sensing: Scenario,
                   chunk: int = 4096, workers: int = 1) -> Outcomes:
    """
    Run every start in closed loop and return per-run outcomes.

    Parameters
    ----------
    params : ControllerParams
        The controller, as the node would run it.
    starts : Starts
        N start poses and seeds, relative to the target's start (``Scenario.target_start``).
    sensing : Scenario
        Target, sample rate, noise, dropouts, latency, duration and the hardware wheel
        limit; its start pose and seed are replaced by each start's.
    chunk : int
        Runs simulated together; bounds memory (noise is drawn in blocks of chunk x 256,
        the radial error of the last ``RADIAL_ERROR_WINDOW`` s is kept as float32).
    workers : int
        Processes that simulate chunks in parallel (``spawn``, so safe beside DDS threads);
        1 runs in this process. Results do not depend on it.

    """
    n = len(starts.x)
    if workers > 1 and n > 1:
        chunk = min(chunk, -(-n // workers))
    pieces = [Starts(*(None if a is None else a[lo:lo + chunk] for a in starts))
              for lo in range(0, n, chunk)]
    parts = map_processes(_simulate_chunk, [(params, piece, sensing) for piece in pieces],
                          workers)
    steps = parts[0].steps if parts else 0
    return Outcomes(*(np.concatenate([getattr(p, f) for p in parts])
                      for f in Outcomes._fields[:-1]), steps)


def _simulate_chunk(p: ControllerParams, starts: Starts, s: Scenario) -> Outcomes:
    """
    Run the vector form of ``closed_loop.simulate_world`` for one robot per run.

    The equations are ``core.law``'s and ``sim.plant``'s, evaluated on arrays, the draws
    ``sim.streams``' (each run's own seed); only the per-sample state machine (accepted,
    fresh, at a barrier, held, the watchdog, the robot's command timeout) is written here
    again, with a fast path for steps where every run is live at a uniform period.
    """
    n_steps = s.steps
    dt = 1.0 / s.range_rate_hz
    m = len(starts.x)
    seeds = [int(seed) for seed in starts.seed]
    noises = None if s.noise_std == 0.0 else Draws(
        [stream(k, NOISE) for k in seeds], 'standard_normal', scale=s.noise_std)
    drops = None if s.dropout == 0.0 else Draws([stream(k, DROPOUT) for k in seeds], 'random')
    turns = Draws([target_stream(k) for k in seeds], 'standard_normal') \
        if s.target_motion == 'random' and s.target_speed > 0.0 else None
    lw = law.Law(p)
    d, kappa = p.desired_radius, p.kappa
    r_i, r_o = p.safe_radius, p.sensing_radius
    rate_law = p.law == 'range_rate'
    timeout = p.range_timeout
    cmd_timeout = s.cmd_timeout
    boost = not rate_law and p.boost_scale > 0.0
    tau = p.damping_boost_filter
    mover = target.motion(s, starts.target_heading, np)
    ones = np.ones(m)
    goal = tuple(ones * a for a in mover.pose)
    tx0, ty0 = goal[0][0], goal[1][0]
    x, y = starts.x + tx0, starts.y + ty0
    c, sn = np.cos(starts.yaw), np.sin(starts.yaw)
    tail_from = max(n_steps - int(round(RADIAL_ERROR_WINDOW * s.range_rate_hz)), 0)
    tail = np.empty((n_steps - tail_from, m), dtype=np.float32)
    z = np.full(m, np.nan)
    started = np.zeros(m, dtype=bool)
    last_stamp = np.full(m, -np.inf)
    last_y = np.full(m, np.nan)
    last_clock: Any = np.ones(m)
    r_f = np.full(m, np.nan)
    last_lam: Any = np.ones(m)
    lam: Any = 1.0
    last_ok = np.zeros(m)
    last_cmd: Any = np.zeros(m)  # when the robot last took a command (its cmd_timeout)
    v_held: Any = np.zeros(m)
    w_held: Any = np.zeros(m)
    v_cmd: Any = np.zeros(m)
    w_cmd: Any = np.zeros(m)
    r_min = np.full(m, np.inf)
    r_max = np.full(m, -np.inf)
    last_out = np.full(m, -1)
    max_wheel = np.zeros(m)
    max_w = np.zeros(m)
    r = np.zeros(m)
    prev_all_live = False
    old = np.seterr(all='ignore')
    try:
        for k in range(n_steps):
            t = k * dt
            tx, ty, tc, ts = goal
            r = plant.sensed_range(x, y, tx, ty, np)
            np.minimum(r_min, r, out=r_min)
            np.maximum(r_max, r, out=r_max)
            error = np.abs(r - d)
            np.copyto(last_out, k, where=error >= CONVERGED_TOLERANCE)
            if k >= tail_from:
                tail[k - tail_from] = error
            meas = r if noises is None else r + noises.next()
            dropped = None if drops is None else drops.next() < s.dropout
            accepted = meas >= 0.0 if dropped is None else (meas >= 0.0) & ~dropped
            # a moving target's law runs on at and beyond a barrier (escape)
            live = accepted if lw.moving else accepted & inside(meas, r_i, r_o)
            all_live = bool(live.all())
            at_barrier = accepted & ~live
            # steady: every run was live at the previous sample, (k - 1) dt ago
            steady = k > 0 and prev_all_live and dt <= timeout
            dtk = t - (k - 1) * dt if steady else t - last_stamp
            y_out = law.output(meas)
            z_new = law.z_hold(z, last_y, kappa, dtk * last_clock, np)
            fresh = None if steady else ~started | (dtk > timeout)
            if fresh is not None and fresh.any():
                z_new = np.where(fresh, law.initial_z(meas, p), z_new)
            if rate_law:
                b = arg = meas * plant.range_rate(x, y, c, sn, v_held, tx, ty, r,
                                                  mover.speed * tc, mover.speed * ts)
            else:
                b = law.beta(z_new, y_out, kappa)
                arg = b
                if boost:
                    smoothed = law.lowpass(r_f, meas, law.filter_weight(dtk, tau, np))
                    r_f_new = smoothed if fresh is None else np.where(fresh, meas, smoothed)
                    lam = lw.boost(r_f_new, np)
                    b_r, z_r = law.ratchet(b, z_new, y_out, last_lam, lam, kappa, np)
                    if fresh is None:
                        b, z_new = b_r, z_r
                    else:
                        b, z_new = np.where(fresh, b, b_r), np.where(fresh, z_new, z_r)
                    arg = lam * b
            period = dtk if fresh is None else np.where(fresh, timeout, dtk)
            lin, ang, factor, _, clock = lw.command(meas, arg, period, np)
            # the robot takes each command wheel-limited (plant.executed, as Robot.command)
            lin, ang = plant.executed(lin, ang, s.limit_wheels, s.wheel_base,
                                      s.max_wheel_speed, np)
            prev_all_live = all_live
            if all_live:
                z, last_y, last_clock = z_new, y_out, clock
                if boost:
                    r_f, last_lam = r_f_new, lam
                if not steady:
                    started = np.ones(m, dtype=bool)
                    last_stamp = np.full(m, t)
                v_cmd, w_cmd = lin, ang
                last_ok = last_cmd = t
            else:
                if steady:
                    last_stamp = np.full(m, (k - 1) * dt)
                z = np.where(live, z_new, np.where(at_barrier, np.nan, z))
                started = np.where(live, True, np.where(at_barrier, False, started))
                last_stamp = np.where(accepted, t, last_stamp)
                last_y = np.where(live, y_out, np.where(at_barrier, np.nan, last_y))
                last_clock = np.where(live, clock, np.where(at_barrier, 1.0, last_clock))
                if boost:
                    r_f = np.where(live, r_f_new, np.where(at_barrier, np.nan, r_f))
                    last_lam = np.where(live, lam, np.where(at_barrier, 1.0, last_lam))
                lin = np.where(at_barrier, 0.0, lin)
                ang = np.where(at_barrier, 0.0, ang)
                # a rejected range sends nothing; the watchdog a zero twist (as simulate_world)
                watchdog = ~accepted & (t - last_ok > timeout)
                v_cmd = law.hold(accepted, lin, v_cmd, t - last_ok, timeout, np)
                w_cmd = law.hold(accepted, ang, w_cmd, t - last_ok, timeout, np)
                last_cmd = np.where(accepted | watchdog, t, last_cmd)
                last_ok = np.where(accepted, t, last_ok)
            if cmd_timeout < (k + 1) * dt:  # the robot stops without commands (Robot.executing)
                stale = t - last_cmd > cmd_timeout
                if np.any(stale):
                    v_cmd, w_cmd = np.where(stale, 0.0, v_cmd), np.where(stale, 0.0, w_cmd)
            abs_w = np.abs(w_cmd)
            np.maximum(max_wheel, peak_wheel_speed(v_cmd, w_cmd, s.wheel_base), out=max_wheel)
            np.maximum(max_w, abs_w, out=max_w)
            x, y, c, sn = plant.step((x, y, c, sn), (v_held, w_held), (v_cmd, w_cmd), dt,
                                     s.latency, np)
            goal = target.step(mover, goal, dt, None if turns is None else turns.next(), np)
            v_held, w_held = v_cmd, w_cmd
    finally:
        np.seterr(**old)
    t_conv = np.where(last_out < n_steps - 1, (last_out + 1) * dt, np.nan)
    converged = np.isfinite(t_conv) & ((n_steps - 1) * dt - t_conv >= CONVERGED_HOLD)
    inner, outer = r_min - r_i, r_o - r_max
    p95 = np.percentile(tail, 95.0, axis=0).astype(float) if len(tail) else np.full(m, np.nan)
    return Outcomes((inner > 0.0) & (outer > 0.0), inner, outer, converged,
                    np.where(converged, t_conv, np.nan), max_wheel, max_w, r, p95, n_steps)


def converged_fraction(outcomes: Outcomes) -> float:
    """Return the fraction of runs that converged (|r - d| < 1 cm for the last 5 s)."""
    return float(np.mean(outcomes.converged)) if len(outcomes.converged) else math.nan
