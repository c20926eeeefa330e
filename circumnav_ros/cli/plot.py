"""``circumnav plot``: the paper's four panels from a bag with range and commands."""
from __future__ import annotations

import argparse
from pathlib import Path

from circumnav_ros import config
from circumnav_ros.bags.plot import plot_bag
from circumnav_ros.cli import add_force
from circumnav_ros.cli.replay import print_summary
from circumnav_ros.core.params import ControllerParams

NAME = 'plot'
HELP = 'draw the four panels (trajectory, radial error, range, omega) of a bag'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ``plot`` options."""
    p.add_argument('bag', type=Path, help='input bag (a demo recording or a replay output)')
    p.add_argument('--out', required=True, type=Path,
                   help='output PNG (must not exist, unless --force)')
    p.add_argument('--config', help='params file for the reference radii (default: defaults)')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='override a controller parameter (repeatable)')
    p.add_argument('--range-topic', help='Range topic (needed when the bag has several)')
    p.add_argument('--target-topic',
                   help='PoseStamped topic of a moving target (default: the *target_pose one)')
    add_force(p)
    p.add_argument('--json', action='store_true', help='print one JSON object')


def run(args: argparse.Namespace) -> int:
    """Plot; exit 0."""
    overrides = dict(config.parse_assignment(s) for s in args.set)
    sections = config.read_sections(args.config) if args.config else {}
    params = config.controller_params(sections, args.config or '', overrides) \
        if sections or overrides else ControllerParams()
    print_summary(plot_bag(args.bag, args.out, params, args.range_topic, force=args.force,
                           inputs=[('--config', args.config)],
                           target_topic=args.target_topic), args.json)
    return 0
