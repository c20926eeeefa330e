"""
The ``circumnav`` command: one subcommand per module of this package.

A module here that defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int`` is a subcommand. Errors a user can fix (UsageError, ValueError, and so
BagError and OutputError, OSError) print one line on stderr and exit with status 2; any other
exception is a bug and shows its traceback. SIGINT and SIGTERM unwind the command (its
outputs are cleaned up), print ``circumnav CMD: interrupted`` and exit 130 / 143.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import signal
import sys
from typing import Any, Sequence

from circumnav_ros.bags.errors import one_line
from circumnav_ros.process.interrupts import Interrupted, INTERRUPTS


class UsageError(Exception):
    """A problem with the user's input: printed as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``circumnav CMD: error: ...``), exit 2."""

    def error(self, message: str):  # type: ignore[override]
        """Print the error in one line, without the usage, and exit with status 2."""
        self.exit(2, f'{self.prog}: error: {message}\n')


def add_force(parser: argparse.ArgumentParser) -> None:
    """Add ``--force``, the one way to replace existing outputs."""
    parser.add_argument('--force', action='store_true',
                        help='replace existing outputs (atomically; never a symbolic link, '
                             'never an input)')


# the flags of the sensor-and-link model (sim.sensing), each a parameter of the sim_robot
# section: a flag not given keeps the file's value (after --set)
SENSOR_FLAGS = (
    ('--sensor', 'sensor_profile', str, 'PROFILE',
     'the sensor-and-link model to start from: ideal, mocap_wifi, uwb (the fields below '
     'override it)'),
    ('--rate', 'range_rate_hz', float, 'HZ', 'range sample rate, Hz'),
    ('--noise', 'noise_std', float, 'M', 'range noise sigma, m'),
    ('--dropout', 'dropout', float, 'P', 'probability that a range is lost'),
    ('--bias', 'range_bias', float, 'M', 'constant error of every range, m'),
    ('--outliers', 'outlier_probability', float, 'P',
     'probability of an NLOS outlier (always longer)'),
    ('--latency', 'measurement_latency', float, 'S',
     'measurement latency: a range is of the pose this long before, s'),
    ('--delay', 'actuation_delay', float, 'S', 'delay before a command takes effect, s'),
    ('--delay-spike', 'delay_spike_probability', float, 'P',
     'probability that a command is delayed by --delay-spike-size more'),
    ('--delay-spike-size', 'delay_spike_size', float, 'S', 'the extra delay of a spike, s'),
)


def add_sensor_arguments(parser: argparse.ArgumentParser, skip: Sequence[str] = ()) -> None:
    """Add the sensor-and-link flags (``SENSOR_FLAGS``): not given, the file's value."""
    for flag, name, kind, metavar, text in SENSOR_FLAGS:
        if flag not in skip:
            parser.add_argument(flag, type=kind, default=None, metavar=metavar,
                                help=f'{text} (not given: the file\'s {name})')


def sensor_flags(args: argparse.Namespace) -> dict[str, tuple[str, Any]]:
    """Return flag -> (parameter, value) of the sensor-and-link flags (``config`` layers)."""
    return {flag: (name, getattr(args, flag[2:].replace('-', '_')))
            for flag, name, *_ in SENSOR_FLAGS}


def sensor_report(scenario: Any) -> dict[str, Any]:
    """Return the sensor-and-link model in force (the JSON's ``sensor``)."""
    from circumnav_ros.sim.sensing import MODEL_FIELDS
    return {'sensor_profile': scenario.sensor_profile,
            **{name: getattr(scenario, name) for name in MODEL_FIELDS}}


def inter_sensor_report(fleet: Any) -> dict[str, Any]:
    """Return a fleet's inter-robot sensor model in force (the JSON's ``inter_sensor``)."""
    from circumnav_ros.sim.fleet import INTER_FIELDS
    return {'inter_sensor_profile': fleet.inter_sensor_profile,
            **{name: getattr(fleet, name) for name in INTER_FIELDS.values()}}


def _subcommands() -> list:
    mods = []
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name.startswith('_'):
            continue
        mod = importlib.import_module(f'{__name__}.{info.name}')
        if hasattr(mod, 'NAME') and hasattr(mod, 'run'):
            mods.append(mod)
    return mods


def build_parser() -> argparse.ArgumentParser:
    """Return the ``circumnav`` argument parser with every subcommand."""
    parser = Parser(prog='circumnav',
                    description='Range-only target circumnavigation tools (offline).')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for mod in _subcommands():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``circumnav`` console script."""
    name = 'circumnav'
    try:
        with INTERRUPTS:
            try:
                args = build_parser().parse_args(argv)
            except SystemExit as exc:  # --help (0), or a usage error: its one line (2)
                return int(exc.code or 0)
            name = f'circumnav {args.command}'
            return int(args.run(args))
    except (UsageError, ValueError, OSError) as exc:
        print(f'{name}: error: {one_line(exc)}', file=sys.stderr)
        return 2
    except (Interrupted, KeyboardInterrupt) as exc:
        print(f'{name}: interrupted', file=sys.stderr)
        return 128 + getattr(exc, 'signum', signal.SIGINT)


if __name__ == '__main__':
    sys.exit(main())
