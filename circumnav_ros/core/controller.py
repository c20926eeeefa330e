"""
The range-only controller as a state machine: input rules, z, the law, saturation.

One ``RangeController.update`` per range sample gives either a ``Command`` or a
``Rejection``; the ROS node, the bag replay and the offline simulation all call it, so the
same samples give the same commands everywhere.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from circumnav_ros.core import damping
from circumnav_ros.core.barrier import clamped
from circumnav_ros.core.design_function import design_function
from circumnav_ros.core.kinematics import saturate, TURN_RATE_CEILING
from circumnav_ros.core.params import ControllerParams

# Why a sample was not used; keys of the rejection counts in diagnostics and summaries.
REASONS = ('nan', 'too_close', 'no_return', 'negative', 'out_of_limits', 'stale_stamp',
           'bad_stamp', 'no_range_rate', 'foreign_source')

# step_guard: the smallest gap (m) it assumes, so a sample beyond a law barrier still creeps
GAP_FLOOR = 1e-4


class Command(NamedTuple):
    """One command and the controller state it came from (SI units)."""

    stamp: float
    range: float
    linear: float
    angular: float
    wheel_left: float
    wheel_right: float
    factor: float
    angular_nominal: float
    z: float
    beta: float
    e_r: float
    stopped: bool
    boost: float = 1.0


class Rejection(NamedTuple):
    """A sample that was not used, and why (one of ``REASONS``)."""

    stamp: float
    range: float
    reason: str


def classify_range(r: float, min_range: float = 0.0, max_range: float = 0.0) -> str | None:
    """
    Return why a range reading is unusable, or None when it is usable (REP 117).

    NaN -> ``nan``; -inf -> ``too_close``; +inf -> ``no_return``; negative -> ``negative``;
    outside [min_range, max_range] -> ``out_of_limits``, except when both limits are 0 (the
    convention of drivers that do not fill them).
    """
    if math.isnan(r):
        return 'nan'
    if math.isinf(r):
        return 'too_close' if r < 0.0 else 'no_return'
    if r < 0.0:
        return 'negative'
    if not (min_range == 0.0 and max_range == 0.0):
        if not (min_range <= r <= max_range):
            return 'out_of_limits'
    return None


class RangeController:
    """
    Range-only circumnavigation controller (eq. control_2, or control_1 with range rate).

    Parameters
    ----------
    params : ControllerParams
        The validated parameter set; replace it with ``retune``.

    """

    def __init__(self, params: ControllerParams) -> None:
        self.retune(params)
        self.reset()
        self.source: str | None = None

    def retune(self, params: ControllerParams) -> None:
        """Use ``params`` from the next sample on; z and the sample history are kept."""
        self.params = params
        self.omega_fn = design_function(params.design_function, params.design_power).value
        self._d = params.desired_radius
        self._v = params.linear_speed
        self._r_i = params.safe_radius
        self._r_o = params.sensing_radius
        self._da = params.delta_a
        self._db = params.delta_b
        self._lo = params.desired_radius - params.delta_a
        self._hi = params.desired_radius + params.delta_b
        self._clock = params.z_clock
        self._rate = params.law == 'range_rate'
        self._boost = not self._rate and damping.boost_scale(params) > 0.0

    def reset(self) -> None:
        """Forget the sample history: the next sample re-initialises z."""
        self.z = math.nan
        self.last_stamp = -math.inf
        self._last_y = math.nan
        self._last_clock = 1.0
        self._r_f = math.nan
        self._lam = 1.0

    @property
    def started(self) -> bool:
        """Tell whether a sample has initialised z (since the last ``reset``)."""
        return not math.isnan(self.z)

    def initial_z(self, r: float) -> float:
        """Return z(0) for a first range ``r``: y/kappa (beta(0) = 0) or ``initial_z``."""
        p = self.params
        return 0.5 * r * r / p.kappa if p.z_init == 'steady' else p.initial_z

    def update(self, stamp: float, r: float, range_rate: float | None = None,
               min_range: float = 0.0, max_range: float = 0.0,
               source: str = '') -> Command | Rejection:
        """
        Take one range sample (stamp in s, r in m) and return the command to hold until the next.

        A rejected sample changes nothing. A range at or beyond a barrier (r <= r_i or
        r >= r_o) gives a stop command (zero twist, ``stopped``) and resets z. A gap longer
        than ``range_timeout`` since the last sample re-initialises z. ``source`` names the
        sensor (a Range's frame_id): the first accepted sample fixes it, and samples of any
        other source are rejected (``foreign_source``: two robots' ranges on one topic).
        """
        reason = classify_range(r, min_range, max_range)
        if reason is None and self.source is not None and source != self.source:
            reason = 'foreign_source'
        if reason is None and not math.isfinite(stamp):
            reason = 'bad_stamp'
        if reason is None and stamp <= self.last_stamp:
            reason = 'stale_stamp'
        if reason is None and self._rate and (
                range_rate is None or not math.isfinite(range_rate)):
            reason = 'no_range_rate'
        if reason is not None:
            return Rejection(stamp, r, reason)
        self.source = source
        p = self.params
        d = self._d
        e_r = r - d
        if not (self._r_i < r < self._r_o):
            self.reset()
            self.last_stamp = stamp
            return Command(stamp, r, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.nan, math.nan, e_r,
                           True)
        kappa = p.kappa
        y = 0.5 * r * r
        dt = stamp - self.last_stamp
        fresh = not self.started or dt > p.range_timeout
        if fresh:
            z = self.initial_z(r)
        else:
            h = dt * self._last_clock
            decay = math.exp(-kappa * h)
            z = decay * self.z + (1.0 - decay) * self._last_y / kappa
        lam = 1.0
        if self._rate:
            b = s = r * range_rate  # type: ignore[operator]
        else:
            b = -kappa * z + y
            if self._boost:
                # damping boost (core/damping.py): lambda from the low-passed range, and the
                # ratchet that keeps lambda beta when lambda rises (V2 does not increase)
                if fresh:
                    r_f = r
                else:
                    r_f = self._r_f + damping.filter_weight(dt, p.damping_boost_filter) * (
                        r - self._r_f)
                lam = damping.gain(r_f, p)
                if not fresh and lam > self._lam:
                    b = damping.ratchet(b, self._lam, lam)
                    z = (y - b) / kappa
                self._r_f = r_f
                self._lam = lam
            s = lam * b
        # eq. (eta) with e_r clamped inside the law's barriers when they lie inside the annulus
        e, delta = clamped(e_r, self._da, self._db)
        v = self._v
        omega_nom = (v / d + v * p.k1 * self.omega_fn(s)
                     + v * p.k2 * (e / r) / (delta * delta - e * e))
        if not math.isfinite(omega_nom):
            omega_nom = math.copysign(math.inf, omega_nom) if not math.isnan(omega_nom) \
                else math.inf
        lin, ang, factor = saturate(v, omega_nom, p.wheel_base, p.max_wheel_speed, p.saturation)
        if p.saturation == 'scale':
            extra = 1.0
            cap = p.max_turn_rate or TURN_RATE_CEILING
            if abs(ang) > cap:
                extra = cap / abs(ang)
            if p.step_guard > 0.0:
                period = dt if self.started and dt <= p.range_timeout else p.range_timeout
                gap = max(min(r - self._lo, self._hi - r), GAP_FLOOR)
                room = p.step_guard * gap / period
                if abs(lin) * extra > room:
                    extra = room / abs(lin)
            if extra < 1.0:
                lin, ang, factor = lin * extra, ang * extra, factor * extra
        if not math.isfinite(ang):
            # saturation none with an overflowing Omega: stop rather than send inf
            lin, ang, factor = 0.0, 0.0, 0.0
        half = 0.5 * p.wheel_base * ang
        self.z = z
        self.last_stamp = stamp
        self._last_y = y
        if self._clock == 'time':
            self._last_clock = 1.0
        elif self._clock == 'arc_length':
            self._last_clock = factor
        else:
            self._last_clock = max(factor, abs(ang) / kappa)
        return Command(stamp, r, lin, ang, lin - half, lin + half, factor, omega_nom, z, b, e_r,
                       False, lam)
