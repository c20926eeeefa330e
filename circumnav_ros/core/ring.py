"""
A ring of robots on one circle, from ranges alone: the angular gaps and the spacing speed.

Robots have ids 0..N-1 in ring order (counter-clockwise); robot i's neighbours are i + 1
(ahead) and i - 1 (behind), mod N (``neighbours``), and its topics live in the namespace
``robot{i}`` (``namespace``): the fleet's nodes, its launch file and the demo share these.

Robot i measures its range r_i to the target and its range d_ij to a ring neighbour j, and
hears j's own target range r_j. The three ranges are a triangle (target, i, j), so the law
of cosines gives the angle at the target between the two robots, with no position and no
bearing:

    cos(gamma_ij) = (r_i^2 + r_j^2 - d_ij^2) / (2 r_i r_j),    gamma_ij in [0, pi].

A triangle gives the angle only up to pi: a gap beyond half a turn reads as 2 pi minus it
(on an evenly spaced ring of three or more robots every gap is below pi).

The spacing law changes only the forward speed: v_i = v (1 + k_s (gap_ahead - gap_behind)),
clipped to [min_speed_factor v, max_speed_factor v], at most min_speed_factor v close
behind the robot ahead (``clearance``) and falling to 0 as the gap ahead closes
(``overtake_gap``: a robot waits rather than overtake). The turn law is the single robot's,
time-rescaled with v_i, so each robot's barrier argument carries over (docs/design.md,
section 1: V2 does not increase under any time rescaling). For a noisy radio
(``inter_range_noise_std``) the inter-robot ranges are filtered (``robust``, ``filtered``)
and the gain is shaped by the gaps' noise (``gap_noise``, ``effective_gain``,
``noise_shaped``; docs/design.md, section 6). The gap and the factor take floats or numpy
arrays (``xp``).
"""
from __future__ import annotations

import math
from typing import Any, Sequence

from circumnav_ros.core.xp import SCALAR

INTER_FILTER = 0.5  # s: time constant of an inter-robot range's low-pass (``filtered``)
# rad: with gaps measured to within sigma_gap rad, the spacing gain is at most this /
# sigma_gap^2 (``effective_gain``; docs/fleet.md: 0.35 /rad for six robots at 10 cm)
NOISE_GAIN = 0.0035
OVERTAKE_SIGMAS = 0.5  # a noisy range ahead may be this many sigmas long (``_held_back``)
NOISE_BAND = 2.0  # the low gain's band (``noise_shaped``), in gap noises
# s: making way (``make_way_offset``), a peer ahead this long silent holds the robot still
HOLD_AGE = 0.2
MADE_WAY = 0.5  # making way: at full speed again once this share of the offset off the circle
# a ring of two (``PairSide``): the leader's factor while it does not know which side the
# other is on, the window over which it compares the gap's change with its own doing, and
# the least change of the gap (rad) its own doing must cause in a window to tell
PAIR_PROBE = 1.25
PAIR_WINDOW = 0.5  # s
PAIR_MIN_CHANGE = math.radians(1.0)
# ... and the band below pi (rad) of the window's mean gap in which the pair counts as
# spaced (factor 1): near pi the gap's noise folds into a bias below pi (3 deg at 1 mm)
PAIR_BAND = math.radians(4.0)


def namespace(i: int) -> str:
    """Return the topic namespace of robot ``i`` (``robot0``, ``robot1``, ...)."""
    return f'robot{i}'


def neighbours(i: int, robots: int) -> tuple[int, int]:
    """Return the ids of robot i's ring neighbours: (the one ahead, the one behind)."""
    return (i + 1) % robots, (i - 1) % robots


def gap(r_i: Any, r_j: Any, d_ij: Any, xp: Any = SCALAR) -> Any:
    """
    Return the angle at the target between robots i and j (rad, in [0, pi]).

    ``r_i``, ``r_j``: their ranges to the target (m, > 0); ``d_ij``: their range to each
    other (m). Inconsistent ranges (noise: no such triangle) are clipped to the nearest
    triangle, a collinear one (0 or pi).
    """
    cos_gap = (r_i * r_i + r_j * r_j - d_ij * d_ij) / (2.0 * r_i * r_j)
    return xp.arccos(xp.clip(cos_gap, -1.0, 1.0))


def robust(recent: list[float]) -> float:
    """
    Return the median of the last three inter-robot ranges (of two: the shorter).

    An NLOS outlier is longer than the truth and comes alone (5 % of ranges: two in three
    consecutive 0.7 % of the time), so it is never the median; a true change is followed
    one range late, at any speed, whatever the noise.
    """
    if len(recent) < 3:
        return min(recent)
    a, b, c = recent
    return max(min(a, b), min(max(a, b), c))


def filtered(kept: float, d: float, dt: float) -> float:
    """Return ``kept`` low-passed toward ``d`` over ``dt`` s (time constant ``INTER_FILTER``)."""
    return kept - math.expm1(-max(dt, 0.0) / INTER_FILTER) * (d - kept)


def gap_noise(sigma: float, r: float, gap_ahead: float, gap_behind: float) -> float:
    """
    Return the noise of a robot's gaps (rad) for inter-robot ranges of noise ``sigma`` (m).

    On the circle of its range ``r`` a gap gamma has the chord d = 2 r sin(gamma / 2), so
    d gamma / d d = 1 / (r cos(gamma / 2)): about 1 / r for close robots, growing toward
    pi, where the range hardly changes with the gap. gamma is the mean of the two gaps
    (what the ring's gap is once spaced), cos(gamma / 2) taken at least 0.1.
    """
    return sigma / (r * max(math.cos(0.25 * (gap_ahead + gap_behind)), 0.1))


def effective_gain(params: Any, noise: float = 0.0) -> float:
    """
    Return the spacing gain in force: ``spacing_gain``, at most ``NOISE_GAIN`` / noise^2.

    ``noise``: the gaps' noise (rad, ``gap_noise``; 0 for exact ranges: the gain as set).
    The gaps' noise passes into the speed factor through the gain and piles up in the
    true gaps in proportion to it (their variance: gain x the measured gaps' noise
    power), so a noisier radio needs a smaller gain (docs/fleet.md, real radios).
    """
    if noise == 0.0:
        return params.spacing_gain
    return min(params.spacing_gain, NOISE_GAIN / (noise * noise))


def noise_shaped(error: float, gain: float, low_gain: float, band: float) -> float:
    """
    Return ``error`` (gap ahead - gap behind, rad) scaled for a noisy radio's spacing law.

    ``low_gain`` / ``gain`` within ``band`` of 0, where the error is mostly the gaps' noise
    and a low gain keeps it from piling up, and the whole ``gain`` on what lies beyond, so
    that a transient's large errors (a robot about to overtake) are met as with exact
    ranges; continuous in ``error``. Times ``gain`` it is the factor's offset.
    """
    beyond = max(abs(error) - band, 0.0)
    return (low_gain * error + (gain - low_gain) * math.copysign(beyond, error)) / gain


def spacing_factor(gap_ahead: Any, gap_behind: Any, gain: float, low: float, high: float,
                   xp: Any = SCALAR) -> Any:
    """
    Return the speed factor 1 + k_s (gap_ahead - gap_behind), clipped to [low, high].

    A robot with more room ahead than behind speeds up (closing the gap ahead, opening
    the one behind) and one with less slows down, so the gaps equalise; ``low`` > 0 keeps
    every robot moving (the time rescaling needs a positive factor).
    """
    return xp.clip(1.0 + gain * (gap_ahead - gap_behind), low, high)


def spaced(spacing: 'Spacing', core: Any, r: float, now: float) -> float:
    """
    Return the speed factor for own range ``r`` at ``now``, ``core`` on the law's set.

    ``core`` (a ``RangeController``) is retuned to ``Spacing.law_params`` where that
    changed (making way, or back): the one fleet step of the node and the offline loop.
    With ``make_way_hop`` making way begins with a radial hop (``RangeController.hop``)
    where the robot is near the circle.
    """
    way = spacing.law_params(r, now)
    if core.params is not way:
        base = core.params
        if base is spacing.params and base.make_way_hop:  # making way begins: a hop?
            core.hop(r, base.make_way_offset)
        core.retune(way)
    return spacing.factor(r, now)


def ring_order(peers: Sequence[str], own: str = '') -> tuple[str, ...]:
    """
    Return the other robots in ring order from the one ahead (``peers``' order, rotated).

    ``peers``: the fleet's robots by name in ring order (counter-clockwise). When ``own``
    is among them the list is rotated to start after it and ``own`` left out (one list for
    every robot of a fleet); else it is taken as the others, from the one ahead.
    """
    names = tuple(peers)
    if own in names:
        k = names.index(own)
        names = names[k + 1:] + names[:k]
    return names


def ahead_half(active: Sequence[str], own: str) -> list[str]:
    """
    Return the peers of ``active`` (ring order, from the one ahead) that this robot yields to.

    Of n robots on the ring (``active`` and this one), the one k places ahead is ahead when
    k < n / 2; at k = n / 2 (opposite, n even) the pair is settled by name, this robot
    yielding when its own name is the greater. Of every pair exactly one yields to the
    other. In a ring of two the other robot is both (n / 2 = 1 place ahead): the name
    settles it, and the pair's spacing (``PairSide``) keeps the two half a circle apart.
    """
    n = len(active) + 1
    return [name for k, name in enumerate(active, start=1)
            if 2 * k < n or (2 * k == n and own > name)]


class Spacing:
    """
    One robot's spacing factor from its neighbours' data, with a timeout (scalar).

    Four inputs, each with its stamp (s): the neighbours' target ranges
    (``neighbour_range``: ahead, behind; m) and the ranges to them (``inter_range``; m).
    ``factor`` returns the speed factor at a time: 1 while any of the four is older than
    ``spacing_timeout`` (the robot circles alone), else ``spacing_factor`` of the two
    gaps, at most ``min_speed_factor`` while the robot ahead is closer than the parameter
    ``clearance`` (m): it does not run into it, and less below ``overtake_gap``: it does
    not pass it (docs/design.md, section 6).

    With ``peers`` (all-pairs ranging: ``ring_order`` of the fleet's names, ``own`` this
    robot's) the inputs are per peer, keyed by its name. A peer is active while both its
    data are fresh; the robot ahead is the first active peer in ring order and the robot
    behind the last, so a peer that goes silent drops out of the ring and its neighbours
    close the gap (360 / (N - 1) deg). ``clearance`` and ``overtake_gap`` hold for every
    active peer of the ``ahead_half``: each pair is kept apart by the one that yields.

    Making way (peers and ``make_way_offset``, docs/fleet.md): a peer of the ahead half
    whose data is older than ``HOLD_AGE`` holds the robot still (factor 0: it may have
    stopped on the circle ahead); once a peer that was heard is silent for
    ``spacing_timeout`` while others are heard, the law runs on ``law_params``, the
    circle ``make_way_offset`` further out at ``make_way_speed`` (``making_way``), and
    back on the circle as set once it is heard again. A robot that hears none of the
    peers it heard (its radio failed) stands still: to them it is a robot that stopped.
    """

    SIDES = ('ahead', 'behind')

    def __init__(self, params: Any, peers: Sequence[str] = (), own: str = '') -> None:
        self.params = params
        self.peers = ring_order(peers, own)
        self.own = own
        nothing = (math.nan, math.nan)  # (stamp, value)
        keys = self.peers or self.SIDES
        self.target_ranges = {key: nothing for key in keys}
        self.distances = {key: nothing for key in keys}
        self.recent: dict[str, list[float]] = {key: [] for key in keys}  # raw ranges
        self.seen: set[str] = set()  # the peers heard at some time (``making_way``)
        self._way: tuple[Any, ...] = (None,)  # params, its making-way sets: slow, on
        self._made = False  # making way: off the circle far enough to run at full speed
        self.pair = PairSide()  # a ring of two: which side the other robot is on

    def neighbour_range(self, side: str, stamp: float, r: float) -> None:
        """Take the target range of the neighbour ``ahead`` or ``behind``, or of a peer (m)."""
        self.target_ranges[side] = (stamp, r)

    def inter_range(self, side: str, stamp: float, d: float) -> None:
        """
        Take the range to the neighbour ``ahead`` or ``behind``, or to a peer (m).

        With ``inter_range_noise_std`` > 0 the range kept is the median of the last three
        (``robust``: no outlier passes) low-passed (time constant ``INTER_FILTER``:
        ``filtered``), from the first range after ``spacing_timeout`` without one.
        """
        p = self.params
        if p.inter_range_noise_std > 0.0:
            last, kept = self.distances[side]
            if stamp - last <= p.spacing_timeout:  # False for NaN: none yet
                recent = self.recent[side] = (self.recent[side] + [d])[-3:]
                d = filtered(kept, robust(recent), stamp - last)
            else:
                self.recent[side] = [d]
        self.distances[side] = (stamp, d)

    def _usable(self, key: str, r: float, now: float) -> bool:
        """Tell whether ``key``'s two data are fresh at ``now`` and make a triangle."""
        timeout = self.params.spacing_timeout
        (t_r, r_j), (t_d, _) = self.target_ranges[key], self.distances[key]
        fresh = now - t_r <= timeout and now - t_d <= timeout  # False for NaN
        # a target range of 0 is no triangle (the law of cosines divides by it)
        return fresh and r > 0.0 and r_j > 0.0

    def active(self, r: float, now: float) -> list[str]:
        """Return the peers usable at ``now`` in ring order (none without ``peers``)."""
        return [name for name in self.peers if self._usable(name, r, now)]

    def _age(self, key: str, now: float) -> float:
        """Return the age of ``key``'s older datum at ``now`` (s)."""
        return now - min(self.target_ranges[key][0], self.distances[key][0])

    def making_way(self, r: float, now: float) -> bool:
        """
        Tell whether the robot makes way at ``now``: a peer once heard is silent, some not.

        Only with ``peers`` and ``make_way_offset``; every call marks the active peers
        as heard.
        """
        if not self.peers or self.params.make_way_offset == 0.0:
            return False
        active = self.active(r, now)
        self.seen.update(active)
        return bool(active) and len(active) < len(self.seen)

    def law_params(self, r: float, now: float) -> Any:
        """
        Return the parameters the law runs on now: ``params``, or its making-way set.

        Making way, the law runs at ``make_way_speed`` until the range is half
        ``make_way_offset`` off the circle (``MADE_WAY``: clear of a robot stopped on it),
        then at ``linear_speed`` on to the new circle.
        """
        p = self.params
        if not self.making_way(r, now):
            self._made = False
            return p
        if not self._made and abs(r - p.desired_radius) >= MADE_WAY * abs(p.make_way_offset):
            self._made = True
        if self._way[0] is not p:
            self._way = (p, p.making_way(), p.making_way(slow=False))
        return self._way[2 if self._made else 1]

    def _gap(self, key: str, r: float) -> float:
        return gap(r, self.target_ranges[key][1], self.distances[key][1])

    def gaps(self, r: float, now: float) -> tuple[float, float]:
        """Return (gap ahead, gap behind) in rad for own range ``r``; NaN where stale or 0."""
        if self.peers:
            return self._ring_gaps(r, self.active(r, now))
        out = [self._gap(side, r) if self._usable(side, r, now) else math.nan
               for side in self.SIDES]
        return out[0], out[1]

    def _ring_gaps(self, r: float, active: list[str]) -> tuple[float, float]:
        """Return (gap ahead, gap behind) to the first and last of ``active`` (NaN: none)."""
        if not active:
            return math.nan, math.nan
        return self._gap(active[0], r), self._gap(active[-1], r)

    def factor(self, r: float, now: float) -> float:
        """
        Return the speed factor for own range ``r`` at ``now``.

        1 while a neighbour's data is stale (with ``peers``: while no peer is active); else
        the spacing law's factor (``noise_shaped`` with ``inter_range_noise_std`` > 0), at
        most ``min_speed_factor`` while the robot ahead (with ``peers``: any active peer
        of the ``ahead_half``) is closer than ``clearance``, and falling from
        ``min_speed_factor`` to 0 as the gap to it closes below ``overtake_gap``
        (``_held_back``).
        """
        p = self.params
        if p.spacing_gain == 0.0:
            return 1.0
        active = self.active(r, now) if self.peers else []
        ahead, behind = self._ring_gaps(r, active) if self.peers else self.gaps(r, now)
        if ahead != ahead or behind != behind:
            # making way, a robot that hears none of the peers it heard stands still: to
            # them it is silent, and they make way past it as past a robot that stopped
            return 0.0 if self.seen and p.make_way_offset != 0.0 else 1.0
        sigma = p.inter_range_noise_std
        lead = len(active) == 1 and self.own > active[0]  # a ring of two: this robot spaces it
        if lead:
            side = self.pair.side(now, ahead, abs(p.linear_speed) / self.target_ranges[
                active[0]][1], abs(p.linear_speed) / r)
            if side == 0.0:  # not known yet: faster than the other, to learn it
                f = min(PAIR_PROBE, p.max_speed_factor)
            elif self.pair.mean >= math.pi - PAIR_BAND:  # spaced as well as the gap tells
                f = 1.0
            else:  # the angle counter-clockwise to the other, and the rest of the circle
                alpha = ahead if side > 0.0 else 2.0 * math.pi - ahead
                f = spacing_factor(alpha, 2.0 * math.pi - alpha, p.spacing_gain,
                                   p.min_speed_factor, p.max_speed_factor)
        elif len(active) == 1:  # the other robot of a ring of two spaces it
            f = 1.0
        elif sigma > 0.0:
            noise = gap_noise(sigma, r, ahead, behind)
            f = spacing_factor(noise_shaped(ahead - behind, p.spacing_gain,
                                            effective_gain(p, noise), NOISE_BAND * noise),
                               0.0, p.spacing_gain, p.min_speed_factor, p.max_speed_factor)
        else:
            f = spacing_factor(ahead, behind, p.spacing_gain, p.min_speed_factor,
                               p.max_speed_factor)
        yielded = ahead_half(active, self.own) if self.peers else ['ahead']
        hold = self.peers and p.make_way_offset != 0.0
        for key in yielded:
            if hold and self._age(key, now) > HOLD_AGE:
                return 0.0
            if self.distances[key][1] < p.clearance:
                f = min(f, p.min_speed_factor)
            if p.overtake_gap > 0.0:
                f = min(f, self._held_back(r, key, self._gap(key, r)))
        if lead:
            self.pair.sent(f)
        return f

    def _held_back(self, r: float, key: str, ahead: float) -> float:
        """
        Return the most the factor may be with the gap ``ahead`` (rad) to ``key``: no overtaking.

        ``min_speed_factor`` x gap / ``overtake_gap`` below ``overtake_gap``, so a robot
        waits (a time rescaling by 0: it stands still, its barrier argument intact) rather
        than pass the robot ahead, which would fold the ring (close it twice round the
        target, a balanced state the spacing law cannot undo); robots set down at
        different ranges, the inner turning faster round the target, otherwise overtake in
        the first seconds (docs/fleet.md). With a noisy radio the gap is the one a range
        ``OVERTAKE_SIGMAS`` sigma shorter gives: between robots at different ranges near
        one bearing the range hardly tells the gap, and then the robot waits.
        """
        p = self.params
        near = ahead
        if p.inter_range_noise_std > 0.0:
            shorter = self.distances[key][1] - OVERTAKE_SIGMAS * p.inter_range_noise_std
            near = gap(r, self.target_ranges[key][1], max(shorter, 0.0))
        if near >= p.overtake_gap:
            return math.inf
        return p.min_speed_factor * near / p.overtake_gap


class PairSide:
    """
    Which side the other robot of a ring of two is on, learnt from this robot's own speed.

    Two robots give one unsigned gap theta in [0, pi], the same whichever is ahead (the
    mirror image). The robot that spaces the pair (the greater name) knows its own factor:
    over each ``PAIR_WINDOW`` it adds up what its own and the other's angular rates round
    the target change the counter-clockwise angle alpha to the other by (the other at
    factor 1: ``|v| / r_j - f |v| / r``), and averages theta (near pi the law of cosines
    is steep: one gap is several degrees noisy there). Where that change is at least
    ``PAIR_MIN_CHANGE`` and the mean theta moved from the last window's by at least half of it
    (no fold at 0 or pi), theta moved with alpha (the other is within half a circle ahead:
    +1) or against it (-1). Otherwise the last answer stands (0: none yet, or the pair is
    new: no call for ``PAIR_WINDOW``).
    """

    def __init__(self) -> None:
        self.sign = 0.0
        self._start = math.nan  # when the window began
        self._sum = self._n = 0.0  # theta summed over the window, and how many
        self.mean = math.nan  # the last window's mean theta (rad)
        self._last = math.nan  # time of the last call
        self._expected = 0.0  # alpha's change over the window by the rates (rad)
        self._rate = 0.0  # the own angular rate f |v| / r, f the last sent
        self._own = 0.0  # |v| / r of the last call

    def side(self, now: float, theta: float, other_rate: float, own_rate: float) -> float:
        """
        Return +1, -1 or 0 (unknown) for the gap ``theta`` (rad) at ``now`` (s).

        ``other_rate``, ``own_rate``: |v| / r_j and |v| / r (rad/s, at factor 1).
        """
        if not now - self._last <= PAIR_WINDOW:  # the first call, or the pair is new
            self.sign = 0.0  # what an earlier pair told is void
            self._start, self.mean = now, math.nan
            self._sum = self._n = self._expected = 0.0
        else:
            self._expected += (other_rate - self._rate) * (now - self._last)
        self._sum += theta
        self._n += 1.0
        if now - self._start >= PAIR_WINDOW:
            mean, expected = self._sum / self._n, self._expected
            change = mean - self.mean  # NaN in the first window: no answer
            if abs(expected) >= PAIR_MIN_CHANGE and abs(change) >= 0.5 * abs(expected):
                self.sign = math.copysign(1.0, change * expected)
            self._start, self.mean = now, mean
            self._sum = self._n = self._expected = 0.0
        self._last = now
        self._own = own_rate
        return self.sign

    def sent(self, factor: float) -> None:
        """Take the factor this robot runs at until the next call."""
        self._rate = factor * self._own
