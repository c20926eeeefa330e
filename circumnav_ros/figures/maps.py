"""The preflight's outcome maps: one (start range x heading) map per design mode."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from circumnav_ros.figures.panels import image_format


def outcome_maps(path: str | Path, results: Sequence, n_ranges: int, n_headings: int) -> None:
    """
    Write one (start range x heading) outcome map per preflight mode.

    ``results`` are ``sim.preflight.ModeResult``s over one grid of ``n_ranges`` x
    ``n_headings`` starts (a start's worst outcome over the target's directions):
    red where a barrier was crossed, amber safe but not converged, green converged.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 4.0), squeeze=False)
    cmap = ListedColormap(['#d62728', '#ffbf00', '#2ca02c'])
    for ax, res in zip(axes[0], results):
        o = res.outcomes
        # a start's worst outcome over the target's directions
        code = np.where(~o.barrier_held, 0, np.where(o.converged, 2, 1))
        code = code.reshape(n_ranges, n_headings, -1).min(axis=2)
        starts = res.starts
        low, high = starts.x.min(), starts.x.max()
        half = (high - low) / (2 * (n_ranges - 1)) if n_ranges > 1 else 0.005  # a cell, m
        ax.imshow(code, cmap=cmap, vmin=0, vmax=2,
                  aspect='auto', origin='lower', interpolation='nearest',
                  extent=(0.0, 360.0, low - half, high + half))
        ax.set_title(f'{res.mode}: {np.mean(o.barrier_held):.0%} safe, '
                     f'{np.mean(o.converged):.0%} conv.', fontsize=9)
        ax.set_xlabel('start heading (deg, 0 = away from target)')
        ax.set_ylabel('start range (m)')
    fig.suptitle('red: barrier crossed, amber: safe, not converged, green: converged')
    fig.tight_layout()
    fig.savefig(path, dpi=90, format=image_format(path))
    plt.close(fig)
