"""
The controller's status as a pure function of its state: level, every reason, key values.

``/diagnostics`` shows the most severe level and every reason that holds, most severe
first: an ERROR (stopped at a barrier, no usable range, halted, the emergency stop) never
hides a WARN of the configuration (certificate, preflight), of the input (a second range
source) or of the operator (``enable`` false, a lifecycle state other than active).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from circumnav_ros.core.probe import split

OK, WARN, ERROR = 0, 1, 2


@dataclass(frozen=True)
class ControllerState:
    """What the controller node knows, for its status (SI units; counts since start)."""

    halted: str = ''                # why the node stopped for good ('' while running)
    started: bool = False           # a range was accepted since start
    at_barrier: bool = False        # the last accepted range was at or beyond a barrier
    escaping: str = ''              # moving target: which barrier the range is at or beyond
    probing: str = ''               # a probe's or a hop's phase (core.probe.PHASES), '' in the law
    target_speed: float = float('nan')  # estimated target speed (m/s)
    max_target_speed: float = 0.0   # the design's bound (m/s; 0: static)
    silent_for: float = 0.0         # s without an accepted range (node clock)
    timed_out: bool = False         # the watchdog is holding the robot stopped
    last_rejection: str = ''        # reason of the last rejected sample since the last accepted
    foreign_source: str = ''        # frame_id of a refused second source, if any
    source: str = ''                # the frame_id the controller follows
    warnings: tuple[str, ...] = ()  # configuration warnings: certificate, preflight
    lifecycle: str = 'active'       # the node's lifecycle state (not active: commands nothing)
    enabled: bool = True            # the last ``enable`` (false: held stopped)
    emergency_stop: bool = False    # the last ``emergency_stop`` (true: held stopped)
    values: Mapping[str, Any] = field(default_factory=dict)


def reasons(s: ControllerState) -> list[tuple[int, str]]:
    """Return every (level, reason) that holds, most severe first."""
    out: list[tuple[int, str]] = []
    if s.halted:
        out.append((ERROR, f'halted: {s.halted}; zero twist sent'))
    if s.timed_out:
        why = f' (last sample rejected: {s.last_rejection})' if s.last_rejection else ''
        out.append((ERROR, f'stopped: no usable range for {s.silent_for:.2f} s{why}'))
    elif s.escaping:
        way = 'moving away from the target' if s.escaping == 'inner' else 'turning back'
        out.append((ERROR, f'range at or beyond the {s.escaping} barrier: escaping ({way})'))
    elif s.at_barrier:
        out.append((ERROR, 'stopped: range at or beyond a barrier'))
    move, step = split(s.probing)
    if move and not (s.halted or s.timed_out):
        if move == 'start':
            out.append((OK, f'starting: the start probe\'s {step} (a loop, then a turn in '
                            f'place to the circling direction)'))
        elif move == 'hop':
            out.append((OK, f'making way: a radial hop ({step})'))
        else:
            out.append((WARN, f'beyond a law barrier: the margin probe ({step})'))
    if not s.halted:
        if s.emergency_stop:
            out.append((ERROR, 'emergency stop: zero twist until released and a fresh range'))
        if not s.enabled:
            out.append((WARN, 'disabled (enable false): zero twist until enabled'))
        if s.lifecycle != 'active':
            out.append((WARN, f'lifecycle state {s.lifecycle}: commanding nothing'))
    if not s.started and not s.timed_out and not s.halted:
        out.append((WARN, 'waiting for range'))
    if s.foreign_source:
        out.append((WARN, f'refused ranges from a second source (frame_id '
                          f'{s.foreign_source!r}); following {s.source!r}'))
    if s.max_target_speed > 0.0 and s.target_speed > s.max_target_speed:
        out.append((WARN, f'target too fast: about {s.target_speed:.3f} m/s, the design '
                          f'holds up to max_target_speed {s.max_target_speed:g} m/s'))
    out.extend((WARN, w) for w in s.warnings)
    return sorted(out, key=lambda item: -item[0])


def summary(s: ControllerState) -> tuple[int, str]:
    """Return (level, message): the most severe level and every reason, joined."""
    found = reasons(s)
    if not found:
        return OK, 'circumnavigating'
    return found[0][0], '; '.join(text for _, text in found)
