"""
Batch closed loop: N sampled-data runs at once, vectorised over runs with numpy.

Each run is exactly ``closed_loop.simulate`` (same controller rules, same noise and
dropout draws from its own seed, same exact unicycle arcs, same hardware wheel limit), but
only per-run outcomes are kept, so 10,000 runs fit in a few MB per chunk.
"""
from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import math
import multiprocessing
from typing import NamedTuple

import numpy as np

from circumnav_ros.core.closed_loop import (CONVERGED_HOLD, CONVERGED_TOLERANCE,
                                            noise_streams, Scenario)
from circumnav_ros.core import damping
from circumnav_ros.core.barrier import array_clamped
from circumnav_ros.core.controller import GAP_FLOOR
from circumnav_ros.core.design_function import design_function
from circumnav_ros.core.kinematics import TURN_RATE_CEILING
from circumnav_ros.core.params import ControllerParams


class Starts(NamedTuple):
    """Start poses (m, rad) and noise seeds of N runs."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    seed: np.ndarray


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


def _arc(x, y, c, s, v, w, dt):
    """
    Integrate exact unicycle arcs (as ``kinematics.arc_step``) for arrays.

    The heading is carried as (c, s) = (cos, sin) of yaw, rotated by each step; the arc is
    x += (v / w) (sin(yaw + w dt) - sin(yaw)), y -= (v / w) (cos(yaw + w dt) - cos(yaw)),
    with the series of ``arc_step`` when some |w dt| < 1e-6.
    """
    dth = w * dt
    sin_d = np.sin(dth)
    size = np.abs(dth)
    # cos from sin: one transcendental fewer, the costliest part of a step
    cos_d = np.sqrt(1.0 - sin_d * sin_d) if size.max() <= 1.5 else np.cos(dth)
    c_new, s_new = c * cos_d - s * sin_d, s * cos_d + c * sin_d
    if size.min() < 1e-6:
        small = size < 1e-6
        safe = np.where(small, 1.0, dth)
        sinc = np.where(small, 1.0 - dth * dth / 6.0, sin_d / safe)
        cosc = np.where(small, 0.5 * dth * (1.0 - dth * dth / 12.0), (1.0 - cos_d) / safe)
        dist = v * dt
        return (x + dist * (sinc * c - cosc * s), y + dist * (sinc * s + cosc * c),
                c_new, s_new)
    radius = v / w
    return x + radius * (s_new - s), y - radius * (c_new - c), c_new, s_new


def simulate_batch(params: ControllerParams, starts: Starts, sensing: Scenario,
                   chunk: int = 4096, workers: int = 1) -> Outcomes:
    """
    Run every start in closed loop and return per-run outcomes.

    Parameters
    ----------
    params : ControllerParams
        The controller, as the node would run it.
    starts : Starts
        N start poses and seeds (target at the origin).
    sensing : Scenario
        Target, sample rate, noise, dropouts, latency, duration and the hardware wheel
        limit; its start pose and seed are replaced by each start's.
    chunk : int
        Runs simulated together; bounds memory (noise is drawn in blocks of chunk x 1024).
    workers : int
        Processes that simulate chunks in parallel (``spawn``, so safe beside DDS threads);
        1 runs in this process. Results do not depend on it.

    """
    n = len(starts.x)
    if workers > 1 and n > 1:
        chunk = min(chunk, -(-n // workers))
    pieces = [Starts(*(a[lo:lo + chunk] for a in starts)) for lo in range(0, n, chunk)]
    if workers > 1 and len(pieces) > 1:
        ctx = multiprocessing.get_context('spawn')
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            parts = list(pool.map(_simulate_chunk, [params] * len(pieces), pieces,
                                  [sensing] * len(pieces)))
    else:
        parts = [_simulate_chunk(params, piece, sensing) for piece in pieces]
    steps = parts[0].steps if parts else 0
    return Outcomes(*(np.concatenate([getattr(p, f) for p in parts])
                      for f in Outcomes._fields[:-1]), steps)


class _Draws:
    """
    Per-run noise and dropout streams, drawn in blocks of steps (as ``noise_streams``).

    Each run's draws fill a row of a (runs x block) buffer that is allocated once (fresh
    pages cost more than the draws on a VM); a step reads a column of it.
    """

    def __init__(self, seeds: np.ndarray, s: Scenario, n_steps: int,
                 block: int = 256) -> None:
        self.s, self.n_steps, self.block = s, n_steps, block
        self.noise = None if s.noise_std == 0.0 else []
        self.drop = None if s.dropout == 0.0 else []
        for seed in seeds:
            noise_rng, drop_rng = noise_streams(int(seed))
            if self.noise is not None:
                self.noise.append(noise_rng)
            if self.drop is not None:
                self.drop.append(drop_rng)
        m = len(seeds)
        self.noise_block = None if self.noise is None else np.empty((m, block))
        self.drop_raw = None if self.drop is None else np.empty((m, block))
        self.drop_block = None if self.drop is None else np.empty((m, block), dtype=bool)
        self.start = -block

    @staticmethod
    def _fill(generators: list, draw: str, out: np.ndarray, size: int) -> np.ndarray:
        for i, g in enumerate(generators):
            getattr(g, draw)(size, out=out[i, :size])
        return out[:, :size]

    def at(self, k: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Return (noise, dropped) of step k for every run (None when absent)."""
        if k >= self.start + self.block:
            self.start = k
            size = min(self.block, self.n_steps - k)
            if self.noise is not None:
                raw = self._fill(self.noise, 'standard_normal', self.noise_block, size)
                np.multiply(raw, self.s.noise_std, out=raw)
            if self.drop is not None:
                raw = self._fill(self.drop, 'random', self.drop_raw, size)
                np.less(raw, self.s.dropout, out=self.drop_block[:, :size])
        i = k - self.start
        return (None if self.noise_block is None else self.noise_block[:, i],
                None if self.drop_block is None else self.drop_block[:, i])


def _simulate_chunk(p: ControllerParams, starts: Starts, s: Scenario) -> Outcomes:
    n_steps = int(round(s.duration * s.range_rate_hz)) + 1
    dt = 1.0 / s.range_rate_hz
    m = len(starts.x)
    draws = _Draws(starts.seed, s, n_steps)
    omega_fn = design_function(p.design_function, p.design_power).array_value
    d, v, kappa = p.desired_radius, p.linear_speed, p.kappa
    r_i, r_o, da, db = p.safe_radius, p.sensing_radius, p.delta_a, p.delta_b
    lo_b, hi_b = d - da, d + db
    half_l = 0.5 * p.wheel_base
    rate_law = p.law == 'range_rate'
    hw_half = 0.5 * s.wheel_base
    cap = p.max_turn_rate or TURN_RATE_CEILING
    spin = min(p.max_wheel_speed / half_l, cap)  # turning in place at the wheel limit
    vk1, vk2, vd = v * p.k1, v * p.k2, v / d
    timeout = p.range_timeout
    boost = not rate_law and damping.boost_scale(p) > 0.0
    tau = p.damping_boost_filter
    steady_weight = damping.filter_weight(dt, tau)

    # positions relative to the target
    x, y = starts.x - s.target_x, starts.y - s.target_y
    z = np.full(m, np.nan)
    started = np.zeros(m, dtype=bool)
    last_stamp = np.full(m, -np.inf)
    last_y = np.full(m, np.nan)
    last_clock = np.ones(m)
    r_f = np.full(m, np.nan)
    last_lam = np.ones(m)
    lam = last_lam
    last_ok = np.zeros(m)
    v_held, w_held = np.zeros(m), np.zeros(m)
    r_min = np.full(m, np.inf)
    r_max = np.full(m, -np.inf)
    last_out = np.full(m, -1)
    max_wheel = np.zeros(m)
    max_w = np.zeros(m)
    r = np.zeros(m)
    ones = np.ones(m)
    c, sn = np.cos(starts.yaw), np.sin(starts.yaw)
    prev_all_live = False
    old = np.seterr(all='ignore')
    try:
        for k in range(n_steps):
            t = k * dt
            r = np.sqrt(x * x + y * y)
            np.minimum(r_min, r, out=r_min)
            np.maximum(r_max, r, out=r_max)
            np.copyto(last_out, k, where=np.abs(r - d) >= CONVERGED_TOLERANCE)
            noise, dropped = draws.at(k)
            meas = r if noise is None else r + noise
            if dropped is None:
                live = (meas > r_i) & (meas < r_o)  # r_i > 0: a live range is accepted
                all_live = bool(live.all())
                if not all_live:
                    accepted = meas >= 0.0
                    at_barrier = accepted & ~live
            else:
                accepted = (meas >= 0.0) & ~dropped
                at_barrier = accepted & ((meas <= r_i) | (meas >= r_o))
                live = accepted & ~at_barrier
                all_live = bool(live.all())
            # steady: every run was live at the previous sample, so dt and state are uniform
            steady = k > 0 and prev_all_live and dt <= timeout
            dtk = dt if steady else t - last_stamp
            yv = 0.5 * meas * meas
            decay = np.exp((-kappa * dtk) * last_clock)
            z_new = decay * z + (1.0 - decay) * (last_y / kappa)
            fresh = None if steady else ~started | (dtk > timeout)
            if fresh is not None and fresh.any():
                z0 = yv / kappa if p.z_init == 'steady' else np.full(m, p.initial_z)
                z_new = np.where(fresh, z0, z_new)
            if rate_law:
                sig = meas * (v * (x * c + y * sn) / r)
            else:
                sig = yv - kappa * z_new
                if boost:
                    if steady:
                        r_f_new = r_f + steady_weight * (meas - r_f)
                    else:
                        weight = 1.0 if tau <= 0.0 else -np.expm1(-dtk / tau)
                        r_f_new = np.where(fresh, meas, r_f + weight * (meas - r_f))
                    lam = damping.array_gain(r_f_new, p)
                    up = lam > last_lam
                    if fresh is not None:
                        up &= ~fresh
                    if up.any():
                        sig = np.where(up, sig * (last_lam / lam), sig)
                        z_new = np.where(up, (yv - sig) / kappa, z_new)
            e, delta_sq = array_clamped(meas - d, da, db)
            w_nom = vk1 * omega_fn(lam * sig if boost else sig)
            w_nom += vd
            w_nom += vk2 * (e / meas) / (delta_sq - e * e)
            finite = bool(np.isfinite(w_nom).all())
            if not finite:
                w_nom[np.isnan(w_nom)] = np.inf
            lin = np.full(m, v)
            ang = w_nom
            factor = ones
            if p.saturation == 'scale':
                # the scalar controller's factors in one: min(1, wheel, turn cap, guard)
                abs_ang = np.abs(ang)
                factor = p.max_wheel_speed / (abs(v) + half_l * abs_ang)
                np.minimum(factor, cap / abs_ang, out=factor)
                if p.step_guard > 0.0:
                    period = dt if steady else np.where(started & (dtk <= timeout), dtk,
                                                        timeout)
                    gap = np.maximum(np.minimum(meas - lo_b, hi_b - meas), GAP_FLOOR)
                    np.minimum(factor, gap * (p.step_guard / abs(v)) / period, out=factor)
                np.minimum(factor, 1.0, out=factor)
                lin, ang = v * factor, ang * factor
                if not finite:
                    # an unbounded turn rate (NaN is +inf here, as in the controller): turn in
                    # place at the wheel limit or the turn cap, factor 0 (kinematics.saturate)
                    inf = np.isinf(w_nom)
                    lin = np.where(inf, 0.0, lin)
                    ang = np.where(inf, np.copysign(spin, w_nom), ang)
            elif p.saturation == 'clip':
                limit = min(max(p.max_wheel_speed - abs(v), 0.0) / half_l, TURN_RATE_CEILING)
                ang = np.clip(ang, -limit, limit)
            else:
                ang = np.clip(ang, -TURN_RATE_CEILING, TURN_RATE_CEILING)
            if not finite:
                bad = ~np.isfinite(ang)
                lin, ang, factor = (np.where(bad, 0.0, a) for a in (lin, ang, factor))
            if p.z_clock == 'time':
                clock = ones
            elif p.z_clock == 'arc_length':
                clock = factor
            else:
                clock = np.maximum(factor, np.abs(ang) / kappa)
            prev_all_live = all_live
            if all_live:
                z, last_y, last_clock = z_new, yv, clock
                if boost:
                    r_f, last_lam = r_f_new, lam
                if not steady:
                    started = ones.astype(bool)
                    last_stamp = np.full(m, t)
                    last_ok = last_stamp
                v_new, w_new = lin, ang
            else:
                if steady:
                    last_stamp = np.full(m, t - dt)
                    last_ok = last_stamp
                z = np.where(live, z_new, np.where(at_barrier, np.nan, z))
                started = np.where(live, True, np.where(at_barrier, False, started))
                last_stamp = np.where(accepted, t, last_stamp)
                last_y = np.where(live, yv, np.where(at_barrier, np.nan, last_y))
                last_clock = np.where(live, clock, np.where(at_barrier, 1.0, last_clock))
                if boost:
                    r_f = np.where(live, r_f_new, r_f)
                    last_lam = np.where(live, lam, last_lam)
                stop = at_barrier | (~accepted & (t - last_ok > timeout))
                v_new = np.where(live, lin, np.where(stop, 0.0, v_held))
                w_new = np.where(live, ang, np.where(stop, 0.0, w_held))
                last_ok = np.where(accepted, t, last_ok)
            abs_w = np.abs(w_new)
            wheel = np.abs(v_new) + hw_half * abs_w
            if s.limit_wheels and wheel.max() > s.max_wheel_speed:
                hw = hw_half * w_new
                vm = s.max_wheel_speed
                left = np.minimum(np.maximum(v_new - hw, -vm), vm)
                right = np.minimum(np.maximum(v_new + hw, -vm), vm)
                v_new, w_new = 0.5 * (left + right), (right - left) / s.wheel_base
                abs_w = np.abs(w_new)
                wheel = np.abs(v_new) + hw_half * abs_w
            np.maximum(max_wheel, wheel, out=max_wheel)
            np.maximum(max_w, abs_w, out=max_w)
            if s.latency > 0.0:
                x, y, c, sn = _arc(x, y, c, sn, v_held, w_held, s.latency)
                x, y, c, sn = _arc(x, y, c, sn, v_new, w_new, dt - s.latency)
            else:
                x, y, c, sn = _arc(x, y, c, sn, v_new, w_new, dt)
            v_held, w_held = v_new, w_new
    finally:
        np.seterr(**old)
    t_conv = np.where(last_out < n_steps - 1, (last_out + 1) * dt, np.nan)
    converged = np.isfinite(t_conv) & ((n_steps - 1) * dt - t_conv >= CONVERGED_HOLD)
    inner, outer = r_min - r_i, r_o - r_max
    return Outcomes((inner > 0.0) & (outer > 0.0), inner, outer, converged,
                    np.where(converged, t_conv, np.nan), max_wheel, max_w, r, n_steps)


def converged_fraction(outcomes: Outcomes) -> float:
    """Return the fraction of runs that converged (|r - d| < 1 cm for the last 5 s)."""
    return float(np.mean(outcomes.converged)) if len(outcomes.converged) else math.nan
