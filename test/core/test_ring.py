"""The ring's gaps from ranges (law of cosines) and the spacing speed factor (core.ring)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core import ring
from circumnav_ros.core.ring import gap, Spacing, spacing_factor


@pytest.mark.parametrize('a, b, r_a, r_b', [(0.0, 2.0944, 0.75, 0.75), (0.3, 1.2, 0.6, 1.1),
                                            (1.0, 1.0 + math.pi - 1e-6, 0.8, 0.7),
                                            (2.0, 2.0, 0.9, 0.5)])
def test_the_gap_is_the_angle_at_the_target(a, b, r_a, r_b):
    """Two robots at polar angles a, b around a target at (0.3, -0.2): their gap |a - b|."""
    tx, ty = 0.3, -0.2
    pa = np.array([tx + r_a * math.cos(a), ty + r_a * math.sin(a)])
    pb = np.array([tx + r_b * math.cos(b), ty + r_b * math.sin(b)])
    d = float(np.hypot(*(pa - pb)))
    assert gap(r_a, r_b, d) == pytest.approx(abs(b - a), abs=1e-6)
    assert gap(np.array([r_a]), np.array([r_b]), np.array([d]), np)[0] == \
        pytest.approx(gap(r_a, r_b, d), abs=1e-15)


def test_a_gap_beyond_half_a_turn_reads_as_its_complement():
    d = 2.0 * 0.75 * math.sin(0.5 * 4.0)  # chord of a 4 rad gap on the circle
    assert gap(0.75, 0.75, d) == pytest.approx(2.0 * math.pi - 4.0, abs=1e-12)


def test_inconsistent_ranges_give_a_collinear_gap_not_nan():
    assert gap(0.75, 0.75, 1.6) == pytest.approx(math.pi)   # d > r_i + r_j: pi
    assert gap(0.75, 0.70, 0.0) == pytest.approx(0.0)       # d < |r_i - r_j|: 0
    assert math.isfinite(gap(0.75, 0.75, 0.0))


def test_the_spacing_factor_moves_the_crowded_robot_and_is_bounded():
    assert spacing_factor(2.0944, 2.0944, 0.5, 0.5, 1.5) == 1.0  # even: v
    assert spacing_factor(2.5, 1.5, 0.2, 0.5, 1.5) == pytest.approx(1.2)  # room ahead: faster
    assert spacing_factor(1.5, 2.5, 0.2, 0.5, 1.5) == pytest.approx(0.8)
    assert spacing_factor(3.0, 0.1, 1.0, 0.5, 1.5) == 1.5
    assert spacing_factor(0.1, 3.0, 1.0, 0.5, 1.5) == 0.5
    arr = spacing_factor(np.array([3.0, 0.1]), np.array([0.1, 3.0]), 1.0, 0.5, 1.5, np)
    np.testing.assert_array_equal(arr, [1.5, 0.5])


def test_speed_spacing_equalises_the_gaps_of_a_ring():
    """Three robots on the circle at v_i = v factor_i: the gaps converge to 2 pi / 3."""
    angles = np.array([0.0, 0.5, 1.4])  # counter-clockwise order 0 -> 1 -> 2 -> 0
    v, d, dt = 0.5, 0.75, 0.01
    for _ in range(6000):  # 60 s
        ahead = (np.roll(angles, -1) - angles) % (2 * math.pi)
        behind = (angles - np.roll(angles, 1)) % (2 * math.pi)
        angles = angles + v / d * spacing_factor(ahead, behind, 0.5, 0.5, 1.5, np) * dt
    gaps = (np.roll(angles, -1) - angles) % (2 * math.pi)
    np.testing.assert_allclose(gaps, 2 * math.pi / 3, atol=1e-3)


def test_a_neighbour_target_range_of_zero_is_no_gap_and_no_crash():
    """The law of cosines divides by both target ranges: 0 is no triangle, the robot alone."""
    p = ControllerParams()
    spacing = Spacing(p)
    for side, r_j in (('ahead', 0.0), ('behind', 0.75)):
        spacing.neighbour_range(side, 1.0, r_j)
        spacing.inter_range(side, 1.0, 0.3)
    ahead, behind = spacing.gaps(0.75, 1.0)
    assert math.isnan(ahead) and behind == pytest.approx(gap(0.75, 0.75, 0.3))
    assert spacing.factor(0.75, 1.0) == 1.0


def chord(gap_rad: float, r: float = 0.75) -> float:
    """Return the distance between two robots on the circle of radius r, gap_rad apart."""
    return 2.0 * r * math.sin(0.5 * gap_rad)


def spaced(params: ControllerParams, ahead: float, behind: float, now: float = 1.0,
           r: float = 0.75) -> Spacing:
    """Return a Spacing that heard both neighbours on the circle at these gaps at ``now``."""
    spacing = Spacing(params)
    for side, g in (('ahead', ahead), ('behind', behind)):
        spacing.neighbour_range(side, now, r)
        spacing.inter_range(side, now, chord(g, r))
    return spacing


def test_a_robot_waits_rather_than_overtake_the_one_ahead():
    """Below overtake_gap the factor falls from min_speed_factor to 0 at a gap of 0."""
    p = ControllerParams(clearance=0.0)  # the gap rule alone
    g = p.overtake_gap
    assert spaced(p, 2.0 * g, 2.0 * g).factor(0.75, 1.0) == 1.0  # balanced, clear ahead
    for fraction in (0.75, 0.5, 0.1):
        factor = spaced(p, fraction * g, 2.0 * g).factor(0.75, 1.0)
        assert factor == pytest.approx(p.min_speed_factor * fraction, rel=1e-6)
    assert spaced(p, 0.0, 2.0 * g).factor(0.75, 1.0) == 0.0  # on its bearing: it stands
    off = p.with_changes(overtake_gap=0.0)
    assert spaced(off, 0.1 * g, 2.0 * g).factor(0.75, 1.0) == p.min_speed_factor


def test_two_robots_at_one_bearing_and_different_ranges_are_held_apart():
    """The inner one (faster round the target) waits behind the outer one ahead of it."""
    p = ControllerParams(clearance=0.0)
    spacing = Spacing(p)
    spacing.neighbour_range('ahead', 1.0, 1.3)
    spacing.inter_range('ahead', 1.0, math.hypot(1.3 - 0.6 * math.cos(0.05),
                                                 0.6 * math.sin(0.05)))  # 0.05 rad ahead
    spacing.neighbour_range('behind', 1.0, 0.75)
    spacing.inter_range('behind', 1.0, 0.5)
    assert spacing.factor(0.6, 1.0) == pytest.approx(p.min_speed_factor * 0.05 / 0.26,
                                                     rel=1e-6)


def test_with_a_noisy_radio_the_gap_ahead_is_taken_at_its_shortest():
    """
    Near one bearing at different ranges a range hardly tells the gap: 0.5 sigma shorter.

    The robot ahead is 0.35 rad ahead (beyond overtake_gap) at another range; with 10 cm
    noise the gap could be 0.18 rad, so the robot slows; with exact ranges it does not.
    """
    exact = ControllerParams(clearance=0.0, spacing_gain=0.0001)
    noisy = exact.with_changes(inter_range_noise_std=0.1)
    factors = []
    for p in (exact, noisy):
        spacing = Spacing(p)
        spacing.neighbour_range('ahead', 1.0, 1.2)
        spacing.inter_range('ahead', 1.0, math.sqrt(0.6 ** 2 + 1.2 ** 2
                                                    - 2 * 0.6 * 1.2 * math.cos(0.35)))
        spacing.neighbour_range('behind', 1.0, 0.6)
        spacing.inter_range('behind', 1.0, chord(0.35, 0.6))
        factors.append(spacing.factor(0.6, 1.0))
    assert factors[0] == pytest.approx(1.0, abs=1e-3)
    assert factors[1] < 0.75 * exact.min_speed_factor


def test_a_noisy_inter_range_is_the_median_of_three_low_passed():
    """An outlier (longer, alone) never passes; a fast true change is followed one range late."""
    p = ControllerParams(inter_range_noise_std=0.1)
    spacing = Spacing(p)
    spacing.inter_range('ahead', 0.0, 0.7)  # the first: taken as it is
    assert spacing.distances['ahead'] == (0.0, 0.7)
    weight = -math.expm1(-0.1 / ring.INTER_FILTER)
    spacing.inter_range('ahead', 0.1, 1.7)  # an NLOS outlier 1 m long: of two, the shorter
    assert spacing.distances['ahead'] == (0.1, 0.7)
    spacing.inter_range('ahead', 0.2, 0.72)  # median of 0.7, 1.7, 0.72
    assert spacing.distances['ahead'][1] == pytest.approx(0.7 + weight * 0.02)
    spacing.inter_range('ahead', 5.0, 0.9)  # after spacing_timeout: afresh
    assert spacing.distances['ahead'] == (5.0, 0.9)
    assert [ring.robust(v) for v in ([0.5], [0.6, 0.4], [0.3, 0.9, 0.5], [0.9, 0.3, 0.5],
                                     [0.5, 0.3, 0.9])] == [0.5, 0.4, 0.5, 0.5, 0.5]
    quiet = Spacing(ControllerParams(inter_range_noise_std=0.001))
    for k in range(30):  # robots moving apart at 1 m/s: followed, whatever sigma
        quiet.inter_range('ahead', 0.1 * k, 0.3 + 0.1 * k)
    lag = 0.1 + 0.1 * (1.0 - weight) / weight  # the median's range, then the low-pass's
    assert quiet.distances['ahead'][1] == pytest.approx(3.2 - lag, abs=0.01)
    exact = Spacing(ControllerParams())
    exact.inter_range('ahead', 0.0, 0.7)
    exact.inter_range('ahead', 0.1, 1.7)
    assert exact.distances['ahead'] == (0.1, 1.7)  # 0: the raw ranges, as before


def test_a_noisy_radio_lowers_the_gain_near_balance_and_keeps_it_beyond():
    """The gaps' noise sets the low gain; a large error (a transient) meets the whole gain."""
    p = ControllerParams(inter_range_noise_std=0.1, clearance=0.0, overtake_gap=0.0)
    noise = ring.gap_noise(0.1, 0.75, 1.0472, 1.0472)
    assert noise == pytest.approx(0.1 / (0.75 * math.cos(0.5236)))  # 60 deg gaps
    low = ring.effective_gain(p, noise)
    assert low == pytest.approx(ring.NOISE_GAIN / noise ** 2) and low < p.spacing_gain
    assert ring.effective_gain(p, 0.0) == p.spacing_gain
    assert ring.effective_gain(p, 1e-4) == p.spacing_gain  # a quiet radio: the gain as set
    band = ring.NOISE_BAND * noise
    small = 0.5 * band
    assert p.spacing_gain * ring.noise_shaped(small, p.spacing_gain, low, band) == \
        pytest.approx(low * small)
    big = band + 0.4
    assert p.spacing_gain * ring.noise_shaped(big, p.spacing_gain, low, band) == \
        pytest.approx(low * band + p.spacing_gain * 0.4)
    assert ring.noise_shaped(-big, p.spacing_gain, low, band) == \
        -ring.noise_shaped(big, p.spacing_gain, low, band)
    # in the spacing: a small imbalance moves the robot by the low gain only
    ahead, behind = 1.0472 + 0.5 * small, 1.0472 - 0.5 * small
    factor = spaced(p, ahead, behind).factor(0.75, 1.0)
    assert factor - 1.0 == pytest.approx(low * small, rel=1e-3)


# --- all-pairs ranging: peers ---------------------------------------------------------------

NAMES = [f'robot{i}' for i in range(6)]


def _ring_data(spacing: Spacing, bearings: dict[str, tuple[float, float]], own: float,
               r: float, stamp: float) -> None:
    """Give ``spacing`` each peer's (bearing, target range) as heard from ``own`` at ``r``."""
    for name, (bearing, r_j) in bearings.items():
        d = math.sqrt(r * r + r_j * r_j - 2.0 * r * r_j * math.cos(bearing - own))
        spacing.neighbour_range(name, stamp, r_j)
        spacing.inter_range(name, stamp, d)


def test_the_ring_order_starts_after_the_robot_itself_or_with_the_list():
    assert ring.ring_order(NAMES, 'robot2') == ('robot3', 'robot4', 'robot5', 'robot0',
                                                'robot1')
    assert ring.ring_order(NAMES, 'robot5') == tuple(NAMES[:5])
    assert ring.ring_order(['b', 'c', 'a'], 'x') == ('b', 'c', 'a')  # not in it: the others


@pytest.mark.parametrize('robots', [2, 3, 4, 5, 6, 10])
def test_of_every_pair_exactly_one_yields_to_the_other(robots):
    names = NAMES[:robots] if robots <= 6 else [f'robot{i}' for i in range(robots)]
    yields = {own: set(ring.ahead_half(ring.ring_order(names, own), own)) for own in names}
    for a in names:
        for b in names:
            if a < b:
                assert (b in yields[a]) != (a in yields[b]), (a, b)
    # the robot just ahead is always yielded to (robots >= 3), the one just behind never
    if robots >= 3:
        for own in names:
            order = ring.ring_order(names, own)
            assert order[0] in yields[own] and order[-1] not in yields[own]


def test_peers_give_the_gaps_to_the_nearest_active_robots_in_ring_order():
    p = ControllerParams()
    spacing = Spacing(p, NAMES, 'robot0')
    step = 2.0 * math.pi / 6
    bearings = {name: (i * step, 0.75) for i, name in enumerate(NAMES) if i}
    _ring_data(spacing, bearings, 0.0, 0.75, 1.0)
    assert spacing.active(0.75, 1.0) == NAMES[1:]
    assert spacing.gaps(0.75, 1.0) == pytest.approx((step, step))
    assert spacing.factor(0.75, 1.0) == pytest.approx(1.0)
    # robot1 goes silent: robot2 is the robot ahead, the gap ahead twice the one behind
    del bearings['robot1']
    _ring_data(spacing, bearings, 0.0, 0.75, 1.0 + p.spacing_timeout + 0.1)
    now = 1.0 + p.spacing_timeout + 0.1
    assert spacing.active(0.75, now) == NAMES[2:]
    assert spacing.gaps(0.75, now) == pytest.approx((2.0 * step, step))
    assert spacing.factor(0.75, now) == pytest.approx(
        spacing_factor(2.0 * step, step, p.spacing_gain, p.min_speed_factor,
                       p.max_speed_factor))
    # every peer silent: the robot circles alone
    assert spacing.factor(0.75, now + p.spacing_timeout + 0.1) == 1.0


def test_peers_as_neighbours_give_the_neighbour_modes_factor():
    """Three robots: the peers are the two neighbours, the factor the same bit for bit."""
    p = ControllerParams()
    rng = np.random.default_rng(3)
    for _ in range(50):
        r, b1, b2 = 0.75 + 0.1 * rng.standard_normal(), *np.sort(rng.uniform(0.1, 6.2, 2))
        r1, r2 = 0.75 + 0.1 * rng.standard_normal(2)
        peers = Spacing(p, NAMES[:3], 'robot0')
        _ring_data(peers, {'robot1': (b1, r1), 'robot2': (b2, r2)}, 0.0, r, 2.0)
        sides = Spacing(p)
        _ring_data(sides, {'ahead': (b1, r1), 'behind': (b2, r2)}, 0.0, r, 2.0)
        assert peers.factor(r, 2.0) == sides.factor(r, 2.0)


def test_clearance_and_overtake_hold_for_every_robot_ahead_not_behind():
    """A robot two places ahead, close by (a fold): the factor is held back; behind: not."""
    p = ControllerParams()
    step = 2.0 * math.pi / 6
    bearings = {name: (i * step, 0.75) for i, name in enumerate(NAMES) if i}
    free = Spacing(p, NAMES, 'robot0')
    _ring_data(free, bearings, 0.0, 0.75, 1.0)
    crowded = Spacing(p, NAMES, 'robot0')
    ahead = dict(bearings, robot2=(0.1, 0.75))  # robot2 just ahead, at 0.075 m
    _ring_data(crowded, ahead, 0.0, 0.75, 1.0)
    assert crowded.factor(0.75, 1.0) <= p.min_speed_factor * 0.1 / p.overtake_gap + 1e-12
    behind = Spacing(p, NAMES, 'robot0')
    _ring_data(behind, dict(bearings, robot4=(-0.1, 0.75)), 0.0, 0.75, 1.0)  # yields to us
    assert behind.factor(0.75, 1.0) == pytest.approx(free.factor(0.75, 1.0))


def test_making_way_holds_for_a_silent_peer_ahead_then_runs_the_outer_circle_slowly():
    """A peer ahead goes silent: held still after HOLD_AGE, then the circle 0.3 m out."""
    p = ControllerParams(make_way_offset=0.3)
    step = 2.0 * math.pi / 6
    bearings = {name: (i * step, 0.75) for i, name in enumerate(NAMES) if i}
    spacing = Spacing(p, NAMES, 'robot0')
    _ring_data(spacing, bearings, 0.0, 0.75, 1.0)
    assert spacing.law_params(0.75, 1.0) is p
    assert spacing.factor(0.75, 1.0) == pytest.approx(1.0)
    # robot1 (just ahead) stops talking at 1.0 s; the others go on
    rest = {k: v for k, v in bearings.items() if k != 'robot1'}
    t = 1.0
    while t < 1.0 + p.spacing_timeout + 0.05:
        t += 0.01
        _ring_data(spacing, rest, 0.0, 0.75, t)
        held = spacing.factor(0.75, t)
        way = spacing.law_params(0.75, t)
        if t - 1.0 <= ring.HOLD_AGE:
            assert held > 0.0 and way is p
        elif t - 1.0 <= p.spacing_timeout:
            assert held == 0.0 and way is p  # held still: it may have stopped ahead
    assert way.desired_radius == pytest.approx(1.05) and way.linear_speed == 0.07
    assert spacing.law_params(0.75, t) is way  # the one set, not rebuilt
    assert held > 0.0  # out of the ring: no longer held
    # it is heard again: back on the circle as set
    _ring_data(spacing, bearings, 0.0, 0.75, t + 0.01)
    assert spacing.law_params(0.75, t + 0.01) is p


def test_a_silent_peer_behind_holds_nobody_and_without_an_offset_nothing_changes():
    step = 2.0 * math.pi / 6
    bearings = {name: (i * step, 0.75) for i, name in enumerate(NAMES) if i}
    rest = {k: v for k, v in bearings.items() if k != 'robot5'}  # the one behind
    for offset, way_after in ((0.3, True), (0.0, False)):
        p = ControllerParams(make_way_offset=offset)
        spacing = Spacing(p, NAMES, 'robot0')
        _ring_data(spacing, bearings, 0.0, 0.75, 1.0)
        spacing.law_params(0.75, 1.0)
        _ring_data(spacing, rest, 0.0, 0.75, 1.5)
        assert spacing.factor(0.75, 1.5) > 0.0
        _ring_data(spacing, rest, 0.0, 0.75, 2.5)
        assert (spacing.law_params(0.75, 2.5) is not p) == way_after
    # every peer silent (its own radio): alone, on the circle as set
    spacing = Spacing(ControllerParams(make_way_offset=0.3), NAMES, 'robot0')
    _ring_data(spacing, bearings, 0.0, 0.75, 1.0)
    spacing.law_params(0.75, 1.0)
    assert spacing.law_params(0.75, 5.0) is spacing.params


def test_the_circle_made_way_on_must_be_a_valid_design():
    p = ControllerParams(make_way_offset=-0.2)
    assert p.making_way().desired_radius == pytest.approx(0.55)
    with pytest.raises(ValueError, match='make_way_offset: the circle it makes way on'):
        ControllerParams(make_way_offset=0.7)  # 1.45 m: beyond r_o


def test_making_way_a_robot_that_hears_none_of_its_peers_stands_still():
    """Its radio failed: to the others it is silent, and they make way past it as stopped."""
    step = 2.0 * math.pi / 6
    bearings = {name: (i * step, 0.75) for i, name in enumerate(NAMES) if i}
    for offset, alone in ((0.3, 0.0), (0.0, 1.0)):
        spacing = Spacing(ControllerParams(make_way_offset=offset), NAMES, 'robot0')
        assert ring.spaced(spacing, _Core(spacing.params), 0.75, 0.5) == 1.0  # none heard yet
        _ring_data(spacing, bearings, 0.0, 0.75, 1.0)
        core = _Core(spacing.params)
        ring.spaced(spacing, core, 0.75, 1.0)
        assert ring.spaced(spacing, core, 0.75, 5.0) == alone
        assert core.params is spacing.params  # on its own circle: it makes no way itself


class _Core:
    """A stand-in for the RangeController ``spaced`` retunes."""

    def __init__(self, params) -> None:
        self.params = params

    def retune(self, params) -> None:
        self.params = params


@pytest.mark.parametrize('alpha, side', [(1.0, 1.0), (2.0 * math.pi - 1.0, -1.0),
                                         (3.0, 1.0), (3.4, -1.0)])
def test_in_a_ring_of_two_the_leader_learns_the_side_from_its_own_speed(alpha, side):
    """The unsigned gap moves with the angle counter-clockwise to the other, or against it."""
    pair = ring.PairSide()
    v, r, dt = 0.5, 0.75, 0.01
    assert pair.side(0.0, min(alpha, 2.0 * math.pi - alpha), v / r, v / r) == 0.0
    for k in range(1, 200):
        pair.sent(ring.PAIR_PROBE)  # faster than the other: alpha closes
        alpha -= (ring.PAIR_PROBE - 1.0) * v / r * dt
        got = pair.side(k * dt, min(alpha, 2.0 * math.pi - alpha), v / r, v / r)
    assert got == side


def test_in_a_ring_of_two_the_side_is_kept_where_the_gap_does_not_tell():
    """Both at one speed, or the gap folding at pi within the window: the last answer stands."""
    pair = ring.PairSide()
    v, r, dt = 0.5, 0.75, 0.01
    alpha = 1.0
    for k in range(160):
        pair.sent(1.3)
        alpha -= 0.3 * v / r * dt
        pair.side(k * dt, alpha, v / r, v / r)
    assert pair.sign == 1.0
    for k in range(160, 300):  # the same speed: no change of the gap, no evidence
        pair.sent(1.0)
        pair.side(k * dt, alpha, v / r, v / r)
    assert pair.sign == 1.0
    alpha = math.pi - 0.05  # slower across the fold at pi: theta rises, then falls back
    for k in range(300, 351):  # one window
        pair.sent(0.7)
        alpha += 0.3 * v / r * dt
        pair.side(k * dt, min(alpha, 2.0 * math.pi - alpha), v / r, v / r)
    assert pair.sign == 1.0


def test_a_new_pair_forgets_the_side_an_earlier_one_told():
    """A silence longer than PAIR_WINDOW (another ring of two later): the side is unknown."""
    pair = ring.PairSide()
    v, r, dt, alpha = 0.5, 0.75, 0.01, 1.0
    for k in range(160):
        pair.sent(1.3)
        alpha -= 0.3 * v / r * dt
        pair.side(k * dt, alpha, v / r, v / r)
    assert pair.sign == 1.0
    assert pair.side(10.0, alpha, v / r, v / r) == 0.0
