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
from circumnav_ros.sim.streams import (BatchDraws, DELAY, DROPOUT, NOISE, OUTLIER,
                                       OUTLIER_SIZE, streams, TARGET)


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
    if params.start_probe_radius:
        raise ValueError(f'start_probe_radius: the batch runs the law from its starts and '
                         f'does not simulate the start probe; set it to 0 (got '
                         f'{params.start_probe_radius!r})')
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


def _draws(s: Scenario, seeds: list[int]) -> BatchDraws | None:
    """
    Return every run's draws of a step (``sim.streams``' keys), each as the step uses it.

    The sensor's noise (times its sigma), loss (the comparisons ``sensing.lost`` makes),
    outlier (``sensing.is_outlier`` and the size, sparse: the runs that have one and theirs)
    and the link's delay spike (whether one), and a random target's turn; None when the
    model draws nothing.
    """
    sources: dict[str, Any] = {}

    def add(name: str, key: int, kind: str) -> None:
        sources[name] = (streams(seeds, key), kind)

    if s.noise_std != 0.0:
        add('noise', NOISE, 'standard_normal')
    if s.dropout != 0.0:
        add('drop', DROPOUT, 'random')
    if s.outlier_probability != 0.0:
        add('outlier', OUTLIER, 'random')
        add('size', OUTLIER_SIZE, 'standard_exponential')
    if s.delay_spike_probability > 0.0:
        add('delay', DELAY, 'random')
    if s.target_motion == 'random' and s.target_speed > 0.0:
        add('turn', TARGET, 'standard_normal')  # the target's random walk (target_stream)
    if not sources:
        return None
    stay, enter = sensing.burst_chances(s.dropout, s.dropout_burst)

    def derive(rows: dict[str, Any]) -> dict[str, Any]:
        out = {}
        if 'noise' in rows:
            out['noise'] = rows['noise'] * s.noise_std
        if 'drop' in rows:
            out.update(zip(('stay', 'enter'), sensing.loss_chances(
                rows['drop'], s.dropout, s.dropout_burst, stay, enter)))
        if 'outlier' in rows:  # which ranges are outliers, and their sizes
            out['outlier'] = (sensing.is_outlier(rows['outlier'], s.outlier_probability),
                              rows['size'])
        if 'delay' in rows:
            out['spiked'] = rows['delay'] < s.delay_spike_probability
        if 'turn' in rows:
            out['turn'] = rows['turn']
        return out

    return BatchDraws(sources, derive, sparse=('outlier',))


class _Sensor:
    """
    The vector form of ``Robot.sense``: every run's range reading of a step, drawn alike.

    Noise (AR(1)), losses (in bursts), NLOS outliers and, with a measurement latency, the
    ranges measured on the way and delivered ``late`` steps after (``sim.sensing``).
    """

    def __init__(self, s: Scenario, m: int, period: float) -> None:
        self.s = s
        self.state: Any = np.zeros(m)
        self.lost: Any = np.zeros(m, dtype=bool)
        self.gain = sensing.innovation_gain(s.noise_correlation)
        self.late, self.offset = sensing.sensing_offset(s.measurement_latency, period)
        self.record = None if s.measurement_latency == 0.0 else self.offset
        self.measured: deque[tuple[np.ndarray, np.ndarray]] = deque()

    def reading(self, now: tuple[np.ndarray, np.ndarray], draws: dict[str, Any]
                ) -> tuple[Any, Any, Any]:
        """
        Return (measured, rate, usable) of the step; ``now``: (range, rate) at the step.

        ``draws``: the step's (``_draws``). ``usable``: a range was delivered (not lost, not
        before the first measurement).
        """
        s = self.s
        noise = draws.get('noise')
        if noise is not None:
            self.state = sensing.noise_step(self.state, noise, s.noise_correlation, self.gain)
        usable: Any = True
        if 'stay' in draws:
            self.lost = sensing.lost_after(self.lost, draws['stay'], draws['enter'], np)
            usable = ~self.lost
        if self.record is None:
            taken, rate = now
        elif len(self.measured) >= self.late:
            taken, rate = self.measured.popleft()
        else:  # nothing measured that long ago yet
            return now[0], now[1], False
        if noise is None and s.range_bias == 0.0 and 'outlier' not in draws:
            return taken, rate, usable
        meas = taken + s.range_bias + self.state  # an array of its own
        if 'outlier' in draws:  # + the extra range, by index: elsewhere it is 0 (and meas is
            runs, size = draws['outlier']  # never -0)
            meas[runs] = meas[runs] + sensing.outlier_range(size, s.outlier_scale)
        return meas, rate, usable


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


class _Periods:
    """
    Every run's sample period of a step (dtk, s): one number, or an array mostly of one value.

    A run live at the previous sample has the usual period, ``usual``; the others (a range
    lost, rejected or beyond a barrier before, or none yet) are ``odd``, few: the runs whose
    last stamp is not the previous sample's (their indices, or a superset). What the step
    computes of the periods elementwise (the filters' weights, the comparisons with a
    timeout) is computed once for the usual one and by index for the odd ones: the same
    values, as numpy evaluates each element alike wherever it is.
    """

    def __init__(self, m: int) -> None:
        self.m = m
        self.dtk: Any = 0.0
        self.usual = 0.0
        self.odd: Any = None
        self._weights: dict[float, np.ndarray] = {}
        self._usual: dict[tuple[float, float], float] = {}  # (tau, usual period): its weight
        self._done: dict[float, Any] = {}
        self._over: dict[float, Any] = {}

    def set(self, dtk: Any, usual: float, odd: Any) -> None:
        """
        Take the step's periods: ``dtk`` (one number, or an array), ``usual`` the common one.

        ``odd``: the indices of the runs whose period may not be ``usual`` (an array dtk).
        """
        self.dtk, self.usual = dtk, usual
        self.odd = odd if np.ndim(dtk) else None
        self._done.clear()
        self._over.clear()

    def over(self, limit: float) -> Any:
        """Return the indices of the runs whose period exceeds ``limit``."""
        if limit not in self._over:
            dtk, odd = self.dtk, self.odd
            if odd is None:
                over = np.arange(self.m) if dtk > limit else np.zeros(0, dtype=int)
            elif self.usual > limit:
                over = np.flatnonzero(dtk > limit)
            else:
                over = odd[dtk[odd] > limit]
            self._over[limit] = over
        return self._over[limit]

    def weight(self, tau: float) -> Any:
        """
        Return ``law.filter_weight`` of the periods for ``tau``, an array (numpy's expm1).

        Only for an array of periods; the array is the step's (kept for the next step).
        """
        if tau not in self._done:
            if tau not in self._weights:
                self._weights[tau] = np.empty(self.m)
            weight, odd = self._weights[tau], self.odd
            key = (tau, self.usual)
            if key not in self._usual:  # (the usual period takes a few values, an ulp apart)
                self._usual[key] = law.filter_weight(np.full(1, self.usual), tau, np)[0]
            weight.fill(self._usual[key])
            if len(odd):
                weight[odd] = law.filter_weight(self.dtk[odd], tau, np)
            self._done[tau] = weight
        return self._done[tau]


def _any(mask: Any) -> bool:
    """Return whether any element of a boolean array is set (``any`` at a fraction of its cost)."""
    return bool(np.count_nonzero(mask))


class _ProbeRuns:
    """
    The margin probe's state of the runs in it, compact (``_Probe`` keeps which they are).

    The vector form of ``RangeController._probe_step`` from WAIT on; the equations are
    ``core.probe``'s. The state is one array, a row per quantity (``STATE``, then the loop
    fit's ``probe.SUMS`` sums), a column per run, updated in place: runs enter and leave
    with one copy of it, and each phase writes only its runs.
    """

    STATE = ('phase', 'theta', 'side', 'rho', 'need', 'segment', 'goal', 'ref', 'ref_sd',
             'known', 'travel', 'w_n', 'w_sum', 'w_time', 'v', 'w')

    def __init__(self, p: ControllerParams, lw: law.Law) -> None:
        self.p, self.lw = p, lw
        self.rate = probe.turn_rate(p)
        self.v_sign = math.copysign(1.0, p.linear_speed)
        self._set(np.zeros((len(self.STATE) + probe.SUMS, 0)))

    def _set(self, state: Any) -> None:
        """Take ``state`` as the runs' state; each quantity a view of its row."""
        self.state = state
        for i, name in enumerate(self.STATE):
            setattr(self, name, state[i])
        self.sums = state[len(self.STATE):]

    @property
    def sent(self) -> tuple[Any, Any]:
        """Return the commands in force (v, omega): the probe's, 0 where a barrier stopped it."""
        return self.v, self.w

    def add(self, side: Any) -> None:
        """Take in runs entering the probe beyond ``side`` (one per element): WAIT."""
        fresh = np.zeros((len(self.state), len(side)))
        fresh[self.STATE.index('phase')] = probe.WAIT
        fresh[self.STATE.index('side')] = side
        fresh[self.STATE.index('rho')] = 1.0
        self._set(np.concatenate([self.state, fresh], axis=1))

    def keep(self, which: Any) -> None:
        """Keep the runs ``which`` (a mask over them); the others have left the probe."""
        self._set(self.state[:, which])

    def _wait(self, where: Any, known: bool) -> None:
        """Begin WAIT where ``where``, beyond the same side (``known``: after a segment)."""
        np.copyto(self.phase, probe.WAIT, where=where)
        np.copyto(self.known, float(known), where=where)
        for quantity in (self.w_n, self.w_sum, self.w_time):
            np.copyto(quantity, 0.0, where=where)
        if not known:
            np.copyto(self.theta, 0.0, where=where)

    def _begin(self, where: Any, mean: Any, sd: Any) -> None:
        """Begin a loop where ``where``, at the mean range WAIT took (std ``sd``)."""
        p = self.p
        np.copyto(self.phase, probe.LOOP, where=where)
        rho = probe.radius(mean, self.side, sd, p, np)
        np.copyto(self.rho, rho, where=where)
        np.copyto(self.need, probe.samples_needed(rho, p.range_noise_std), where=where)
        np.copyto(self.theta, 0.0, where=where)
        np.copyto(self.sums, 0.0, where=where)
        np.copyto(self.known, 0.0, where=where)

    def _accumulate(self, theta: Any, r: Any, where: Any) -> None:
        """
        Add the ranges ``r`` taken at headings ``theta`` to the fit's sums where ``where``.

        ``probe.accumulate``'s sums, each the same addition, its terms made as one array;
        elsewhere the terms are 0, and a sum plus 0 is the sum (a sum that began at 0 is
        never -0).
        """
        s, c = np.sin(theta), np.cos(theta)
        terms = np.empty((probe.SUMS, len(theta)))  # 1, s, c, ss, cc, sc, r, rs, rc
        terms[0] = 1.0
        terms[1], terms[2] = s, c
        np.multiply(terms[1:3], terms[1:3], out=terms[3:5])
        np.multiply(s, c, out=terms[5])
        terms[6] = r
        np.multiply(r, terms[1:3], out=terms[7:9])
        np.add(self.sums, np.where(where, terms, 0.0), out=self.sums)

    def step(self, mask: Any, r: Any, dt: Any, r_p: Any, fresh: Any
             ) -> tuple[Any, Any, Any, Any]:
        """
        Step the members of ``mask`` by one range; ``fresh``: they enter the probe now.

        Return (move, back, lin, ang) over the members: which the probe commands, which
        have just left it (the law afresh), and the commands.
        """
        p, lw, w = self.p, self.lw, self.rate
        sigma, delay = p.range_noise_std, p.max_delay
        v_sent, w_sent = self.sent
        np.add(self.theta, w_sent * dt, out=self.theta, where=mask & ~fresh)
        lin = np.zeros_like(r_p)
        ang = np.zeros_like(r_p)
        none = np.zeros(len(r), dtype=bool)
        turns = keep = still = onward = looping = back = none
        side, phase = self.side, self.phase
        # TURN
        turning = mask & (phase == probe.TURN)
        if _any(turning):
            rest = probe.turn_rest(self.goal, self.theta, np)
            turns = turning & (np.abs(rest) > probe.TURN_TOLERANCE)
            np.copyto(ang, probe.turn_step(rest, dt, w, np), where=turns)
            to_leg = turning & ~turns
            np.copyto(phase, probe.LEG, where=to_leg)
            np.copyto(self.travel, 0.0, where=to_leg)
        # LEG
        legging = mask & (phase == probe.LEG)
        if _any(legging):
            np.add(self.travel, np.abs(v_sent) * dt, out=self.travel, where=legging)
            back = legging & probe.back_in(r_p, side, lw.lo, lw.hi, probe.EXIT_SIGMAS * sigma)
            np.copyto(phase, probe.LAW, where=back)
            keep = legging & ~back & (self.travel < self.segment)
            np.copyto(lin, probe.leg_speed(r_p, side, dt, p, np), where=keep)
            self._wait(legging & ~back & ~keep, True)
        # WAIT
        waiting = mask & (phase == probe.WAIT)
        if _any(waiting):
            np.add(self.w_n, 1.0, out=self.w_n, where=waiting)
            np.add(self.w_sum, r, out=self.w_sum, where=waiting)
            np.add(self.w_time, dt, out=self.w_time, where=waiting)
            n = np.maximum(self.w_n, 1.0)
            mean = self.w_sum / n
            sd = sigma / np.sqrt(n)
            inside_again = probe.back_in(mean, side, lw.lo, lw.hi, 2.0 * sd)
            home = waiting & (self.w_n >= probe.WAIT_MIN) & inside_again
            np.copyto(phase, probe.LAW, where=home)
            back = back | home
            known = waiting & ~home & probe.waited(n, mean, side, self.w_time, p)
            still = waiting & ~home & ~known
            ahead = probe.progress(mean, sd, self.ref, self.ref_sd, side, np)
            onward = known & (self.known != 0.0) & ahead
            if _any(onward):  # the heading leads back in: one more segment
                np.copyto(phase, probe.LEG, where=onward)
                np.copyto(self.ref, mean, where=onward)
                np.copyto(self.ref_sd, sd, where=onward)
                np.copyto(self.travel, 0.0, where=onward)
                np.copyto(self.segment, probe.segment(mean, side, sd, p, np), where=onward)
                np.copyto(lin, probe.leg_speed(r_p, side, dt, p, np), where=onward)
            anew = known & ~onward
            if _any(anew):
                self._begin(anew, mean, sd)
        # LOOP
        looping = mask & (phase == probe.LOOP)
        if _any(looping):
            turn = side * w
            loop_lin = self.v_sign * w * self.rho
            self._accumulate(self.theta - turn * delay, r, looping)
            loops = np.abs(self.theta) / (2.0 * math.pi)
            done = looping & (((loops >= 1.0) & (self.sums[0] >= self.need))
                              | (loops >= probe.MAX_LOOPS))
            if _any(done):  # the fit, of the few runs whose loop is done (by index)
                i = np.flatnonzero(done)
                sums, turn_i, side_i = self.sums[:, i], turn[i], side[i]
                phi, _, r_c = probe.fit(sums, turn_i, loop_lin[i], np)
                sd_c = sigma / np.sqrt(sums[0])
                ref = r_c + side_i * self.rho[i]  # at worst rho nearer the barrier
                self.ref[i], self.ref_sd[i] = ref, sd_c
                self.segment[i] = probe.segment(ref, side_i, sd_c, p, np)
                self.known[i] = 1.0
                goal = probe.leg_heading(phi, side_i, self.v_sign)
                self.goal[i] = goal
                phase[i] = probe.TURN
                rest = probe.turn_rest(goal, self.theta[i], np)
                ang[i] = probe.turn_step(rest, _at(dt, i), w, np)
            circling = looping & ~done
            np.copyto(lin, loop_lin, where=circling)
            np.copyto(ang, turn, where=circling)
        move = turns | keep | still | onward | looping
        np.copyto(self.v, lin, where=move)
        np.copyto(self.w, ang, where=move)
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
        self.flag: Any = np.zeros(m, dtype=bool)  # scratch: a set of runs as a mask
        self.runs = _ProbeRuns(p, self.lw)
        self.weight_dt, self.weight = math.nan, 1.0

    def forget(self, which: Any) -> None:
        """Reset the runs ``which`` (indices; a stop at a barrier in the law): no r_p."""
        self.r_p[which] = np.nan

    def step(self, live: Any, held: Any, idle: Any, r: Any, periods: _Periods
             ) -> tuple[Any, Any, Any, Any] | None:
        """
        Advance the live runs and the ``held`` by one range (``held``: stopped at a barrier).

        ``held`` and ``idle`` (the runs neither live nor held) are indices, None when every
        run is live; ``periods``: each run's period (``_Periods``). r_p and the age are
        updated in place (for every run, then the idle ones' put back).

        Return (moved, lin, ang, back): the run indices the probe commands and the
        commands, and the indices that have just left it; None where nothing moved or left.
        """
        p, lw = self.p, self.lw
        dt = periods.dtk
        r_p, age = self.r_p, self.age
        mask = live
        if held is not None:
            mask = live.copy()
            mask[held] = True
            idle_r_p, idle_age = r_p[idle], age[idle]
        # the members whose r_p is none (NaN) or whose period is over the timeout: r_p anew
        again = np.flatnonzero(np.isnan(r_p))
        again = again[mask[again]]
        late = periods.over(p.range_timeout)
        if len(late):
            again = np.union1d(again, late[mask[late]])
        if np.ndim(dt):
            weight = periods.weight(probe.FILTER)
        else:  # a uniform period: its weight once
            if dt != self.weight_dt:
                self.weight_dt, self.weight = dt, law.filter_weight(dt, probe.FILTER)
            weight = self.weight
        # law.lowpass(r_p, r, weight) and the age, in place
        step = r - r_p
        np.multiply(weight, step, out=step)
        np.add(r_p, step, out=r_p)
        np.add(age, dt, out=age)
        if held is not None:
            r_p[idle], age[idle] = idle_r_p, idle_age
        runs = self.runs
        if len(again):
            r_p[again] = r[again]
            age[again] = 0.0
            flag = self.flag
            flag[again] = True
            gone = flag[self.at]
            flag[again] = False
            if _any(gone):  # the robot was stopped: the probe begins afresh
                self.member[self.at[gone]] = False
                self.at = self.at[~gone]
                runs.keep(~gone)
        # beyond a law barrier (probe.beyond), settled, not in the probe: the probe begins
        beyond = np.flatnonzero((r_p >= lw.hi) | (r_p <= lw.lo))
        new = beyond[mask[beyond] & ~self.member[beyond] & (age[beyond] >= probe.SETTLE)]
        if len(new):
            self.at = np.concatenate([self.at, new])
            self.member[new] = True
            runs.add(probe.beyond(r_p[new], lw.lo, lw.hi))
        at = self.at
        if not len(at):
            return None
        sub = mask[at]
        if not _any(sub):
            return None
        step_dt = dt[at] if np.ndim(dt) else dt
        fresh = np.zeros(len(at), dtype=bool)
        fresh[len(at) - len(new):] = True  # the runs that entered now, last
        move, back, lin, ang = runs.step(sub, r[at], step_dt, r_p[at], fresh)
        if held is not None:
            stopped = np.zeros(len(mask), dtype=bool)
            stopped[held] = True
            stopped = stopped[at]
            np.copyto(runs.v, 0.0, where=stopped)
            np.copyto(runs.w, 0.0, where=stopped)
            move &= ~stopped
        left = at[back]
        if _any(back):
            self.member[left] = False
            self.at = at[~back]
            runs.keep(~back)
        return at[move], lin[move], ang[move], left


def _at(a: Any, which: Any) -> Any:
    """Return ``a[which]``, or ``a`` itself where it is one number for every run."""
    return a[which] if np.ndim(a) else a


def _copy(a: Any, m: int) -> Any:
    """Return a copy of ``a`` as an array of m values (one number: repeated)."""
    return np.full(m, a) if np.ndim(a) == 0 else a.copy()


def _own(a: Any, m: int) -> Any:
    """Return ``a`` as an array of m values (one number: repeated), to be written in place."""
    return np.full(m, a) if np.ndim(a) == 0 else a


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
    sensor = _Sensor(s, m, dt)
    link = _Link(s, m, dt)
    draws = _draws(s, seeds)
    nothing: dict[str, Any] = {}
    lw = law.Law(p)
    d, kappa = p.desired_radius, p.kappa
    r_i, r_o = p.safe_radius, p.sensing_radius
    rate_law = p.law == 'range_rate'
    timeout = p.range_timeout
    cmd_timeout = s.cmd_timeout
    latency = s.measurement_latency
    range_offset = p.range_offset
    floor = max(range_offset, 0.0)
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
    sending = np.ones(m, dtype=bool)  # which runs send a command (a step's, written in place)
    r_min = np.full(m, np.inf)
    r_max = np.full(m, -np.inf)
    last_out = np.full(m, -1)
    max_wheel = np.zeros(m)
    max_w = np.zeros(m)
    r = np.zeros(m)
    prev_all_live = False
    recorded: Any = None  # the next step's true range, when the step recorded it already
    periods = _Periods(m)
    no_runs = np.zeros(0, dtype=int)
    behind = np.arange(m)  # the runs whose last stamp is not the previous sample's
    old = np.seterr(all='ignore')
    try:
        for k in range(n_steps):
            t = k * dt
            stamp = t - latency  # when the step's range was taken (Reading.stamp)
            tx, ty, tc, ts = goal
            r = plant.sensed_range(x, y, tx, ty, np) if recorded is None else recorded
            np.minimum(r_min, r, out=r_min)
            np.maximum(r_max, r, out=r_max)
            error = np.abs(r - d)
            np.copyto(last_out, k, where=error >= CONVERGED_TOLERANCE)
            if k >= tail_from:
                tail[k - tail_from] = error
            rate_now = plant.range_rate(x, y, c, sn, v_held, tx, ty, r, mover.speed * tc,
                                        mover.speed * ts) if rate_law else None
            drawn = nothing if draws is None else draws.next()
            meas, rate, usable = sensor.reading((r, rate_now), drawn)
            spiked = drawn.get('spiked', no_spike)
            # a range is >= 0, and so is the range less the calibration (RangeController
            # .corrected): meas - offset >= 0 is meas >= offset in floating point
            accepted = meas >= floor if usable is True else (meas >= floor) & usable
            if range_offset != 0.0:
                meas = meas - range_offset
            # steady: every run was live at the previous sample, (k - 1) dt ago
            steady = k > 0 and prev_all_live and dt <= timeout
            usual = stamp - ((k - 1) * dt - latency)  # the period since the previous sample
            dtk = usual if steady else stamp - last_stamp
            periods.set(dtk, usual, behind)
            resync = None
            if gate_width < math.inf:  # the outlier gate (RangeController.update)
                # |meas - last| > gate_speed dtk + gate_width within the timeout, accepted:
                # at the usual period for all, then the odd periods' runs by index
                step = np.abs(meas - last_range)
                if usual <= timeout:
                    jump = accepted & (step > gate_speed * usual + gate_width)
                else:
                    jump = np.zeros(m, dtype=bool)
                odd = periods.odd
                if odd is not None and len(odd):
                    odd_dt = dtk[odd]
                    jump[odd] = accepted[odd] & (odd_dt <= timeout) & (
                        step[odd] > gate_speed * odd_dt + gate_width)
                jumped = np.flatnonzero(jump)
                if len(jumped):  # few: counted; a run of them resynchronises
                    count = outliers[jumped] + 1
                    over = count > OUTLIER_RESYNC
                    accepted[jumped[~over]] = False
                    if _any(over):
                        resync = np.zeros(m, dtype=bool)
                        resync[jumped[over]] = True
                    outliers[jumped] = count
                counted = np.flatnonzero(outliers)  # (few): an accepted range ends the run
                outliers[counted[accepted[counted]]] = 0
                np.copyto(last_range, meas, where=accepted)
            # a moving target's law runs on at and beyond a barrier (escape)
            live = accepted if lw.moving else accepted & inside(meas, r_i, r_o)
            all_live = bool(live.all())
            out: Any = None  # the runs not live (indices), few
            if not all_live:
                out = np.flatnonzero(~live)
                took = accepted[out]  # at a barrier; else no range (rejected, lost)
                reset = took  # a stop at a barrier that resets the law
            y_out = law.output(meas)
            z_new = law.z_hold(z, last_y, kappa, dtk * last_clock, np)
            fresh = None
            if not steady:
                fresh = ~started
                fresh[periods.over(timeout)] = True
            if resync is not None:
                fresh = resync if fresh is None else fresh | resync
            moved: Any = None  # the runs the probe commands (indices)
            if prb is not None:
                held = idle = None
                if out is not None:
                    member = prb.member[out]
                    held = out[took & member]  # the probe goes on, stopped
                    idle = out[~(took & member)]
                    reset = took & ~member
                stepped = prb.step(live, held, idle, meas, periods)
                if out is not None:
                    prb.forget(out[reset])
                if stepped is not None:
                    moved, p_lin, p_ang, left = stepped
                    if len(left):  # back from the probe: the law afresh
                        back = np.zeros(m, dtype=bool)
                        back[left] = True
                        fresh = back if fresh is None else fresh | back
            again: Any = None  # the runs whose law starts afresh (indices), if any
            if fresh is not None and _any(fresh):
                again = np.flatnonzero(fresh)
                z_new[again] = law.initial_z(meas[again], p)
            z_plain = z_new
            if rate_law:
                b = arg = meas * rate
            else:
                b = law.beta(z_new, y_out, kappa)
                arg = b
                if boost:
                    weight = periods.weight(tau) if np.ndim(dtk) else \
                        law.filter_weight(dtk, tau, np)
                    smoothed = law.lowpass(r_f, meas, weight)
                    r_f_new = smoothed
                    if again is not None:
                        r_f_new[again] = meas[again]
                    lam = lw.boost(r_f_new, np)
                    b_r, z_r = law.ratchet(b, z_new, y_out, last_lam, lam, kappa, np)
                    if again is not None:  # afresh: no ratchet (the arrays are the step's own)
                        b_r[again], z_r[again] = b[again], z_new[again]
                    b, z_new = b_r, z_r
                    arg = lam * b
            period = dtk
            if again is not None:
                period = _copy(dtk, m)
                period[again] = timeout
            lin, ang, factor, _, clock = lw.command(meas, arg, period, np)
            if moved is not None and len(moved):  # the probe's; z on the law's clock, r_f kept
                # (the law's arrays are the step's own, written in place)
                lin, ang, z_new, clock = _own(lin, m), _own(ang, m), _own(z_new, m), _own(clock, m)
                lin[moved], ang[moved], z_new[moved] = p_lin, p_ang, z_plain[moved]
                clock[moved] = 1.0
                if boost:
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
                    started.fill(True)
                    last_stamp.fill(stamp)
                behind = no_runs
                sent: Any = True
                last_ok = t
            else:
                # the runs not live (few): each keeps its state, or loses it at a law barrier;
                # the arrays of this step are its own, so they are written in place
                kept = out[~took]  # rejected or lost: no range this step
                z_new[out] = np.where(reset, np.nan, z[out])
                y_out[out] = np.where(reset, np.nan, last_y[out])
                clock = _own(clock, m)
                clock[out] = np.where(reset, 1.0, _at(last_clock, out))
                z, last_y, last_clock = z_new, y_out, clock
                if boost:
                    r_f_new[out] = np.where(reset, np.nan, r_f[out])
                    lam[out] = np.where(reset, 1.0, _at(last_lam, out))
                    r_f, last_lam = r_f_new, lam
                was_started = started[out]
                started.fill(True)
                started[out] = ~reset & was_started
                # (steady: every stamp was the previous sample's, not written since)
                kept_stamps = (k - 1) * dt - latency if steady else last_stamp[kept]
                last_stamp.fill(stamp)
                last_stamp[kept] = kept_stamps
                behind = kept
                # at a barrier a zero twist; a rejected range sends nothing, the watchdog a zero
                # twist (as simulate_world)
                lin, ang = _own(lin, m), _own(ang, m)
                lin[out] = 0.0
                ang[out] = 0.0
                sent_out = took | (t - _at(last_ok, out) > timeout)
                sent = sending
                sent.fill(True)
                sent[out] = sent_out
                v_out, w_out = _at(v_cmd, out), _at(w_cmd, out)
                kept_ok = _at(last_ok, kept)
                last_ok = _own(last_ok, m)
                last_ok.fill(t)
                last_ok[kept] = kept_ok
            link.send(k, sent, lin, ang, spiked)  # (copied: lin and ang are v_cmd, w_cmd now)
            v_cmd, w_cmd = lin, ang
            if not all_live:  # the runs not live: 0 where they sent (a zero twist), else kept
                v_cmd[out] = np.where(sent_out, 0.0, v_out)
                w_cmd[out] = np.where(sent_out, 0.0, w_out)
            # the robot: stopped once stale (Robot.stale), then the step's arrivals
            stale = t - last_arrival > cmd_timeout
            if _any(stale):
                v_held, w_held = np.where(stale, 0.0, v_held), np.where(stale, 0.0, w_held)
                v_cmd, w_cmd = np.where(stale, 0.0, v_cmd), np.where(stale, 0.0, w_cmd)
            np.maximum(max_wheel, peak_wheel_speed(v_cmd, w_cmd, s.wheel_base), out=max_wheel)
            np.maximum(max_w, np.abs(w_cmd), out=max_w)
            events = link.events(k)
            arrivals: dict[float, Any] = {}  # which runs a command reaches at each offset
            for offset, arrived, _, _ in events:
                arrivals[offset] = arrivals[offset] | arrived if offset in arrivals else arrived
            for offset, arrived in arrivals.items():
                np.copyto(last_arrival, t + offset, where=arrived)
            turn = drawn.get('turn')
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
            # a range recorded at the period's end of a target that stands is the next step's
            # true range: the same operations on the same arrays (neither is written in place)
            recorded = sr if seen is not None and sx is x and sy is y and \
                sg[0] is goal[0] and sg[1] is goal[1] else None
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
