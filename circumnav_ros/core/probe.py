"""
The margin probe: how a robot beyond a law barrier finds its way back, from ranges alone.

With ``range_noise_std`` > 0 the law's barriers lie ``NOISE_MARGIN`` sigmas inside the
annulus (``ControllerParams.law_margin``). A robot between a law barrier and the annulus's
barrier (the margin) is one the law treats as at its barrier: the clamped eta turns it in
place and the rescaling holds its speed near 0, so it learns nothing and stays (docs/design.md,
section 7). The probe replaces the law there by four moves, each safe whatever the heading:

1. ``WAIT``: stand still and average the ranges until the gap to the annulus's barrier is
   known to ``WAIT_SHARE`` of itself (2 sd of the mean), at most ``WAIT_MAX`` s
   (``waited``); a mean back inside the law's barrier ends the probe.
2. ``LOOP``: a circle of radius rho, ``SHARE`` of the sure gap (the gap less 2 sd: the robot
   stays within 2 rho of where it was), at least once round and until enough ranges were
   taken (``samples_needed``). On a circle of radius rho the range is r_c + (v/omega)
   (g_x sin(theta) - g_y cos(theta)), theta the heading since the probe began
   (dead-reckoned from the turns sent) and g the unit vector from the target to the
   circle's centre: a least-squares fit of the ranges on (1, sin, cos) gives g, the
   target's bearing, with its noise averaged over the whole loop (``fit``).
3. ``TURN``: in place to the heading that leads back in, at ``BLEND`` from the radial
   towards the circling direction (``leg_heading``).
4. ``LEG``: straight on, at ``LEG_SHARE`` of the law's speed and no faster than the step
   guard allows over the gap, in segments of ``SEGMENT`` of the sure gap (``segment``):
   whatever the heading, a segment leaves the robot part of its gap. After each, WAIT
   again: nearer the circle (``progress``), one more segment; not, a new LOOP from there.
   The low-passed range ``EXIT_SIGMAS`` sigmas inside the law's barrier (or a WAIT's mean
   2 sd inside it) ends the probe: the law takes over, z afresh.

Every function takes floats or arrays (``xp``); the per-sample state machine that calls them
has a scalar form (``range_controller.RangeController``) and a vector one (``sim.batch``).

The same moves serve two more of ``RangeController``'s, before and beside the law: the start
probe (``START_LOOP``, ``START_TURN``; ``start_probe_radius``: a loop where the robot was set
down, the fit's bearing, a turn in place to the circling direction: starts in any heading)
and a fleet's radial hop (``HOP_TURN``, ``HOP_LEG``, ``HOP_BACK``; ``make_way_hop``: a
quarter turn from the circle, straight out, a quarter turn back), docs/design.md, section 6.
"""
from __future__ import annotations

import math
from typing import Any

from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.xp import SCALAR

LAW, LOOP, TURN, LEG, WAIT = 0, 1, 2, 3, 4
START_LOOP, START_TURN = 5, 6  # the start probe's (start_probe_radius), before the law
HOP_TURN, HOP_LEG, HOP_BACK = 7, 8, 9  # a fleet's radial hop (make_way_hop)
PHASES = ('law', 'loop', 'turn', 'leg', 'wait', 'start loop', 'start turn', 'hop turn',
          'hop leg', 'hop back')
HOP_NEAR = 0.05  # m: a hop only from this near the circle, where the heading is the tangent
HOP_SPEED = 0.5  # the hop's leg speed, of |linear_speed|
HOP_TRAVEL = 1.5  # the leg ends after this many times the hop's length whatever the range
FILTER = 0.5  # s: the time constant of the probe's low-passed range r_p
SHARE = 0.3  # rho = SHARE * the gap to the annulus's barrier (less 2 sigma of its mean)
WAIT_SHARE = 0.25  # WAIT ends once 2 sigma of the mean range is within this share of the gap
WAIT_MIN = 5  # ... and at least this many ranges were averaged
WAIT_MAX = 10.0  # s: ... or after this long
SETTLE = 1.0  # s: r_p is averaged this long (since its start) before the probe may begin
RHO_FLOOR = 1e-3  # m
TURN_RATE = 1.0  # rad/s: the loop's and the turn's rate (at most max_turn_rate)
SNR = 2.5  # the fit's amplitude rho over its standard error sigma sqrt(2 / n)
MAX_LOOPS = 6.0  # the fit is taken after this many loops whatever n
BLEND = math.pi / 6.0  # the leg's heading from the radial towards the circling direction
TURN_TOLERANCE = 0.05  # rad: the turn is done within this
LEG_SHARE = 0.25  # the leg's speed, of |linear_speed|
EXIT_SIGMAS = 2.0  # the leg ends this many range_noise_std inside the law's barrier
PROGRESS = 0.0  # a segment led back in when the range moved this many sd of it circlewards
SEGMENT = 0.7  # a leg goes this share of the sure gap at a time, then WAITs: nearer the circle?
START_SLACK = 0.5  # s: the start probe's hold beyond one loop and a half turn
SUMS = 9  # n, sum s, c, ss, cc, sc, r, rs, rc


def split(name: str) -> tuple[str, str]:
    """
    Return (move, step) of a phase's name (``PHASES``): ``margin``, ``start`` or ``hop``.

    ('margin', 'loop') for ``loop``, ('start', 'turn') for ``start turn``; ('', '') for
    the law (``law`` or '').
    """
    if name in ('', 'law'):
        return '', ''
    move, _, step = name.rpartition(' ')
    return move or 'margin', step


def turn_rate(p: ControllerParams) -> float:
    """Return the probe's turn rate (rad/s): ``TURN_RATE``, at most max_turn_rate."""
    return min(TURN_RATE, p.max_turn_rate) if p.max_turn_rate > 0.0 else TURN_RATE


def samples_needed(rho: Any, sigma: float, xp: Any = SCALAR) -> Any:
    """Return the ranges a loop of radius ``rho`` needs: ``SNR``^2 2 sigma^2 / rho^2."""
    return 2.0 * (SNR * sigma) ** 2 / (rho * rho)


def gap(r_p: Any, side: Any, p: ControllerParams) -> Any:
    """Return the distance from r_p to the annulus's barrier of ``side`` (+1 outer, -1 inner)."""
    return (side > 0.0) * (p.sensing_radius - r_p) + (side < 0.0) * (r_p - p.safe_radius)


def sure_part(share: float, mean: Any, side: Any, sd: Any, p: ControllerParams,
              xp: Any = SCALAR) -> Any:
    """
    Return ``share`` of the sure gap, gap(mean) - 2 sd, at least ``RHO_FLOOR`` (m).

    ``mean``: a range averaged over n ranges (m), ``sd`` its standard deviation (m).
    """
    return xp.maximum(share * (gap(mean, side, p) - 2.0 * sd), RHO_FLOOR)


def radius(mean: Any, side: Any, sd: Any, p: ControllerParams, xp: Any = SCALAR) -> Any:
    """Return the loop's radius: ``SHARE`` of the sure gap (``sure_part``, m)."""
    return sure_part(SHARE, mean, side, sd, p, xp)


def waited(n: Any, mean: Any, side: Any, elapsed: Any, p: ControllerParams) -> Any:
    """
    Tell whether WAIT knows the gap well enough: 2 sd of the mean within ``WAIT_SHARE`` of it.

    At least ``WAIT_MIN`` ranges, or after ``WAIT_MAX`` s whatever it knows.
    """
    sd = p.range_noise_std / n ** 0.5
    return ((n >= WAIT_MIN) & (2.0 * sd <= WAIT_SHARE * gap(mean, side, p))) | (
        elapsed >= WAIT_MAX)


def accumulate(sums: tuple[Any, ...], theta: Any, r: Any, xp: Any = SCALAR
               ) -> tuple[Any, ...]:
    """Add the range ``r`` taken at heading ``theta`` to the fit's sums."""
    n, s1, c1, ss, cc, sc, r1, rs, rc = sums
    s, c = xp.sin(theta), xp.cos(theta)
    return (n + 1.0, s1 + s, c1 + c, ss + s * s, cc + c * c, sc + s * c, r1 + r, rs + r * s,
            rc + r * c)


def fit(sums: tuple[Any, ...], turn: Any, lin: Any, xp: Any = SCALAR
        ) -> tuple[Any, Any, Any]:
    """
    Return (phi, amplitude, r_c): g's bearing (target to robot), the fit's rho, the centre's range.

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
    r_c = (r1 * m00 - s1 * (rs * cc - sc * rc) + c1 * (rs * sc - ss * rc)) / det
    sign = xp.copysign(1.0, turn) * xp.copysign(1.0, lin)
    return xp.arctan2(-b * sign, a * sign), xp.sqrt(a * a + b * b), r_c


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


def start_heading(phi: Any, v_sign: float) -> Any:
    """
    Return the heading along the tangent the law circles along, the target's bearing ``phi``.

    The motion's direction is phi + pi/2 for v > 0 (counter-clockwise), phi - pi/2 for
    v < 0, and a robot driving backwards faces against its motion: phi + pi/2 either way.
    """
    return phi + v_sign * 0.5 * math.pi + (v_sign < 0.0) * math.pi


def start_time(rate: float) -> float:
    """Return how long the start probe holds the law back (s): a loop and half a turn."""
    return 3.0 * math.pi / rate + START_SLACK


def turn_rest(goal: Any, theta: Any, xp: Any = SCALAR) -> Any:
    """
    Return the turn left to the heading ``goal`` (rad, wrapped) from the dead-reckoned ``theta``.

    ``theta`` sums every command sent, those still in flight too: it is the heading the robot
    comes to once they have acted, so no delay is added (docs/design.md, section 7: the
    probe's turn).
    """
    return wrap(goal - theta, xp)


def turn_step(rest: Any, dt: Any, rate: float, xp: Any = SCALAR) -> Any:
    """Return the turn rate that covers ``rest`` (rad) in ``dt``, at most ``rate``."""
    return xp.clip(rest / xp.maximum(dt, 1e-9), -rate, rate)


def segment(mean: Any, side: Any, sd: Any, p: ControllerParams, xp: Any = SCALAR) -> Any:
    """
    Return how far a leg goes before the next WAIT (m): ``SEGMENT`` of the sure gap.

    Whatever the heading, a segment leaves the robot (1 - ``SEGMENT``) of the sure gap: the
    WAIT after it tells whether it led back in.
    """
    return sure_part(SEGMENT, mean, side, sd, p, xp)


def progress(mean: Any, sd: Any, ref: Any, ref_sd: Any, side: Any, xp: Any = SCALAR) -> Any:
    """Tell whether ``mean`` is nearer the circle than ``ref``, by ``PROGRESS`` sd of the two."""
    return -side * (mean - ref) > PROGRESS * xp.sqrt(sd * sd + ref_sd * ref_sd)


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
