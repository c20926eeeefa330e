"""
Batch closed loop: N sampled-data runs at once, vectorised over runs with numpy.

Each run is exactly ``closed_loop.simulate`` (same controller rules, same noise and
dropout draws from its own seed, same exact unicycle arcs, same hardware wheel limit), but
only per-run outcomes are kept, so 10,000 runs fit in a few MB per chunk.
"""
from __future__ import annotations

from collections import deque
import math
from typing import Any, NamedTuple

import numpy as np

from circumnav_ros.core import law, probe
from circumnav_ros.core.barrier import inside
from circumnav_ros.core.kinematics import peak_wheel_speed
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.range_controller import gate, OUTLIER_RESYNC
from circumnav_ros.sim import plant, sensing, target
from circumnav_ros.sim.closed_loop import (CONVERGED_HOLD, CONVERGED_TOLERANCE,
                                           RADIAL_ERROR_WINDOW)
from circumnav_ros.sim.processes import map_processes
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.sim.streams import (DELAY, Draws, DROPOUT, NOISE, OUTLIER, OUTLIER_SIZE,
                                       stream, target_stream)


class Starts(NamedTuple):
    """
    Start poses (m, rad) and noise seeds of N runs, relative to the target's start.

    ``target_heading`` (rad, optional) gives each run's direction of a ``constant``
    target velocity (at the scenario's speed).
    """

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    seed: np.ndarray
    target_heading: np.ndarray | None = None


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
    radial_error_p95: np.ndarray
    radial_error_max: np.ndarray  # the largest |r - d| over the last RADIAL_ERROR_WINDOW s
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


def simulate_batch(params: ControllerParams, starts: Starts, sensing: Scenario,
                   chunk: int = 4096, workers: int = 1) -> Outcomes:
    """
    Run every start in closed loop and return per-run outcomes.

    Parameters
    ----------
    params : ControllerParams
        The controller, as the node would run it.
    starts : Starts
        N start poses and seeds, relative to the target's start (``Scenario.target_start``).
    sensing : Scenario
        Target, sample rate, noise, dropouts, latency, duration and the hardware wheel
        limit; its start pose and seed are replaced by each start's.
    chunk : int
        Runs simulated together; bounds memory (noise is drawn in blocks of chunk x 256,
        the radial error of the last ``RADIAL_ERROR_WINDOW`` s is kept as float32).
    workers : int
        Processes that simulate chunks in parallel (``spawn``, so safe beside DDS threads);
        1 runs in this process. Results do not depend on it.

    """
    n = len(starts.x)
    if workers > 1 and n > 1:
        chunk = min(chunk, -(-n // workers))
    pieces = [Starts(*(None if a is None else a[lo:lo + chunk] for a in starts))
              for lo in range(0, n, chunk)]
    parts = map_processes(_simulate_chunk, [(params, piece, sensing) for piece in pieces],
                          workers)
    steps = parts[0].steps if parts else 0
    return Outcomes(*(np.concatenate([getattr(p, f) for p in parts])
                      for f in Outcomes._fields[:-1]), steps)


class _Sensor:
    """
    The vector form of ``Robot.sense``: every run's range reading of a step, drawn alike.

    Noise (AR(1)), losses (in bursts), NLOS outliers and, with a measurement latency, the
    ranges measured on the way and delivered ``late`` steps after (``sim.sensing``).
    """

    def __init__(self, s: Scenario, seeds: list[int], period: float) -> None:
        self.s = s
        m = len(seeds)
        self.noises = None if s.noise_std == 0.0 else Draws(
            [stream(k, NOISE) for k in seeds], 'standard_normal', scale=s.noise_std)
        self.drops = None if s.dropout == 0.0 else Draws([stream(k, DROPOUT) for k in seeds],
                                                         'random')
        self.outliers = None if s.outlier_probability == 0.0 else (
            Draws([stream(k, OUTLIER) for k in seeds], 'random'),
            Draws([stream(k, OUTLIER_SIZE) for k in seeds], 'standard_exponential'))
        self.state: Any = np.zeros(m)
        self.lost: Any = np.zeros(m, dtype=bool)
        self.gain = sensing.innovation_gain(s.noise_correlation)
        self.stay, self.enter = sensing.burst_chances(s.dropout, s.dropout_burst)
        self.late, self.offset = sensing.sensing_offset(s.measurement_latency, period)
        self.record = None if s.measurement_latency == 0.0 else self.offset
        self.measured: deque[tuple[np.ndarray, np.ndarray]] = deque()

    def reading(self, now: tuple[np.ndarray, np.ndarray]) -> tuple[Any, Any, Any]:
        """
        Return (measured, rate, usable) of the step; ``now``: (range, rate) at the step.

        ``usable``: a range was delivered (not lost, not before the first measurement).
        """
        s = self.s
        if self.noises is not None:
            self.state = sensing.noise_step(self.state, self.noises.next(),
                                            s.noise_correlation, self.gain)
        usable: Any = True
        if self.drops is not None:
            self.lost = sensing.lost(self.lost, self.drops.next(), s.dropout, s.dropout_burst,
                                     self.stay, self.enter, np)
            usable = ~self.lost
        extra: Any = 0.0
        if self.outliers is not None:
            u, size = self.outliers
            extra = sensing.outlier(u.next(), size.next(), s.outlier_probability,
                                    s.outlier_scale, np)
        if self.record is None:
            taken, rate = now
        elif len(self.measured) >= self.late:
            taken, rate = self.measured.popleft()
        else:  # nothing measured that long ago yet
            return now[0], now[1], False
        if self.noises is None and s.range_bias == 0.0 and self.outliers is None:
            return taken, rate, usable
        return taken + s.range_bias + self.state + extra, rate, usable


class _Link:
    """
    The vector form of a robot's commands in flight (``Robot.command``, ``Robot.advance``).

    A command sent at step j with the base delay takes effect ``normal[0]`` steps later,
    ``normal[1]`` s into that period; a spiked one ``spiked[0]`` steps, ``spiked[1]`` s
    (``sensing.arrival``). So a period has at most two arrivals, at offsets common to every
    run: which runs they reach is in the ring of what each step sent.
    """

    def __init__(self, s: Scenario, m: int, period: float) -> None:
        self.normal = sensing.arrival(s.command_delay, period)
        self.spiked = sensing.arrival(s.command_delay + s.delay_spike_size, period)
        self.p_spike = s.delay_spike_probability
        size = max(self.normal[0], self.spiked[0] if self.p_spike > 0.0 else 0) + 1
        self.sent = np.zeros((size, m), dtype=bool)
        self.spike = np.zeros((size, m), dtype=bool)
        self.v = np.zeros((size, m))
        self.w = np.zeros((size, m))
        self.size = size

    def send(self, k: int, sent: Any, v: Any, w: Any, spiked: Any) -> None:
        """Note step k's commands: ``sent`` (which runs sent one), v and omega, spiked."""
        i = k % self.size
        self.sent[i], self.v[i], self.w[i] = sent, v, w
        self.spike[i] = spiked

    def events(self, k: int) -> list[tuple[float, Any, Any, Any]]:
        """Return the arrivals of period k in time order, for ``plant.advance`` (older first)."""
        out = []
        kinds = [(self.spiked, True), (self.normal, False)] if self.p_spike > 0.0 else \
            [(self.normal, None)]
        for (periods, offset), spiked in kinds:
            j = k - periods
            if j < 0:
                continue
            i = j % self.size
            arrived = self.sent[i] if spiked is None else \
                self.sent[i] & (self.spike[i] if spiked else ~self.spike[i])
            out.append((offset, -periods, arrived, self.v[i], self.w[i]))
        out.sort(key=lambda e: (e[0], e[1]))  # equal offsets: the older first, the newer wins
        return [(offset, arrived, v, w) for offset, _, arrived, v, w in out]


class _ProbeRuns:
    """
    The margin probe's state of the runs in it, compact (``_Probe`` keeps which they are).

    The vector form of ``RangeController._probe_step`` from WAIT on; the equations are
    ``core.probe``'s.
    """

    STATE = ('phase', 'theta', 'side', 'rho', 'need', 'segment', 'goal', 'ref', 'ref_sd',
             'known', 'travel', 'w_n', 'w_sum', 'w_time', 'v', 'w')

    def __init__(self, p: ControllerParams, lw: law.Law) -> None:
        self.p, self.lw = p, lw
        self.rate = probe.turn_rate(p)
        self.v_sign = math.copysign(1.0, p.linear_speed)
        for name in self.STATE:
            setattr(self, name, np.zeros(0, dtype=bool if name == 'known' else float))
        self.sums: tuple[Any, ...] = tuple(np.zeros(0) for _ in range(probe.SUMS))

    @property
    def sent(self) -> tuple[Any, Any]:
        """Return the commands in force (v, omega): the probe's, 0 where a barrier stopped it."""
        return self.v, self.w

    def add(self, side: Any) -> None:
        """Take in runs entering the probe beyond ``side`` (one per element): WAIT."""
        k = len(side)
        fresh = {name: np.zeros(k, dtype=bool if name == 'known' else float)
                 for name in self.STATE}
        fresh['phase'][:] = probe.WAIT
        fresh['side'][:] = side
        fresh['rho'][:] = 1.0
        for name in self.STATE:
            setattr(self, name, np.concatenate([getattr(self, name), fresh[name]]))
        self.sums = tuple(np.concatenate([a, np.zeros(k)]) for a in self.sums)

    def keep(self, which: Any) -> None:
        """Keep the runs ``which`` (a mask over them); the others have left the probe."""
        for name in self.STATE:
            setattr(self, name, getattr(self, name)[which])
        self.sums = tuple(a[which] for a in self.sums)

    def _wait(self, where: Any, side: Any, known: bool) -> None:
        """Begin WAIT where ``where``, beyond ``side`` (``known``: after a segment)."""
        self.phase = np.where(where, probe.WAIT, self.phase)
        self.side = np.where(where, side, self.side)
        self.known = np.where(where, known, self.known)
        self.w_n = np.where(where, 0.0, self.w_n)
        self.w_sum = np.where(where, 0.0, self.w_sum)
        self.w_time = np.where(where, 0.0, self.w_time)
        if not known:
            self.theta = np.where(where, 0.0, self.theta)

    def _begin(self, where: Any, mean: Any, sd: Any) -> None:
        """Begin a loop where ``where``, at the mean range WAIT took (std ``sd``)."""
        p, side = self.p, self.side
        self.phase = np.where(where, probe.LOOP, self.phase)
        rho = probe.radius(mean, side, sd, p, np)
        self.rho = np.where(where, rho, self.rho)
        self.need = np.where(where, probe.samples_needed(rho, p.range_noise_std), self.need)
        self.theta = np.where(where, 0.0, self.theta)
        self.sums = tuple(np.where(where, 0.0, a) for a in self.sums)
        self.known = np.where(where, False, self.known)

    def step(self, mask: Any, r: Any, dt: Any, r_p: Any, fresh: Any
             ) -> tuple[Any, Any, Any, Any]:
        """
        Step the members of ``mask`` by one range; ``fresh``: they enter the probe now.

        Return (move, back, lin, ang) over the members: which the probe commands, which
        have just left it (the law afresh), and the commands.
        """
        p, lw, w = self.p, self.lw, self.rate
        sigma, delay = p.range_noise_std, p.max_delay
        self.theta = np.where(mask & ~fresh, self.theta + self.sent[1] * dt, self.theta)
        lin = np.zeros_like(r_p)
        ang = np.zeros_like(r_p)
        none = np.zeros(len(r), dtype=bool)
        turns = keep = still = onward = looping = back = none
        side = self.side
        # TURN
        turning = mask & (self.phase == probe.TURN)
        if turning.any():
            rest = probe.wrap(self.goal - self.theta - self.sent[1] * delay, np)
            turns = turning & (np.abs(rest) > probe.TURN_TOLERANCE)
            ang = np.where(turns, probe.turn_step(rest, dt, w, np), ang)
            to_leg = turning & ~turns
            self.phase = np.where(to_leg, probe.LEG, self.phase)
            self.travel = np.where(to_leg, 0.0, self.travel)
        # LEG
        legging = mask & (self.phase == probe.LEG)
        if legging.any():
            self.travel = np.where(legging, self.travel + np.abs(self.sent[0]) * dt,
                                   self.travel)
            back = legging & probe.back_in(r_p, side, lw.lo, lw.hi, probe.EXIT_SIGMAS * sigma)
            self.phase = np.where(back, probe.LAW, self.phase)
            keep = legging & ~back & (self.travel < self.segment)
            lin = np.where(keep, probe.leg_speed(r_p, side, dt, p, np), lin)
            self._wait(legging & ~back & ~keep, side, True)
        # WAIT
        waiting = mask & (self.phase == probe.WAIT)
        if waiting.any():
            self.w_n = np.where(waiting, self.w_n + 1.0, self.w_n)
            self.w_sum = np.where(waiting, self.w_sum + r, self.w_sum)
            self.w_time = np.where(waiting, self.w_time + dt, self.w_time)
            n = np.maximum(self.w_n, 1.0)
            mean = self.w_sum / n
            sd = sigma / np.sqrt(n)
            inside_again = probe.back_in(mean, side, lw.lo, lw.hi, 2.0 * sd)
            home = waiting & (self.w_n >= probe.WAIT_MIN) & inside_again
            self.phase = np.where(home, probe.LAW, self.phase)
            back = back | home
            known = waiting & ~home & probe.waited(n, mean, side, self.w_time, p)
            still = waiting & ~home & ~known
            onward = known & self.known & probe.progress(mean, sd, self.ref, self.ref_sd, side,
                                                         np)
            if onward.any():  # the heading leads back in: one more segment
                self.phase = np.where(onward, probe.LEG, self.phase)
                self.ref = np.where(onward, mean, self.ref)
                self.ref_sd = np.where(onward, sd, self.ref_sd)
                self.travel = np.where(onward, 0.0, self.travel)
                self.segment = np.where(onward, probe.segment(mean, side, sd, p, np),
                                        self.segment)
                lin = np.where(onward, probe.leg_speed(r_p, side, dt, p, np), lin)
            if (known & ~onward).any():
                self._begin(known & ~onward, mean, sd)
        # LOOP
        looping = mask & (self.phase == probe.LOOP)
        if looping.any():
            turn = side * w
            loop_lin = self.v_sign * w * self.rho
            added = probe.accumulate(self.sums, self.theta - turn * delay, r, np)
            self.sums = added if looping.all() else tuple(
                np.where(looping, a, b) for a, b in zip(added, self.sums))
            loops = np.abs(self.theta) / (2.0 * math.pi)
            done = looping & (((loops >= 1.0) & (self.sums[0] >= self.need))
                              | (loops >= probe.MAX_LOOPS))
            if done.any():
                phi, _, r_c = probe.fit(self.sums, turn, loop_lin, np)
                sd_c = sigma / np.sqrt(self.sums[0])
                ref = r_c + side * self.rho  # at worst rho nearer the barrier
                self.ref = np.where(done, ref, self.ref)
                self.ref_sd = np.where(done, sd_c, self.ref_sd)
                self.segment = np.where(done, probe.segment(ref, side, sd_c, p, np),
                                        self.segment)
                self.known = self.known | done
                self.goal = np.where(done, probe.leg_heading(phi, side, self.v_sign),
                                     self.goal)
                self.phase = np.where(done, probe.TURN, self.phase)
                rest = probe.wrap(self.goal - self.theta - turn * delay, np)
                ang = np.where(done, probe.turn_step(rest, dt, w, np), ang)
            lin = np.where(looping & ~done, loop_lin, lin)
            ang = np.where(looping & ~done, turn, ang)
        move = turns | keep | still | onward | looping
        self.v, self.w = np.where(move, lin, self.v), np.where(move, ang, self.w)
        return move, back, lin, ang


class _Probe:
    """
    The vector form of the margin probe (``RangeController._probe_step``) over every run.

    The low-passed range r_p and its age are kept for every run; the state of the runs
    that are in the probe is ``_ProbeRuns``' (a few of many, so they step on their own).
    ``step`` returns the indices the probe commands and their commands, and those that
    have just left it.
    """

    def __init__(self, p: ControllerParams, m: int, lw: law.Law) -> None:
        self.p = p
        self.lw = lw
        self.r_p: Any = np.full(m, np.nan)
        self.age: Any = np.zeros(m)
        self.at: Any = np.zeros(0, dtype=int)  # the runs in the probe, in _ProbeRuns' order
        self.member: Any = np.zeros(m, dtype=bool)
        self.runs = _ProbeRuns(p, self.lw)
        self.weight_dt, self.weight = math.nan, 1.0

    def forget(self, where: Any) -> None:
        """Reset the runs ``where`` (a stop at a barrier in the law): no r_p."""
        self.r_p = np.where(where, np.nan, self.r_p)

    def step(self, mask: Any, held: Any, r: Any, dt: Any
             ) -> tuple[Any, Any, Any, Any] | None:
        """
        Advance the runs of ``mask`` by one range (``held``: stopped at a barrier, in the probe).

        Return (moved, lin, ang, back): the run indices the probe commands and the
        commands, and the indices that have just left it; None where nothing moved or left.
        """
        p, lw = self.p, self.lw
        restart = mask & ((dt > p.range_timeout) | np.isnan(self.r_p))
        if np.ndim(dt):
            weight = law.filter_weight(dt, probe.FILTER, np)
        else:  # a uniform period: its weight once
            if dt != self.weight_dt:
                self.weight_dt, self.weight = dt, law.filter_weight(dt, probe.FILTER)
            weight = self.weight
        r_p = np.where(mask, law.lowpass(self.r_p, r, weight), self.r_p)
        age = np.where(mask, self.age + dt, self.age)
        runs = self.runs
        if restart.any():
            r_p = np.where(restart, r, r_p)
            age = np.where(restart, 0.0, age)
            gone = restart[self.at]
            if gone.any():  # the robot was stopped: the probe begins afresh
                self.member[self.at[gone]] = False
                self.at = self.at[~gone]
                runs.keep(~gone)
        self.r_p, self.age = r_p, age
        side_now = probe.beyond(r_p, lw.lo, lw.hi)
        enter = mask & ~self.member & (side_now != 0.0) & (age >= probe.SETTLE)
        if enter.any():
            new = np.flatnonzero(enter)
            self.at = np.concatenate([self.at, new])
            self.member[new] = True
            runs.add(side_now[new])
        at = self.at
        if not len(at):
            return None
        sub = mask[at]
        if not sub.any():
            return None
        step_dt = dt[at] if np.ndim(dt) else dt
        fresh = enter[at]
        move, back, lin, ang = runs.step(sub, r[at], step_dt, r_p[at], fresh)
        if held is not None:
            stopped = held[at]
            runs.v, runs.w = np.where(stopped, 0.0, runs.v), np.where(stopped, 0.0, runs.w)
        moved = move & ~held[at] if held is not None else move
        left = at[back]
        if back.any():
            self.member[left] = False
            self.at = at[~back]
            runs.keep(~back)
        return at[moved], lin[moved], ang[moved], left


def _simulate_chunk(p: ControllerParams, starts: Starts, s: Scenario) -> Outcomes:
    """
    Run the vector form of ``closed_loop.simulate_world`` for one robot per run.

    The equations are ``core.law``'s, ``sim.plant``'s and ``sim.sensing``'s, evaluated on
    arrays, the draws ``sim.streams``' (each run's own seed); only the per-sample state
    machine (accepted, fresh, at a barrier, held, the watchdog, the link, the robot's
    command timeout) is written here again, with a fast path for steps where every run is
    live at a uniform period.
    """
    n_steps = s.steps
    dt = 1.0 / s.range_rate_hz
    m = len(starts.x)
    seeds = [int(seed) for seed in starts.seed]
    sensor = _Sensor(s, seeds, dt)
    link = _Link(s, m, dt)
    delays = Draws([stream(k, DELAY) for k in seeds], 'random') \
        if s.delay_spike_probability > 0.0 else None
    turns = Draws([target_stream(k) for k in seeds], 'standard_normal') \
        if s.target_motion == 'random' and s.target_speed > 0.0 else None
    lw = law.Law(p)
    d, kappa = p.desired_radius, p.kappa
    r_i, r_o = p.safe_radius, p.sensing_radius
    rate_law = p.law == 'range_rate'
    timeout = p.range_timeout
    cmd_timeout = s.cmd_timeout
    latency = s.measurement_latency
    range_offset = p.range_offset
    gate_speed, gate_width = gate(p)
    last_range = np.full(m, np.nan)  # the last accepted range (the outlier gate's)
    outliers = np.zeros(m, dtype=int)  # in a row
    boost = lw.boosted
    tau = p.damping_boost_filter
    # the margin probe (RangeController._probe): a noisy range, a static target, range_only
    prb = _Probe(p, m, lw) if p.range_noise_std > 0.0 and not lw.moving and not rate_law \
        else None
    mover = target.motion(s, starts.target_heading, np)
    ones = np.ones(m)
    goal = tuple(ones * a for a in mover.pose)
    tx0, ty0 = goal[0][0], goal[1][0]
    x, y = starts.x + tx0, starts.y + ty0
    c, sn = np.cos(starts.yaw), np.sin(starts.yaw)
    tail_from = max(n_steps - int(round(RADIAL_ERROR_WINDOW * s.range_rate_hz)), 0)
    tail = np.empty((n_steps - tail_from, m), dtype=np.float32)
    z = np.full(m, np.nan)
    started = np.zeros(m, dtype=bool)
    last_stamp = np.full(m, -np.inf)
    last_y = np.full(m, np.nan)
    last_clock: Any = np.ones(m)
    r_f = np.full(m, np.nan)
    last_lam: Any = np.ones(m)
    lam: Any = 1.0
    last_ok = np.zeros(m)
    last_arrival: Any = np.zeros(m)  # when a command last took effect (the cmd_timeout)
    v_held: Any = np.zeros(m)  # in force
    w_held: Any = np.zeros(m)
    v_cmd: Any = np.zeros(m)  # the latest sent
    w_cmd: Any = np.zeros(m)
    no_spike = np.zeros(m, dtype=bool)
    r_min = np.full(m, np.inf)
    r_max = np.full(m, -np.inf)
    last_out = np.full(m, -1)
    max_wheel = np.zeros(m)
    max_w = np.zeros(m)
    r = np.zeros(m)
    prev_all_live = False
    old = np.seterr(all='ignore')
    try:
        for k in range(n_steps):
            t = k * dt
            stamp = t - latency  # when the step's range was taken (Reading.stamp)
            tx, ty, tc, ts = goal
            r = plant.sensed_range(x, y, tx, ty, np)
            np.minimum(r_min, r, out=r_min)
            np.maximum(r_max, r, out=r_max)
            error = np.abs(r - d)
            np.copyto(last_out, k, where=error >= CONVERGED_TOLERANCE)
            if k >= tail_from:
                tail[k - tail_from] = error
            rate_now = plant.range_rate(x, y, c, sn, v_held, tx, ty, r, mover.speed * tc,
                                        mover.speed * ts) if rate_law else None
            meas, rate, usable = sensor.reading((r, rate_now))
            spiked = no_spike if delays is None else delays.next() < s.delay_spike_probability
            accepted = meas >= 0.0 if usable is True else (meas >= 0.0) & usable
            if range_offset != 0.0:  # the calibration (RangeController.corrected)
                meas = meas - range_offset
                accepted = accepted & (meas >= 0.0)
            # steady: every run was live at the previous sample, (k - 1) dt ago
            steady = k > 0 and prev_all_live and dt <= timeout
            dtk = stamp - ((k - 1) * dt - latency) if steady else stamp - last_stamp
            resync = None
            if gate_width < math.inf:  # the outlier gate (RangeController.update)
                jump = accepted & (dtk <= timeout) & (
                    np.abs(meas - last_range) > gate_speed * dtk + gate_width)
                outliers = np.where(jump, outliers + 1, np.where(accepted, 0, outliers))
                resync = jump & (outliers > OUTLIER_RESYNC)
                accepted = accepted & ~(jump & ~resync)
                outliers = np.where(accepted, 0, outliers)
                last_range = np.where(accepted, meas, last_range)
            # a moving target's law runs on at and beyond a barrier (escape)
            live = accepted if lw.moving else accepted & inside(meas, r_i, r_o)
            all_live = bool(live.all())
            at_barrier = accepted & ~live
            at_law_barrier = at_barrier  # a stop at a barrier that resets the law
            y_out = law.output(meas)
            z_new = law.z_hold(z, last_y, kappa, dtk * last_clock, np)
            fresh = None if steady else ~started | (dtk > timeout)
            if resync is not None and resync.any():
                fresh = resync if fresh is None else fresh | resync
            moved: Any = None  # the runs the probe commands (indices)
            held: Any = None
            if prb is not None:
                if not all_live:
                    held = at_barrier & prb.member  # the probe goes on, stopped
                    at_law_barrier = at_barrier & ~held
                stepped = prb.step(live if held is None else live | held, held, meas, dtk)
                if held is not None:
                    prb.forget(at_law_barrier)
                if stepped is not None:
                    moved, p_lin, p_ang, left = stepped
                    if len(left):  # back from the probe: the law afresh
                        back = np.zeros(m, dtype=bool)
                        back[left] = True
                        fresh = back if fresh is None else fresh | back
            if fresh is not None and fresh.any():
                z_new = np.where(fresh, law.initial_z(meas, p), z_new)
            z_plain = z_new
            if rate_law:
                b = arg = meas * rate
            else:
                b = law.beta(z_new, y_out, kappa)
                arg = b
                if boost:
                    smoothed = law.lowpass(r_f, meas, law.filter_weight(dtk, tau, np))
                    r_f_new = smoothed if fresh is None else np.where(fresh, meas, smoothed)
                    lam = lw.boost(r_f_new, np)
                    b_r, z_r = law.ratchet(b, z_new, y_out, last_lam, lam, kappa, np)
                    if fresh is None:
                        b, z_new = b_r, z_r
                    else:
                        b, z_new = np.where(fresh, b, b_r), np.where(fresh, z_new, z_r)
                    arg = lam * b
            period = dtk if fresh is None else np.where(fresh, timeout, dtk)
            lin, ang, factor, _, clock = lw.command(meas, arg, period, np)
            if moved is not None and len(moved):  # the probe's; z on the law's clock, r_f kept
                lin, ang, z_new = lin.copy(), ang.copy(), z_new.copy()
                lin[moved], ang[moved], z_new[moved] = p_lin, p_ang, z_plain[moved]
                clock = np.full(m, clock) if np.ndim(clock) == 0 else clock.copy()
                clock[moved] = 1.0
                if boost:
                    r_f_new, lam = r_f_new.copy(), lam.copy()
                    r_f_new[moved], lam[moved] = r_f[moved], last_lam[moved]
            # the robot takes each command wheel-limited (plant.executed, as Robot.command)
            lin, ang = plant.executed(lin, ang, s.limit_wheels, s.wheel_base,
                                      s.max_wheel_speed, np)
            prev_all_live = all_live
            if all_live:
                z, last_y, last_clock = z_new, y_out, clock
                if boost:
                    r_f, last_lam = r_f_new, lam
                if not steady:
                    started = np.ones(m, dtype=bool)
                    last_stamp = np.full(m, stamp)
                v_cmd, w_cmd = lin, ang
                sent: Any = True
                last_ok = t
            else:
                if steady:
                    last_stamp = np.full(m, (k - 1) * dt - latency)
                z = np.where(live, z_new, np.where(at_law_barrier, np.nan, z))
                started = np.where(live, True, np.where(at_law_barrier, False, started))
                last_stamp = np.where(accepted, stamp, last_stamp)
                last_y = np.where(live, y_out, np.where(at_law_barrier, np.nan, last_y))
                last_clock = np.where(live, clock, np.where(at_law_barrier, 1.0, last_clock))
                if boost:
                    r_f = np.where(live, r_f_new, np.where(at_law_barrier, np.nan, r_f))
                    last_lam = np.where(live, lam, np.where(at_law_barrier, 1.0, last_lam))
                lin = np.where(at_barrier, 0.0, lin)
                ang = np.where(at_barrier, 0.0, ang)
                # a rejected range sends nothing; the watchdog a zero twist (as simulate_world)
                watchdog = ~accepted & (t - last_ok > timeout)
                lin = np.where(accepted, lin, 0.0)
                ang = np.where(accepted, ang, 0.0)
                sent = accepted | watchdog
                v_cmd, w_cmd = np.where(sent, lin, v_cmd), np.where(sent, ang, w_cmd)
                last_ok = np.where(accepted, t, last_ok)
            link.send(k, sent, lin, ang, spiked)
            # the robot: stopped once stale (Robot.stale), then the step's arrivals
            stale = t - last_arrival > cmd_timeout
            if np.any(stale):
                v_held, w_held = np.where(stale, 0.0, v_held), np.where(stale, 0.0, w_held)
                v_cmd, w_cmd = np.where(stale, 0.0, v_cmd), np.where(stale, 0.0, w_cmd)
            np.maximum(max_wheel, peak_wheel_speed(v_cmd, w_cmd, s.wheel_base), out=max_wheel)
            np.maximum(max_w, np.abs(w_cmd), out=max_w)
            events = link.events(k)
            for offset, arrived, _, _ in events:
                last_arrival = np.where(arrived, t + offset, last_arrival)
            turn = None if turns is None else turns.next()
            (x, y, c, sn), (v_held, w_held), seen = plant.advance(
                (x, y, c, sn), (v_held, w_held), events, dt, sensor.record, np)
            if seen is not None:
                (sx, sy, sc, ss), (sv, _) = seen
                sg = target.step(mover, goal, sensor.offset, turn, np, period=dt)
                sr = plant.sensed_range(sx, sy, sg[0], sg[1], np)
                sensor.measured.append((sr, plant.range_rate(
                    sx, sy, sc, ss, sv, sg[0], sg[1], sr, mover.speed * sg[2],
                    mover.speed * sg[3]) if rate_law else None))
            goal = target.step(mover, goal, dt, turn, np)
    finally:
        np.seterr(**old)
    t_conv = np.where(last_out < n_steps - 1, (last_out + 1) * dt, np.nan)
    converged = np.isfinite(t_conv) & ((n_steps - 1) * dt - t_conv >= CONVERGED_HOLD)
    inner, outer = r_min - r_i, r_o - r_max
    p95 = np.percentile(tail, 95.0, axis=0).astype(float) if len(tail) else np.full(m, np.nan)
    worst = tail.max(axis=0).astype(float) if len(tail) else np.full(m, np.nan)
    return Outcomes((inner > 0.0) & (outer > 0.0), inner, outer, converged,
                    np.where(converged, t_conv, np.nan), max_wheel, max_w, r, p95, worst,
                    n_steps)


def converged_fraction(outcomes: Outcomes) -> float:
    """Return the fraction of runs that converged (|r - d| < 1 cm for the last 5 s)."""
    return float(np.mean(outcomes.converged)) if len(outcomes.converged) else math.nan
