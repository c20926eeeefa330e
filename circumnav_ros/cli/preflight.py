"""``circumnav preflight``: will this configuration stay safe on the robot? A Monte-Carlo grid."""
from __future__ import annotations

import argparse
from dataclasses import replace
import json
import math
import os
from pathlib import Path

import numpy as np

from circumnav_ros import config
from circumnav_ros.bags.outputs import Output, Outputs
from circumnav_ros.cli import add_force, sample_count, UsageError
from circumnav_ros.sim import preflight, target
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.sim.closed_loop import Scenario

NAME = 'preflight'
HELP = 'simulate a grid of starts (range x heading) per design mode and report safety'

TARGET_FIELDS = ('target_x', 'target_y', 'target_vx', 'target_vy', 'target_orbit_radius',
                 'target_speed')
MAX_RUNS = 1_000_000
"""Starts per mode (--ranges x --headings): their outcomes stay within ~100 MB a mode."""
MAX_STEPS = 1_000_000
"""Samples per run (--duration x --rate): the length of the batch simulation's loop."""
MAX_RUN_STEPS = 10**10
"""Runs x samples x modes: about an hour of batch simulation on two cores."""


def usable_cores() -> int:
    """Return the CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ``preflight`` options."""
    p.add_argument('--config', required=True, help='params file (config/*.yaml)')
    p.add_argument('--ranges', type=int, default=12,
                   help='start ranges over [r_i + m, r_o - m], m = --start-margin')
    p.add_argument('--start-margin', type=float, default=preflight.START_MARGIN,
                   help='the starts\' least distance to a barrier, m '
                        f'({preflight.START_MARGIN:g})')
    p.add_argument('--headings', type=int, default=48, help='start headings in [0, 2 pi)')
    p.add_argument('--rate', type=float, default=100.0, help='range sample rate, Hz (100)')
    p.add_argument('--noise', type=float, default=0.001, help='range noise sigma, m (0.001)')
    p.add_argument('--dropout', type=float, default=0.0, help='dropout probability (0)')
    p.add_argument('--duration', type=float, default=None,
                   help='simulated time per run, s (default 60, or 120 when k1 < 10)')
    p.add_argument('--modes', default=','.join(preflight.MODES),
                   help=f'comma-separated modes ({", ".join(preflight.MODES)})')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='override a controller parameter of the file (repeatable; the '
                        '`config` mode runs it as given, the other modes replace the design)')
    p.add_argument('--target-motion', choices=target.MOTIONS, default=None,
                   help='how the target moves (default: the file\'s sim_robot target_motion)')
    p.add_argument('--target-speed', type=float, default=None,
                   help='target speed, m/s (constant: along each direction; circle, random: '
                        'target_speed; default: the file\'s)')
    p.add_argument('--target-directions', type=int, default=8,
                   help='constant: directions of the target velocity per start (8)')
    p.add_argument('--workers', type=int, default=usable_cores(),
                   help='processes for the batch simulation (default and most: one per '
                        'usable CPU)')
    p.add_argument('--plot', type=Path, help='write the (range x heading) outcome maps here')
    add_force(p)
    p.add_argument('--json', action='store_true', help='print one JSON object')


def _fmt(value, spec: str) -> str:
    return '-'.rjust(int(spec.split('.')[0])) if value is None else format(value, spec)


def plot_maps(path: Path, results, n_ranges: int, n_headings: int) -> None:
    """Write one (start range x heading) outcome map per mode."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from circumnav_ros.figures import image_format

    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 4.0), squeeze=False)
    cmap = ListedColormap(['#d62728', '#ffbf00', '#2ca02c'])
    for ax, res in zip(axes[0], results):
        o = res.outcomes
        # a start's worst outcome over the target's directions
        code = np.where(~o.barrier_held, 0, np.where(o.converged, 2, 1))
        code = code.reshape(n_ranges, n_headings, -1).min(axis=2)
        starts = res.starts
        low, high = starts.x.min(), starts.x.max()
        half = (high - low) / (2 * (n_ranges - 1)) if n_ranges > 1 else 0.005  # a cell, m
        ax.imshow(code, cmap=cmap, vmin=0, vmax=2,
                  aspect='auto', origin='lower', interpolation='nearest',
                  extent=(0.0, 360.0, low - half, high + half))
        ax.set_title(f'{res.mode}: {np.mean(o.barrier_held):.0%} safe, '
                     f'{np.mean(o.converged):.0%} conv.', fontsize=9)
        ax.set_xlabel('start heading (deg, 0 = away from target)')
        ax.set_ylabel('start range (m)')
    fig.suptitle('red: barrier crossed, amber: safe, not converged, green: converged')
    fig.tight_layout()
    fig.savefig(path, dpi=90, format=image_format(path))
    plt.close(fig)


def target_scenario(args: argparse.Namespace, scenario: Scenario, base: ControllerParams,
                    duration: float) -> Scenario:
    """Return the grid's scenario: the flags' sensing and target over the file's target."""
    if args.target_directions < 1:
        raise UsageError(f'--target-directions must be >= 1 (got {args.target_directions})')
    motion = args.target_motion or scenario.target_motion
    values = dict(target_motion=motion)
    if args.target_speed is not None:
        if not 0.0 <= args.target_speed <= 10.0:
            raise UsageError(f'--target-speed must be in [0, 10] m/s (got {args.target_speed})')
        values.update(target_vx=args.target_speed, target_vy=0.0,
                      target_speed=args.target_speed)
    elif motion == 'constant' and scenario.target_motion != 'constant':
        raise UsageError('--target-motion constant needs --target-speed (the file has no '
                         'constant target velocity)')
    sensing = Scenario(range_rate_hz=args.rate, noise_std=args.noise, dropout=args.dropout,
                       duration=duration, wheel_base=base.wheel_base,
                       max_wheel_speed=base.max_wheel_speed)
    return replace(sensing, **{**{f: getattr(scenario, f) for f in TARGET_FIELDS}, **values})


def _cm(value: float | None) -> float | None:
    return None if value is None else value * 100.0


def _speed(s: Scenario) -> float:
    return math.hypot(s.target_vx, s.target_vy) if s.target_motion == 'constant' \
        else s.target_speed if s.target_motion != 'static' else 0.0


def check_size(runs: int, steps: float, modes: int) -> None:
    """Raise UsageError for a grid beyond ``MAX_RUNS``, ``MAX_STEPS`` or ``MAX_RUN_STEPS``."""
    if runs > MAX_RUNS:
        raise UsageError(f'--ranges x --headings: {runs:,} starts; the limit is {MAX_RUNS:,}')
    if steps > MAX_STEPS:
        raise UsageError(f'--duration x --rate: {steps:.3g} samples per run; the limit is '
                         f'{MAX_STEPS:,}')
    if runs * steps * modes > MAX_RUN_STEPS:
        raise UsageError(f'{runs:,} starts x {steps:.3g} samples x {modes} modes = '
                         f'{runs * steps * modes:.3g} run-samples; the limit is '
                         f'{MAX_RUN_STEPS:.3g} (about an hour)')


def run(args: argparse.Namespace) -> int:
    """Run the grid; exit 0 when the configuration's own mode is 100 % safe, else 1."""
    base, scenario = config.load(args.config,
                                 dict(config.parse_assignment(s) for s in args.set))
    modes = tuple(m.strip() for m in args.modes.split(',') if m.strip())
    unknown = [m for m in modes if m not in preflight.MODES]
    if unknown or not modes:
        raise UsageError(f'--modes: unknown mode(s) {", ".join(unknown) or "(none)"}; '
                         f'choose from {", ".join(preflight.MODES)}')
    if args.ranges < 1 or args.headings < 1:
        raise UsageError('--ranges and --headings must be >= 1')
    if not args.rate > 0.0 or not args.noise >= 0.0 or not 0.0 <= args.dropout < 1.0:
        raise UsageError('--rate must be > 0, --noise >= 0, --dropout in [0, 1)')
    duration = args.duration or (60.0 if base.k1 >= 10.0 else 120.0)
    if not duration > 0.0:
        raise UsageError('--duration must be > 0')
    half = 0.5 * (base.sensing_radius - base.safe_radius)
    if not 0.0 <= args.start_margin < half:
        raise UsageError(f'--start-margin must be in [0, {half:g}) m (got {args.start_margin})')
    if args.workers < 1:
        raise UsageError(f'--workers must be >= 1 (got {args.workers})')
    sensing = target_scenario(args, scenario, base, duration)
    directions = args.target_directions if sensing.target_motion == 'constant' else 1
    check_size(args.ranges * args.headings * directions, sample_count(duration, args.rate),
               len(modes))
    outputs = Outputs([Output('--plot', args.plot)], [('--config', args.config)], args.force)
    if args.plot:
        from circumnav_ros.figures import image_format
        image_format(args.plot)
    with outputs as staged:
        results = preflight.run(base, modes, args.ranges, args.headings, sensing,
                                workers=min(args.workers, usable_cores()),
                                directions=directions if directions > 1 else 0,
                                margin=args.start_margin)
        if '--plot' in staged:
            plot_maps(staged['--plot'], results, args.ranges, args.headings)
    rows = [preflight.summarize(r) for r in results]
    default_params, _ = preflight.mode_params(base, preflight.DEFAULT_MODE)
    starts = preflight.start_grid(base, args.ranges, 1, margin=args.start_margin)
    env = preflight.envelopes(default_params, starts.x)
    report = {'config': str(args.config), 'rate': args.rate, 'noise': args.noise,
              'dropout': args.dropout, 'duration': duration, 'ranges': args.ranges,
              'headings': args.headings, 'default_mode': preflight.DEFAULT_MODE,
              'target_motion': sensing.target_motion, 'target_speed': _speed(sensing),
              'target_directions': directions, 'start_margin': args.start_margin,
              'rows': rows, 'certified_envelope': env}
    if args.json:
        print(json.dumps(report))
    else:
        print(f'{args.config}: {args.ranges} x {args.headings} starts, {args.rate:g} Hz, '
              f'noise {args.noise * 1000:g} mm, {duration:g} s')
        if sensing.target_motion != 'static':
            spread = f', {directions} directions per start' if directions > 1 else ''
            print(f'target {sensing.target_motion} at {_speed(sensing):g} m/s{spread}')
        print(f'{"mode":<8} {"safe":>7} {"conv.":>7} {"worst margin":>13} '
              f'{"worst start (r, hdg)":>21} {"t50":>6} {"t95":>6} {"max wheel":>10} '
              f'{"err p95":>8}')
        for r in rows:
            ws = r['worst_start']
            print(f'{r["mode"]:<8} {r["safe_fraction"]:>7.1%} {r["converged_fraction"]:>7.1%} '
                  f'{r["worst_margin"] * 1000:>10.1f} mm '
                  f'{ws["range"]:>11.3f} m {np.degrees(ws["heading"]):>5.0f} deg '
                  f'{_fmt(r["converge_time_p50"], "6.1f")} {_fmt(r["converge_time_p95"], "6.1f")}'
                  f' {r["max_wheel_speed"]:>8.3f} m/s'
                  f' {_fmt(_cm(r["radial_error_p95"]), "5.2f")} cm')
        lows = [e['range_low'] for e in env]
        highs = [e['range_high'] for e in env]
        print(f'certified envelope ({preflight.DEFAULT_MODE}, worst heading, Theorem 4): '
              f'[{min(lows):.4f}, {max(highs):.4f}] m over the start ranges')
    own = rows[modes.index('config')] if 'config' in modes else None
    return 0 if own is None or own['safe_fraction'] == 1.0 else 1
