"""
A fleet on one circle, offline: N robots, each the single robot's controller, spaced by speed.

Robot i (ids 0..N-1, counter-clockwise in that order around the target at the start, all
circling counter-clockwise) measures its range to the target and its ranges to its ring
neighbours i + 1 (ahead) and i - 1 (behind), as UWB radios do, and hears the neighbours'
own target ranges (over ROS in a real fleet). ``core.ring`` turns those into the two gaps
and a speed factor; the controller is ``RangeController`` with that factor as a time
rescaling. The ring order is fixed by id: the robots must start in that angular order
(``starts`` draws them so).

A radio failure (``radio_failure_robot``, over [``radio_failure_start``,
``radio_failure_end``) s): one radio carries a robot's UWB ranging and its data link, so
while it is down that robot measures no range to its neighbours and hears none of their
target ranges, and they measure no range to it (two-way ranging needs both ends) and do not
hear its target range. Its own target range still arrives (in the lab it comes from motion
capture). So the robot and its two neighbours circle alone (speed factor 1, once their data
is older than ``spacing_timeout``), the others keep spacing on what they hear, and all
re-space when it comes back.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, NamedTuple, Sequence

import numpy as np

from circumnav_ros.core.params import ControllerParams, parameter, Parameters
from circumnav_ros.core.ring import neighbours
from circumnav_ros.sim import plant, sensing, target
from circumnav_ros.sim.closed_loop import simulate_world, summarize, Trajectory
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.sim.sensing import PROFILE_NAMES, PROFILES
from circumnav_ros.sim.streams import Draws, inter_streams, start_stream
from circumnav_ros.sim.world import World

SPACED_WINDOW = 10.0  # s: spacing_error_deg is the largest gap error over the last this long
SPACED_DEG = 5.0  # deg: a fleet is spaced when every gap is within this of 360/N
# the sensor model's fields (``Scenario``, ``sim.sensing``) and the fleet's inter-robot ones
INTER_FIELDS = {'range_rate_hz': 'inter_rate_hz', 'noise_std': 'inter_noise_std',
                'noise_correlation': 'inter_noise_correlation', 'range_bias': 'inter_range_bias',
                'outlier_probability': 'inter_outlier_probability',
                'outlier_scale': 'inter_outlier_scale', 'dropout': 'inter_dropout',
                'dropout_burst': 'inter_dropout_burst'}


@dataclass(frozen=True)
class Fleet(Parameters):
    """The fleet of an offline run (the ``fleet_sim`` section of a params file)."""

    robots: int = parameter(3, 'robots on the circle', '', 2, 12)
    fleet_seed: int = parameter(0, 'seed of the start poses and the inter-robot ranges', '',
                                0, 2 ** 31 - 1)
    start_margin: float = parameter(0.05, 'starts at least this far inside both barriers',
                                    'm', 0.0, 1.0)
    min_start_distance: float = parameter(0.3, 'starts at least this far from each other',
                                          'm', 0.0, 10.0)
    start_heading_spread: float = parameter(
        math.pi / 4, 'start headings within this of the counter-clockwise tangent (pi: any '
        'heading)', 'rad', 0.0, math.pi)
    inter_sensor_profile: str = parameter(
        '', 'the sensor model the inter-robot ranges start from (sim.sensing; an inter_ field '
        'given beside it overrides it; empty: the inter_ fields alone)', '',
        choices=('', *PROFILE_NAMES))
    inter_rate_hz: float = parameter(100.0, 'inter-robot ranges per second on each link (at '
                                     'most one per loop step)', 'Hz', 0.1, 1e4)
    inter_noise_std: float = parameter(0.001, 'Gaussian noise of the inter-robot ranges', 'm',
                                       0.0, 10.0)
    inter_noise_correlation: float = parameter(0.0, 'lag-1 autocorrelation of that noise from '
                                               'one range to the next (AR(1))', '', 0.0, 0.99)
    inter_range_bias: float = parameter(0.0, 'constant error added to every inter-robot '
                                        'range', 'm', -10.0, 10.0)
    inter_outlier_probability: float = parameter(0.0, 'probability that an inter-robot range '
                                                 'is an NLOS outlier (always longer)', '',
                                                 0.0, 0.5)
    inter_outlier_scale: float = parameter(0.3, 'mean extra range of such an outlier '
                                           '(exponential)', 'm', 0.0, 10.0)
    inter_dropout: float = parameter(0.1, 'probability that an inter-robot range is lost',
                                     '', 0.0, 0.99)
    inter_dropout_burst: float = parameter(1.0, 'mean length of a burst of lost inter-robot '
                                           'ranges (1: independent losses)', 'samples', 1.0,
                                           1e4)
    radio_failure_robot: int = parameter(-1, 'robot whose radio fails: no inter-robot ranges '
                                         'to or from it, no neighbour data (-1: none)', '',
                                         -1, 11)
    radio_failure_start: float = parameter(0.0, 'its radio fails at this time', 's', 0.0, 1e7)
    radio_failure_end: float = parameter(0.0, 'its radio works again at this time', 's',
                                         0.0, 1e7)
    all_pairs: bool = parameter(False, 'range every pair of robots and relay every robot\'s '
                                'target range to every other (the controllers\' peers); '
                                'false: ring neighbours only')
    leave_robot: int = parameter(-1, 'robot that stops where it is at leave_time, its topics '
                                 'silent from then on (-1: none)', '', -1, 11)
    leave_time: float = parameter(60.0, 'when leave_robot stops', 's', 0.0, 1e7)
    join_robot: int = parameter(-1, 'robot set down only at join_time, in its ring slot '
                                '(-1: none)', '', -1, 11)
    join_time: float = parameter(60.0, 'when join_robot is set down', 's', 0.0, 1e7)

    def rules(self) -> list[str]:
        """Return the cross-field rules this fleet breaks."""
        errs = []
        if self.radio_failure_robot >= self.robots:
            errs.append(f'radio_failure_robot: must be -1 or a robot id < robots '
                        f'({self.robots}) (got {self.radio_failure_robot!r})')
        if self.radio_failure_end < self.radio_failure_start:
            errs.append(f'radio_failure_end: must be >= radio_failure_start '
                        f'({self.radio_failure_start:g}) (got {self.radio_failure_end!r})')
        for name in ('leave_robot', 'join_robot'):
            if getattr(self, name) >= self.robots:
                errs.append(f'{name}: must be -1 or a robot id < robots ({self.robots}) '
                            f'(got {getattr(self, name)!r})')
        if self.join_robot >= 0 and self.join_robot == self.leave_robot:
            errs.append(f'join_robot: must differ from leave_robot (got {self.join_robot!r})')
        if (self.leave_robot >= 0 or self.join_robot >= 0) and not self.all_pairs:
            errs.append('all_pairs: must be true with leave_robot or join_robot (the ring '
                        'closes over a gap only with every pair\'s data) (got False)')
        burst, loss = self.inter_dropout_burst, self.inter_dropout
        if burst != 1.0 and burst * (1.0 - loss) < loss:  # as the target range's (Scenario)
            errs.append(f'inter_dropout_burst: must be >= inter_dropout / (1 - inter_dropout) '
                        f'({loss / (1.0 - loss):g}) for losses of that probability (got '
                        f'{burst!r})')
        return errs

    PROFILE_FIELD = 'inter_sensor_profile'  # the ROS parameters declare it first

    @staticmethod
    def profile(name: str) -> dict[str, object]:
        """Return the inter_ fields sensor profile ``name`` sets ({} for none or unknown)."""
        return {INTER_FIELDS[k]: v for k, v in PROFILES.get(name, {}).items()
                if k in INTER_FIELDS}

    def model(self) -> Scenario:
        """
        Return the inter-robot ranges' sensor model: a ``Scenario`` with the inter_ fields.

        The one sensor model (``sim.sensing``) of every range: noise, its correlation, bias,
        outliers and losses in bursts, at ``inter_rate_hz``. The inter-robot ranges are of
        the poses now (no measurement latency) and carry no command, so the link's fields
        are the exact defaults.
        """
        return Scenario().with_changes(**{own: getattr(self, mine)
                                          for own, mine in INTER_FIELDS.items()})


class Start(NamedTuple):
    """Start poses of the fleet relative to the target's start (m, rad), ring order."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray


def starts(params: ControllerParams, fleet: Fleet, seed: int | None = None) -> Start:
    """
    Draw start poses anywhere in [r_i + margin, r_o - margin], pairwise apart, in ring order.

    Positions are uniform over the annulus' area; a draw closer than
    ``min_start_distance`` to an earlier robot is redrawn. Ids follow the polar angle
    (counter-clockwise), so robot i + 1 is ahead of robot i. Headings are uniform within
    ``start_heading_spread`` of the counter-clockwise tangent: the fleet is set down in
    ring order, each robot facing roughly the way it will circle, so that the transient
    keeps the order the spacing relies on (docs/design.md, section 6; pi: any heading).
    """
    rng = start_stream(fleet.fleet_seed if seed is None else seed)
    low = params.safe_radius + fleet.start_margin
    high = params.sensing_radius - fleet.start_margin
    xs: list[float] = []
    ys: list[float] = []
    for _ in range(100_000):
        if len(xs) == fleet.robots:
            break
        r = math.sqrt(rng.uniform(low * low, high * high))
        a = rng.uniform(0.0, 2.0 * math.pi)
        x, y = r * math.cos(a), r * math.sin(a)
        if all(math.hypot(x - u, y - w) >= fleet.min_start_distance for u, w in zip(xs, ys)):
            xs.append(x)
            ys.append(y)
    else:
        raise ValueError(f'robots: {fleet.robots} starts {fleet.min_start_distance:g} m apart '
                         f'do not fit in the annulus')
    order = np.argsort(np.arctan2(ys, xs))
    x, y = np.asarray(xs)[order], np.asarray(ys)[order]
    spread = fleet.start_heading_spread
    yaw = np.arctan2(y, x) + 0.5 * math.pi + rng.uniform(-spread, spread, fleet.robots)
    return Start(x, y, yaw)


def links(fleet: Fleet) -> list[list[int]]:
    """
    Return the robots each robot ranges, in ring order: ``[i][k]`` is robot i's k-th link.

    Ring neighbours: (the one ahead, the one behind); with ``all_pairs`` every other robot
    from the one ahead, i + 1, i + 2, ..., i - 1 (mod N), the order of its ``peers``.
    """
    n = fleet.robots
    if fleet.all_pairs:
        return [[(i + k) % n for k in range(1, n)] for i in range(n)]
    return [list(neighbours(i, n)) for i in range(n)]


def on_field(fleet: Fleet, t: Any) -> np.ndarray:
    """
    Return where each robot is on the field at times ``t``: their shape + (robots,).

    Every robot but ``join_robot``, which is set down at ``join_time``; the one that
    leaves (``leave_robot``) stays on it, stopped where it was.
    """
    t = np.asarray(t, dtype=float)
    out = np.ones(t.shape + (fleet.robots,), dtype=bool)
    if fleet.join_robot >= 0:
        out[..., fleet.join_robot] = t >= fleet.join_time
    return out


def in_ring(fleet: Fleet, t: Any) -> np.ndarray:
    """
    Return where each robot is in the ring at times ``t``: their shape + (robots,).

    On the field and not yet left: a robot that left at ``leave_time`` is stopped and
    silent, out of the ring, which closes over its gap.
    """
    t = np.asarray(t, dtype=float)
    out = on_field(fleet, t)
    if fleet.leave_robot >= 0:
        out[..., fleet.leave_robot] &= t < fleet.leave_time
    return out


def links_down(fleet: Fleet, t: Any) -> np.ndarray:
    """
    Return where a robot's links (``links``) are down at times ``t``.

    ``t``: a time (s) or an array of them; the result has their shape + (robots, links):
    for ring neighbours ``[..., i, 0]`` robot i and the robot ahead (i + 1), ``[..., i, 1]``
    the robot behind (i - 1). A link is down while either end's radio has failed, or
    either end is out of the ring (``in_ring``). The offline loop and the fleet_sim node
    both ask here.
    """
    t = np.asarray(t, dtype=float)
    radio = ~in_ring(fleet, t)
    if fleet.radio_failure_robot >= 0:
        radio[..., fleet.radio_failure_robot] |= ((t >= fleet.radio_failure_start)
                                                  & (t < fleet.radio_failure_end))
    return radio[..., None] | radio[..., np.asarray(links(fleet))]


def changes(fleet: Fleet) -> bool:
    """Tell whether a fleet's links ever go down by a failure, a leave or a join."""
    return fleet.radio_failure_robot >= 0 or fleet.leave_robot >= 0 or fleet.join_robot >= 0


class Radio:
    """
    A fleet's inter-robot ranging between ring neighbours, under the one sensor model.

    Each step robot i ranges robot i + 1 (ahead) and i - 1 (behind). Each of these links is
    a range sensor of the fleet's inter-robot model (``Fleet.model``: ``sim.sensing``'s
    noise, its correlation, bias, NLOS outliers and losses in bursts, from the streams of
    ``fleet_seed``: ``sim.streams.inter_streams``), measured every ``every`` loop steps
    (``inter_rate_hz`` over the loop's rate, ``period``: the nearest whole number of
    steps, at least 1) and lost while the radio at either end has failed (``links_down``).
    The offline loop and the fleet_sim node measure here, so a seed gives the same ranges
    in both.
    """

    def __init__(self, fleet: Fleet, period: float | None = None) -> None:
        self.fleet = fleet
        m = self.model = fleet.model()
        noise, loss, outlier, size = inter_streams(fleet.fleet_seed)
        self.links = links(fleet)
        self.all_pairs = fleet.all_pairs
        shape = (fleet.robots, len(self.links[0]))
        self._noise = Draws(noise, 'standard_normal', shape, m.noise_std)
        self._loss = Draws(loss, 'random', shape)
        self._outliers = m.outlier_probability > 0.0
        if self._outliers:
            self._outlier = Draws(outlier, 'random', shape)
            self._size = Draws(size, 'standard_exponential', shape)
        self._gain = sensing.innovation_gain(m.noise_correlation)
        self._stay, self._enter = sensing.burst_chances(m.dropout, m.dropout_burst)
        self._state = [[0.0] * shape[1] for _ in range(fleet.robots)]  # each link's AR(1)
        self._lost = [[False] * shape[1] for _ in range(fleet.robots)]
        self.every = 1 if period is None else max(1, round(1.0 / (period * m.range_rate_hz)))
        self._steps = 0
        self._last: list[list[float]] | None = None

    def ranges(self, poses: Sequence[tuple[float, float, float, float]], t: float,
               redraw: bool = True) -> list[list[float]]:
        """
        Return the step's measured ranges over each robot's ``links`` (m).

        NaN where lost, or where a link measures nothing this step (``every``).
        ``redraw=False`` gives the step's ranges again (a step sent again).
        """
        if not redraw and self._last is not None:
            return self._last
        f, m = self.fleet, self.model
        step, self._steps = self._steps, self._steps + 1
        width = len(self.links[0])
        if step % self.every:
            self._last = [[math.nan] * width for _ in poses]
            return self._last
        noise, loss = self._noise.next_value(), self._loss.next_value()
        nothing = [[None] * width] * len(poses)
        outlier, size = (self._outlier.next_value(), self._size.next_value()) \
            if self._outliers else (nothing, nothing)
        down = links_down(f, t).tolist() if changes(f) else None
        out = []
        for i, (pose, others) in enumerate(zip(poses, self.links)):
            row = []
            state, was_lost = self._state[i], self._lost[i]
            for k, j in enumerate(others):
                state[k], was_lost[k], extra = sensing.errors(
                    state[k], was_lost[k], noise[i][k], loss[i][k], outlier[i][k], size[i][k],
                    m, self._gain, self._stay, self._enter)
                if was_lost[k] or (down is not None and down[i][k]):
                    row.append(math.nan)
                    continue
                other = poses[j]
                row.append(sensing.measured(math.hypot(pose[0] - other[0], pose[1] - other[1]),
                                            m, state[k], extra))
            out.append(row)
        self._last = out
        return out


class Roster:
    """
    A fleet's robots on the field and in the ring (``on_field``, ``in_ring``), for ``World``.

    ``join_robot`` is set down at ``join_time`` in its ring slot: at the bearing halfway
    round the target from the ring's robot before it (by id) to the one after it, at
    its drawn start range and with its drawn heading off the tangent (``starts``), as one
    sets a robot down into the gap it belongs in.
    """

    def __init__(self, fleet: Fleet, start: Start) -> None:
        self.fleet, self.start = fleet, start

    def in_ring(self, t: float) -> list[bool]:
        """Return, per robot, whether it is in the ring at ``t`` (s)."""
        return in_ring(self.fleet, t).tolist()

    def on_field(self, t: float) -> list[bool]:
        """Return, per robot, whether it is on the field at ``t`` (s)."""
        return on_field(self.fleet, t).tolist()

    def set_down(self, i: int, poses: Sequence[tuple[float, float, float, float]],
                 target: tuple[float, float, float, float],
                 ringed: Sequence[bool]) -> tuple[float, float, float, float]:
        """Return robot ``i``'s pose set down in its slot among the ``ringed`` ``poses``."""
        tx, ty = target[:2]
        others = [j for j, in_it in enumerate(ringed) if in_it and j != i]
        before = max((j for j in others if j < i), default=max(others))
        after = min((j for j in others if j > i), default=min(others))
        a = math.atan2(poses[before][1] - ty, poses[before][0] - tx)
        b = math.atan2(poses[after][1] - ty, poses[after][0] - tx)
        bearing = a + 0.5 * ((b - a) % (2.0 * math.pi))
        s = self.start
        r = math.hypot(s.x[i], s.y[i])
        off = float(s.yaw[i]) - math.atan2(s.y[i], s.x[i])
        return plant.pose(tx + r * math.cos(bearing), ty + r * math.sin(bearing), bearing + off)


class Ring(NamedTuple):
    """A fleet's ring, sample by sample, from the robots' and the target's positions."""

    gaps: np.ndarray          # (robots, samples) angle from robot i to the next in the ring (rad)
    gap_error: np.ndarray     # (samples,) largest |gap - 2 pi / M| over the M in the ring (rad)
    min_distance: np.ndarray  # (samples,) closest pair on the field (m)
    closest: np.ndarray       # (samples, 2) the ids of the closest pair
    ringed: np.ndarray        # (robots, samples) in the ring (``in_ring``)


def ring(x: np.ndarray, y: np.ndarray, tx: np.ndarray, ty: np.ndarray,
         ringed: np.ndarray | None = None, fielded: np.ndarray | None = None) -> Ring:
    """
    Return the ring of positions ``x``, ``y`` (robots, samples) around ``tx``, ``ty`` (m).

    The true gaps (counter-clockwise, in [0, 2 pi), from each robot in the ring to the
    next one in it by id; NaN for a robot out of it) and the closest pair of the robots on
    the field: what the runs are judged by (``summarize_fleet``, the fleet demo), not what
    a robot measures. ``ringed``, ``fielded``: (robots, samples) masks (None: all).
    """
    robots, samples = x.shape
    angle = np.arctan2(y - ty, x - tx)
    everyone = np.ones_like(x, dtype=bool)
    ringed = everyone if ringed is None else ringed
    fielded = everyone if fielded is None else fielded
    gaps = np.full_like(x, np.nan)
    gap_error = np.empty(samples)
    patterns, which = np.unique(ringed.T, axis=0, return_inverse=True)
    for p, mask in enumerate(patterns):
        cols = np.flatnonzero(which.ravel() == p)
        ids = np.flatnonzero(mask)
        sub = angle[np.ix_(ids, cols)]
        g = (np.roll(sub, -1, axis=0) - sub) % (2.0 * math.pi)
        gaps[np.ix_(ids, cols)] = g
        gap_error[cols] = np.max(np.abs(g - 2.0 * math.pi / max(len(ids), 1)), axis=0) \
            if len(ids) else np.nan
    i, j = np.triu_indices(robots, 1)
    pair = np.hypot(x[i] - x[j], y[i] - y[j])  # (pairs, samples)
    pair = np.where(fielded[i] & fielded[j], pair, np.inf)
    closest_pair = np.argmin(pair, axis=0)
    return Ring(gaps, gap_error, pair[closest_pair, np.arange(samples)],
                np.column_stack([i[closest_pair], j[closest_pair]]), ringed)


class FleetRun(NamedTuple):
    """Samples of a fleet run: one ``Trajectory`` per robot (same times, same target)."""

    robots: list[Trajectory]
    ring: Ring  # the true ring, sample by sample

    @classmethod
    def of(cls, robots: list[Trajectory], fleet: Fleet | None = None) -> 'FleetRun':
        """
        Return the run of these trajectories (offline or recorded), its ring computed.

        ``fleet``: who is in the ring and on the field when (``in_ring``, ``on_field``:
        a leave or a join); None: every robot throughout.
        """
        t = robots[0].t
        ringed = in_ring(fleet, t).T if fleet is not None else None
        fielded = on_field(fleet, t).T if fleet is not None else None
        return cls(robots, ring(np.array([p.x for p in robots]),
                                np.array([p.y for p in robots]),
                                robots[0].target_x, robots[0].target_y, ringed, fielded))

    @property
    def gap_error(self) -> np.ndarray:
        """Return the largest |gap - 2 pi / N| over the ring, per sample (rad)."""
        return self.ring.gap_error

    @property
    def min_distance(self) -> np.ndarray:
        """Return the closest pair's distance, per sample (m)."""
        return self.ring.min_distance


# a robot that joins a running ring must not run the start probe (docs/fleet.md, leave and join)
JOIN_PROBE = ('join_robot: the start probe (start_probe_radius) is for a fleet set down '
              'together; a robot joining a running ring stands in it for the probe\'s 10 s '
              'and the others wait behind it (0 % collision-free); set start_probe_radius '
              'to 0 with join_robot')


def simulate_fleet(params: ControllerParams, scenario: Scenario, fleet: Fleet,
                   start: Start | None = None) -> FleetRun:
    """
    Run the fleet's sampled-data closed loop (each robot as ``closed_loop.simulate``).

    The world of ``world(params, scenario, fleet)``, stepped by ``closed_loop.simulate_world`` with
    spacing: each robot's target range with the scenario's noise and dropout (its own
    streams), the inter-robot ranges of the fleet's ``Radio``; the target moves as
    ``sim.target`` says. A ``join_robot`` with the start probe on is refused (ValueError:
    ``JOIN_PROBE``).
    """
    if fleet.join_robot >= 0 and params.start_probe_radius > 0.0:
        raise ValueError(JOIN_PROBE + f' (got {params.start_probe_radius!r})')
    steps = scenario.steps
    return FleetRun.of(simulate_world(params, world(params, scenario, fleet, start), steps,
                                      spacing=True), fleet)


def world(params: ControllerParams, scenario: Scenario, fleet: Fleet,
          start: Start | None = None) -> World:
    """
    Return the fleet's world: its robots at ``start`` (``starts``) around the target's start.

    Robot i has the seed ``scenario.seed + i``; the fleet_sim node steps the same world.
    """
    start = start if start is not None else starts(params, fleet)
    tx, ty = target.motion(scenario).pose[:2]
    poses = [plant.pose(tx + start.x[i], ty + start.y[i], start.yaw[i])
             for i in range(fleet.robots)]
    roster = Roster(fleet, start) if fleet.leave_robot >= 0 or fleet.join_robot >= 0 else None
    return World(scenario, poses, [scenario.seed + i for i in range(fleet.robots)],
                 Radio(fleet, 1.0 / scenario.range_rate_hz), roster)


def summarize_fleet(run: FleetRun, params: ControllerParams) -> dict[str, Any]:
    """Summary of a fleet run: per-robot summaries and the fleet's keys (``sim --json``)."""
    t = run.robots[0].t
    tail = t >= t[-1] - SPACED_WINDOW
    robots = [summarize(traj, params) for traj in run.robots]
    ringed = run.ring.ringed
    return {
        'robots': robots,
        'spacing_error_deg': float(np.degrees(run.gap_error[tail].max())),
        'min_robot_distance': float(run.min_distance.min()),
        'barrier_held': all(r['barrier_held'] for r in robots),
        'samples': int(len(t)),
        'active_robots': [int(i) for i in np.flatnonzero(ringed[:, -1])],
        'respaced_time': respaced_time(t, run.gap_error, ringed),
    }


def respaced_time(t: np.ndarray, gap_error: np.ndarray, ringed: np.ndarray) -> float | None:
    """
    Return when the ring was re-spaced after its last change of robots (s; None if not).

    The first time after the last leave or join from which every gap stays within
    ``SPACED_DEG`` of 360 / M (the M robots in the ring) to the end; None without a
    change, or when the ring is not re-spaced by the end.
    """
    changed = np.flatnonzero(np.any(ringed[:, 1:] != ringed[:, :-1], axis=0))
    if changed.size == 0:
        return None
    after = changed[-1] + 1
    off = np.flatnonzero(np.degrees(gap_error[after:]) > SPACED_DEG)
    if off.size == 0:
        return float(t[after])
    if off[-1] == len(t) - after - 1:
        return None
    return float(t[after + off[-1] + 1])


def csv_rows(run: FleetRun):
    """Yield the ``--csv`` rows: t, robot, x, y, theta, target_x, target_y, range, v, omega."""
    for k in range(len(run.robots[0].t)):
        for i, traj in enumerate(run.robots):
            yield (float(traj.t[k]), i, float(traj.x[k]), float(traj.y[k]),
                   float(traj.yaw[k]), float(traj.target_x[k]), float(traj.target_y[k]),
                   float(traj.range[k]), float(traj.linear[k]), float(traj.angular[k]))


CSV_HEADER = ('t', 'robot', 'x', 'y', 'theta', 'target_x', 'target_y', 'range', 'linear',
              'angular')
