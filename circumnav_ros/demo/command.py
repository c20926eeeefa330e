"""The demo's command line: read the params file, run one robot or a fleet, print the summary."""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import sys
from typing import Sequence, TYPE_CHECKING

import circumnav_ros.demo as package
from circumnav_ros.demo.children import DemoError
from circumnav_ros.demo.recording import START_TIMEOUT
from circumnav_ros.process.interrupts import Interrupted, INTERRUPTS, stop_with

if TYPE_CHECKING:
    from circumnav_ros.config import Run

PARENT = os.getppid()  # the process that started the demo (make): the demo stops with it


def positive(text: str) -> float:
    """Parse a finite number > 0 (argparse type)."""
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'expected a number > 0, got {text}')
    return value


def parser() -> argparse.ArgumentParser:
    """Return the command line parser."""
    p = argparse.ArgumentParser(prog='circumnav-demo', description=package.__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--config', type=Path, default=Path('config/paper_sim.yaml'))
    p.add_argument('--out', type=Path, default=Path('demo_out'))
    p.add_argument('--duration', type=float, default=60.0, help='simulated s (60)')
    p.add_argument('--rate', type=float, default=None,
                   help='range rate = simulation steps per simulated s, Hz (not given: the '
                        'file\'s range_rate_hz; paper_sim.yaml\'s 100; 1000: paper-exact)')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='override a parameter of the file, as circumnav sim does: the '
                        'controller\'s, the sim_robot section\'s or the fleet_sim section\'s '
                        '(repeatable; --rate and --duration override it in turn)')
    p.add_argument('--stall-timeout', type=positive, default=30.0,
                   help='fail when no new range is recorded for this long, wall s (30; '
                        f'the start-up until the first range has at least {START_TIMEOUT:g} s)')
    p.add_argument('--force', action='store_true',
                   help='replace the outputs of an earlier run (else they are refused)')
    return p


def made_directories(out: Path) -> list[Path]:
    """Create ``out`` and its missing parents; return those created (deepest first)."""
    created = [p for p in (out, *out.parents) if not p.exists()]
    out.mkdir(parents=True, exist_ok=True)
    return created


def remove_empty(directories: Sequence[Path]) -> None:
    """Remove the directories a failed run created, deepest first, while they are empty."""
    for path in directories:
        try:
            path.rmdir()
        except OSError:
            break


def with_envelope(run: Run) -> tuple[Run, str]:
    """
    Return the run with the controller sized for its sensor model, and what was set.

    A controller with no envelope at all (``range_noise_std``, ``max_delay`` and
    ``range_offset`` all 0) facing a model that is not exact takes the model's envelope
    (``sim.sensing.envelope``): the demo shows the design a user would run with that sensor.
    Any of the three given (the file, ``--set``) leaves the controller as it is ('').
    """
    from circumnav_ros.sim import sensing

    p = run.params
    if p.range_noise_std or p.max_delay or p.range_offset or sensing.exact(run.scenario):
        return run, ''
    sized = sensing.envelope(run.scenario)
    said = ', '.join(f'{name} {value:g}' for name, value in sized.items())
    return run._replace(params=p.with_changes(**sized)), said


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; return the exit status."""
    with INTERRUPTS:
        stop_with(PARENT)  # SIGTERM when make dies, even by SIGKILL: stop as on Ctrl-C
        created: list[Path] = []
        written = False
        bag = png = Path()
        try:
            from circumnav_ros import config
            from circumnav_ros.bags.errors import OutputError
            from circumnav_ros.bags.outputs import Kind, Output, Outputs

            args = parser().parse_args(argv)
            bag, png = args.out / args.config.stem, args.out / f'{args.config.stem}.png'
            try:
                run = config.load_run(args.config, config.command_overrides(args.set, {
                    '--rate': ('range_rate_hz', args.rate),
                    '--duration': ('duration', args.duration)}))
                run, sized = with_envelope(run)
                if sized:
                    print(f'demo: the params file declares no envelope for its simulated '
                          f'sensor; the controller is sized for it: {sized} (docs/sensing.md; '
                          f'--set any of them to size it yourself)', flush=True)
                fleet = run.fleet
                with INTERRUPTS.held():
                    created = made_directories(args.out)
                outputs = Outputs([Output('bag', bag, Kind.BAG), Output('plot', png)],
                                  [('--config', args.config)], args.force)
                nodes = ('sim_robot and controller' if fleet is None else
                         f'fleet_sim and {fleet.robots} controllers')
                print(f'demo: {args.config} at {run.scenario.range_rate_hz:g} Hz for '
                      f'{run.scenario.duration:g} simulated s, {nodes} in lockstep over DDS',
                      flush=True)
                with outputs as staged:
                    if fleet is None:
                        from circumnav_ros.demo.single_run import demo
                    else:
                        from circumnav_ros.demo.fleet_run import demo
                    summary, success = demo(args, run, staged['bag'], staged['plot'])
                written = True
            except (config.ConfigError, DemoError, OutputError, OSError) as exc:
                remove_empty(created)
                print(f'error: {exc}', file=sys.stderr, flush=True)
                for child in getattr(exc, 'children', ()):
                    for line in child.tail():
                        print(f'  {child.name}| {line}', file=sys.stderr)
                return 1
        except Interrupted as exc:
            if not written:
                remove_empty(created)
            kept = f'{bag} written' if written else 'nothing written'
            print(f'interrupted ({exc}): nodes stopped, {kept}', file=sys.stderr)
            return 128 + exc.signum
    result = summary.pop('outcome')
    summary.update(bag=str(bag), plot=str(png), outcome=result)
    for key, value in summary.items():
        print(f'{key:>16}: {value:.6g}' if isinstance(value, float) else f'{key:>16}: {value}')
    return 0 if success else 1
