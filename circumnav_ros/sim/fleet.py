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

    def rules(self) -> list[str]:
        """Return the cross-field rules this fleet breaks."""
        errs = []
        if self.radio_failure_robot >= self.robots:
            errs.append(f'radio_failure_robot: must be -1 or a robot id < robots '
                        f'({self.robots}) (got {self.radio_failure_robot!r})')
        if self.radio_failure_end < self.radio_failure_start:
            errs.append(f'radio_failure_end: must be >= radio_failure_start '
                        f'({self.radio_failure_start:g}) (got {self.radio_failure_end!r})')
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


def links_down(fleet: Fleet, t: Any) -> np.ndarray:
    """
    Return where a robot's link to a ring neighbour is down at times ``t``.

    ``t``: a time (s) or an array of them; the result has their shape + (robots, 2):
    ``[..., i, 0]`` robot i and the robot ahead (i + 1), ``[..., i, 1]`` the robot behind
    (i - 1). A link is down while either end's radio has failed. The offline loop and the
    fleet_sim node both ask here.
    """
    t = np.asarray(t, dtype=float)
    radio = np.zeros(t.shape + (fleet.robots,), dtype=bool)
    if fleet.radio_failure_robot >= 0:
        radio[..., fleet.radio_failure_robot] = ((t >= fleet.radio_failure_start)
                                                 & (t < fleet.radio_failure_end))
    return radio[..., None] | np.stack([np.roll(radio, -1, axis=-1),
                                        np.roll(radio, 1, axis=-1)], axis=-1)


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
        shape = (fleet.robots, 2)
        self._noise = Draws(noise, 'standard_normal', shape, m.noise_std)
        self._loss = Draws(loss, 'random', shape)
        self._outliers = m.outlier_probability > 0.0
        if self._outliers:
            self._outlier = Draws(outlier, 'random', shape)
            self._size = Draws(size, 'standard_exponential', shape)
        self._gain = sensing.innovation_gain(m.noise_correlation)
        self._stay, self._enter = sensing.burst_chances(m.dropout, m.dropout_burst)
        self._state = [[0.0, 0.0] for _ in range(fleet.robots)]  # each link's AR(1) noise
        self._lost = [[False, False] for _ in range(fleet.robots)]
        self.every = 1 if period is None else max(1, round(1.0 / (period * m.range_rate_hz)))
        self._steps = 0
        self._last: list[list[float]] | None = None
        self._ahead, self._behind = zip(*(neighbours(i, fleet.robots)
                                          for i in range(fleet.robots)))

    def ranges(self, poses: Sequence[tuple[float, float, float, float]], t: float,
               redraw: bool = True) -> list[list[float]]:
        """
        Return the step's measured ranges to (ahead, behind), m: one pair per robot.

        NaN where lost, or where a link measures nothing this step (``every``).
        ``redraw=False`` gives the step's ranges again (a step sent again).
        """
        if not redraw and self._last is not None:
            return self._last
        f, m = self.fleet, self.model
        step, self._steps = self._steps, self._steps + 1
        if step % self.every:
            self._last = [[math.nan, math.nan] for _ in poses]
            return self._last
        noise, loss = self._noise.next_value(), self._loss.next_value()
        nothing = [[None, None]] * len(poses)
        outlier, size = (self._outlier.next_value(), self._size.next_value()) \
            if self._outliers else (nothing, nothing)
        failing = f.radio_failure_robot >= 0 and \
            f.radio_failure_start <= t < f.radio_failure_end
        down = links_down(f, t).tolist() if failing else None
        out = []
        for i, (pose, ahead, behind) in enumerate(zip(poses, self._ahead, self._behind)):
            row = []
            state, was_lost = self._state[i], self._lost[i]
            for side, j in enumerate((ahead, behind)):
                state[side], was_lost[side], extra = sensing.errors(
                    state[side], was_lost[side], noise[i][side], loss[i][side],
                    outlier[i][side], size[i][side], m, self._gain, self._stay, self._enter)
                if was_lost[side] or (down is not None and down[i][side]):
                    row.append(math.nan)
                    continue
                other = poses[j]
                row.append(sensing.measured(math.hypot(pose[0] - other[0], pose[1] - other[1]),
                                            m, state[side], extra))
            out.append(row)
        self._last = out
        return out


class Ring(NamedTuple):
    """A fleet's ring, sample by sample, from the robots' and the target's positions."""

    gaps: np.ndarray          # (robots, samples) angle from robot i to robot i + 1 (rad)
    gap_error: np.ndarray     # (samples,) largest |gap - 2 pi / N| (rad)
    min_distance: np.ndarray  # (samples,) closest pair (m)
    closest: np.ndarray       # (samples, 2) the ids of the closest pair


def ring(x: np.ndarray, y: np.ndarray, tx: np.ndarray, ty: np.ndarray) -> Ring:
    """
    Return the ring of positions ``x``, ``y`` (robots, samples) around ``tx``, ``ty`` (m).

    The true gaps (counter-clockwise, in [0, 2 pi)) and the closest pair: what the runs
    are judged by (``summarize_fleet``, the fleet demo), not what a robot measures.
    """
    robots = len(x)
    angle = np.arctan2(y - ty, x - tx)
    gaps = (np.roll(angle, -1, axis=0) - angle) % (2.0 * math.pi)
    i, j = np.triu_indices(robots, 1)
    pair = np.hypot(x[i] - x[j], y[i] - y[j])  # (pairs, samples)
    which = np.argmin(pair, axis=0)
    return Ring(gaps, np.max(np.abs(gaps - 2.0 * math.pi / robots), axis=0),
                pair[which, np.arange(pair.shape[1])], np.column_stack([i[which], j[which]]))


class FleetRun(NamedTuple):
    """Samples of a fleet run: one ``Trajectory`` per robot (same times, same target)."""

    robots: list[Trajectory]
    ring: Ring  # the true ring, sample by sample

    @classmethod
    def of(cls, robots: list[Trajectory]) -> 'FleetRun':
        """Return the run of these trajectories (offline or recorded), its ring computed."""
        return cls(robots, ring(np.array([p.x for p in robots]),
                                np.array([p.y for p in robots]),
                                robots[0].target_x, robots[0].target_y))

    @property
    def gap_error(self) -> np.ndarray:
        """Return the largest |gap - 2 pi / N| over the ring, per sample (rad)."""
        return self.ring.gap_error

    @property
    def min_distance(self) -> np.ndarray:
        """Return the closest pair's distance, per sample (m)."""
        return self.ring.min_distance


def simulate_fleet(params: ControllerParams, scenario: Scenario, fleet: Fleet,
                   start: Start | None = None) -> FleetRun:
    """
    Run the fleet's sampled-data closed loop (each robot as ``closed_loop.simulate``).

    The world of ``world(params, scenario, fleet)``, stepped by ``closed_loop.simulate_world`` with
    spacing: each robot's target range with the scenario's noise and dropout (its own
    streams), the inter-robot ranges of the fleet's ``Radio``; the target moves as
    ``sim.target`` says.
    """
    steps = scenario.steps
    return FleetRun.of(simulate_world(params, world(params, scenario, fleet, start), steps,
                                      spacing=True))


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
    return World(scenario, poses, [scenario.seed + i for i in range(fleet.robots)],
                 Radio(fleet, 1.0 / scenario.range_rate_hz))


def summarize_fleet(run: FleetRun, params: ControllerParams) -> dict[str, Any]:
    """Summary of a fleet run: per-robot summaries and the fleet's keys (``sim --json``)."""
    t = run.robots[0].t
    tail = t >= t[-1] - SPACED_WINDOW
    robots = [summarize(traj, params) for traj in run.robots]
    return {
        'robots': robots,
        'spacing_error_deg': float(np.degrees(run.gap_error[tail].max())),
        'min_robot_distance': float(run.min_distance.min()),
        'barrier_held': all(r['barrier_held'] for r in robots),
        'samples': int(len(t)),
    }


def csv_rows(run: FleetRun):
    """Yield the ``--csv`` rows: t, robot, x, y, theta, target_x, target_y, range, v, omega."""
    for k in range(len(run.robots[0].t)):
        for i, traj in enumerate(run.robots):
            yield (float(traj.t[k]), i, float(traj.x[k]), float(traj.y[k]),
                   float(traj.yaw[k]), float(traj.target_x[k]), float(traj.target_y[k]),
                   float(traj.range[k]), float(traj.linear[k]), float(traj.angular[k]))


CSV_HEADER = ('t', 'robot', 'x', 'y', 'theta', 'target_x', 'target_y', 'range', 'linear',
              'angular')
