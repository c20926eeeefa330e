"""``circumnav mocap-range``: recorded PoseStamped -> Range, as the ``mocap_range`` node."""
from __future__ import annotations

import argparse
from pathlib import Path

from circumnav_ros.bags.mocap import mocap_range_bag
from circumnav_ros.cli import add_force
from circumnav_ros.cli.replay import print_summary

NAME = 'mocap-range'
HELP = 'turn recorded MoCap poses into Range messages in an MCAP bag'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ``mocap-range`` options."""
    p.add_argument('bag', type=Path, help='input bag')
    p.add_argument('--robot-topic', required=True, help='PoseStamped topic of the robot')
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument('--target-topic', help='PoseStamped topic of the target')
    target.add_argument('--target-xy', nargs=2, type=float, metavar=('X', 'Y'),
                        help='fixed target position, m')
    p.add_argument('--max-target-age', type=float, default=0.5,
                   help='skip robot poses farther than this from the target pose, s (0.5)')
    p.add_argument('--frame-id', default='base_link',
                   help='frame_id of the Range messages (base_link)')
    p.add_argument('--out-topic', default='/range', help='Range topic written (/range)')
    p.add_argument('--compare-topic', help='recorded Range topic to compare with')
    p.add_argument('--match-window', type=float, default=0.02,
                   help='time window for --compare-topic matching, s (0.02)')
    p.add_argument('--out', required=True, type=Path,
                   help='output MCAP bag (must not exist, unless --force)')
    add_force(p)
    p.add_argument('--json', action='store_true', help='print one JSON object')


def run(args: argparse.Namespace) -> int:
    """Convert; exit 0 (1 when no range was written)."""
    summary = mocap_range_bag(args.bag, args.out, args.robot_topic, args.target_topic,
                              tuple(args.target_xy) if args.target_xy else None,
                              args.max_target_age, args.out_topic, args.compare_topic,
                              args.match_window, args.frame_id, force=args.force)
    print_summary(summary, args.json)
    return 0 if summary['written'] else 1
