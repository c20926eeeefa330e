"""
The closed loop in continuous time: the package's design as an ODE, for reference.

The same ``law`` and ``plant`` functions as the sampled loop, without sampling: the law
with the damping boost lambda(r_f) (r_f low-passed as a state, or the range itself when
``damping_boost_filter`` is 0), time-rescaled by the saturation (``scale``: the wheel factor
and the turn cap; the step guard vanishes as the sample period goes to 0), clipped
(``clip``) or as written (``none``), the z clock of ``z_clock`` and the ratchet as the
extra z clock (d ln lambda / dt)^+ / kappa (docs/design.md, sections 1 and 4); the robot's
wheel limit as ``plant.executed``. The range-rate law's r rdot is taken at the nominal
speed v (the sampled loop measures it at the speed in force: the same while no limit slows
the robot). Noise, dropouts and latency are sampled-data effects and are not modelled.
``integrate`` is a fixed-step RK4; the benchmark hands ``rhs`` to scipy's solve_ivp.
"""
from __future__ import annotations

from dataclasses import replace
import math
from typing import Callable, NamedTuple

import numpy as np

from circumnav_ros.core import law
from circumnav_ros.sim import plant
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.sim.scenario import Scenario


class Model(NamedTuple):
    """The ODE: ``rhs(t, state)`` and the initial state, (x, y, theta, z, r_f)."""

    rhs: Callable[[float, list[float]], list[float]]
    initial: list[float]


def model(params: ControllerParams, scenario: Scenario) -> Model:
    """Return the continuous-time closed loop of ``params`` from ``scenario``'s start."""
    p = params
    p_rate = replace(p, step_guard=0.0)  # the guard's bound grows without limit as T -> 0
    lw, lw_rate = law.Law(p), law.Law(p_rate)
    kappa, v = p.kappa, p.linear_speed
    tx, ty = scenario.target_x, scenario.target_y
    rate_law = p.law == 'range_rate'
    boosted = lw.boosted
    tau = p.damping_boost_filter

    def rhs(_t: float, state: list[float]) -> list[float]:
        x, y, th, z, r_f = state
        c, s = math.cos(th), math.sin(th)
        r = plant.sensed_range(x, y, tx, ty)
        y_out = law.output(r)
        b = law.beta(z, y_out, kappa)
        lam, rf_dot = 1.0, 0.0
        if rate_law:
            arg = r * plant.range_rate(x, y, c, s, v, tx, ty, r)
        else:
            if boosted:
                if tau > 0.0:
                    rf_dot = (r - r_f) / tau
                else:
                    r_f = r  # the raw range: lambda follows r itself
                lam = lw.boost(r_f)
            arg = lam * b
        lin, ang, factor, _, rho = lw_rate.command(r, arg, 1.0)
        lin, ang = plant.executed(lin, ang, scenario.limit_wheels, scenario.wheel_base,
                                  scenario.max_wheel_speed)
        z_dot = rho * b
        if boosted:
            moving = rf_dot if tau > 0.0 else plant.range_rate(x, y, c, s, lin, tx, ty, r)
            z_dot += max(lw.boost_slope(r_f) * moving / lam, 0.0) * b / kappa
        return [lin * c, lin * s, ang, z_dot, rf_dot]

    r0 = scenario.initial_range
    z0 = law.initial_z(r0, p)
    return Model(rhs, [scenario.initial_x, scenario.initial_y, scenario.initial_yaw, z0, r0])


def integrate(m: Model, duration: float, dt: float = 1e-3) -> np.ndarray:
    """Integrate ``m`` with fixed-step RK4; return rows (t, x, y, theta, z, r_f)."""
    n = int(round(duration / dt))
    out = np.empty((n + 1, 6))
    state = list(m.initial)
    rhs = m.rhs
    out[0] = (0.0, *state)
    half = 0.5 * dt
    for k in range(1, n + 1):
        t = (k - 1) * dt
        a = rhs(t, state)
        b = rhs(t + half, [s + half * d for s, d in zip(state, a)])
        c = rhs(t + half, [s + half * d for s, d in zip(state, b)])
        e = rhs(t + dt, [s + dt * d for s, d in zip(state, c)])
        state = [s + (dt / 6.0) * (da + 2.0 * db + 2.0 * dc + de)
                 for s, da, db, dc, de in zip(state, a, b, c, e)]
        out[k] = (k * dt, *state)
    return out
