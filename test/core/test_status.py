"""The controller's status: the most severe level, and every reason that holds."""
from __future__ import annotations

import pytest

from circumnav_ros.core.status import ControllerState, ERROR, OK, summary, WARN

PREFLIGHT = 'preflight: 3 of 48 grid starts cross a barrier at 100 Hz'


@pytest.mark.parametrize('state, level, parts', [
    (ControllerState(), WARN, ['waiting for range']),
    (ControllerState(started=True), OK, ['circumnavigating']),
    (ControllerState(started=True, warnings=(PREFLIGHT,)), WARN, [PREFLIGHT]),
    # an ERROR keeps every WARN reason beside it (issue 9: ERROR masked the preflight)
    (ControllerState(started=True, timed_out=True, silent_for=0.73, warnings=(PREFLIGHT,)),
     ERROR, ['no usable range for 0.73 s', PREFLIGHT]),
    (ControllerState(started=True, at_barrier=True, warnings=(PREFLIGHT,)), ERROR,
     ['range at or beyond a barrier', PREFLIGHT]),
    (ControllerState(started=True, timed_out=True, last_rejection='no_range_rate'), ERROR,
     ['(last sample rejected: no_range_rate)']),
    (ControllerState(started=True, foreign_source='robot2', source='robot1'), WARN,
     ["second source (frame_id 'robot2'); following 'robot1'"]),
    (ControllerState(halted='SIGTERM received', started=True, warnings=(PREFLIGHT,)), ERROR,
     ['halted: SIGTERM received; zero twist sent', PREFLIGHT]),
    # the start probe is how a robot set down in any heading starts: no warning
    (ControllerState(started=True, probing='start loop'), OK, ["start probe's loop"]),
    (ControllerState(started=True, probing='start turn', warnings=(PREFLIGHT,)), WARN,
     [PREFLIGHT, "start probe's turn"]),
    (ControllerState(started=True, probing='loop'), WARN, ['the margin probe (loop)']),
    (ControllerState(started=True, probing='hop leg'), OK, ['a radial hop (leg)']),
])
def test_every_reason_is_kept_most_severe_first(state, level, parts):
    got_level, message = summary(state)
    assert got_level == level
    positions = [message.index(p) for p in parts]
    assert positions == sorted(positions)
