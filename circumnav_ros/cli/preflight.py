"""
``circumnav preflight``: will this configuration stay safe on the robot? A Monte-Carlo grid.

A params file with a ``fleet_sim`` section (as ``circumnav sim`` detects it) runs seeded
random fleet starts instead (``sim.fleet_preflight``): fraction safe, spaced and
collision-free, and the worst cases.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from circumnav_ros import config
from circumnav_ros.bags.outputs import Output, Outputs
from circumnav_ros.cli import (add_force, add_sensor_arguments, inter_sensor_report,
                               sensor_flags, sensor_report, UsageError)
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.sim import fleet_preflight, preflight, target
from circumnav_ros.sim.fleet import Fleet, SPACED_DEG, SPACED_WINDOW
from circumnav_ros.sim.scenario import Scenario

NAME = 'preflight'
HELP = ('simulate a grid of starts (range x heading) per design mode and report safety '
        '(a fleet file: seeded random fleet starts)')

MAX_RUNS = 1_000_000
"""Starts per mode (--ranges x --headings): their outcomes stay within ~100 MB a mode."""
MAX_STEPS = 1_000_000
"""Samples per run (--duration x --rate): the length of the batch simulation's loop."""
MAX_RUN_STEPS = 10**10
"""Runs x samples x modes: about an hour of batch simulation on two cores."""
MAX_FLEET_ROBOT_STEPS = 10**8
"""Fleet runs x samples x robots: about an hour of fleet simulation on two cores."""
GRID_DEFAULTS = {'ranges': 12, 'headings': 48, 'start_margin': preflight.START_MARGIN,
                 'modes': ','.join(preflight.MODES), 'target_directions': 8}
"""The grid's options (``None`` when not given): a fleet file refuses them."""
FLEET_DEFAULTS = {'runs': 100}
"""The fleet's options (``None`` when not given): a single-robot file refuses them."""
FLEET_DURATION = 120.0  # s: a fleet run's default (the issue's spacing deadline)


def usable_cores() -> int:
    """Return the CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ``preflight`` options."""
    p.add_argument('--config', required=True, help='params file (config/*.yaml)')
    p.add_argument('--ranges', type=int, default=None,
                   help='start ranges over [r_i + m, r_o - m], m = --start-margin (12)')
    p.add_argument('--start-margin', type=float, default=None,
                   help='the starts\' least distance to a barrier, m '
                        f'({preflight.START_MARGIN:g})')
    p.add_argument('--headings', type=int, default=None,
                   help='start headings in [0, 2 pi) (48)')
    p.add_argument('--runs', type=int, default=None,
                   help='fleet file: seeded random fleet runs, fleet_seed onwards '
                        f'({FLEET_DEFAULTS["runs"]})')
    add_sensor_arguments(p)
    p.add_argument('--duration', type=float, default=None,
                   help='simulated time per run, s (default 60, or 120 when k1 < 10; '
                        f'a fleet: {FLEET_DURATION:g})')
    p.add_argument('--modes', default=None,
                   help=f'comma-separated modes ({", ".join(preflight.MODES)})')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='override a parameter of the file: the controller\'s (the `config` '
                        'mode runs it as given, the other modes replace the design), the '
                        'sim_robot section\'s or (a fleet file) the fleet_sim section\'s '
                        '(repeatable; an explicit flag overrides it in turn)')
    p.add_argument('--target-motion', choices=target.MOTIONS, default=None,
                   help='how the target moves (not given: the file\'s target_motion)')
    p.add_argument('--target-speed', type=float, default=None,
                   help='target speed, m/s (constant: along each direction; circle, random: '
                        'target_speed; not given: the file\'s)')
    p.add_argument('--target-directions', type=int, default=None,
                   help='constant: directions of the target velocity per start (8)')
    p.add_argument('--workers', type=int, default=usable_cores(),
                   help='processes for the batch simulation (default and most: one per '
                        'usable CPU)')
    p.add_argument('--plot', type=Path, help='write the (range x heading) outcome maps here')
    p.add_argument('--out', type=Path,
                   help='fleet file: write one CSV row per run (the JSON outcomes) here')
    add_force(p)
    p.add_argument('--json', action='store_true', help='print one JSON object')


def _fmt(value, spec: str) -> str:
    return '-'.rjust(int(spec.split('.')[0])) if value is None else format(value, spec)


def sensing_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """Return the flags that set the simulated sensing over the file (``--set`` first)."""
    return config.command_overrides(args.set, {
        **sensor_flags(args), '--target-motion': ('target_motion', args.target_motion)})


def sensing(args: argparse.Namespace, scenario: Scenario, duration: float) -> Scenario:
    """
    Return the runs' scenario: the file's, after ``--set`` and the flags, for ``duration`` s.

    ``--target-speed`` is the speed of the file's (or ``--target-motion``'s) target: along
    each direction for a ``constant`` one (``target_vx``), ``target_speed`` otherwise.
    """
    flags = {'--duration': ('duration', duration)}
    if args.target_speed is not None:
        flags['--target-speed'] = ('target_speed', args.target_speed)
    changes = config.command_overrides([], flags)[1]  # the flags' layer
    if args.target_speed is not None:
        changes.update(target_vx=args.target_speed, target_vy=0.0)
    elif scenario.target_motion == 'constant' and args.target_motion == 'constant' \
            and math.hypot(scenario.target_vx, scenario.target_vy) == 0.0:
        raise UsageError('--target-motion constant needs --target-speed (the file has no '
                         'constant target velocity)')
    return scenario.with_changes(**changes)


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


def _flag(name: str) -> str:
    return '--' + name.replace('_', '-')


def _refuse(args: argparse.Namespace, names, why: str) -> None:
    given = [_flag(n) for n in names if getattr(args, n) is not None]
    if given:
        raise UsageError(f'{", ".join(given)}: {why}')


def check_workers(args: argparse.Namespace) -> None:
    """Raise UsageError for --workers < 1."""
    if args.workers < 1:
        raise UsageError(f'--workers must be >= 1 (got {args.workers})')


def run(args: argparse.Namespace) -> int:
    """Run the grid (a fleet file: the fleet runs); exit 0 when 100 % safe, else 1."""
    run_config = config.load_run(args.config, sensing_overrides(args))
    base, scenario, fleet = run_config.params, run_config.scenario, run_config.fleet
    if fleet is not None:
        return run_fleet(args, base, scenario, fleet)
    _refuse(args, [*FLEET_DEFAULTS, 'out'], f'only for a fleet file (a fleet_sim section); '
            f'{args.config} has none')
    if base.start_probe_radius:
        raise UsageError(f'start_probe_radius: the grid of one robot runs the law from every '
                         f'heading and does not simulate the start probe; --set '
                         f'start_probe_radius=0 here (got {base.start_probe_radius:g})')
    args = argparse.Namespace(**{**vars(args), **{
        k: v for k, v in GRID_DEFAULTS.items() if getattr(args, k) is None}})
    if args.target_directions < 1:
        raise UsageError(f'--target-directions must be >= 1 (got {args.target_directions})')
    modes = tuple(m.strip() for m in args.modes.split(',') if m.strip())
    unknown = [m for m in modes if m not in preflight.MODES]
    if unknown or not modes:
        raise UsageError(f'--modes: unknown mode(s) {", ".join(unknown) or "(none)"}; '
                         f'choose from {", ".join(preflight.MODES)}')
    if args.ranges < 1 or args.headings < 1:
        raise UsageError('--ranges and --headings must be >= 1')
    duration = (60.0 if base.k1 >= 10.0 else 120.0) if args.duration is None else args.duration
    half = 0.5 * (base.sensing_radius - base.safe_radius)
    if not 0.0 <= args.start_margin < half:
        raise UsageError(f'--start-margin must be in [0, {half:g}) m (got {args.start_margin})')
    check_workers(args)
    sensed = sensing(args, scenario, duration)
    directions = args.target_directions if sensed.target_motion == 'constant' else 1
    check_size(args.ranges * args.headings * directions, sensed.steps, len(modes))
    outputs = Outputs([Output('--plot', args.plot)], [('--config', args.config)], args.force)
    if args.plot:
        from circumnav_ros.figures import image_format
        image_format(args.plot)
    with outputs as staged:
        results = preflight.run(base, modes, args.ranges, args.headings, sensed,
                                workers=min(args.workers, usable_cores()),
                                directions=directions if directions > 1 else 0,
                                margin=args.start_margin)
        if '--plot' in staged:
            from circumnav_ros.figures import outcome_maps
            outcome_maps(staged['--plot'], results, args.ranges, args.headings)
    rows = [preflight.summarize(r) for r in results]
    default_params, _ = preflight.mode_params(base, preflight.DEFAULT_MODE)
    starts = preflight.start_grid(base, args.ranges, 1, margin=args.start_margin)
    env = preflight.envelopes(default_params, starts.x)
    report = {'config': str(args.config), 'rate': sensed.range_rate_hz,
              'noise': sensed.noise_std, 'dropout': sensed.dropout, 'duration': duration,
              'ranges': args.ranges, 'headings': args.headings,
              'default_mode': preflight.DEFAULT_MODE,
              'target_motion': sensed.target_motion, 'target_speed': _speed(sensed),
              'target_directions': directions, 'start_margin': args.start_margin,
              'sensor': sensor_report(sensed),
              'rows': rows, 'certified_envelope': env}
    if args.json:
        print(json.dumps(report))
    else:
        print(f'{args.config}: {args.ranges} x {args.headings} starts, '
              f'{sensed.range_rate_hz:g} Hz, noise {sensed.noise_std * 1000:g} mm, '
              f'{duration:g} s, sensor {sensed.sensor_profile}')
        if sensed.target_motion != 'static':
            spread = f', {directions} directions per start' if directions > 1 else ''
            print(f'target {sensed.target_motion} at {_speed(sensed):g} m/s{spread}')
        print(f'{"mode":<8} {"safe":>7} {"conv.":>7} {"worst margin":>13} '
              f'{"worst start (r, hdg)":>21} {"t50":>6} {"t95":>6} {"max wheel":>10} '
              f'{"err p95":>8} {"q95":>8} {"settled":>8} {"near":>7}')
        for r in rows:
            ws = r['worst_start']
            print(f'{r["mode"]:<8} {r["safe_fraction"]:>7.1%} {r["converged_fraction"]:>7.1%} '
                  f'{r["worst_margin"] * 1000:>10.1f} mm '
                  f'{ws["range"]:>11.3f} m {np.degrees(ws["heading"]):>5.0f} deg '
                  f'{_fmt(r["converge_time_p50"], "6.1f")} {_fmt(r["converge_time_p95"], "6.1f")}'
                  f' {r["max_wheel_speed"]:>8.3f} m/s'
                  f' {_fmt(_cm(r["radial_error_p95"]), "5.2f")} cm'
                  f' {_fmt(_cm(r["radial_error_p95_q95"]), "5.2f")} cm'
                  f' {r["settled_fraction"]:>8.1%} {r["near_fraction"]:>7.1%}')
        lows = [e['range_low'] for e in env]
        highs = [e['range_high'] for e in env]
        print(f'certified envelope ({preflight.DEFAULT_MODE}, worst heading, Theorem 4): '
              f'[{min(lows):.4f}, {max(highs):.4f}] m over the start ranges')
    own = rows[modes.index('config')] if 'config' in modes else None
    return 0 if own is None or own['safe_fraction'] == 1.0 else 1


def run_fleet(args: argparse.Namespace, base: ControllerParams, scenario: Scenario,
              fleet: Fleet) -> int:
    """
    Run ``--runs`` seeded fleets of a params file's ``fleet_sim``; exit 1 unless all safe.

    The file's scenario after ``--set`` and the flags (--rate, --noise, --dropout, the target
    flags), as the grid's, so that each run is ``circumnav sim --config F --set
    fleet_seed=S`` with the same sensing. Inter-robot noise and loss are the ``fleet_sim``
    section's (``--set inter_noise_std=...``).
    """
    from circumnav_ros.cli.sim import check_fleet_memory

    _refuse(args, GRID_DEFAULTS, 'not for a fleet file (its starts are random: --runs, '
            '--set fleet_seed=, --set start_margin=)')
    if args.plot is not None:
        raise UsageError('--plot: not available for a fleet (use --out for the runs)')
    runs = FLEET_DEFAULTS['runs'] if args.runs is None else args.runs
    if runs < 1:
        raise UsageError(f'--runs must be >= 1 (got {runs})')
    last = fleet.fleet_seed + runs - 1
    if last > 2 ** 31 - 1:
        raise UsageError(f'--runs {runs} from fleet_seed {fleet.fleet_seed}: the last seed '
                         f'{last} is beyond 2**31 - 1')
    check_workers(args)
    sensed = sensing(args, scenario, FLEET_DURATION if args.duration is None else args.duration)
    steps = sensed.steps
    if steps > MAX_STEPS:
        raise UsageError(f'--duration x --rate: {steps:.3g} samples per run; the limit is '
                         f'{MAX_STEPS:,}')
    if runs * steps * fleet.robots > MAX_FLEET_ROBOT_STEPS:
        raise UsageError(f'{runs:,} runs x {steps:.3g} samples x {fleet.robots} robots = '
                         f'{runs * steps * fleet.robots:.3g} robot-samples; the limit is '
                         f'{MAX_FLEET_ROBOT_STEPS:.3g} (about an hour)')
    check_fleet_memory(sensed, fleet.robots)
    outputs = Outputs([Output('--out', args.out)], [('--config', args.config)], args.force)
    with outputs as staged:
        try:
            outcomes = fleet_preflight.run(base, sensed, fleet, runs,
                                           workers=min(args.workers, usable_cores()))
        except ValueError as exc:
            raise UsageError(f'{args.config}: fleet_sim: {exc}') from None
        if '--out' in staged:
            with open(staged['--out'], 'w', newline='') as fh:
                w = csv.writer(fh)
                w.writerow(fleet_preflight.FleetOutcome._fields)
                w.writerows(outcomes)
    result = fleet_preflight.summarize(outcomes)
    report = {'config': str(args.config), 'robots': fleet.robots,
              'first_seed': fleet.fleet_seed, 'rate': sensed.range_rate_hz,
              'noise': sensed.noise_std, 'dropout': sensed.dropout,
              'inter_noise': fleet.inter_noise_std, 'inter_dropout': fleet.inter_dropout,
              'inter_sensor': inter_sensor_report(fleet),
              'duration': sensed.duration,
              'radio_failure_robot': fleet.radio_failure_robot,
              'radio_failure_start': fleet.radio_failure_start,
              'radio_failure_end': fleet.radio_failure_end,
              'all_pairs': fleet.all_pairs,
              'leave_robot': fleet.leave_robot, 'leave_time': fleet.leave_time,
              'join_robot': fleet.join_robot, 'join_time': fleet.join_time,
              'target_motion': sensed.target_motion, 'target_speed': _speed(sensed),
              'sensor': sensor_report(sensed), 'spaced_deg': SPACED_DEG,
              'collision_distance': fleet_preflight.COLLISION_DISTANCE,
              **result}
    if args.json:
        print(json.dumps(report))
    else:
        print_fleet(report)
    return 0 if result['safe_fraction'] == 1.0 else 1


def print_fleet(report: dict) -> None:
    """Print a fleet preflight's report as text."""
    r = report
    print(f'{r["config"]}: {r["robots"]} robots, {r["runs"]} seeded starts (fleet_seed '
          f'{r["first_seed"]}..{r["first_seed"] + r["runs"] - 1}), {r["rate"]:g} Hz, noise '
          f'{r["noise"] * 1000:g} mm (inter-robot {r["inter_noise"] * 1000:g} mm, '
          f'{r["inter_dropout"]:.0%} lost), {r["duration"]:g} s')
    inter = r['inter_sensor']
    if inter['inter_rate_hz'] < r['rate'] or inter['inter_outlier_probability'] > 0.0 \
            or inter['inter_range_bias'] != 0.0 or inter['inter_noise_correlation'] > 0.0:
        print(f'inter-robot ranges {inter["inter_sensor_profile"] or "(no profile)"}: '
              f'{min(inter["inter_rate_hz"], r["rate"]):g} Hz, '
              f'{inter["inter_outlier_probability"]:.0%} outliers, bias '
              f'{inter["inter_range_bias"]:g} m, correlation '
              f'{inter["inter_noise_correlation"]:g}')
    if r['target_motion'] != 'static':
        print(f'target {r["target_motion"]} at {r["target_speed"]:g} m/s')
    if r['radio_failure_robot'] >= 0:
        print(f'robot {r["radio_failure_robot"]}\'s radio down over '
              f'[{r["radio_failure_start"]:g}, {r["radio_failure_end"]:g}) s')
    if r['leave_robot'] >= 0:
        print(f'robot {r["leave_robot"]} leaves at {r["leave_time"]:g} s (stops, silent)')
    if r['join_robot'] >= 0:
        print(f'robot {r["join_robot"]} joins at {r["join_time"]:g} s')
    w = r['worst']
    for label, key in (('safe (every robot inside (r_i, r_o))', 'safe_fraction'),
                       (f'spaced (every gap within {r["spaced_deg"]:g} deg of 360/N, last '
                        f'{SPACED_WINDOW:g} s)', 'spaced_fraction'),
                       (f'collision-free (every pair >= {r["collision_distance"]:g} m)',
                        'collision_free_fraction')):
        print(f'  {label:<56} {r[key]:7.1%}')
    print(f'  worst: closest pair {w["min_robot_distance"]["value"]:.3f} m (fleet_seed '
          f'{w["min_robot_distance"]["fleet_seed"]}), spacing error '
          f'{w["spacing_error_deg"]["value"]:.1f} deg (fleet_seed '
          f'{w["spacing_error_deg"]["fleet_seed"]}), barrier margin '
          f'{w["barrier_margin"]["value"] * 1000:.1f} mm (fleet_seed '
          f'{w["barrier_margin"]["fleet_seed"]})')
