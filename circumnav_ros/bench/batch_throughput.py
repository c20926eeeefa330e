"""Batch closed-loop throughput (control steps per second) beside scipy's solve_ivp."""
from __future__ import annotations

import os
import time

import numpy as np

from circumnav_ros.bench import Row
from circumnav_ros.sim.batch import grid_starts, simulate_batch, Starts
from circumnav_ros.sim.continuous import model
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.core.params import ControllerParams


def _solve_ivp_seconds(params: ControllerParams, starts, duration: float,
                       limit_wheels: bool) -> float | None:
    """Time solve_ivp (rtol 1e-8) of ``sim.continuous`` per trajectory."""
    try:
        from scipy.integrate import solve_ivp
    except ImportError:
        return None
    start = time.perf_counter()
    for x0, th0 in zip(starts.x, starts.yaw):
        m = model(params, Scenario(initial_x=float(x0), initial_y=0.0,
                                   initial_yaw=float(th0), limit_wheels=limit_wheels))
        solve_ivp(m.rhs, (0.0, duration), m.initial, rtol=1e-8)
    return (time.perf_counter() - start) / len(starts.x)


# every part of the sensor-and-link model on (sim.sensing), and the design sized for it
WHOLE_MODEL = dict(noise_std=0.01, noise_correlation=0.3, range_bias=0.05,
                   outlier_probability=0.02, dropout=0.05, dropout_burst=3.0,
                   measurement_latency=0.02, actuation_delay=0.05,
                   delay_spike_probability=0.05, delay_spike_size=0.06)
WHOLE_DESIGN = dict(range_offset=0.05, range_noise_std=0.01, max_delay=0.13)
REPEATS = 3  # runs of the ideal and of the whole model, in turn


def _throughput(params: ControllerParams, starts, duration: float, workers: int,
                **model: float) -> float:
    start = time.perf_counter()
    sensing = Scenario(range_rate_hz=100.0, noise_std=0.001, duration=duration)
    # at the simulator's own chunk, as `circumnav preflight` runs it
    out = simulate_batch(params, starts, sensing.with_changes(**model), workers=workers)
    return out.steps * len(starts.x) / (time.perf_counter() - start)


def subset(starts: Starts, pick: np.ndarray) -> Starts:
    """Return the starts at the indices ``pick`` (a field that is None stays None)."""
    return Starts(*(None if a is None else a[pick] for a in starts))


def rows(quick: bool) -> list[Row]:
    """
    10,000 starts x 60 s at 100 Hz (quick: 1,000 x 10 s), beside solve_ivp on 10 of them.

    The 1-process rows are the best of ``REPEATS`` runs each, the ideal and the whole model
    in turn (quick: one of each).
    """
    n_r, n_h, duration = (10, 100, 10.0) if quick else (100, 100, 60.0)
    params = ControllerParams(k1=14.0, k2=0.5, kappa=7.0)
    starts = grid_starts(params.safe_radius + 0.01, params.sensing_radius - 0.01, n_r, n_h)
    steps_per_run = round(duration * 100.0) + 1
    # the ideal and the whole model in turn, the best of each: a slow spell of a shared
    # machine (they come and go over seconds) then slows both, not one
    ones, wholes = [], []
    for _ in range(1 if quick else REPEATS):
        ones.append(_throughput(params, starts, duration, 1))
        wholes.append(_throughput(params.with_changes(**WHOLE_DESIGN), starts, duration, 1,
                                  **WHOLE_MODEL))
    one, whole = max(ones), max(wholes)
    cpus = os.cpu_count() or 1
    many = _throughput(params, starts, duration, cpus) if cpus > 1 else one
    pick = np.linspace(0, len(starts.x) - 1, 10).astype(int)
    sub = subset(starts, pick)
    paper = params.paper()
    ivp = _solve_ivp_seconds(paper, sub, duration, limit_wheels=False)
    ivp_same = _solve_ivp_seconds(params, sub, duration, limit_wheels=True)
    label = f'({len(starts.x)} runs x {duration:g} s, 100 Hz)'
    out = [Row(f'batch closed loop, 1 process {label}', one, 'steps/s', float('nan'), '-',
               '>= 1e7 steps/s', one >= 1e7),
           Row(f'batch closed loop, {cpus} processes', many, 'steps/s', one, '1 process',
               '>= 1e7 steps/s', many >= 1e7),
           Row('batch closed loop, 1 process, the whole sensor-and-link model on', whole,
               'steps/s', one, '1 process, ideal', '>= 0.5 x ideal', whole >= 0.5 * one)]
    if ivp is not None and ivp_same is not None:
        for what, seconds in (('the paper\'s law', ivp), ('the same design', ivp_same)):
            speedup = seconds / (steps_per_run / many)
            out.append(Row(f'batch speed-up over solve_ivp of {what} ({cpus} processes)',
                           speedup, 'x', seconds, f'solve_ivp (rtol 1e-8) of {what}, '
                           's/trajectory, 10 of the starts', '>= 100x', speedup >= 100.0))
    return out
