"""``circumnav fit-sensor``: a range sensor's error model from a bag (``bags.sensor_fit``)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from circumnav_ros import config
from circumnav_ros.bags.sensor_fit import fit_sensor
from circumnav_ros.cli import UsageError

NAME = 'fit-sensor'
HELP = 'fit the range error model (bias, noise, correlation, outliers) against MoCap poses'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ``fit-sensor`` options."""
    p.add_argument('bag', type=Path, help='input bag with Range and PoseStamped topics')
    p.add_argument('--link', nargs=3, action='append', default=[], required=True,
                   metavar=('RANGE_TOPIC', 'POSE_TOPIC', 'POSE_TOPIC'),
                   help='a Range topic and the PoseStamped topics of its two ends '
                        '(repeatable: the links are pooled)')
    p.add_argument('--window', type=float, default=0.02,
                   help='match a range to poses this close in log time, s (0.02)')
    p.add_argument('--rate', type=float, default=10.0,
                   help='the range rate the profile is stated at, Hz (10)')
    p.add_argument('--config', type=Path,
                   help='params file: also run its controller\'s outlier rule over each link '
                        '(range_offset, range_noise_std) and cross it with the MoCap distance')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='with --config: override a controller parameter (repeatable)')
    p.add_argument('--json', action='store_true', help='print one JSON object')


def _line(name: str, s: dict) -> str:
    """Return one link's (or the pooled) figures as one line."""
    longer = s['beyond_3sigma_longer']
    return (f'{name}: {s["matched"]} ranges, bias {s["bias"]:+.3f} m, std {s["std"]:.3f} m, '
            f'time constant {s["time_constant"]:.3f} s, beyond 3 sigma '
            f'{100 * s["beyond_3sigma"]:.2f} %'
            + (f' ({100 * longer:.0f} % longer)' if longer is not None else ''))


def run(args: argparse.Namespace) -> int:
    """Fit and print; exit 0."""
    params = None
    if args.config is not None:
        overrides = dict(config.parse_assignment(s) for s in args.set)
        params = config.controller_params(config.read_sections(args.config), args.config,
                                          overrides)
    elif args.set:
        raise UsageError('--set needs --config (the controller whose outlier rule runs)')
    summary = fit_sensor(args.bag, [tuple(link) for link in args.link], args.window,
                         args.rate, params)
    if args.json:
        print(json.dumps(summary))
        return 0
    for s in summary['links']:
        print(_line(s['range_topic'], s) + f', lag-1 {s["lag1"]:.2f} at {s["rate_hz"]:.0f} Hz')
        rule = s.get('outlier_rule')
        if rule is not None:
            print(f'  outlier rule: {rule["rejected_outlier"]} of {rule["ranges"]} rejected, '
                  f'{rule["rejected_beyond_3sigma"]} of them beyond 3 sigma of the MoCap '
                  f'distance; {rule["accepted_beyond_3sigma"]} of the '
                  f'{rule["beyond_3sigma"]} beyond 3 sigma accepted')
    print(_line('pooled', summary['pooled'])
          + f', bias spread {summary["pooled"]["bias_spread"]:.3f} m')
    print('profile: ' + ', '.join(f'{k}={v:.4g}' for k, v in summary['profile'].items()))
    return 0
