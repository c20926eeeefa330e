"""
The range-only controller as a state machine: input rules, z, the law, saturation.

One ``RangeController.update`` per range sample gives either a ``Command`` or a
``Rejection``; the ROS node, the bag replay and the offline simulation all call it, so the
same samples give the same commands everywhere.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from circumnav_ros.core import law, probe
from circumnav_ros.core.barrier import inside
from circumnav_ros.core.kinematics import wheel_speeds
from circumnav_ros.core.params import ControllerParams

_INF = math.inf
_new = tuple.__new__  # builds a Command without NamedTuple's argument parsing (3x faster)

# Why a sample was not used; keys of the rejection counts in diagnostics and summaries.
REASONS = ('nan', 'too_close', 'no_return', 'negative', 'out_of_limits', 'stale_stamp',
           'bad_stamp', 'no_range_rate', 'foreign_source', 'outlier')
# the outlier gate (range_noise_std > 0): a range farther than the robot's and the target's
# motion and this many sigmas of the difference of two ranges from the last accepted one is
# an outlier; after this many in a row the next range is taken afresh (z re-initialised)
OUTLIER_SIGMAS = 4.0
OUTLIER_RESYNC = 3


def gate(p: ControllerParams) -> tuple[float, float]:
    """
    Return (speed, width) of the outlier gate: |r - r_last| <= speed * dt + width.

    speed: the fastest the range can change, the robot at its fastest (a fleet's
    ``max_speed_factor``) plus ``max_target_speed``; width: ``OUTLIER_SIGMAS`` sigmas of the
    difference of two ranges (sqrt(2) ``range_noise_std``). No gate (inf) without a noise.
    """
    if p.range_noise_std == 0.0:
        return math.inf, math.inf
    return (abs(p.linear_speed) * max(1.0, p.max_speed_factor) + p.max_target_speed,
            OUTLIER_SIGMAS * math.sqrt(2.0) * p.range_noise_std)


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
    escape: bool = False  # moving target: the range is at or beyond a barrier, the law runs on
    probe: int = probe.LAW  # the margin probe's phase (core.probe): LAW, the law commands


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

    The scalar form of the per-sample state machine: which sample is accepted, fresh (z
    re-initialised) or at a barrier (stop); the equations are ``core.law``'s, which the
    batch simulator's vector form evaluates too.

    Parameters
    ----------
    params : ControllerParams
        The validated parameter set; replace it with ``retune``.

    """

    def __init__(self, params: ControllerParams) -> None:
        self.retune(params)
        self.reset()
        self.source: str | None = None
        self.last_range = math.nan  # the last accepted range (the outlier gate's reference)
        self.outliers = 0  # outliers in a row
        self.aligned = False  # the law has commanded (start_probe_radius: after the start probe)

    def retune(self, params: ControllerParams) -> None:
        """Use ``params`` from the next sample on; z and the sample history are kept."""
        self.params = params
        self.law = law.Law(params)
        self._weight_dt, self._weight = math.nan, 1.0  # the low-pass weight of a period
        self._rate = params.law == 'range_rate'
        self._boost = self.law.boosted
        self._offset = params.range_offset
        self._gate_speed, self._gate_width = gate(params)
        # the margin probe (core.probe): a noisy range, a static target, the range-only law
        self._probe = params.range_noise_std > 0.0 and not self.law.moving and not self._rate
        self._probe_turn = probe.turn_rate(params)
        self._v_sign = math.copysign(1.0, params.linear_speed)
        # the start probe (start_probe_radius): a static target only (the loop's fit needs one)
        self._start_rho = 0.0 if self.law.moving else params.start_probe_radius

    def reset(self) -> None:
        """Forget the sample history: the next sample re-initialises z."""
        self.z = math.nan
        self.last_stamp = -math.inf
        self._last_y = math.nan
        self._last_clock = 1.0
        self._r_f = math.nan
        self._lam = 1.0
        self._phase = probe.LAW
        self._r_p = math.nan
        self._p_dt, self._p_weight = math.nan, 1.0
        self._sent = (0.0, 0.0)  # the last command sent (v, omega): the one in force
        self._start_phase = probe.LAW  # the start probe's (START_LOOP, START_TURN), LAW: none
        self._hop_phase = probe.LAW  # a radial hop's (HOP_TURN, HOP_LEG, HOP_BACK), LAW: none

    def corrected(self, r: float) -> float:
        """Return a range with the calibration ``range_offset`` taken off (m)."""
        return r - self._offset

    @property
    def started(self) -> bool:
        """Tell whether a sample has initialised z (since the last ``reset``)."""
        return not math.isnan(self.z)

    def initial_z(self, r: float) -> float:
        """Return z(0) for a first range ``r``: y/kappa (beta(0) = 0) or ``initial_z``."""
        return law.initial_z(r, self.params)

    def update(self, stamp: float, r: float, range_rate: float | None = None,
               min_range: float = 0.0, max_range: float = 0.0,
               source: str = '', speed: float = 1.0) -> Command | Rejection:
        """
        Take one range sample (stamp in s, r in m) and return the command to hold until the next.

        A rejected sample changes nothing (but the count of outliers in a row). With
        ``range_noise_std`` > 0 a range the robot's and the target's motion cannot explain
        (``gate``) is rejected as ``outlier``; the ``OUTLIER_RESYNC``-th after another is
        taken afresh, so a jump that is real never locks the robot out. ``range_offset`` is
        taken off every range first. A range at or beyond a barrier (r <= r_i or
        r >= r_o) gives a stop command (zero twist, ``stopped``) and resets z; for a moving
        target (``max_target_speed`` > 0) the law runs on instead (``escape``): it turns the
        robot until the range moves back towards the circle, then drives out at least at
        the floor speed (docs/design.md, section 5). A gap longer
        than ``range_timeout`` since the last sample re-initialises z. ``source`` names the
        sensor (a Range's frame_id): the first accepted sample fixes it, and samples of any
        other source are rejected (``foreign_source``: two robots' ranges on one topic).
        ``speed`` is a fleet's spacing factor (``core.ring``; 1 for a single robot).
        """
        reason = None
        if not 0.0 <= r < _INF or min_range != 0.0 or max_range != 0.0:
            reason = classify_range(r, min_range, max_range)  # else usable: the common case
        if reason is None and self._offset != 0.0:
            r = self.corrected(r)
            if not r >= 0.0:
                reason = 'negative'
        if reason is None:
            known = self.source
            if known is not None and source != known:
                reason = 'foreign_source'
            elif not -_INF < stamp < _INF:
                reason = 'bad_stamp'
            elif stamp <= self.last_stamp:
                reason = 'stale_stamp'
            elif self._rate and (range_rate is None or not math.isfinite(range_rate)):
                reason = 'no_range_rate'
        p = self.params
        resync = False
        if reason is None and self._gate_width < _INF:
            dt = stamp - self.last_stamp
            if dt <= p.range_timeout and \
                    abs(r - self.last_range) > self._gate_speed * dt + self._gate_width:
                self.outliers += 1
                if self.outliers <= OUTLIER_RESYNC:
                    reason = 'outlier'
                else:  # a run of them: take this range afresh
                    resync = True
        if reason is not None:
            return Rejection(stamp, r, reason)
        self.source = source
        self.outliers = 0
        self.last_range = r
        escape = not inside(r, p.safe_radius, p.sensing_radius)
        if escape and not self.law.moving:
            if self._phase != probe.LAW:  # the probe goes on (its range counts), stopped
                self._probe_step(r, stamp - self.last_stamp)
                self.last_stamp = stamp
                self._sent = (0.0, 0.0)
                return Command(stamp, r, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.nan, math.nan,
                               r - p.desired_radius, True, 1.0, False, self._phase)
            self.reset()
            self.last_stamp = stamp
            return Command(stamp, r, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.nan, math.nan,
                           r - p.desired_radius, True)
        kappa = p.kappa
        lw = self.law
        y = law.output(r)
        dt = stamp - self.last_stamp
        z = self.z
        fresh = z != z or dt > p.range_timeout or resync  # z is NaN until started
        if self._hop_phase != probe.LAW:
            move = self._hop_step(r, dt, fresh)
            if move is True:  # back along the tangent: the law afresh
                fresh = True
            else:
                return self._probe_command(stamp, r, y, dt, fresh, move, self._hop_phase)
        if self._start_rho > 0.0 and not self.aligned:
            move = self._start_step(r, dt, fresh)
            if move is True:  # aligned: the law afresh
                fresh = True
            else:
                return self._probe_command(stamp, r, y, dt, fresh, move, self._start_phase)
        if self._probe:
            move = self._probe_step(r, dt)
            if move is True:  # the leg has just ended: the law afresh
                fresh = True
            elif move is not False:
                return self._probe_command(stamp, r, y, dt, fresh, move)
        if fresh:
            z = self.initial_z(r)
        else:
            z = law.z_hold(z, self._last_y, kappa, dt * self._last_clock)
        lam = 1.0
        if self._rate:
            b = s = r * range_rate  # type: ignore[operator]
        else:
            b = law.beta(z, y, kappa)
            if self._boost:
                if fresh:
                    r_f = r
                else:
                    if dt != self._weight_dt:  # at a steady rate, computed once
                        self._weight_dt = dt
                        self._weight = law.filter_weight(dt, p.damping_boost_filter)
                    r_f = law.lowpass(self._r_f, r, self._weight)
                lam = lw.boost(r_f)
                if not fresh and lam > self._lam:
                    b, z = law.ratchet(b, z, y, self._lam, lam, kappa)
                self._r_f = r_f
                self._lam = lam
            s = lam * b
        lin, ang, factor, nominal, self._last_clock = lw.command(
            r, s, p.range_timeout if fresh else dt, speed=speed)
        left, right = wheel_speeds(lin, ang, p.wheel_base)
        self.z = z
        self.last_stamp = stamp
        self._last_y = y
        self._sent = (lin, ang)
        self.aligned = True
        return _new(Command, (stamp, r, lin, ang, left, right, factor, nominal, z,
                              b, r - p.desired_radius, False, lam, escape, probe.LAW))

    def _probe_step(self, r: float, dt: float) -> tuple[float, float] | bool:
        """
        Advance the margin probe (``core.probe``) by one accepted range ``dt`` after the last.

        Return the probe's (v, omega); False where the law commands (phase LAW); True when
        the leg has just ended (phase LAW again, and the caller takes the law afresh). A gap
        longer than ``range_timeout`` (the robot was stopped) begins the probe afresh.
        """
        p = self.params
        lw = self.law
        if dt > p.range_timeout or self._r_p != self._r_p:
            self._phase = probe.LAW
            r_p = self._r_p = r
            self._age = 0.0
        else:
            if dt != self._p_dt:
                self._p_dt, self._p_weight = dt, law.filter_weight(dt, probe.FILTER)
            r_p = self._r_p = law.lowpass(self._r_p, r, self._p_weight)
            self._age += dt
        phase = self._phase
        if phase == probe.LAW:
            side = probe.beyond(r_p, lw.lo, lw.hi)
            if side == 0.0 or self._age < probe.SETTLE:
                return False
            self._start_wait(side)
            phase = probe.WAIT
        else:
            self._theta += self._sent[1] * dt
        sigma = p.range_noise_std
        side = self._side
        w = self._probe_turn
        if phase == probe.TURN:
            turning = self._turn_to(self._goal, dt)
            if turning is not None:
                return turning
            self._phase = phase = probe.LEG
            self._travel = 0.0
        if phase == probe.LEG:
            self._travel += abs(self._sent[0]) * dt
            if probe.back_in(r_p, side, lw.lo, lw.hi, probe.EXIT_SIGMAS * sigma):
                self._phase = probe.LAW
                return True
            if self._travel < self._segment:
                return probe.leg_speed(r_p, side, dt, p), 0.0
            self._start_wait(side, True)  # the segment is done: where is the barrier now?
            phase = probe.WAIT
        if phase == probe.WAIT:  # still, averaging the range: how far is the barrier?
            self._w_n += 1.0
            self._w_sum += r
            self._w_time += dt
            n, mean = self._w_n, self._w_sum / self._w_n
            sd = sigma / math.sqrt(n)
            if n >= probe.WAIT_MIN and probe.back_in(mean, side, lw.lo, lw.hi, 2.0 * sd):
                self._phase = probe.LAW  # not beyond after all: the law afresh
                return True
            if not probe.waited(n, mean, side, self._w_time, p):
                return 0.0, 0.0
            if self._known and probe.progress(mean, sd, self._ref, self._ref_sd, side):
                self._phase = probe.LEG  # the heading leads back in: one more segment
                self._ref, self._ref_sd, self._travel = mean, sd, 0.0
                self._segment = probe.segment(mean, side, sd, p)
                return probe.leg_speed(r_p, side, dt, p), 0.0
            self._start_loop(mean, side, sd)
        # LOOP
        turn = side * w
        lin = self._v_sign * w * self._rho
        self._sums = probe.accumulate(self._sums, self._theta - turn * p.max_delay, r)
        loops = abs(self._theta) / (2.0 * math.pi)
        if loops >= 1.0 and self._sums[0] >= self._need or loops >= probe.MAX_LOOPS:
            phi, _, r_c = probe.fit(self._sums, turn, lin)
            sd_c = sigma / math.sqrt(self._sums[0])
            # the leg begins somewhere on the loop: at worst rho nearer the barrier
            self._ref, self._ref_sd = r_c + side * self._rho, sd_c
            self._segment = probe.segment(self._ref, side, sd_c, p)
            self._known = True
            self._goal = probe.leg_heading(phi, side, self._v_sign)
            self._phase = probe.TURN
            return 0.0, probe.turn_step(probe.turn_rest(self._goal, self._theta), dt, w)
        return lin, turn

    def _start_wait(self, side: float, known: bool = False) -> None:
        """Begin the probe's WAIT beyond ``side``: stand still and average the range."""
        self._phase = probe.WAIT
        self._side = side
        self._known = known  # a heading the fit gave, which a segment followed
        self._w_n = self._w_sum = self._w_time = 0.0
        if not known:
            self._theta = 0.0

    def _start_loop(self, mean: float, side: float, sd: float) -> None:
        """Begin a loop at the mean range ``mean`` (std ``sd``) WAIT took, beyond ``side``."""
        p = self.params
        self._phase = probe.LOOP
        self._rho = rho = probe.radius(mean, side, sd, p)
        self._need = probe.samples_needed(rho, p.range_noise_std)
        self._theta = 0.0
        self._sums = (0.0,) * probe.SUMS
        self._known = False

    def _turn_to(self, goal: float, dt: float) -> tuple[float, float] | None:
        """
        Return the command that turns in place towards the dead-reckoned heading ``goal``.

        ``_theta`` sums the commands sent, those in flight too, so it is the heading the
        robot comes to once they have acted: the turn ends when it reaches ``goal``, a
        delay or none (``probe.turn_rest``). None once within ``probe.TURN_TOLERANCE``
        (the turn is done).
        """
        rest = probe.turn_rest(goal, self._theta)
        if abs(rest) > probe.TURN_TOLERANCE:
            return 0.0, probe.turn_step(rest, dt, self._probe_turn)
        return None

    @property
    def hopping(self) -> bool:
        """Tell whether a radial hop is under way (``hop``)."""
        return self._hop_phase != probe.LAW

    def hop(self, r: float, length: float) -> bool:
        """
        Begin a radial hop of ``length`` m (> 0: outwards) at the range ``r``; tell if begun.

        Only from within ``probe.HOP_NEAR`` of the circle, where the law has the robot
        along the tangent: it turns in place a quarter turn (away from the target for an
        outward hop), drives straight on at ``probe.HOP_SPEED`` of the law's speed until the
        range has changed by ``length`` (at most ``probe.HOP_TRAVEL`` times it of travel,
        never up to a law barrier; a retune meanwhile, the making-way set, does not change
        the hop's speed), turns back and starts the law afresh (a fleet making way:
        docs/design.md, section 6). The spacing factor does not scale the hop.
        """
        r = self.corrected(r)
        if length == 0.0 or not abs(r - self.params.desired_radius) <= probe.HOP_NEAR \
                or not self.started or not self.aligned or self._phase != probe.LAW:
            return False
        self._hop_phase = probe.HOP_TURN
        self._hop_to, self._hop_length = r + length, abs(length)
        self._hop_speed = probe.HOP_SPEED * self.params.linear_speed  # the set as it was
        self._hop_side = math.copysign(1.0, length)
        self._hop_goal = -self._v_sign * self._hop_side * 0.5 * math.pi
        self._theta = self._travel = 0.0
        return True

    def _hop_step(self, r: float, dt: float, fresh: bool) -> tuple[float, float] | bool:
        """
        Advance the radial hop by one accepted range; True once done (the law afresh).

        ``fresh`` (a gap longer than ``range_timeout``: the dead-reckoned heading is void)
        ends it at once: the law keeps the barrier from any heading.
        """
        if fresh:
            self._hop_phase = probe.LAW
            return True
        self._theta += self._sent[1] * dt
        self._travel += abs(self._sent[0]) * dt
        if self._hop_phase == probe.HOP_TURN:
            turning = self._turn_to(self._hop_goal, dt)
            if turning is not None:
                return turning
            self._hop_phase = probe.HOP_LEG
            self._travel = 0.0
        if self._hop_phase == probe.HOP_LEG:
            if self._hop_side * (r - self._hop_to) < 0.0 and \
                    self._travel < probe.HOP_TRAVEL * self._hop_length and \
                    self.law.lo < r < self.law.hi:  # never up to a law barrier
                return self._hop_speed, 0.0
            self._hop_phase = probe.HOP_BACK
        turning = self._turn_to(0.0, dt)
        if turning is not None:
            return turning
        self._hop_phase = probe.LAW
        return True

    def _start_step(self, r: float, dt: float, fresh: bool) -> tuple[float, float] | bool:
        """
        Advance the start probe (``start_probe_radius``) by one accepted range.

        Return its (v, omega), or True once the robot faces the circling direction (the
        law then starts afresh). ``fresh``: the first range, or the first after a gap
        longer than ``range_timeout``: the loop begins (again). The loop, of radius rho at
        most ``probe.SHARE`` of the gap to the nearer law barrier (and at most the law's
        speed over the turn rate), keeps the robot within 2 rho of where it began; the fit
        of its ranges (``probe.fit``) gives the target's bearing phi, and the robot turns in
        place to the tangent the law circles along (``probe.start_heading``), then stands
        until ``probe.start_time`` after the loop began. A start beyond a law barrier skips
        the probe; the spacing factor does not scale it.
        """
        p = self.params
        w = self._probe_turn
        if fresh or self._start_phase == probe.LAW:
            room = min(r - self.law.lo, self.law.hi - r)
            if not room > 0.0:
                self.aligned = True
                return True
            self._start_phase = probe.START_LOOP
            self._rho = min(self._start_rho, max(probe.SHARE * room, probe.RHO_FLOOR),
                            abs(p.linear_speed) / w)  # the loop no faster than the law
            self._need = probe.samples_needed(self._rho, p.range_noise_std)
            self._theta = 0.0
            self._sums = (0.0,) * probe.SUMS
            self._elapsed = 0.0
        else:
            self._theta += self._sent[1] * dt
            self._elapsed += dt
        if self._start_phase == probe.START_LOOP:
            lin = self._v_sign * w * self._rho
            self._sums = probe.accumulate(self._sums, self._theta - w * p.max_delay, r)
            loops = abs(self._theta) / (2.0 * math.pi)
            if not (loops >= 1.0 and self._sums[0] >= self._need or loops >= probe.MAX_LOOPS):
                return lin, w
            phi, _, _ = probe.fit(self._sums, w, lin)
            self._goal = probe.start_heading(phi, self._v_sign)
            self._start_phase = probe.START_TURN
        turning = self._turn_to(self._goal, dt)
        if turning is not None:
            return turning
        if self._elapsed < probe.start_time(w):  # every robot of a fleet starts together
            return 0.0, 0.0
        self._start_phase = probe.LAW
        return True

    def _probe_command(self, stamp: float, r: float, y: float, dt: float, fresh: bool,
                       move: tuple[float, float], phase: int | None = None) -> Command:
        """Return the probe's command; z is kept on the law's clock meanwhile."""
        p = self.params
        if fresh:
            z = self.initial_z(r)
        else:
            z = law.z_hold(self.z, self._last_y, p.kappa, dt * self._last_clock)
        lin, ang = move
        left, right = wheel_speeds(lin, ang, p.wheel_base)
        self.z = z
        self.last_stamp = stamp
        self._last_y = y
        self._last_clock = 1.0
        self._sent = move
        return _new(Command, (stamp, r, lin, ang, left, right, 1.0, ang, z,
                              law.beta(z, y, p.kappa), r - p.desired_radius, False, 1.0,
                              False, self._phase if phase is None else phase))
