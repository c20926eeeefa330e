"""The paper's four panels (Fig. 2): trajectory, radial error, range, turn rate."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from circumnav_ros.core.params import ControllerParams


def image_format(path: str | Path) -> str:
    """Return the image format of ``path``: its suffix (png without one); ValueError if unknown."""
    from matplotlib.backend_bases import FigureCanvasBase

    fmt = Path(path).suffix[1:].lower() or 'png'
    known = FigureCanvasBase.get_supported_filetypes()
    if fmt not in known:
        raise ValueError(f'{path}: no image format {fmt!r} (known: {", ".join(sorted(known))})')
    return fmt


def four_panels(path: str | Path, t: Sequence[float], r: Sequence[float],
                omega: Sequence[float], params: ControllerParams,
                xy: tuple[Sequence[float], Sequence[float]] | None = None,
                target: tuple[float, float] | tuple[Sequence[float], Sequence[float]]
                = (0.0, 0.0),
                e_r_bounds: tuple[float, float] | None = None, title: str = '') -> Path:
    """
    Write the four-panel PNG and return its path.

    Parameters
    ----------
    path : path
        Output file; its suffix gives the format (``image_format``, PNG without one).
    t, r, omega : sequences
        Time (s), range (m) and commanded turn rate (rad/s), equal lengths.
    params : ControllerParams
        Radii, speed and design for the reference lines.
    xy : (x, y), optional
        Robot positions (m) for the trajectory panel; the panel says so when absent.
    target : (x, y) or (xs, ys)
        Target position (m), or the moving target's path: two sequences of equal,
        non-zero length, in the frame of ``xy``. A path is drawn with its start and end;
        the radii are drawn around its end.
    e_r_bounds : (low, high), optional
        Certified radial error bounds (Theorem 4) drawn on the radial error panel.
    title : str
        Figure title.

    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t_arr, r_arr, w_arr = (np.asarray(a, dtype=float) for a in (t, r, omega))
    moving = np.ndim(target[0]) > 0
    tx, ty = (np.atleast_1d(np.asarray(v, dtype=float)) for v in target)
    if tx.ndim != 1 or tx.shape != ty.shape or not len(tx):
        raise ValueError('target: a point (x, y) or a path (xs, ys) of equal, non-zero '
                         f'lengths (got {tx.shape} and {ty.shape})')
    end = (tx[-1], ty[-1])
    d, r_i, r_o = params.desired_radius, params.safe_radius, params.sensing_radius
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.2))
    ax = axes[0]
    circle = np.linspace(0.0, 2.0 * np.pi, 361)
    for radius, style, label in ((r_i, 'r--', 'r_i (safe)'), (d, 'g:', 'd'),
                                 (r_o, 'b--', 'r_o (sensing)')):
        ax.plot(end[0] + radius * np.cos(circle), end[1] + radius * np.sin(circle),
                style, lw=1, label=label)
    if moving:
        ax.plot(tx, ty, '-', color='tab:orange', lw=1, label='target path')
        ax.plot(tx[0], ty[0], '^', color='tab:orange', ms=5, label='target start')
        ax.plot(*end, 'kx', label='target end')
    else:
        ax.plot(*end, 'kx', label='target')
    if xy is not None and len(xy[0]):
        ax.plot(xy[0], xy[1], 'k-', lw=1, label='robot')
        ax.plot(xy[0][0], xy[1][0], 'ko', ms=4)
    else:
        ax.text(0.5, 0.5, 'no pose recorded', transform=ax.transAxes, ha='center')
    ax.set_aspect('equal')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_title('trajectory')
    ax.legend(fontsize=7, loc='best' if moving else 'upper right')
    ax = axes[1]
    ax.plot(t_arr, r_arr - d, 'k-', lw=1, label='e_r = r - d')
    ax.axhline(-(d - r_i), color='r', ls='--', lw=1, label='-delta_a')
    ax.axhline(r_o - d, color='b', ls='--', lw=1, label='delta_b')
    if e_r_bounds is not None:
        ax.axhline(e_r_bounds[0], color='r', ls=':', lw=1, label='certified bounds')
        ax.axhline(e_r_bounds[1], color='b', ls=':', lw=1)
    ax.set_xlabel('t (s)')
    ax.set_ylabel('e_r (m)')
    ax.set_title('radial error')
    ax.legend(fontsize=7)
    ax = axes[2]
    ax.plot(t_arr, r_arr, 'k-', lw=1, label='r')
    ax.axhline(r_i, color='r', ls='--', lw=1, label='r_i')
    ax.axhline(d, color='g', ls=':', lw=1, label='d')
    ax.axhline(r_o, color='b', ls='--', lw=1, label='r_o')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('r (m)')
    ax.set_title('range')
    ax.legend(fontsize=7)
    ax = axes[3]
    ax.plot(t_arr, w_arr, 'k-', lw=1, label='omega')
    ax.axhline(params.linear_speed / d, color='g', ls=':', lw=1, label='v/d')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('omega (rad/s)')
    ax.set_title('turn rate')
    ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=90, format=image_format(out))
    plt.close(fig)
    return out
