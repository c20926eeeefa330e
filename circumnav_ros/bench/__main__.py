"""Run every benchmark module of this package; print one table (or ``--json``)."""
from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys

import circumnav_ros.bench as bench


def main() -> int:
    """Run the benchmarks; exit 0 (goals are reported, not enforced)."""
    parser = argparse.ArgumentParser(prog='python -m circumnav_ros.bench')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--quick', action='store_true', help='smaller runs (smoke test)')
    parser.add_argument('--only', default='', help='comma-separated module names')
    args = parser.parse_args()
    only = {s for s in args.only.split(',') if s}
    rows = []
    for info in sorted(pkgutil.iter_modules(bench.__path__), key=lambda i: i.name):
        if only and info.name not in only:
            continue
        mod = importlib.import_module(f'circumnav_ros.bench.{info.name}')
        if hasattr(mod, 'rows'):
            rows.extend(mod.rows(args.quick))
    if args.json:
        print(json.dumps({'rows': [r._asdict() for r in rows]}, indent=1))
        return 0
    head = f'{"benchmark":<62} {"value":>14} {"unit":<12} {"baseline":>12}  {"goal":<28} met'
    print(head)
    print('-' * len(head))
    for r in rows:
        print(f'{r.name:<62} {r.value:>14.4g} {r.unit:<12} {r.baseline:>12.4g}  '
              f'{r.goal:<28} {"yes" if r.met else "NO"}')
        print(f'{"":<62} baseline: {r.baseline_name}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
