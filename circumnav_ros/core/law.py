"""
The control law, each equation once.

Eq. (control_1), (control_2a, control_2b), the barrier, the damping boost, the saturation
and its guards, the z clock.

Every function takes a float or a numpy array (operators work on both) and a namespace
``xp`` for the rest (``core.xp.SCALAR`` by default, ``numpy`` for arrays). The equations
that need the parameters are the methods of ``Law``, built once per parameter set. The
scalar controller (``controller.RangeController``), the batch simulator (``batch``) and the
continuous-time model (``continuous``) all evaluate these lines; only the per-sample state
machine (which sample is fresh, what is held) has a scalar and a vector form.
"""
from __future__ import annotations

import math
from typing import Any

from circumnav_ros.core.barrier import eta, width_sq
from circumnav_ros.core.design_function import design_function
from circumnav_ros.core.kinematics import peak_wheel_speed, TURN_RATE_CEILING
from circumnav_ros.core.params import ControllerParams, NOISE_BOOST
from circumnav_ros.core.xp import SCALAR

# e_r is clamped this close to a law barrier (keeps the law finite at and beyond it)
E_R_CLAMP = 1.0 - 1e-6
# step_guard: the smallest gap (m) it assumes, so a sample beyond a law barrier still creeps
GAP_FLOOR = 1e-4
_TINY = 1e-300  # added to |omega| in the turn cap: no division by zero
# moving target: the barrier turn is dropped while the error shrinks where e^2 > this delta^2
GATE_BAND = 0.25


def output(r: Any) -> Any:
    """Output y = r^2 / 2 of the dynamic output feedback (section III-B), m^2."""
    return 0.5 * r * r


def beta(z: Any, y: Any, kappa: float) -> Any:
    """Signal beta = -kappa z + y (eq. beta_dynamics), the range-only stand-in for r rdot."""
    return y - kappa * z


def steady_z(y: Any, kappa: float) -> Any:
    """Return z = y / kappa, the z of beta = 0 (``z_init: steady``)."""
    return y / kappa


def initial_z(r: Any, p: ControllerParams) -> Any:
    """
    Return z(0) for a first range ``r`` (m), a float or an array like ``r``.

    y(0)/kappa for ``z_init: steady`` (beta(0) = 0), else ``initial_z`` (the paper's z(0) =
    0): the one rule of the controller, the batch, the continuous model and the certificate.
    """
    if p.z_init == 'steady':
        return steady_z(output(r), p.kappa)
    return p.initial_z + 0.0 * r


def z_hold(z: Any, y: Any, kappa: float, h: Any, xp: Any = SCALAR) -> Any:
    """
    Advance z' = -kappa z + y (eq. control_2b) exactly over ``h`` with y held (zero-order hold).

    z(t + h) = exp(-kappa h) z(t) + (1 - exp(-kappa h)) y / kappa; ``h`` is the sample
    period times the z clock (``Law.command``'s rho).
    """
    decay = xp.exp(-kappa * h)
    return decay * z + (1.0 - decay) * (y / kappa)


def filter_weight(dt: Any, tau: float, xp: Any = SCALAR) -> Any:
    """Return the weight 1 - exp(-dt / tau) of a new range in r_f (1 when tau = 0)."""
    return 1.0 if tau <= 0.0 else -xp.expm1(-dt / tau)


def lowpass(r_f: Any, r: Any, weight: Any) -> Any:
    """Return the low-passed range after one sample: r_f + weight (r - r_f)."""
    return r_f + weight * (r - r_f)


def ratchet(b: Any, z: Any, y: Any, previous: Any, lam: Any, kappa: float,
            xp: Any = SCALAR) -> tuple[Any, Any]:
    """
    Return (beta, z) after lambda moved from ``previous`` to ``lam``.

    Where lambda rose, beta is scaled by previous / lambda (so Omega's argument lambda beta
    is kept and the storage (1/lambda) I(lambda beta) of V2 falls) and z moves to match,
    z = (y - beta) / kappa; elsewhere both are unchanged (docs/design.md, section 4).
    """
    up = lam > previous
    if not xp.any(up):
        return b, z
    scaled = b * (previous / lam)
    return xp.where(up, scaled, b), xp.where(up, (y - scaled) / kappa, z)


class Law:
    """
    The law of one parameter set: its equations, with the constants they need computed once.

    Build one per parameter set (``Law(params)``: the scalar controller at each retune, the
    batch simulator per chunk); each method takes a float or an array and ``xp``.
    """

    __slots__ = ('p', 'omega', 'v', 'v_over_d', 'vk1', 'vk2', 'd', 'clamp_low', 'clamp_high',
                 'delta_a', 'delta_b', 'boost_scale', 'boost_limit', 'boost_floor', 'delay',
                 'noise_boost',
                 'half', 'base', 'vmax',
                 'cap', 'spin', 'lo', 'hi', 'guard', 'clip_limit', 'kappa', 'scale', 'linear',
                 'clock', 'vk3', 'floor', 'moving', 'floor_spin', 'boosted', 'wait_band')

    def __init__(self, p: ControllerParams) -> None:
        self.p = p
        self.omega = design_function(p.design_function, p.design_power).value
        self.v = v = p.linear_speed
        self.d = p.desired_radius
        self.v_over_d, self.vk1, self.vk2 = v / p.desired_radius, v * p.k1, v * p.k2
        self.moving = p.max_target_speed > 0.0
        self.vk3 = v * p.radial_gain if self.moving else 0.0
        self.floor = p.speed_floor
        # a fleet's spacing may hold a robot below the floor this near the circle (a share of
        # the barrier width on its side; 0: never)
        self.wait_band = p.spacing_wait_band if self.moving else 0.0
        self.kappa = p.kappa
        self.clamp_low, self.clamp_high = -p.delta_a * E_R_CLAMP, p.delta_b * E_R_CLAMP
        self.delta_a, self.delta_b = p.delta_a, p.delta_b
        self.boost_scale, self.boost_limit = p.boost_scale, p.damping_boost_limit
        self.boost_floor = p.damping_floor
        # the noise cap of lambda: NOISE_BOOST k2 / (k1 sigma) (0: none, an exact range)
        self.noise_boost = NOISE_BOOST * p.k2 / (p.k1 * p.range_noise_std) \
            if p.range_noise_std > 0.0 else 0.0
        self.delay = p.max_delay
        # range_only with a boost (near the barriers, or the floor of a delayed design)
        self.boosted = p.law == 'range_only' and (p.boost_scale > 0.0 or self.boost_floor > 1.0)
        self.base, self.vmax = p.wheel_base, p.max_wheel_speed
        self.half = 0.5 * p.wheel_base
        # the turn cap, a hair under it: omega * (cap / |omega|) may round 1 ulp above cap
        self.cap = (p.max_turn_rate or TURN_RATE_CEILING) * (1.0 - 1e-12)
        self.spin = min(self.vmax / self.half, self.cap)
        # the turn rate the wheels allow at the floor speed (moving target)
        self.floor_spin = min(max(self.vmax - abs(v) * self.floor, 0.0) / self.half,
                              TURN_RATE_CEILING)
        self.lo, self.hi = p.desired_radius - p.delta_a, p.desired_radius + p.delta_b
        self.guard = p.step_guard / abs(v)
        limit = max(self.vmax - abs(v), 0.0) / self.half if p.saturation == 'clip' \
            else TURN_RATE_CEILING
        self.clip_limit = min(limit, TURN_RATE_CEILING)
        self.scale = p.saturation == 'scale'
        self.linear = p.design_function == 'linear'  # Omega(s) = s: no call
        self.clock = p.z_clock

    def clamped(self, e_r: Any, xp: Any = SCALAR) -> tuple[Any, Any]:
        """
        Return (e, delta^2): e_r clamped inside the law's barriers and its side's width squared.

        delta is delta_b for e_r > 0 and delta_a otherwise (the logic parameter sigma of
        eq. Vr); the clamp at E_R_CLAMP of the width keeps the law finite for a range at or
        beyond a law barrier.
        """
        e = xp.clip(e_r, self.clamp_low, self.clamp_high)
        return e, width_sq(e_r, self.delta_a, self.delta_b)

    def turn_rate(self, r: Any, s: Any, xp: Any = SCALAR) -> Any:
        """
        Turn rate of eq. (control_1) / (control_2a), rad/s.

        omega = v/d + v k1 Omega(s) + v k2 ((r - d)/r) eta(r), with s = r rdot for
        eq. (control_1) and s = lambda beta (the boosted beta) for eq. (control_2a); the
        barrier term with e_r clamped inside the law's barriers (``E_R_CLAMP``).
        """
        if self.moving:  # escaping: r may be anywhere (even 0) beyond the inner barrier
            r = xp.maximum(r, self.p.safe_radius)
        e = xp.clip(r - self.d, self.clamp_low, self.clamp_high)
        barrier = self.vk2 * (e / r) * eta(e, self.delta_a, self.delta_b, xp)
        if self.moving:
            # moving target: no barrier turn while the error shrinks (e s < 0: moving away
            # from the nearer barrier) in the outer half of the band (inside it the term is
            # small, and switching it with noise in s would make omega chatter), and the
            # radial term k3 (docs/design.md, section 5)
            band = GATE_BAND * width_sq(e, self.delta_a, self.delta_b)
            away = (e * s < 0.0) & (e * e > band)
            barrier = xp.where(away, 0.0, barrier) + self.vk3 * (e / r)
        return self.v_over_d + self.vk1 * (s if self.linear else self.omega(s, xp)) + barrier

    def boost(self, r_f: Any, xp: Any = SCALAR) -> Any:
        """
        Return the damping boost lambda(r_f) = min(L, 1 + B (kappa k2/k1) e^2/(delta^2 - e^2)).

        e = r_f - d of the low-passed range, clamped inside the law's barriers, so lambda
        reaches ``damping_boost_limit`` at and beyond a barrier; 1 on the circle and with
        ``damping_boost`` 0 (docs/design.md, section 4).
        """
        e = xp.clip(r_f - self.d, self.clamp_low, self.clamp_high)
        gain = eta(e, self.delta_a, self.delta_b, xp)
        lam = xp.minimum(self.boost_limit, 1.0 + self.boost_scale * (e * e) * gain)
        if self.noise_boost:
            lam = xp.minimum(lam, self.noise_cap(r_f, e, gain, xp))
        return lam if self.boost_floor == 1.0 else xp.maximum(lam, self.boost_floor)

    def noise_cap(self, r_f: Any, e: Any, gain: Any, xp: Any = SCALAR) -> Any:
        """
        Return the noise cap of lambda: max(1, NOISE_BOOST k2 |e| eta / (k1 sigma r_f^2)).

        beta = y - kappa z carries y's noise, r sigma; Omega's argument lambda beta takes it into
        omega as v k1 lambda r sigma. The cap keeps that at most ``NOISE_BOOST`` times the
        barrier turn v k2 (|e| / r) eta, so that near a barrier the barrier term, not the
        noise, sets the turn's sign (docs/design.md, section 7). A positive function of
        r_f, as lambda is: V2's argument holds.
        """
        return xp.maximum(1.0, self.noise_boost * abs(e) * gain / xp.maximum(
            r_f * r_f, _TINY))

    def boost_slope(self, r_f: float) -> float:
        """
        Return d lambda / d r_f of ``boost`` (1/m): 0 where the clamp or the limit holds it.

        For the continuous-time model, where the ratchet becomes the extra z clock
        (d ln lambda / dt)^+ / kappa.
        """
        e_r = r_f - self.d
        e, delta_sq = self.clamped(e_r)
        lam = self.boost(r_f)
        if e != e_r or lam >= self.boost_limit or lam == self.boost_floor > 1.0:
            return 0.0
        if self.noise_boost and lam == self.noise_cap(
                r_f, e, eta(e, self.delta_a, self.delta_b)):
            return 0.0  # the continuous model is of exact ranges: the cap is not its law
        gap = delta_sq - e * e
        return self.boost_scale * 2.0 * e * delta_sq / (gap * gap)

    def saturate(self, omega: Any, r: Any, period: Any, xp: Any = SCALAR, speed: Any = 1.0
                 ) -> tuple[Any, Any, Any]:
        """
        Fit the nominal command (v, omega) to the robot; return (v, omega, factor).

        ``scale`` multiplies v and omega by one factor, the smallest of 1, the wheel factor
        max_wheel_speed / (|v| + (L/2)|omega|), the turn cap max_turn_rate / |omega| and the
        step guard step_guard * gap / (|v| period) (gap: the measured range's distance to
        the law's nearest barrier, at least GAP_FLOOR): a time rescaling, which keeps V2
        non-increasing (docs/design.md, section 1). An infinite omega turns in place at the
        wheel limit or the cap (factor 0). ``clip`` clips omega to what the wheels allow at
        speed v; ``none`` passes the law as written. No omega exceeds TURN_RATE_CEILING.
        ``speed`` (> 0) replaces 1 in the smallest-of (``scale`` only): a fleet's spacing
        factor (``core.ring``), one more time rescaling, which may also speed the robot up.
        """
        v = self.v
        if not self.scale:
            limit = self.clip_limit
            return v, xp.clip(omega, -limit, limit), 1.0
        size = abs(omega)
        factor = xp.minimum(self.vmax / peak_wheel_speed(v, size, self.base),
                            self.cap / (size + _TINY))
        if self.guard > 0.0:
            gap = xp.maximum(xp.minimum(r - self.lo, self.hi - r), GAP_FLOOR)
            factor = xp.minimum(factor, gap * self.guard / (period + self.delay))
        factor = xp.minimum(factor, speed)
        if self.moving:
            return self._floored(omega, factor, size, xp, r, speed)
        lin, ang = v * factor, omega * factor
        infinite = size == math.inf
        if xp.any(infinite):
            lin = xp.where(infinite, 0.0, lin)
            ang = xp.where(infinite, xp.copysign(self.spin, omega), ang)
            factor = xp.where(infinite, 0.0, factor)
        return lin, ang, factor

    def _floored(self, omega: Any, factor: Any, size: Any, xp: Any, r: Any = 0.0,
                 speed: Any = 1.0) -> tuple[Any, Any, Any]:
        """
        ``saturate`` for a moving target: the factor at least ``speed_floor``.

        Where the floor lifts the factor, omega is clipped to what the wheels allow at the
        floor speed (the path's curvature is bounded instead of the speed going to 0).
        Within ``spacing_wait_band`` of the barrier width from the circle (on the robot's
        side) a fleet's spacing factor ``speed`` below the floor is kept (down to 0: the
        robot waits, standing still, rather than run into the robot ahead).
        """
        floor = self.floor
        factor = xp.maximum(factor, floor)
        band = self.wait_band
        if band > 0.0:
            e = r - self.d
            waiting = (speed < floor) & (e > -band * self.delta_a) & (e < band * self.delta_b)
            if xp.any(waiting):
                factor = xp.where(waiting, xp.minimum(factor, speed), factor)
        lin = self.v * factor
        ang = omega * factor
        lifted = factor <= floor
        if xp.any(lifted):
            spin = self.floor_spin
            ang = xp.where(lifted, xp.clip(ang, -spin, spin), ang)
        infinite = size == math.inf
        if xp.any(infinite):
            ang = xp.where(infinite, xp.copysign(self.floor_spin, omega), ang)
            if band > 0.0:
                ang = xp.where(infinite & (factor < floor), ang * (factor / floor), ang)
        return lin, xp.clip(ang, -TURN_RATE_CEILING, TURN_RATE_CEILING), factor

    def command(self, r: Any, s: Any, period: Any, xp: Any = SCALAR, speed: Any = 1.0
                ) -> tuple[Any, Any, Any, Any, Any]:
        """
        Return (v, omega, factor, omega_nominal, rho) for range ``r`` and Omega's argument ``s``.

        ``turn_rate`` then ``saturate`` (``speed``: the spacing factor, 1 alone); ``period``
        is the sample period the step guard assumes (s). A NaN nominal turn rate counts as
        +inf (never sent). rho is the z clock this command sets for the next hold
        (``z_clock``): ``time``, 1 (the paper);
        ``arc_length``, the saturation factor (z follows the time-rescaled law);
        ``adaptive``, max(factor, |omega| / kappa), so z keeps up with fast turns
        (docs/design.md, section 1).
        """
        nominal = self.turn_rate(r, s, xp)
        undefined = nominal != nominal
        if xp.any(undefined):
            nominal = xp.where(undefined, math.inf, nominal)
        lin, ang, factor = self.saturate(nominal, r, period, xp, speed)
        clock = self.clock
        if clock == 'adaptive':
            rho = xp.maximum(factor, abs(ang) / self.kappa)
        else:
            rho = 1.0 if clock == 'time' else factor
        return lin, ang, factor, nominal, rho


def hold(accepted: Any, new: Any, held: Any, silent: Any, timeout: float,
         xp: Any = SCALAR) -> Any:
    """
    Return the command in force after a sample: the new one if accepted, else the held one.

    The controller's watchdog: once no range was accepted for more than ``timeout``
    (``silent`` s), the command is zero.
    """
    return xp.where(accepted, new, xp.where(silent > timeout, 0.0, held))
