"""
What the controller node decides, without ROS: input rules, the watchdog, counts, status.

``Supervisor`` wraps ``RangeController`` with what a node adds around the law: the range
rate's age, the watchdog on two clocks, the first range and its certificate, the counts of
every rejection, the background configuration check, the gate of the lifecycle state,
``enable`` and the emergency stop (``motion_gate.MotionGate``), the halt, and the state
the status is computed from (``status.summary``). Times are injected (seconds of the node
clock and of a steady wall clock), so every rule is tested without rclpy; the node only
converts messages, calls one method and publishes what it returns.
"""
from __future__ import annotations

from collections import Counter
import math
from typing import Any, Protocol, Sequence

from circumnav_ros.core.certificate import Certificate, worst_case
from circumnav_ros.core import probe
from circumnav_ros.core.motion_gate import ACTIVE, Change, MotionGate, Verdict
from circumnav_ros.core.range_controller import Command, RangeController, REASONS, Rejection
from circumnav_ros.core.range_quality import RangeQuality
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.ring import spaced, Spacing
from circumnav_ros.core.status import ControllerState
from circumnav_ros.core.target_speed import TargetSpeedEstimator

SIM_TIME_BACKSTOP = 2.0  # s (wall) without a range that stop the robot under use_sim_time
ESTIMATE_PERIOD = 1.0  # s (node clock) between two target speed estimates
INACTIVE = 'inactive'  # the Rejection of a range while the lifecycle state is not active


class Monitor(Protocol):
    """The background configuration check (``preflight_monitor.PreflightMonitor``)."""

    warnings: list[str]
    error: str
    rate: float

    def on_sample(self, stamp: float, params: ControllerParams) -> None:
        """Record an accepted range; start a check when one is due."""

    def poll(self) -> list[str] | None:
        """Return new warnings once a check finished, else None."""


class Supervisor:
    """
    The controller node's rules around ``RangeController``.

    Parameters
    ----------
    params : ControllerParams
        The validated parameters (``retune`` replaces them).
    monitor : Monitor, optional
        The background configuration check; None: no check.
    sim_time : bool
        The node clock is simulated time: the wall-clock backstop then waits at least
        SIM_TIME_BACKSTOP (a simulation may run slower than real time).
    lifecycle : str
        The lifecycle state to start in (a managed node: ``inactive`` until activated).
    peers : sequence of str
        A fleet with all-pairs ranging: its robots in ring order (``core.ring.Spacing``);
        empty: the ring neighbours ``ahead`` and ``behind``.
    own : str
        This robot's name among ``peers``.

    """

    def __init__(self, params: ControllerParams, monitor: Monitor | None = None,
                 sim_time: bool = False, lifecycle: str = ACTIVE,
                 peers: Sequence[str] = (), own: str = '') -> None:
        self.params = params
        self.core = RangeController(params)
        self.monitor = monitor
        self.sim_time = sim_time
        self.rejected: Counter[str] = Counter({reason: 0 for reason in (*REASONS, 'neighbour')})
        self.accepted = self.timeouts = self.retunes = self.unsafe_outputs = 0
        self.last: Command | None = None
        self.certificate: Certificate | None = None
        self.halted = ''
        self.foreign_source = ''
        self.timed_out = False
        self.last_rejection = ''
        self.first_range = math.nan
        self._input = (0.0, 0.0)  # (node clock, wall clock) of the last accepted range
        self.range_rate = (math.nan, -math.inf)  # the last range rate (m/s), its arrival (s)
        self.estimator = TargetSpeedEstimator()
        self.spacing = Spacing(params, peers, own)  # a fleet's (no data: the robot alone)
        self.neighbour_sources: dict[tuple[str, str], str] = {}  # the frame_id each follows
        self.future_neighbour_stamps = 0
        self.neighbour_refusal = ''  # why the last refused neighbour datum was refused
        self.speed_factor = 1.0
        self.target_speed = math.nan  # the latest estimate (m/s)
        self._estimated_at = -math.inf
        self.quality = RangeQuality()  # the range input's noise, age, rate, outliers
        self.quality_warnings: list[str] = []  # renewed with the estimates
        self._now = math.nan  # the node clock of the latest range or tick
        self.gate = MotionGate(lifecycle=lifecycle)

    def start(self, now: float, wall: float) -> None:
        """Start the clocks of the watchdog (the node's start-up)."""
        self._input = (now, wall)

    def set_lifecycle(self, label: str, now: float, wall: float) -> None:
        """Take the node's lifecycle state: only ``active`` commands (from the next range)."""
        self._gate(self.gate.set_lifecycle(label), now, wall)

    def on_enable(self, value: bool, now: float, wall: float) -> bool:
        """Take an ``enable``; return whether to publish a zero twist now (held, active)."""
        self._gate(self.gate.set_enabled(value), now, wall)
        return self.gate.verdict() is Verdict.ZERO

    def on_emergency_stop(self, value: bool, now: float, wall: float) -> bool:
        """Take an ``emergency_stop``; return whether to publish a zero twist now."""
        self._gate(self.gate.set_emergency_stop(value), now, wall)
        return self.gate.verdict() is Verdict.ZERO

    def _gate(self, change: Change, now: float, wall: float) -> None:
        """
        Apply a change of the gate: a hold resets z; a release restarts as at start.

        After a release the law restarts from the next range received, z re-initialised by
        the ``z_init`` rule and the certificate renewed for that new start (the robot may
        have been moved while it stood); nothing is commanded before it, and the watchdog
        counts from the release.
        """
        if change is Change.HOLD:
            self.core.reset()
            self.estimator.reset()
        elif change is Change.RELEASE:
            self.core.reset()
            self.last = None
            self.first_range = math.nan
            self.timed_out = False
            self._input = (now, wall)

    def retune(self, params: ControllerParams) -> None:
        """Use ``params`` from the next range on (z is kept); renew the certificate."""
        self.params = params
        self.core.retune(params)
        self.spacing.params = params
        self.retunes += 1
        self._certify()

    def _certify(self) -> None:
        if self.core.started and math.isfinite(self.first_range):
            self.certificate = worst_case(self.first_range, self.core.z, self.core.params)

    def on_neighbour(self, kind: str, side: str, stamp: float, value: float,
                     now: float, source: str = '') -> bool:
        """
        Take a fleet neighbour's datum; return whether it was used (else: ``neighbour_refusal``).

        ``kind``: ``range`` (the neighbour's own target range) or ``distance`` (the range
        to it); ``side``: ``ahead`` or ``behind``, or a peer's name (``peers``); ``stamp``
        0 means ``now``; ``source``: the Range's frame_id. Ignored, and counted as
        ``rejected_neighbour``: a side that is none of these (``unknown``), a non-finite
        or negative value, or a target range of 0 (``value``); a frame_id other than the
        first this topic gave (``foreign_source``: another sensor on the topic, as the
        controller's own range follows one). A stamp ahead of the node clock is taken at
        ``now`` and counted (``future_neighbour_stamps``): its age never goes negative, so
        ``spacing_timeout`` always brings the robot back to the single robot's law.
        """
        refusal = ''
        if side not in self.spacing.distances:
            refusal = 'unknown'
        elif not (0.0 < value < math.inf or (value == 0.0 and kind == 'distance')):
            refusal = 'value'
        elif self.neighbour_sources.setdefault((kind, side), source) != source:
            refusal = 'foreign_source'
        if refusal:
            self.rejected['neighbour'] += 1
            self.neighbour_refusal = refusal
            return False
        at = stamp if stamp != 0.0 else now
        if not at <= now:  # ahead of our clock (or not a number): as received
            self.future_neighbour_stamps += 1
            at = now
        take = self.spacing.neighbour_range if kind == 'range' else self.spacing.inter_range
        take(side, at, value)
        return True

    def on_range_rate(self, value: float, now: float) -> None:
        """Keep the latest range rate (m/s) and its arrival time (law range_rate)."""
        self.range_rate = (value, now)

    def on_range(self, stamp: float, r: float, min_range: float, max_range: float,
                 source: str, now: float, wall: float) -> Command | Rejection:
        """
        Take one range (stamp in s, 0: use ``now``); return the command or the rejection.

        While the gate holds the robot (``enable`` false, the emergency stop) the command
        is a zero twist, and while the lifecycle state is not active the range is refused
        (``INACTIVE``, not counted): the law sees neither. A range rate older than
        ``range_timeout`` is not used (``no_range_rate``). A command whose wheel speeds
        would not be finite is replaced by a stop (it cannot happen by the core's rules;
        counted in ``unsafe_outputs``).
        """
        if self.halted:
            return Rejection(stamp, r, 'halted')
        verdict = self.gate.verdict()
        if verdict is Verdict.NOTHING:
            return Rejection(stamp, r, INACTIVE)
        if verdict is Verdict.ZERO:
            return Command(stamp, r, 0.0, 0.0, 0.0, 0.0, factor=0.0, angular_nominal=0.0,
                           z=math.nan, beta=math.nan, e_r=math.nan, stopped=True)
        value, at = self.range_rate
        rate = value if now - at <= self.params.range_timeout else None
        at = stamp if stamp != 0.0 else now
        law_set = self.core.params
        self.speed_factor = spaced(self.spacing, self.core, r, at) \
            if 0.0 < r < math.inf else 1.0
        if self.core.params is not law_set:  # making way, or back: certify the set in force
            self._certify()
        result = self.core.update(at, r, rate, min_range, max_range, source,
                                  self.speed_factor)
        self._now = now
        rejected = isinstance(result, Rejection)
        outlier = rejected and result.reason == 'outlier'
        self.quality.add(at, r, now, not rejected or outlier, outlier)
        if rejected:
            self.rejected[result.reason] += 1
            self.last_rejection = result.reason
            if result.reason == 'foreign_source' and not self.foreign_source:
                self.foreign_source = source
            return result
        if not (math.isfinite(result.wheel_left) and math.isfinite(result.wheel_right)):
            self.unsafe_outputs += 1
            result = result._replace(linear=0.0, angular=0.0, wheel_left=0.0,
                                     wheel_right=0.0, stopped=True)
        self.accepted += 1
        self._input = (now, wall)
        self.last_rejection = ''
        self.timed_out = False
        if not math.isfinite(self.first_range) and not result.stopped:
            self.first_range = result.range
            self._certify()
        if not result.stopped and self.monitor is not None:
            self.monitor.on_sample(result.stamp, self.params)
        if result.stopped:
            self.estimator.reset()
        else:
            self.estimator.add(result.stamp, result.range, result.linear, result.angular)
        self.last = result
        return result

    def silence(self, now: float, wall: float) -> tuple[float, bool]:
        """
        Return how long no range was accepted (s, the longer clock) and whether too long.

        Too long: ``range_timeout`` by the node clock, or by the wall clock as a backstop
        (at least SIM_TIME_BACKSTOP with simulated time, which may stop or run slow).
        """
        timeout = self.params.range_timeout
        ros, steady = now - self._input[0], wall - self._input[1]
        bound = max(timeout, SIM_TIME_BACKSTOP) if self.sim_time else timeout
        return max(ros, steady), ros > timeout or steady > bound

    def tick(self, now: float, wall: float) -> tuple[bool, list[str]]:
        """
        Run the watchdog and poll the background check; return (stop, new warnings).

        ``stop``: publish a zero twist now. Once a range was accepted, the robot is held
        stopped while no range arrives for too long (``silence``); the first tick of a
        silence resets z (re-initialised on resume) and counts a timeout. Before the first
        range nothing is commanded, nor while the gate does not command (it sent its zero).
        """
        warnings = (self.monitor.poll() if self.monitor is not None else None) or []
        self._now = now
        if now - self._estimated_at >= ESTIMATE_PERIOD or now < self._estimated_at:
            self._estimated_at = now
            self.target_speed = self.estimator.estimate()
            self.quality_warnings = self.quality.warnings(self.params.range_noise_std,
                                                          self.params.max_delay)
        if (self.halted or self.last is None or not self.gate.commanding
                or not self.silence(now, wall)[1]):
            return False, warnings
        if not self.timed_out:
            self.timed_out = True
            self.timeouts += 1
            self.core.reset()
            self.estimator.reset()
        return True, warnings

    def halt(self, reason: str) -> None:
        """Stop for good (the node publishes its last zero twist)."""
        if not self.halted:
            self.halted = reason
            self.core.reset()

    def warnings(self) -> list[str]:
        """Return the configuration warnings: the certificate, then the preflight."""
        out = []
        if self.certificate is not None and not self.certificate.covers:
            out.append('certified range envelope does not cover the start: the barrier '
                       'guarantee of Theorem 4 does not hold for the worst-case heading')
        if self.monitor is not None:
            if self.monitor.error:
                out.append(f'preflight check failed: {self.monitor.error}')
            out.extend(self.monitor.warnings)
        out.extend(self.quality_warnings)
        return out

    def state(self, now: float, wall: float) -> ControllerState:
        """Return what the status is computed from."""
        last = self.last
        return ControllerState(
            halted=self.halted, started=last is not None,
            at_barrier=last is not None and last.stopped,
            escaping=self._escaping(), probing=self._probing(),
            target_speed=self.target_speed, max_target_speed=self.params.max_target_speed,
            silent_for=self.silence(now, wall)[0], timed_out=self.timed_out,
            last_rejection=self.last_rejection, foreign_source=self.foreign_source,
            source=self.core.source or '', warnings=tuple(self.warnings()),
            lifecycle=self.gate.lifecycle, enabled=self.gate.enabled,
            emergency_stop=self.gate.emergency_stop)

    def _escaping(self) -> str:
        """Return which barrier the last range was at or beyond while escaping ('' if none)."""
        last = self.last
        if last is None or not last.escape:
            return ''
        return 'inner' if last.e_r < 0.0 else 'outer'

    def _probing(self) -> str:
        """Return the probe's or the hop's phase of the last command ('' in the law)."""
        last = self.last
        return probe.PHASES[last.probe] if last is not None and last.probe else ''

    def status_key(self) -> tuple:
        """Return what a range can change of the status (cheap, compared per range)."""
        last = self.last
        monitor = self.monitor
        return (last is None, last is not None and last.stopped, self._escaping(),
                self._probing(), self.target_speed > self.params.max_target_speed > 0.0,
                self.timed_out, self.foreign_source,
                self.certificate is not None and self.certificate.covers,
                len(monitor.warnings) if monitor else 0, monitor.error if monitor else '',
                tuple(self.quality_warnings), self.gate.lifecycle, self.gate.held)

    def values(self) -> dict[str, Any]:
        """Return the key values of the diagnostics (SI units; counts since start)."""
        last = self.last
        cert = self.certificate
        moving = (last is not None and not self.halted and not self.timed_out
                  and self.gate.commanding)
        now = last.stamp if last is not None else math.nan
        gaps = self.spacing.gaps(last.range, now) if last is not None else (math.nan,) * 2
        move, step = probe.split(self._probing())
        values: dict[str, Any] = {
            'z': last.z if last else math.nan,
            'beta': last.beta if last else math.nan,
            'damping_boost_gain': last.boost if last else math.nan,
            'e_r': last.e_r if last else math.nan,
            'saturation_factor': last.factor if last else math.nan,
            'linear': last.linear if moving else 0.0,
            'angular': last.angular if moving else 0.0,
            'escaping': self._escaping(),
            'margin_probe': step if move == 'margin' else '',
            'start_probe': step if move == 'start' else '',
            'speed_factor': self.speed_factor,
            'making_way': self.core.params is not self.params,
            'gap_ahead': gaps[0],
            'gap_behind': gaps[1],
            'target_speed_estimate': self.target_speed,
            'certified_range_low': cert.range_low if cert else math.nan,
            'certified_range_high': cert.range_high if cert else math.nan,
            'certificate_covers': cert.covers if cert else False,
            'preflight_rate': self.monitor.rate if self.monitor else math.nan,
            'source': self.core.source or '',
            'accepted': self.accepted,
            'timeouts': self.timeouts,
            'retunes': self.retunes,
            'unsafe_outputs': self.unsafe_outputs,
            'future_neighbour_stamps': self.future_neighbour_stamps,
            'lifecycle_state': self.gate.lifecycle,
            'enabled': self.gate.enabled,
            'emergency_stop': self.gate.emergency_stop,
            **self.quality.values(self._now),
        }
        values.update({f'rejected_{k}': v for k, v in sorted(self.rejected.items())})
        return values
