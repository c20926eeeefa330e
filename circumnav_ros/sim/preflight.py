"""
Monte-Carlo preflight: a grid of starts (range x heading) per design mode, in batch.

A mode is the controller's design (saturation, z clock and initialisation, margins, guards)
applied on top of a configuration's gains, radii and speed:

- ``paper``: the law as written, unbounded turn rate (wheels not limited), z(0) = 0;
- ``clip``: the paper's law, omega clipped to the wheel limit;
- ``scale``: the paper's law, v and omega scaled together to the wheel limit;
- ``guarded``: the package's default design (``ControllerParams()`` defaults);
- ``config``: the configuration exactly as given.
"""
from __future__ import annotations

from dataclasses import replace
import math
from typing import Any, NamedTuple

import numpy as np

from circumnav_ros.sim.batch import grid_starts, Outcomes, simulate_batch, Starts
from circumnav_ros.core.certificate import worst_case
from circumnav_ros.sim.closed_loop import NEAR_TOLERANCE, Scenario, SETTLED_TOLERANCE
from circumnav_ros.core.range_controller import RangeController
from circumnav_ros.core.params import ControllerParams

DESIGN_FIELDS = ('saturation', 'z_clock', 'z_init', 'initial_z', 'barrier_margin',
                 'max_turn_rate', 'step_guard', 'damping_boost', 'damping_boost_limit',
                 'damping_boost_filter', 'radial_gain')
DEFAULT_MODE = 'guarded'
MODES = ('paper', 'clip', 'scale', DEFAULT_MODE, 'config')
# m: starts span [r_i + 2 cm, r_o - 2 cm], the grid of docs/design.md section 0
START_MARGIN = 0.02


class ModeResult(NamedTuple):
    """The parameters a mode ran with, and its outcomes over the grid."""

    mode: str
    params: ControllerParams
    limit_wheels: bool
    outcomes: Outcomes
    starts: Starts


def mode_params(base: ControllerParams, mode: str) -> tuple[ControllerParams, bool]:
    """Return (parameters, wheels limited) of ``mode`` on top of ``base``."""
    if mode == 'config':
        return base, True
    if mode == DEFAULT_MODE:
        defaults = ControllerParams()
        return base.with_changes(**{f: getattr(defaults, f) for f in DESIGN_FIELDS}), True
    if mode == 'paper':
        return base.paper(), False
    if mode in ('clip', 'scale'):
        return base.paper().with_changes(saturation=mode), True
    raise ValueError(f'mode: must be one of {", ".join(MODES)} (got {mode!r})')


def start_grid(params: ControllerParams, n_ranges: int, n_headings: int,
               directions: int = 0, margin: float = START_MARGIN) -> Starts:
    """
    Return the preflight starts for ``params``' radii, relative to the target's start.

    Ranges span [r_i + margin, r_o - margin]. ``directions`` > 0 repeats each start with
    that many evenly spread directions of a ``constant`` target velocity (run
    ``i * directions + j`` has direction ``2 pi j / directions``).
    """
    starts = grid_starts(params.safe_radius + margin, params.sensing_radius - margin,
                         n_ranges, n_headings)
    if directions < 1:
        return starts
    n = len(starts.x)
    spread = np.linspace(0.0, 2.0 * np.pi, directions, endpoint=False)
    return Starts(np.repeat(starts.x, directions), np.repeat(starts.y, directions),
                  np.repeat(starts.yaw, directions), np.arange(n * directions),
                  np.tile(spread, n))


def run(base: ControllerParams, modes: tuple[str, ...], n_ranges: int, n_headings: int,
        sensing: Scenario, workers: int = 1, directions: int = 0,
        margin: float = START_MARGIN) -> list[ModeResult]:
    """
    Simulate every mode over the same grid (same seeds, so the same noise).

    ``sensing`` carries the target's motion; ``directions`` spreads a ``constant`` target's
    velocity over that many directions per start (``start_grid``).
    """
    if n_ranges < 1 or n_headings < 1:
        raise ValueError('ranges and headings: must be >= 1')
    if sensing.target_motion != 'constant':
        directions = 0
    starts = start_grid(base, n_ranges, n_headings, directions, margin)
    out = []
    for mode in modes:
        params, limit = mode_params(base, mode)
        out.append(ModeResult(mode, params, limit,
                              simulate_batch(params, starts,
                                             replace(sensing, limit_wheels=limit),
                                             workers=workers), starts))
    return out


def summarize(result: ModeResult) -> dict[str, Any]:
    """
    One table row: the keys of ``circumnav preflight --json`` rows.

    ``radial_error_p95`` is the largest, over the runs that stayed inside, of each run's
    95th percentile of |r - d| over its last ``RADIAL_ERROR_WINDOW`` s (m);
    ``settled_fraction`` the runs that stayed inside with |r - d| <= ``SETTLED_TOLERANCE``
    (2 cm) all through that window: converged, as far as a noisy sensor lets a robot be;
    ``radial_error_p95_q95`` the 95th percentile of the runs' p95s over the runs (of the
    safe ones: 95 % of them keep |r - d| under it 95 % of that window);
    ``near_fraction`` the runs that stayed inside with their p95 <= ``NEAR_TOLERANCE``
    (10 cm): the goal a noisy sensor is held to.
    """
    o = result.outcomes
    starts = result.starts
    worst = int(np.argmin(o.margin))
    times = o.converged_time[o.converged]
    steady = o.radial_error_p95[o.barrier_held]
    worst_start = {'range': float(starts.x[worst]), 'heading': float(starts.yaw[worst])}
    if starts.target_heading is not None:
        worst_start['target_direction'] = float(starts.target_heading[worst])
    return {
        'mode': result.mode,
        'runs': int(len(o.margin)),
        'safe_fraction': float(np.mean(o.barrier_held)),
        'converged_fraction': float(np.mean(o.converged)),
        'worst_margin': float(o.margin[worst]),
        'worst_start': worst_start,
        'converge_time_p50': float(np.percentile(times, 50)) if times.size else None,
        'converge_time_p95': float(np.percentile(times, 95)) if times.size else None,
        'max_wheel_speed': float(o.max_wheel_speed.max()),
        'max_abs_omega': float(o.max_abs_omega.max()),
        'radial_error_p95': float(steady.max()) if steady.size else None,
        'radial_error_p95_q95': float(np.percentile(steady, 95)) if steady.size else None,
        'settled_fraction': float(np.mean(o.barrier_held
                                          & (o.radial_error_max <= SETTLED_TOLERANCE))),
        'near_fraction': float(np.mean(o.barrier_held
                                       & (o.radial_error_p95 <= NEAR_TOLERANCE))),
    }


def envelopes(params: ControllerParams, ranges: np.ndarray) -> list[dict[str, Any]]:
    """Theorem 4's certified range envelope for the worst heading at each start range."""
    ctrl = RangeController(params)
    out = []
    for r0 in ranges:
        cert = worst_case(float(r0), ctrl.initial_z(float(r0)), params)
        out.append({'start_range': float(r0), 'range_low': cert.range_low,
                    'range_high': cert.range_high, 'upsilon': cert.upsilon,
                    'covers': bool(cert.covers)})
    return out


def quick_check(params: ControllerParams, rate: float, n_ranges: int = 4, n_headings: int = 12,
                duration: float = 10.0, noise_std: float = 0.001,
                max_steps: int = 2000) -> list[str]:
    """
    Return warnings for ``params`` at ``rate`` Hz from a small, short preflight grid.

    Safety is decided in the first seconds, so a short run (``duration``, at most
    ``max_steps`` samples) suffices to flag a configuration that the grid marks unsafe; an
    empty list means no start of the grid crossed a barrier.
    """
    if not (rate > 0.0 and math.isfinite(rate)):
        return [f'preflight: no usable sample rate ({rate!r} Hz)']
    duration = min(duration, max_steps / rate)
    sensing = Scenario(range_rate_hz=rate, noise_std=noise_std, duration=duration,
                       wheel_base=params.wheel_base, max_wheel_speed=params.max_wheel_speed)
    o = run(params, ('config',), n_ranges, n_headings, sensing)[0].outcomes
    unsafe = int(np.sum(~o.barrier_held))
    if unsafe:
        return [f'preflight: {unsafe} of {len(o.margin)} grid starts cross a barrier at '
                f'{rate:.0f} Hz (worst margin {o.margin.min() * 1000:.1f} mm)']
    return []
