"""
Batch closed loop: N sampled-data runs at once, vectorised over runs with numpy.

Each run is exactly ``closed_loop.simulate`` (same controller rules, same noise and
dropout draws from its own seed, same exact unicycle arcs, same hardware wheel limit), but
only per-run outcomes are kept, so 10,000 runs fit in a few MB per chunk.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from circumnav_ros.core.closed_loop import CONVERGED_HOLD, CONVERGED_TOLERANCE
from circumnav_ros.core.design_function import design_function
from circumnav_ros.core.params import ControllerParams

_CLAMP = 1.0 - 1e-6   # as core.controller
_GAP_FLOOR = 1e-4


class Starts(NamedTuple):
    """Start poses (m, rad) and noise seeds of N runs; the target is at the origin."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    seed: np.ndarray


class Sensing(NamedTuple):
    """How the robot senses and moves (shared by all runs)."""

    rate: float = 100.0
    noise_std: float = 0.0
    dropout: float = 0.0
    latency: float = 0.0
    duration: float = 60.0
    limit_wheels: bool = True
    wheel_base: float = 0.1054
    max_wheel_speed: float = 0.814


class Outcomes(NamedTuple):
    """Per-run results (arrays of length N)."""

    barrier_held: np.ndarray
    inner_margin: np.ndarray
    outer_margin: np.ndarray
    converged: np.ndarray
    converged_time: np.ndarray
    max_wheel_speed: np.ndarray
    max_abs_omega: np.ndarray
    final_range: np.ndarray
    steps: int

    @property
    def margin(self) -> np.ndarray:
        """Return the smaller margin to either barrier per run (m; negative: crossed)."""
        return np.minimum(self.inner_margin, self.outer_margin)


def grid_starts(r_low: float, r_high: float, n_ranges: int, n_headings: int,
                seed: int = 0) -> Starts:
    """Return starts on (range x heading): ranges linspace(r_low, r_high), headings [0, 2 pi)."""
    ranges = np.linspace(r_low, r_high, n_ranges)
    headings = np.linspace(0.0, 2.0 * np.pi, n_headings, endpoint=False)
    rr, hh = np.meshgrid(ranges, headings, indexing='ij')
    n = rr.size
    return Starts(rr.ravel(), np.zeros(n), hh.ravel(), seed + np.arange(n))


def _arc(x, y, yaw, v, w, dt):
    dth = w * dt
    small = np.abs(dth) < 1e-6
    safe = np.where(small, 1.0, dth)
    sinc = np.where(small, 1.0 - dth * dth / 6.0, np.sin(safe) / safe)
    cosc = np.where(small, 0.5 * dth * (1.0 - dth * dth / 12.0), (1.0 - np.cos(safe)) / safe)
    c, s = np.cos(yaw), np.sin(yaw)
    dist = v * dt
    x = x + dist * (sinc * c - cosc * s)
    y = y + dist * (sinc * s + cosc * c)
    yaw = yaw + dth
    yaw = yaw - 2.0 * np.pi * np.round(yaw / (2.0 * np.pi))
    return x, y, yaw


def simulate_batch(params: ControllerParams, starts: Starts, sensing: Sensing,
                   chunk: int = 4096) -> Outcomes:
    """
    Run every start in closed loop and return per-run outcomes.

    Parameters
    ----------
    params : ControllerParams
        The controller, as the node would run it.
    starts : Starts
        N start poses and seeds (target at the origin).
    sensing : Sensing
        Sample rate (Hz), noise sigma (m), dropout probability, latency (s), duration (s),
        and the hardware wheel limit.
    chunk : int
        Runs simulated together; bounds memory (noise draws are chunk x steps floats).

    """
    parts = []
    n = len(starts.x)
    for lo in range(0, n, chunk):
        sl = slice(lo, min(n, lo + chunk))
        parts.append(_simulate_chunk(params, Starts(*(a[sl] for a in starts)), sensing))
    steps = parts[0].steps if parts else 0
    return Outcomes(*(np.concatenate([getattr(p, f) for p in parts])
                      for f in Outcomes._fields[:-1]), steps)


def _simulate_chunk(p: ControllerParams, starts: Starts, s: Sensing) -> Outcomes:
    n_steps = int(round(s.duration * s.rate)) + 1
    dt = 1.0 / s.rate
    m = len(starts.x)
    noise = np.empty((m, n_steps))
    dropped = np.empty((m, n_steps), dtype=bool)
    for i, seed in enumerate(starts.seed):
        rng = np.random.default_rng(int(seed))
        noise[i] = rng.standard_normal(n_steps) * s.noise_std
        dropped[i] = rng.random(n_steps) < s.dropout
    omega_fn = design_function(p.design_function, p.design_power).array_value
    d, v, kappa = p.desired_radius, p.linear_speed, p.kappa
    r_i, r_o, da, db = p.safe_radius, p.sensing_radius, p.delta_a, p.delta_b
    lo_b, hi_b = d - da, d + db
    half_l = 0.5 * p.wheel_base
    arc, rate_law = p.z_clock == 'arc_length', p.law == 'range_rate'
    hw_half = 0.5 * s.wheel_base

    x, y, yaw = starts.x.astype(float), starts.y.astype(float), starts.yaw.astype(float)
    z = np.full(m, np.nan)
    started = np.zeros(m, dtype=bool)
    last_stamp = np.full(m, -np.inf)
    last_y = np.full(m, np.nan)
    last_factor = np.ones(m)
    last_ok = np.zeros(m)
    v_held, w_held = np.zeros(m), np.zeros(m)
    inner = np.full(m, np.inf)
    outer = np.full(m, np.inf)
    last_out = np.full(m, -1)
    max_wheel = np.zeros(m)
    max_w = np.zeros(m)
    r = np.zeros(m)
    for k in range(n_steps):
        t = k * dt
        ex, ey = x, y
        r = np.hypot(ex, ey)
        np.minimum(inner, r - r_i, out=inner)
        np.minimum(outer, r_o - r, out=outer)
        last_out[np.abs(r - d) >= CONVERGED_TOLERANCE] = k
        meas = r + noise[:, k]
        accepted = ~dropped[:, k] & (meas >= 0.0)
        at_barrier = accepted & ~((r_i < meas) & (meas < r_o))
        live = accepted & ~at_barrier
        dtk = t - last_stamp
        fresh = ~started | (dtk > p.range_timeout)
        yv = 0.5 * meas * meas
        z0 = yv / kappa if p.z_init == 'steady' else np.full(m, p.initial_z)
        h = dtk * last_factor if arc else dtk
        with np.errstate(invalid='ignore', over='ignore'):
            decay = np.exp(-kappa * np.where(fresh, 0.0, h))
            z_new = np.where(fresh, z0, decay * z + (1.0 - decay) * last_y / kappa)
        if rate_law:
            rdot = v * (ex * np.cos(yaw) + ey * np.sin(yaw)) / r
            sig = meas * rdot
        else:
            sig = -kappa * z_new + yv
        e_r = meas - d
        pos = e_r > 0.0
        delta = np.where(pos, db, da)
        e = np.where(pos, np.minimum(e_r, db * _CLAMP), np.maximum(e_r, -da * _CLAMP))
        with np.errstate(invalid='ignore', over='ignore', divide='ignore'):
            w_nom = v / d + v * p.k1 * omega_fn(sig) + v * p.k2 * (e / meas) / (
                delta * delta - e * e)
        w_nom = np.where(np.isnan(w_nom), np.inf, w_nom)
        lin = np.full(m, v)
        ang = w_nom.copy()
        factor = np.ones(m)
        if p.saturation == 'scale':
            inf = np.isinf(ang)
            with np.errstate(invalid='ignore'):
                fastest = abs(v) + half_l * np.abs(ang)
                over = fastest > p.max_wheel_speed
                f = np.where(over, p.max_wheel_speed / fastest, 1.0)
            f = np.where(inf, 0.0, f)
            lin = lin * f
            ang = np.where(inf, np.sign(ang) * p.max_wheel_speed / half_l, ang * f)
            factor = f
            extra = np.ones(m)
            if p.max_turn_rate > 0.0:
                big = np.abs(ang) > p.max_turn_rate
                extra = np.where(big, p.max_turn_rate / np.where(big, np.abs(ang), 1.0), 1.0)
            if p.step_guard > 0.0:
                period = np.where(started & (dtk <= p.range_timeout), dtk, p.range_timeout)
                gap = np.maximum(np.minimum(meas - lo_b, hi_b - meas), _GAP_FLOOR)
                room = p.step_guard * gap / period
                slow = np.abs(lin) * extra > room
                extra = np.where(slow, room / np.where(slow, np.abs(lin), 1.0), extra)
            lin, ang, factor = lin * extra, ang * extra, factor * extra
        elif p.saturation == 'clip':
            limit = max(p.max_wheel_speed - abs(v), 0.0) / half_l
            ang = np.clip(ang, -limit, limit)
        bad = ~np.isfinite(ang)
        lin = np.where(bad, 0.0, lin)
        ang = np.where(bad, 0.0, ang)
        factor = np.where(bad, 0.0, factor)
        # controller state
        z = np.where(live, z_new, np.where(at_barrier, np.nan, z))
        started = np.where(live, True, np.where(at_barrier, False, started))
        last_stamp = np.where(accepted, t, last_stamp)
        last_y = np.where(live, yv, np.where(at_barrier, np.nan, last_y))
        last_factor = np.where(live, factor, np.where(at_barrier, 1.0, last_factor))
        # the command the robot holds
        timed_out = ~accepted & (t - last_ok > p.range_timeout)
        v_new = np.where(live, lin, np.where(at_barrier | timed_out, 0.0, v_held))
        w_new = np.where(live, ang, np.where(at_barrier | timed_out, 0.0, w_held))
        last_ok = np.where(accepted, t, last_ok)
        if s.limit_wheels:
            left = np.clip(v_new - hw_half * w_new, -s.max_wheel_speed, s.max_wheel_speed)
            right = np.clip(v_new + hw_half * w_new, -s.max_wheel_speed, s.max_wheel_speed)
            v_new, w_new = 0.5 * (left + right), (right - left) / s.wheel_base
        np.maximum(max_wheel, np.abs(v_new) + half_l * np.abs(w_new), out=max_wheel)
        np.maximum(max_w, np.abs(w_new), out=max_w)
        if s.latency > 0.0:
            x, y, yaw = _arc(x, y, yaw, v_held, w_held, s.latency)
            x, y, yaw = _arc(x, y, yaw, v_new, w_new, dt - s.latency)
        else:
            x, y, yaw = _arc(x, y, yaw, v_new, w_new, dt)
        v_held, w_held = v_new, w_new
    t_conv = np.where(last_out < n_steps - 1, (last_out + 1) * dt, np.nan)
    converged = np.isfinite(t_conv) & ((n_steps - 1) * dt - t_conv >= CONVERGED_HOLD)
    return Outcomes((inner > 0.0) & (outer > 0.0), inner, outer, converged,
                    np.where(converged, t_conv, np.nan), max_wheel, max_w, r, n_steps)


def converged_fraction(outcomes: Outcomes) -> float:
    """Return the fraction of runs that converged (|r - d| < 1 cm for the last 5 s)."""
    return float(np.mean(outcomes.converged)) if len(outcomes.converged) else math.nan
