"""``circumnav sim``: the offline sampled-data closed loop (controller + unicycle)."""
from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

import numpy as np

from circumnav_ros import config
from circumnav_ros.bags.outputs import Output, Outputs
from circumnav_ros.cli import (add_force, add_sensor_arguments, inter_sensor_report,
                               sensor_flags, sensor_report, UsageError)
from circumnav_ros.core import law
from circumnav_ros.core.certificate import certificate, initial_v
from circumnav_ros.sim.closed_loop import Scenario, simulate, summarize, Trajectory
from circumnav_ros.core.lyapunov import transformed_errors
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.sim import target
from circumnav_ros.sim.fleet import SPACED_DEG

NAME = 'sim'
HELP = 'simulate controller + robot offline and print a summary'

MEMORY_LIMIT = 2 * 2**30
"""Bytes a run may need (2 GiB); a longer or faster run is refused before it starts."""
BYTES_PER_SAMPLE = 12 * 8 + 3 * 8 + 1
"""The core's memory per sample: 12 float64 columns, noise and dropout draws (120 measured)."""
PLOT_BYTES_PER_SAMPLE = 140
"""What ``--plot`` adds per sample (matplotlib's copies of the lines; 134 measured)."""
CSV_BLOCK = 65536  # rows converted to text at once


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ``sim`` options."""
    p.add_argument('--config', required=True, help='params file (config/*.yaml)')
    p.add_argument('--duration', type=float, default=60.0, help='simulated time, s (60)')
    add_sensor_arguments(p)
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='override a parameter of the file: the controller\'s, the sim_robot '
                        'section\'s or (a fleet file) the fleet_sim section\'s (repeatable; '
                        'an explicit flag overrides it in turn)')
    p.add_argument('--csv', type=Path, help='write the samples to this CSV file')
    p.add_argument('--plot', type=Path, help='write the four-panel PNG here (a fleet file: '
                   'paths, ranges and gaps)')
    add_force(p)
    p.add_argument('--json', action='store_true', help='print one JSON object')


def true_certificate(params: ControllerParams, scenario: Scenario):
    """
    Theorem 3/4 certificate for the simulated start (heading known).

    e-bar(0) and r(0) both from the target's position at t = 0 (``target_start``: for a
    circling target, a point of its circle, not the centre); beta(0) from z(0)
    (``law.initial_z``), 0 for the range-rate law.
    """
    tx, ty = scenario.target_start
    ebx, eby = transformed_errors(scenario.initial_x, scenario.initial_y, scenario.initial_yaw,
                                  tx, ty, params.desired_radius)
    r0 = scenario.initial_range
    beta0 = 0.0 if params.law == 'range_rate' else \
        law.beta(law.initial_z(r0, params), law.output(r0), params.kappa)
    return certificate(initial_v(ebx * ebx + eby * eby, r0, beta0, params), params)


def write_csv(path: Path, traj: Trajectory) -> None:
    """Write one row per sample with the trajectory's field names as header."""
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(traj._fields)
        for lo in range(0, len(traj.t), CSV_BLOCK):
            w.writerows(zip(*(a[lo:lo + CSV_BLOCK].tolist() for a in traj)))


def check_memory(scenario: Scenario, plot: bool) -> None:
    """Raise UsageError when the run would need more than ``MEMORY_LIMIT`` bytes."""
    n = scenario.steps
    need = n * (BYTES_PER_SAMPLE + (PLOT_BYTES_PER_SAMPLE if plot else 0))
    if need > MEMORY_LIMIT:
        raise UsageError(f'--duration {scenario.duration:g} s at --rate '
                         f'{scenario.range_rate_hz:g} Hz: {n:.3g} samples would need '
                         f'{need / 2**30:.3g} GiB of memory; the limit is '
                         f'{MEMORY_LIMIT / 2**30:g} GiB')


def check_fleet_memory(scenario: Scenario, robots: int, plot: bool = False) -> None:
    """Raise UsageError when one fleet run would need more than ``MEMORY_LIMIT`` bytes."""
    n = scenario.steps * robots
    if n * (BYTES_PER_SAMPLE + (PLOT_BYTES_PER_SAMPLE if plot else 0)) > MEMORY_LIMIT:
        raise UsageError(f'--duration {scenario.duration:g} s at --rate '
                         f'{scenario.range_rate_hz:g} Hz for {robots} robots: too many '
                         f'samples ({n:.3g}); the limit is {MEMORY_LIMIT / 2**30:g} GiB')


def run_fleet(args: argparse.Namespace, params: ControllerParams, scenario: Scenario,
              fleet) -> int:
    """
    Run a params file's fleet (its ``fleet_sim`` section); exit 1 unless safe and spaced.

    Safe: every robot stayed inside (r_i, r_o); spaced: every gap within SPACED_DEG of
    360/N over the last ``fleet.SPACED_WINDOW`` s.
    """
    from circumnav_ros.sim import fleet as fleet_sim

    check_fleet_memory(scenario, fleet.robots, args.plot is not None)
    outputs = Outputs([Output('--csv', args.csv), Output('--plot', args.plot)],
                      [('--config', args.config)], args.force)
    if args.plot:
        from circumnav_ros.figures import image_format
        image_format(args.plot)
    with outputs as staged:
        try:
            result = fleet_sim.simulate_fleet(params, scenario, fleet)
        except ValueError as exc:
            raise UsageError(f'{args.config}: fleet_sim: {exc}') from None
        summary = fleet_sim.summarize_fleet(result, params)
        summary.update(rate=scenario.range_rate_hz, duration=scenario.duration,
                       sensor=sensor_report(scenario), inter_sensor=inter_sensor_report(fleet))
        if '--csv' in staged:
            with open(staged['--csv'], 'w', newline='') as fh:
                w = csv.writer(fh)
                w.writerow(fleet_sim.CSV_HEADER)
                w.writerows(fleet_sim.csv_rows(result))
        if '--plot' in staged:
            from circumnav_ros.figures import fleet_panels
            first = result.robots[0]
            fleet_panels(staged['--plot'], first.t, np.array([p.x for p in result.robots]),
                         np.array([p.y for p in result.robots]),
                         (first.target_x, first.target_y), result.ring.gaps, params,
                         title=f'{Path(args.config).name}: {fleet.robots} robots, '
                               f'{scenario.range_rate_hz:g} Hz', ringed=result.ring.ringed)
    if args.json:
        print(json.dumps(summary))
    else:
        for key, value in summary.items():
            if key == 'robots':
                for i, robot in enumerate(value):
                    print(f'{"robot " + str(i):>18}: final range {robot["final_range"]:.4f} m,'
                          f' min {robot["min_range"]:.4f}, max {robot["max_range"]:.4f}, '
                          f'barrier held {robot["barrier_held"]}')
                continue
            print(f'{key:>18}: {value:.6g}' if isinstance(value, float)
                  else f'{key:>18}: {value}')
    spaced = summary['spacing_error_deg'] <= SPACED_DEG
    return 0 if summary['barrier_held'] and spaced else 1


def run(args: argparse.Namespace) -> int:
    """Run the simulation; exit 1: a barrier crossed, or a static target not converged."""
    run_config = config.load_run(args.config, config.command_overrides(args.set, {
        **sensor_flags(args), '--duration': ('duration', args.duration)}))
    params, scenario, fleet = run_config.params, run_config.scenario, run_config.fleet
    if fleet is not None:
        return run_fleet(args, params, scenario, fleet)
    check_memory(scenario, args.plot is not None)
    outputs = Outputs([Output('--csv', args.csv), Output('--plot', args.plot)],
                      [('--config', args.config)], args.force)
    if args.plot:
        from circumnav_ros.figures import image_format
        image_format(args.plot)
    with outputs as staged:
        traj = simulate(params, scenario)
        summary = summarize(traj, params)
        cert = true_certificate(params, scenario)
        summary['certified_range'] = [cert.range_low, cert.range_high]
        summary['rate'] = scenario.range_rate_hz
        summary['duration'] = scenario.duration
        summary['sensor'] = sensor_report(scenario)
        if '--csv' in staged:
            write_csv(staged['--csv'], traj)
        if '--plot' in staged:
            from circumnav_ros.figures import four_panels
            four_panels(staged['--plot'], traj.t, traj.range, traj.angular, params,
                        xy=(traj.x, traj.y),
                        target=(traj.target_x, traj.target_y)
                        if target.motion(scenario).speed > 0.0
                        else (scenario.target_x, scenario.target_y),
                        e_r_bounds=None if target.motion(scenario).speed > 0.0
                        else (cert.e_r_low, cert.e_r_high),
                        title=f'{Path(args.config).name}: {scenario.range_rate_hz:g} Hz')
    if args.json:
        print(json.dumps(summary))
    else:
        for key, value in summary.items():
            if isinstance(value, float):
                value = f'{value:.6g}'
            print(f'{key:>16}: {value}')
    moving = target.motion(scenario).speed > 0.0  # judged by the barrier alone
    ok = summary['barrier_held'] and (summary['converged'] or moving)
    return 0 if ok and all(math.isfinite(v) for v in summary['certified_range']) else 1
