"""The margin probe (core.probe): its equations, and the controller's state machine of it."""
from __future__ import annotations

import math

import numpy as np
import pytest

from circumnav_ros.core import probe
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.law import Law
from circumnav_ros.core.range_controller import Command, RangeController

# config/khepera_iv.yaml's design with the mocap_wifi envelope: law barriers 3.5 cm in
NOISY = dict(k1=3.0, k2=1.0, kappa=4.0, range_noise_std=0.01, max_delay=0.13)


def _loop_ranges(bearing: float, rho: float, turn: float, lin: float, centre: float,
                 n: int, noise: float = 0.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Ranges of a robot on a loop (heading theta from 0) whose centre lies ``centre`` away."""
    theta = np.linspace(0.0, 2.0 * math.pi * n / (n - 1), n) * math.copysign(1.0, turn)
    c = centre * np.array([math.cos(bearing), math.sin(bearing)])
    k = lin / turn  # p(theta) = c + (v / omega) (sin theta, -cos theta)
    x, y = c[0] + k * np.sin(theta), c[1] - k * np.cos(theta)
    r = np.hypot(x, y) + noise * np.random.default_rng(seed).standard_normal(n)
    return theta, r


@pytest.mark.parametrize('bearing', [0.3, 2.0, -2.5])
@pytest.mark.parametrize('turn, lin', [(1.0, 0.02), (-1.0, 0.02), (1.0, -0.02)])
def test_the_fit_finds_the_bearing_of_the_target_from_one_loop(bearing, turn, lin):
    """A loop's ranges give g, the target-to-robot direction, and the loop's radius."""
    theta, r = _loop_ranges(bearing, abs(lin / turn), turn, lin, 1.0, 200)
    sums = (0.0,) * probe.SUMS
    for t, ri in zip(theta, r):
        sums = probe.accumulate(sums, t, ri)
    phi, amplitude, r_c = probe.fit(sums, turn, lin)
    assert probe.wrap(phi - bearing) == pytest.approx(0.0, abs=2e-3)
    assert amplitude == pytest.approx(abs(lin / turn), rel=0.01)
    assert r_c == pytest.approx(1.0, abs=1e-3)  # the loop's centre, 1 m from the target


def test_the_fit_holds_its_bearing_under_noise_at_the_samples_it_asks_for():
    """samples_needed: at SNR 3 the bearing's error stays well under the leg's BLEND."""
    sigma, rho = 0.062, 0.02
    n = int(math.ceil(probe.samples_needed(rho, sigma)))
    errors = []
    for seed in range(40):
        theta, r = _loop_ranges(1.0, rho, 1.0, rho, 1.2, n, sigma, seed)
        sums = (0.0,) * probe.SUMS
        for t, ri in zip(theta, r):
            sums = probe.accumulate(sums, t, ri)
        errors.append(abs(probe.wrap(probe.fit(sums, 1.0, rho)[0] - 1.0)))
    assert np.percentile(errors, 95) < probe.BLEND + math.pi / 4.0
    assert np.median(errors) < 0.4


def test_the_leg_heads_back_in_and_towards_the_circling_direction():
    """Inner: out along phi, BLEND towards the tangent; outer: in; backwards: turned round."""
    phi = 0.4
    assert probe.leg_heading(phi, -1.0, 1.0) == pytest.approx(phi + probe.BLEND)
    assert probe.leg_heading(phi, 1.0, 1.0) == pytest.approx(phi + math.pi - probe.BLEND)
    assert probe.wrap(probe.leg_heading(phi, -1.0, -1.0)) == pytest.approx(
        probe.wrap(phi - probe.BLEND + math.pi))


def test_the_loop_stays_inside_the_annulus_whatever_the_heading():
    """The loop's diameter 2 rho is under the sure gap (the gap less 2 sd of its mean)."""
    p = ControllerParams(**NOISY)
    sd = 0.002
    for mean in (0.51, 0.52, 0.534):
        rho = probe.radius(mean, -1.0, sd, p)
        assert 2.0 * rho < probe.gap(mean, -1.0, p) - 2.0 * sd
    assert probe.radius(0.503, -1.0, sd, p) == probe.RHO_FLOOR


def _drive(c: RangeController, r: float, dt: float, n: int) -> list[Command]:
    out = []
    for k in range(n):
        cmd = c.update(k * dt, r)
        assert isinstance(cmd, Command)
        out.append(cmd)
    return out


def test_beyond_a_law_barrier_the_probe_waits_then_loops_instead_of_turning_in_place():
    """A range held 1 cm beyond the inner law barrier: after SETTLE, WAIT still, then a loop."""
    p = ControllerParams(**NOISY)
    lo = p.desired_radius - p.delta_a
    c = RangeController(p)
    cmds = _drive(c, lo - 0.01, 0.01, 300)
    settle = int(probe.SETTLE / 0.01)
    assert all(cmd.probe == probe.LAW for cmd in cmds[:settle])
    assert cmds[settle - 1].linear < 1e-3  # the law at its barrier: (nearly) in place
    phases = [cmd.probe for cmd in cmds]
    waits = phases.count(probe.WAIT)
    assert waits >= probe.WAIT_MIN - 1
    assert all(cmd.linear == cmd.angular == 0.0 for cmd in cmds if cmd.probe == probe.WAIT)
    loop = cmds[phases.index(probe.LOOP)]
    # the gap, known to sigma / sqrt(n) after n ranges, sets the loop's radius
    rho = probe.radius(lo - 0.01, -1.0, 0.01 / math.sqrt(waits + 1), p)
    assert 2.0 * rho < probe.gap(lo - 0.01, -1.0, p)
    assert loop.angular == -probe.turn_rate(p)  # the inner barrier's way
    assert loop.linear == pytest.approx(probe.turn_rate(p) * rho)


def test_a_segment_leaves_the_robot_part_of_the_gap_whatever_the_heading():
    """SEGMENT of the sure gap at a time; progress only when the range moved circlewards."""
    p = ControllerParams(**NOISY)
    for mean in (0.51, 0.52, 0.53):
        assert probe.segment(mean, -1.0, 0.002, p) <= probe.SEGMENT * probe.gap(mean, -1.0, p)
    assert probe.progress(0.53, 0.001, 0.52, 0.001, -1.0)      # inner: a longer range
    assert not probe.progress(0.51, 0.001, 0.52, 0.001, -1.0)
    assert probe.progress(1.35, 0.001, 1.36, 0.001, 1.0)       # outer: a shorter one


def test_an_exact_range_never_probes():
    """range_noise_std 0: the law of earlier releases, bit for bit (the probe is off)."""
    p = ControllerParams(k1=3.0, k2=1.0, kappa=4.0)
    lo = p.desired_radius - p.delta_a
    cmds = _drive(RangeController(p), lo - 0.005, 0.01, 400)
    assert all(cmd.probe == probe.LAW for cmd in cmds)


def test_a_range_beyond_the_barrier_stops_the_probe_for_one_sample_and_it_goes_on():
    """At the annulus's barrier the command is zero (the stop), and the loop resumes after."""
    p = ControllerParams(**NOISY)
    lo = p.desired_radius - p.delta_a
    c = RangeController(p)
    _drive(c, lo - 0.01, 0.01, 150)
    assert c._phase == probe.LOOP
    stop = c.update(1.5, p.safe_radius - 0.001)
    assert isinstance(stop, Command) and stop.stopped and stop.linear == stop.angular == 0.0
    after = c.update(1.51, lo - 0.01)
    assert isinstance(after, Command) and after.probe == probe.LOOP and after.linear > 0.0


def test_a_silence_longer_than_range_timeout_begins_the_probe_afresh():
    """The watchdog stopped the robot: the dead-reckoned heading is void, the law first."""
    p = ControllerParams(**NOISY)
    lo = p.desired_radius - p.delta_a
    c = RangeController(p)
    _drive(c, lo - 0.01, 0.01, 150)
    after = c.update(1.5 + 2.0 * p.range_timeout, lo - 0.01)
    assert isinstance(after, Command) and after.probe == probe.LAW


# the start probe (start_probe_radius): config/fleet_6.yaml's design, a loop of 2 cm
START = dict(k1=3.0, k2=1.0, kappa=4.0, max_turn_rate=2.0, start_probe_radius=0.02)


def _unicycle(c: RangeController, x: float, y: float, yaw: float, seconds: float,
              dt: float = 0.01, silent: tuple[float, float] = (0.0, 0.0)
              ) -> list[tuple[float, float, float, float, Command]]:
    """Drive a unicycle (exact arcs) around a target at the origin by ``c``'s commands."""
    out = []
    v = w = 0.0
    for k in range(int(round(seconds / dt))):
        t = k * dt
        if not silent[0] <= t < silent[1]:
            cmd = c.update(t, math.hypot(x, y))
            assert isinstance(cmd, Command)
            out.append((t, x, y, yaw, cmd))
            v, w = cmd.linear, cmd.angular
        x, y, yaw = _arc(x, y, yaw, v, w, dt)
    return out


def _arc(x: float, y: float, yaw: float, v: float, w: float, dt: float
         ) -> tuple[float, float, float]:
    """Return the pose after dt at (v, w): the exact arc."""
    if abs(w) > 1e-12:
        return (x + v / w * (math.sin(yaw + w * dt) - math.sin(yaw)),
                y - v / w * (math.cos(yaw + w * dt) - math.cos(yaw)), yaw + w * dt)
    return x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt, yaw + w * dt


def _tangent_error(x: float, y: float, yaw: float) -> float:
    """Return the heading's angle from the counter-clockwise tangent at (x, y) (rad)."""
    return abs(probe.wrap(yaw - math.atan2(y, x) - 0.5 * math.pi))


@pytest.mark.parametrize('r0', [0.6, 0.9, 1.3])
@pytest.mark.parametrize('heading', np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False))
def test_the_start_probe_turns_the_robot_to_the_circling_direction_from_any_heading(
        r0, heading):
    """A loop near where it was set down, a turn in place, then the law: along the tangent."""
    p = ControllerParams(**START)
    run = _unicycle(RangeController(p), r0, 0.0, heading, 12.0)
    law_at = next(k for k, row in enumerate(run) if row[4].probe == probe.LAW)
    t, x, y, yaw, cmd = run[law_at]
    assert t >= probe.start_time(probe.turn_rate(p))  # every robot starts the law together
    assert cmd.linear > 2.0 * probe.turn_rate(p) * 0.02  # the law's speed, not the loop's
    assert _tangent_error(x, y, yaw) < math.radians(5.0)
    # until then within 2 rho of the start: the loop, then turns in place
    assert max(math.hypot(row[1] - r0, row[2]) for row in run[:law_at]) <= 0.04 + 1e-9
    assert {row[4].probe for row in run[:law_at]} == {probe.START_LOOP, probe.START_TURN}


@pytest.mark.parametrize('heading', np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False))
def test_under_a_delay_the_start_probe_turn_ends_and_the_law_starts_on_time(heading):
    """
    Commands that act 50 ms late, the design sized for 130 ms: the turn in place ends.

    The dead-reckoned heading counts the commands in flight already; counting the last
    turn over max_delay once more left turns that began within 0.13 rad of their goal
    switching between +-1 rad/s for seconds (a fleet's robots then started apart).
    """
    p = ControllerParams(**dict(START, max_delay=0.13))
    c, dt, late = RangeController(p), 0.01, 5
    x, y, yaw = 0.9, 0.0, heading
    sent = [(0.0, 0.0)] * late
    law_at = None
    for k in range(int(round(13.0 / dt))):
        cmd = c.update(k * dt, math.hypot(x, y))
        if cmd.probe == probe.LAW:
            law_at = k * dt
            break
        sent.append((cmd.linear, cmd.angular))
        x, y, yaw = _arc(x, y, yaw, *sent.pop(0), dt)
    assert law_at is not None
    assert law_at <= probe.start_time(probe.turn_rate(p)) + 0.05
    assert _tangent_error(x, y, yaw) < math.radians(8.0)


def test_the_start_probe_loop_is_smaller_near_a_barrier():
    """The loop's radius is at most SHARE of the gap to the nearer law barrier."""
    p = ControllerParams(**START)
    lo = Law(p).lo
    r0 = lo + 0.03
    run = _unicycle(RangeController(p), r0, 0.0, 1.0, 3.0)
    assert max(math.hypot(row[1] - r0, row[2]) for row in run) <= 2.0 * probe.SHARE * 0.03 + 1e-9
    assert min(math.hypot(row[1], row[2]) for row in run) > lo


def test_the_start_probe_runs_once_and_not_around_a_moving_target():
    """Off, around a moving target or beyond a law barrier: the law at once; and only once."""
    for p, r0 in ((ControllerParams(**dict(START, start_probe_radius=0.0)), 0.9),
                  (ControllerParams(**dict(START, max_target_speed=0.1)), 0.9),
                  (ControllerParams(**START), Law(ControllerParams(**START)).lo - 0.002)):
        cmd = RangeController(p).update(0.0, r0)
        assert isinstance(cmd, Command) and cmd.probe == probe.LAW
    c = RangeController(ControllerParams(**START))
    run = _unicycle(c, 0.9, 0.0, 2.0, 12.0)
    assert run[-1][4].probe == probe.LAW and c.aligned
    c.reset()  # as at a barrier: z afresh, the heading is the law's already
    assert c.update(20.0, 0.9).probe == probe.LAW


def test_a_silence_during_the_start_probe_begins_it_afresh():
    """The dead-reckoned heading is void after range_timeout: the loop again from there."""
    p = ControllerParams(**START)
    run = _unicycle(RangeController(p), 0.9, 0.0, 2.5, 16.0, silent=(3.0, 4.0))
    law_at = next(row[0] for row in run if row[4].probe == probe.LAW)
    assert law_at >= 4.0 + probe.start_time(probe.turn_rate(p)) - 0.02
    t, x, y, yaw, _ = next(row for row in run if row[4].probe == probe.LAW)
    assert _tangent_error(x, y, yaw) < math.radians(5.0)


def _drive_on(c: RangeController, state: list[float], t0: float, seconds: float,
              dt: float = 0.01) -> list[tuple[float, float, float, float, Command]]:
    """Go on driving the unicycle ``state`` ([x, y, yaw, v, w]) from ``t0`` by ``c``."""
    out = []
    x, y, yaw, v, w = state
    for k in range(int(round(seconds / dt))):
        t = t0 + k * dt
        cmd = c.update(t, math.hypot(x, y))
        assert isinstance(cmd, Command)
        out.append((t, x, y, yaw, cmd))
        v, w = cmd.linear, cmd.angular
        x, y, yaw = _arc(x, y, yaw, v, w, dt)
    state[:] = [x, y, yaw, v, w]
    return out


def test_a_radial_hop_turns_drives_straight_out_and_turns_back_to_the_tangent():
    """make_way_hop: from the circle a quarter turn, 0.3 m out along the radial, back."""
    p = ControllerParams(k1=3.0, k2=1.0, kappa=4.0, max_turn_rate=2.0, make_way_offset=0.3)
    c = RangeController(p)
    state = [p.desired_radius, 0.0, 0.5 * math.pi, 0.0, 0.0]
    _drive_on(c, state, 0.0, 10.0)  # on the circle, along the tangent
    x0, y0 = state[0], state[1]
    assert c.hop(math.hypot(x0, y0), 0.3) and c.hopping
    run = _drive_on(c, state, 10.0, 8.0)
    law_at = next(k for k, row in enumerate(run) if row[4].probe == probe.LAW)
    phases = [row[4].probe for row in run[:law_at]]
    assert phases[0] == probe.HOP_TURN and set(phases) == {probe.HOP_TURN, probe.HOP_LEG,
                                                           probe.HOP_BACK}
    t, x, y, yaw, _ = run[law_at]
    assert math.hypot(x, y) >= p.desired_radius + 0.3 - 1e-3
    # along the radial: the polar angle hardly moved; back along the tangent
    assert abs(probe.wrap(math.atan2(y, x) - math.atan2(y0, x0))) < math.radians(3.0)
    assert _tangent_error(x, y, yaw) < math.radians(5.0)
    assert not c.hopping


def test_a_hop_only_from_near_the_circle_and_a_silence_ends_it():
    """Away from the circle the heading is not the tangent: no hop; a gap ends it."""
    p = ControllerParams(k1=3.0, k2=1.0, kappa=4.0, max_turn_rate=2.0, make_way_offset=0.3)
    c = RangeController(p)
    assert not c.hop(p.desired_radius, 0.3)  # not started: no heading known
    state = [p.desired_radius + 0.2, 0.0, 0.5 * math.pi, 0.0, 0.0]
    _drive_on(c, state, 0.0, 0.5)
    assert not c.hop(p.desired_radius + 0.2, 0.3)
    _drive_on(c, state, 0.5, 15.0)
    assert c.hop(math.hypot(state[0], state[1]), 0.3)
    _drive_on(c, state, 15.5, 0.5)
    assert c.hopping
    after = c.update(17.0, math.hypot(state[0], state[1]))  # 1 s silent: the law afresh
    assert isinstance(after, Command) and after.probe == probe.LAW and not c.hopping


@pytest.mark.parametrize('name, parts', [('', ('', '')), ('law', ('', '')),
                                         ('loop', ('margin', 'loop')),
                                         ('start turn', ('start', 'turn')),
                                         ('hop leg', ('hop', 'leg'))])
def test_every_phase_name_splits_into_its_move_and_step(name, parts):
    assert probe.split(name) == parts
    assert all(probe.split(n)[0] for n in probe.PHASES[1:])  # only the law is no move
