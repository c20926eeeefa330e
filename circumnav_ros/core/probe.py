"""
The margin probe: how a robot beyond a law barrier finds its way back, from ranges alone.

With ``range_noise_std`` > 0 the law's barriers lie ``NOISE_MARGIN`` sigmas inside the
annulus (``ControllerParams.law_margin``). A robot between a law barrier and the annulus's
barrier (the margin) is one the law treats as at its barrier: the clamped eta turns it in
place and the rescaling holds its speed near 0, so it learns nothing and stays (docs/design.md,
section 7). The probe replaces the law there by three moves, each safe whatever the heading:

1. ``LOOP``: a circle of radius rho, a quarter of the gap to the annulus's barrier (so the
   robot stays within half the gap of where it was), at least once round and until enough
   ranges were taken. On a circle of radius rho the range is r_c + rho (g_x sin(theta) -
   g_y cos(theta)) times the sign of v/omega, theta the heading since the probe began
   (dead-reckoned from the turns sent) and g the unit vector from the target to the
   circle's centre: a least-squares fit of the ranges on (1, sin, cos) gives g, the
   target's bearing, with its noise averaged over the whole loop (``fit``).
2. ``TURN``: in place to the heading that leads back in, at ``BLEND`` from the radial
   towards the circling direction (``leg_heading``).
3. ``LEG``: straight on, at half the law's speed and no faster than the step guard allows
   over the gap, until the low-passed range is ``EXIT_SIGMAS`` sigmas inside the law's
   barrier (the law takes over, z afresh), or back to ``LOOP`` if the range moves towards
   the barrier by ``ABORT_SIGMAS`` sigmas instead, or the leg grows too long.

Every function takes floats or arrays (``xp``); the per-sample state machine that calls them
has a scalar form (``range_controller.RangeController``) and a vector one (``sim.batch``).
"""
from __future__ import annotations

import math
from typing import Any

from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.xp import SCALAR

LAW, LOOP, TURN, LEG = 0, 1, 2, 3
PHASES = ('law', 'loop', 'turn', 'leg')
FILTER = 0.5  # s: the time constant of the probe's low-passed range r_p
SHARE = 0.3  # rho = SHARE * the gap to the annulus's barrier (less 2 sigma of r_p)
SETTLE = 1.0  # s: r_p is averaged this long (since the probe's start) before a loop begins
RHO_FLOOR = 1e-3  # m
TURN_RATE = 1.0  # rad/s: the loop's and the turn's rate (at most max_turn_rate)
SNR = 3.0  # the fit's amplitude rho over its standard error sigma sqrt(2 / n)
MAX_LOOPS = 6.0  # the fit is taken after this many loops whatever n
BLEND = math.pi / 6.0  # the leg's heading from the radial towards the circling direction
TURN_TOLERANCE = 0.05  # rad: the turn is done within this
LEG_SHARE = 0.25  # the leg's speed, of |linear_speed|
EXIT_SIGMAS = 2.0  # the leg ends this many range_noise_std inside the law's barrier
ABORT_SIGMAS = 2.0  # ... or goes back to LOOP this many sigmas of r_p towards the barrier
LEG_LENGTH = 3.0  # ... or when longer than this many times (gap + law margin + exit depth)
SUMS = 9  # n, sum s, c, ss, cc, sc, r, rs, rc


def turn_rate(p: ControllerParams) -> float:
    """Return the probe's turn rate (rad/s): ``TURN_RATE``, at most max_turn_rate."""
    return min(TURN_RATE, p.max_turn_rate) if p.max_turn_rate > 0.0 else TURN_RATE


def samples_needed(rho: Any, sigma: float, xp: Any = SCALAR) -> Any:
    """Return the ranges a loop of radius ``rho`` needs: ``SNR``^2 2 sigma^2 / rho^2."""
    return 2.0 * (SNR * sigma) ** 2 / (rho * rho)


def gap(r_p: Any, side: Any, p: ControllerParams) -> Any:
    """Return the distance from r_p to the annulus's barrier of ``side`` (+1 outer, -1 inner)."""
    return (side > 0.0) * (p.sensing_radius - r_p) + (side < 0.0) * (r_p - p.safe_radius)


def spread(dt: Any, sigma: float, xp: Any = SCALAR) -> Any:
    """Return the std of r_p at a period ``dt``: sigma sqrt(dt / (2 ``FILTER``)) (m)."""
    return sigma * xp.sqrt(dt / (2.0 * FILTER))


def radius(r_p: Any, side: Any, dt: Any, p: ControllerParams, xp: Any = SCALAR) -> Any:
    """Return the loop's radius: ``SHARE`` (gap - 2 ``spread``), at least ``RHO_FLOOR`` (m)."""
    sure = gap(r_p, side, p) - 2.0 * spread(dt, p.range_noise_std, xp)
    return xp.maximum(SHARE * sure, RHO_FLOOR)


def accumulate(sums: tuple[Any, ...], theta: Any, r: Any, xp: Any = SCALAR
               ) -> tuple[Any, ...]:
    """Add the range ``r`` taken at heading ``theta`` to the fit's sums."""
    n, s1, c1, ss, cc, sc, r1, rs, rc = sums
    s, c = xp.sin(theta), xp.cos(theta)
    return (n + 1.0, s1 + s, c1 + c, ss + s * s, cc + c * c, sc + s * c, r1 + r, rs + r * s,
            rc + r * c)


def fit(sums: tuple[Any, ...], turn: Any, lin: Any, xp: Any = SCALAR) -> tuple[Any, Any]:
    """
    Return (phi, amplitude): the bearing of g, the target-to-robot direction, and the fit's rho.

    The least-squares fit r = r_c + a sin(theta) + b cos(theta) over the loop (Cramer's rule on
    the normal equations); on a loop of turn ``turn`` and speed ``lin``, g = (a, -b) times the
    sign of turn / lin. phi is in the probe's frame (theta 0: the heading the probe began at).
    """
    n, s1, c1, ss, cc, sc, r1, rs, rc = sums
    # the 3 x 3 normal equations [[n, s1, c1], [s1, ss, sc], [c1, sc, cc]] (r_c, a, b)
    m00 = ss * cc - sc * sc
    m01 = s1 * cc - sc * c1
    m02 = s1 * sc - ss * c1
    det = n * m00 - s1 * m01 + c1 * m02
    a = (n * (rs * cc - sc * rc) - r1 * (s1 * cc - c1 * sc) + c1 * (s1 * rc - c1 * rs)) / det
    b = (n * (ss * rc - rs * sc) - s1 * (s1 * rc - c1 * rs) + r1 * m02) / det
    sign = xp.copysign(1.0, turn) * xp.copysign(1.0, lin)
    return xp.arctan2(-b * sign, a * sign), xp.sqrt(a * a + b * b)


def leg_heading(phi: Any, side: Any, v_sign: float) -> Any:
    """
    Return the heading of the leg (probe frame): back in, ``BLEND`` towards circling.

    The motion's direction is the radial away from the target (phi) at the inner barrier, the
    one towards it (phi + pi) at the outer, turned ``BLEND`` towards the tangent the law
    circles along (phi + pi/2 for v > 0); a robot driving backwards (v < 0) heads the other way.
    """
    inner = side < 0.0
    motion = phi + (1.0 - inner) * math.pi + v_sign * BLEND * (2.0 * inner - 1.0)
    return motion + (v_sign < 0.0) * math.pi


def turn_step(rest: Any, dt: Any, rate: float, xp: Any = SCALAR) -> Any:
    """Return the turn rate that covers ``rest`` (rad) in ``dt``, at most ``rate``."""
    return xp.clip(rest / xp.maximum(dt, 1e-9), -rate, rate)


def leg_limit(r_p: Any, side: Any, p: ControllerParams) -> Any:
    """Return the longest leg (m): ``LEG_LENGTH`` (gap + law margin + the exit depth)."""
    return LEG_LENGTH * (gap(r_p, side, p) + p.law_margin + EXIT_SIGMAS * p.range_noise_std)


def wrap(angle: Any, xp: Any = SCALAR) -> Any:
    """Return ``angle`` wrapped into [-pi, pi]."""
    return xp.arctan2(xp.sin(angle), xp.cos(angle))


def beyond(r_p: Any, lo: float, hi: float) -> Any:
    """Return +1 where r_p is at or beyond the outer law barrier, -1 the inner, else 0."""
    return (r_p >= hi) * 1.0 - (r_p <= lo) * 1.0


def back_in(r_p: Any, side: Any, lo: float, hi: float, depth: float) -> Any:
    """Tell whether r_p is ``depth`` inside the law's barrier of ``side``."""
    return ((side > 0.0) & (r_p <= hi - depth)) | ((side < 0.0) & (r_p >= lo + depth))


def leg_speed(r_p: Any, side: Any, period: Any, p: ControllerParams, xp: Any = SCALAR) -> Any:
    """
    Return the leg's speed (m/s, v's sign): ``LEG_SHARE`` |v|, and at most the step guard's.

    The guard over the gap to the annulus's barrier: one period plus ``max_delay`` covers at
    most ``step_guard`` of it (as the law's guard does of the gap to its own barrier).
    """
    v = abs(p.linear_speed)
    speed = LEG_SHARE * v
    if p.step_guard > 0.0:
        speed = xp.minimum(speed, p.step_guard * xp.maximum(gap(r_p, side, p), 0.0)
                           / (period + p.max_delay))
    return math.copysign(1.0, p.linear_speed) * speed
