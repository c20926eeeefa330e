"""``circumnav replay``: a bag's range messages through the controller, into a new bag."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from circumnav_ros import config
from circumnav_ros.bags.replay import replay_bag, TIMES
from circumnav_ros.cli import add_force

NAME = 'replay'
HELP = 'replay a bag\'s Range messages through the controller into an MCAP bag'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ``replay`` options."""
    p.add_argument('bag', type=Path, help='input bag (rosbag2 directory/.mcap/.db3, ROS 1 .bag)')
    p.add_argument('--config', required=True, help='params file (config/*.yaml)')
    p.add_argument('--range-topic', help='Range topic (needed when the bag has several)')
    p.add_argument('--time', choices=TIMES, default='log',
                   help='controller clock: bag log time (default) or header stamps')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='override a controller parameter (repeatable)')
    p.add_argument('--out', required=True, type=Path,
                   help='output MCAP bag (must not exist, unless --force)')
    p.add_argument('--csv', type=Path, help='write one row per command here')
    p.add_argument('--plot', type=Path, help='write the four-panel PNG here')
    add_force(p)
    p.add_argument('--json', action='store_true', help='print one JSON object')


def print_summary(summary: dict, as_json: bool) -> None:
    """Print a summary as one JSON object or as aligned lines."""
    if as_json:
        print(json.dumps(summary))
        return
    for key, value in summary.items():
        if isinstance(value, float):
            value = f'{value:.6g}'
        print(f'{key:>24}: {value}')


def run(args: argparse.Namespace) -> int:
    """Replay; exit 0 (1 when no range was accepted)."""
    overrides = dict(config.parse_assignment(s) for s in args.set)
    params = config.controller_params(config.read_sections(args.config), args.config,
                                      overrides)
    summary = replay_bag(args.bag, args.out, params, args.range_topic, args.time,
                         args.csv, args.plot, force=args.force,
                         inputs=[('--config', args.config)])
    print_summary(summary, args.json)
    return 0 if summary['accepted'] else 1
