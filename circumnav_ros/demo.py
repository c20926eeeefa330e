"""
``make demo``: the paper's scenario in closed loop, a summary and the four-panel PNG.

Offline (no DDS): the core controller and the simulated unicycle, sampled at the file's
range rate. Exit status 1 when the barrier was crossed or the range did not converge.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import Sequence

from circumnav_ros.cli import main as circumnav


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; return the exit status."""
    parser = argparse.ArgumentParser(prog='circumnav-demo', description=__doc__)
    parser.add_argument('--config', default='config/paper_sim.yaml')
    parser.add_argument('--out', type=Path, default=Path('demo_out'))
    parser.add_argument('--duration', type=float, default=60.0)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    png = args.out / (Path(args.config).stem + '.png')
    status = circumnav(['sim', '--config', args.config, '--duration', str(args.duration),
                        '--plot', str(png), '--csv', str(png.with_suffix('.csv'))])
    print(f'plot: {png}')
    return status


if __name__ == '__main__':
    sys.exit(main())
