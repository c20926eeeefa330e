"""Batch closed-loop throughput (control steps per second) beside scipy's solve_ivp."""
from __future__ import annotations

import math
import os
import time

import numpy as np

from circumnav_ros.bench import Row
from circumnav_ros.core import damping
from circumnav_ros.core.barrier import clamped
from circumnav_ros.core.batch import grid_starts, simulate_batch
from circumnav_ros.core.closed_loop import Scenario
from circumnav_ros.core.params import ControllerParams


def _paper_rhs(params: ControllerParams):
    """Return the paper's law (eq. control_2) in continuous time: state (x, y, theta, z)."""
    d, v, k1, k2, kappa = (params.desired_radius, params.linear_speed, params.k1, params.k2,
                           params.kappa)
    da, db = params.delta_a, params.delta_b

    def rhs(_t, s):
        x, y, th, z = s
        r = math.hypot(x, y)
        e = r - d
        delta = db if e > 0.0 else da
        beta = -kappa * z + 0.5 * r * r
        w = v / d + v * k1 * beta + v * k2 * (e / r) / max(delta * delta - e * e, 1e-12)
        return [v * math.cos(th), v * math.sin(th), w, beta]

    return rhs, lambda x0: [x0, 0.0, 0.0, 0.5 * x0 * x0 / kappa]


def _guarded_rhs(params: ControllerParams):
    """
    Return the package's design in continuous time: state (x, y, theta, z, r_f).

    The law with the damping boost lambda(r_f), time-rescaled by the wheel factor and the
    turn cap (the step guard vanishes as the sample period goes to 0), the adaptive z clock
    and the ratchet as the extra z clock (d ln lambda / dt)^+ / kappa (docs/design.md).
    """
    d, v, k1, k2, kappa = (params.desired_radius, params.linear_speed, params.k1, params.k2,
                           params.kappa)
    da, db = params.delta_a, params.delta_b
    half_l, vmax, cap = 0.5 * params.wheel_base, params.max_wheel_speed, params.max_turn_rate
    tau, limit, b = params.damping_boost_filter, params.damping_boost_limit, \
        damping.boost_scale(params)

    def rhs(_t, s):
        x, y, th, z, r_f = s
        r = math.hypot(x, y)
        e, delta = clamped(r - d, da, db)
        u = 0.5 * r * r - kappa * z
        ef, df = clamped(r_f - d, da, db)
        gap = df * df - ef * ef
        lam = 1.0 + b * ef * ef / gap
        rf_dot = (r - r_f) / tau
        if lam >= limit:
            lam, lam_dot = limit, 0.0
        else:
            lam_dot = b * 2.0 * ef * df * df / (gap * gap) * rf_dot
        w = v / d + v * k1 * lam * u + v * k2 * (e / r) / (delta * delta - e * e)
        f = min(1.0, vmax / (abs(v) + half_l * abs(w)))
        if cap > 0.0 and abs(w) * f > cap:
            f = cap / abs(w)
        rho = max(f, abs(w) * f / kappa)
        z_dot = rho * u + max(lam_dot, 0.0) / lam * u / kappa
        return [f * v * math.cos(th), f * v * math.sin(th), f * w, z_dot, rf_dot]

    return rhs, lambda x0: [x0, 0.0, 0.0, 0.5 * x0 * x0 / kappa, x0]


def _solve_ivp_seconds(model, starts, duration: float) -> float | None:
    """Time solve_ivp (rtol 1e-8) of ``model`` = (rhs, initial state) per trajectory."""
    try:
        from scipy.integrate import solve_ivp
    except ImportError:
        return None
    rhs, initial = model
    start = time.perf_counter()
    for x0, th0 in zip(starts.x, starts.yaw):
        s0 = initial(float(x0))
        s0[2] = float(th0)
        solve_ivp(rhs, (0.0, duration), s0, rtol=1e-8)
    return (time.perf_counter() - start) / len(starts.x)


def _throughput(params: ControllerParams, starts, duration: float, workers: int) -> float:
    start = time.perf_counter()
    out = simulate_batch(params, starts, Scenario(range_rate_hz=100.0, noise_std=0.001,
                                                  duration=duration), chunk=5000,
                         workers=workers)
    return out.steps * len(starts.x) / (time.perf_counter() - start)


def rows(quick: bool) -> list[Row]:
    """10,000 starts x 60 s at 100 Hz (quick: 1,000 x 10 s), beside solve_ivp on 10 of them."""
    n_r, n_h, duration = (10, 100, 10.0) if quick else (100, 100, 60.0)
    params = ControllerParams(k1=14.0, k2=0.5, kappa=7.0)
    starts = grid_starts(params.safe_radius + 0.01, params.sensing_radius - 0.01, n_r, n_h)
    steps_per_run = round(duration * 100.0) + 1
    one = _throughput(params, starts, duration, 1)
    cpus = os.cpu_count() or 1
    many = _throughput(params, starts, duration, cpus) if cpus > 1 else one
    pick = np.linspace(0, len(starts.x) - 1, 10).astype(int)
    sub = type(starts)(*(a[pick] for a in starts))
    ivp = _solve_ivp_seconds(_paper_rhs(params), sub, duration)
    ivp_same = _solve_ivp_seconds(_guarded_rhs(params), sub, duration)
    label = f'({len(starts.x)} runs x {duration:g} s, 100 Hz)'
    out = [Row(f'batch closed loop, 1 process {label}', one, 'steps/s', float('nan'), '-',
               '>= 1e7 steps/s', one >= 1e7),
           Row(f'batch closed loop, {cpus} processes', many, 'steps/s', one, '1 process',
               '>= 1e7 steps/s', many >= 1e7)]
    if ivp is not None and ivp_same is not None:
        for what, seconds in (('the paper\'s law', ivp), ('the same design', ivp_same)):
            speedup = seconds / (steps_per_run / many)
            out.append(Row(f'batch speed-up over solve_ivp of {what} ({cpus} processes)',
                           speedup, 'x', seconds, f'solve_ivp (rtol 1e-8) of {what}, '
                           's/trajectory, 10 of the starts', '>= 100x', speedup >= 100.0))
    return out
