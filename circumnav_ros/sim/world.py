"""
The simulated world of one closed-loop step: robots around one target, stepped together.

Every simulator steps this: the scalar loop (``sim.closed_loop``: one robot), the fleet
loop (``sim.fleet``), and the ``sim_robot`` and ``fleet_sim`` nodes. A step is: ``sense``
(each robot's reading, and in a fleet the inter-robot ranges of its radio), then the
commands that arrive (``command``), then ``advance`` (every robot over one period with the
command in force, then the target). The step count, the time and the target's random walk
live here; each robot's draws live in its ``Robot``. ``sim.batch`` is the vector form of the
same step for many single-robot runs, held equal run by run.
"""
from __future__ import annotations

import math
from typing import Protocol, Sequence


from circumnav_ros.sim import plant, target
from circumnav_ros.sim.robot import Pose, Reading, Robot
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.sim.streams import Draws, target_stream


class Radio(Protocol):
    """Inter-robot ranging (``sim.fleet.Radio``): each robot's ``links``, in ring order."""

    links: list[list[int]]
    all_pairs: bool  # links to every other robot (the controllers' peers), else neighbours

    def ranges(self, poses: Sequence[Pose], t: float, redraw: bool = True
               ) -> list[list[float]]:
        """Return each robot's measured ranges over its links, m; NaN where lost."""


class Roster(Protocol):
    """Who is on the field and in the ring, and where a robot is set down (``sim.fleet``)."""

    def in_ring(self, t: float) -> list[bool]:
        """Return, per robot, whether it is in the ring at ``t`` (s): moving, heard."""

    def on_field(self, t: float) -> list[bool]:
        """Return, per robot, whether it is on the field at ``t`` (s)."""

    def set_down(self, i: int, poses: Sequence[Pose], target: Pose,
                 ringed: Sequence[bool]) -> Pose:
        """Return where robot ``i`` is set down among the ``ringed`` ``poses`` round ``target``."""


class World:
    """
    Robots around one target: the plant side of the closed-loop step.

    Parameters
    ----------
    scenario : Scenario
        The target's motion, the sample period, each robot's sensing and wheels.
    poses : sequence of Pose
        Each robot's start pose (x, y, cos yaw, sin yaw).
    seeds : sequence of int
        Each robot's seed (its noise and dropout streams).
    radio : Radio, optional
        A fleet's inter-robot ranging (``distances``).
    roster : Roster, optional
        A fleet whose robots leave or join: a robot out of the ring (``in_ring``) takes no
        command, and one that was in it stops where it is; a robot off the field stands
        where it was drawn until it is set down (``set_down``). None: every robot always
        in the ring.

    """

    def __init__(self, scenario: Scenario, poses: Sequence[Pose], seeds: Sequence[int],
                 radio: Radio | None = None, roster: Roster | None = None) -> None:
        self.scenario = scenario
        self.dt = 1.0 / scenario.range_rate_hz
        self.motion = target.motion(scenario)
        self.target: Pose = self.motion.pose
        self.robots = [Robot(scenario, pose, seed) for pose, seed in zip(poses, seeds)]
        self.radio = radio
        self.roster = roster
        self.k = 0
        n = len(self.robots)
        self.ringed, self.fielded = [True] * n, [True] * n
        self._call()
        self._turns = Draws(target_stream(scenario.seed), 'standard_normal') \
            if self.motion.kind == 'random' else None

    @classmethod
    def single(cls, scenario: Scenario) -> 'World':
        """Return the world of one robot at the scenario's start, with the scenario's seed."""
        s = scenario
        return cls(s, [plant.pose(s.initial_x, s.initial_y, s.initial_yaw)], [s.seed])

    @property
    def t(self) -> float:
        """Return the simulated time of the current step (s)."""
        return self.k * self.dt

    def sense(self, redraw: bool = True) -> list[Reading]:
        """Return each robot's reading of the step (``redraw=False``: the step sent again)."""
        return [robot.sense(self.target, self.motion.speed, redraw) for robot in self.robots]

    def distances(self, redraw: bool = True) -> list[list[float]]:
        """Return the step's inter-robot ranges, to (ahead, behind) per robot; NaN where lost."""
        assert self.radio is not None, 'a world without a radio has no inter-robot ranges'
        return self.radio.ranges([robot.pose for robot in self.robots], self.t, redraw)

    def command(self, i: int, v: float, w: float) -> bool:
        """
        Take a command for robot ``i`` now (m/s, rad/s); False if non-finite: ignored.

        A robot out of the ring takes none (a finite one is dropped).
        """
        if not self.ringed[i]:
            return math.isfinite(v) and math.isfinite(w)
        return self.robots[i].command(v, w, self.t)

    def _call(self) -> None:
        """Take the roster's word for now: stop the robots that left, set down the new ones."""
        if self.roster is None:
            return
        t = self.t
        ringed, fielded = self.roster.in_ring(t), self.roster.on_field(t)
        for i, robot in enumerate(self.robots):
            if fielded[i] and not self.fielded[i]:
                robot.place(self.roster.set_down(i, [r.pose for r in self.robots],
                                                 self.target, ringed))
            if self.ringed[i] and not ringed[i]:
                robot.stop()
        self.ringed, self.fielded = list(ringed), list(fielded)

    def advance(self) -> None:
        """Advance every robot over one period with its commands, then the target."""
        t, dt = self.t, self.dt
        motion, goal = self.motion, self.target
        turn = 0.0 if self._turns is None else float(self._turns.next_value())
        move = None if motion.speed == 0.0 else \
            (lambda pose, seconds: target.step(motion, pose, seconds, turn, period=dt))
        for robot in self.robots:
            robot.advance(t, dt, goal, motion.speed, move)
        self.target = target.step(motion, goal, dt, turn)
        self.k += 1
        self._call()
