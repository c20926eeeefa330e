"""
Offline replay of range samples through the controller: the loop, no I/O.

``circumnav replay`` feeds it from a bag; the node feeds ``RangeController`` the same way
from DDS, so the same samples give the same commands. Everything streams: one sample in,
one result out.
"""
from __future__ import annotations

import math
from typing import Any, Iterable, Iterator, NamedTuple

from circumnav_ros.core.range_controller import Command, RangeController, Rejection
from circumnav_ros.core.params import ControllerParams


class RangeSample(NamedTuple):
    """
    One range reading as a Range message has it: stamp (s), range and its limits (m).

    ``frame_id`` names the sensor; the controller follows the first one it accepts and
    rejects the others (``foreign_source``), as the node does.
    """

    stamp: float
    range: float
    min_range: float = 0.0
    max_range: float = 0.0
    frame_id: str = ''


def control(samples: Iterable[RangeSample], params: ControllerParams
            ) -> Iterator[Command | Rejection]:
    """Yield the controller's result for each sample, lazily, in order."""
    update = RangeController(params).update
    for s in samples:
        yield update(s.stamp, s.range, None, s.min_range, s.max_range, s.frame_id)


def replay_commands(samples: Iterable[RangeSample], params: ControllerParams
                    ) -> list[Command]:
    """Return the commands (accepted samples only) the controller gives for ``samples``."""
    return [c for c in control(samples, params) if isinstance(c, Command)]


class Tally:
    """Running summary of a replay: counts, range extremes, last command, barrier."""

    def __init__(self) -> None:
        self.read = 0
        self.accepted = 0
        self.stopped = 0
        self.rejected: dict[str, int] = {}
        self.min_range = math.inf
        self.max_range = -math.inf
        self.last: Command | None = None

    def add(self, result: Command | Rejection) -> None:
        """Count one result."""
        self.read += 1
        if isinstance(result, Rejection):
            self.rejected[result.reason] = self.rejected.get(result.reason, 0) + 1
            return
        self.accepted += 1
        self.stopped += result.stopped
        r = result.range
        if r < self.min_range:
            self.min_range = r
        if r > self.max_range:
            self.max_range = r
        self.last = result

    def summary(self) -> dict[str, Any]:
        """
        Return the JSON summary.

        ``barrier_held`` is true when no accepted range was at or beyond a barrier (no stop
        command); range and omega values are null when nothing was accepted.
        """
        last = self.last
        return {
            'read': self.read,
            'accepted': self.accepted,
            'rejected': dict(sorted(self.rejected.items())),
            'stopped': self.stopped,
            'min_range': self.min_range if self.accepted else None,
            'max_range': self.max_range if self.accepted else None,
            'final_range': last.range if last else None,
            'final_omega': last.angular if last else None,
            'barrier_held': self.stopped == 0,
        }


def stamp_seconds(sec: int, nanosec: int) -> float:
    """Return a stamp (builtin_interfaces/Time's sec, nanosec) in s: sec + nanosec * 1e-9."""
    return sec + nanosec * 1e-9
