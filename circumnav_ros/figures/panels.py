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


def save(fig, path: str | Path, title: str = '') -> Path:
    """Title, lay out, write and close a figure; return its path."""
    import matplotlib.pyplot as plt

    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=90, format=image_format(out))
    plt.close(fig)
    return out


def draw_radii(ax, centre: tuple[float, float], params: ControllerParams) -> None:
    """Draw the circles r_i, d and r_o around ``centre`` (m) on the axes ``ax``."""
    circle = np.linspace(0.0, 2.0 * np.pi, 361)
    for radius, style, label in ((params.safe_radius, 'r--', 'r_i (safe)'),
                                 (params.desired_radius, 'g:', 'd'),
                                 (params.sensing_radius, 'b--', 'r_o (sensing)')):
        ax.plot(centre[0] + radius * np.cos(circle), centre[1] + radius * np.sin(circle),
                style, lw=1, label=label)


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
    draw_radii(ax, end, params)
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
    ax.axhline(r_i - d, color='r', ls='--', lw=1, label='r_i - d (safe)')
    ax.axhline(r_o - d, color='b', ls='--', lw=1, label='r_o - d (sensing)')
    if params.law_margin > 0.0:  # the law's barriers, inside: -delta_a and delta_b
        ax.axhline(-params.delta_a, color='r', ls='-.', lw=0.7, label='-delta_a, delta_b (law)')
        ax.axhline(params.delta_b, color='b', ls='-.', lw=0.7)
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
    return save(fig, path, title)


def even_gap_deg(ringed: np.ndarray) -> np.ndarray:
    """Return 360 / M (deg) at each sample, M the robots in the ring then (NaN: none)."""
    count = np.count_nonzero(np.asarray(ringed, dtype=bool), axis=0).astype(float)
    return np.divide(360.0, count, out=np.full(count.shape, np.nan), where=count > 0)


def fleet_panels(path: str | Path, t: np.ndarray, x: np.ndarray, y: np.ndarray,
                 target: tuple[np.ndarray, np.ndarray], gaps: np.ndarray,
                 params: ControllerParams, title: str = '',
                 ringed: np.ndarray | None = None) -> Path:
    """
    Write a fleet's three panels (paths, ranges, gaps) and return the path.

    Parameters
    ----------
    path : path
        Output file; its suffix gives the format (``image_format``).
    t : (samples,) array
        Time (s).
    x, y : (robots, samples) arrays
        Every robot's positions (m).
    target : (xs, ys), (samples,) arrays
        The target's positions (m); the radii are drawn around its last one.
    gaps : (robots, samples) array
        Robot i's gap to the next robot in the ring (rad), counter-clockwise; NaN while it
        is out of the ring.
    params : ControllerParams
        Radii for the reference lines.
    title : str
        Figure title.
    ringed : (robots, samples) bool array, optional
        Which robots are in the ring (a robot that left or has not joined yet is not): the
        even gap drawn is 360 / M of the M in it (None: every robot throughout).

    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    tx, ty = (np.asarray(v, dtype=float) for v in target)
    robots = len(x)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    ax = axes[0]
    draw_radii(ax, (tx[-1], ty[-1]), params)
    if np.ptp(tx) > 0.0 or np.ptp(ty) > 0.0:
        ax.plot(tx, ty, '-', color='tab:orange', lw=1, label='target path')
    ax.plot(tx[-1], ty[-1], 'kx', label='target')
    for i in range(robots):
        line, = ax.plot(x[i], y[i], '-', lw=0.8, label=f'robot{i}')
        ax.plot(x[i][0], y[i][0], 'o', color=line.get_color(), ms=4)
    ax.set_aspect('equal')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_title('paths (o: start)')
    ax.legend(fontsize=7, loc='upper right')
    ax = axes[1]
    for i in range(robots):
        ax.plot(t, np.hypot(x[i] - tx, y[i] - ty), '-', lw=0.8, label=f'robot{i}')
    ax.axhline(params.safe_radius, color='r', ls='--', lw=1, label='r_i')
    ax.axhline(params.desired_radius, color='g', ls=':', lw=1, label='d')
    ax.axhline(params.sensing_radius, color='b', ls='--', lw=1, label='r_o')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('r (m)')
    ax.set_title('ranges to the target')
    ax.legend(fontsize=7)
    ax = axes[2]
    for i in range(robots):
        ax.plot(t, np.degrees(gaps[i]), '-', lw=0.8, label=f'robot{i} to the next')
    if ringed is None:
        ax.axhline(360.0 / robots, color='k', ls=':', lw=1, label='360 / N')
    else:
        ax.plot(t, even_gap_deg(ringed), 'k:', lw=1, label='360 / N in the ring')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('gap (deg)')
    ax.set_title('angular gaps at the target')
    ax.legend(fontsize=7)
    return save(fig, path, title)
