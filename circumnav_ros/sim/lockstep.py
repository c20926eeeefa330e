"""
The lockstep protocol of the simulator nodes: when to start, to step, to send a step again.

A simulator in lockstep (``sim_robot``, ``fleet_sim`` with ``lockstep``) publishes a step,
then waits for a command from every robot whose range went out before it steps again, so
that the machine's speed changes the wall time of a run, never the run. ``Lockstep`` is
that protocol with the wall times injected; the node only converts messages and does what
it says:

- it starts once its listeners are connected and have stayed so for ``settle`` s (DDS
  discovery is one-sided: a listener that has just appeared may not hear the first step);
- a step is answered by a robot's first command after it went out (a TwistStamped only if
  it carries the step's stamp: an answer to an earlier step does not count);
- once every robot that was sent a range has answered, the simulator steps at once;
- a step unanswered for ``timeout`` s steps on with the held commands (the command was lost
  or the range rejected), except before the first answer of the run: then the first range
  was not heard, and the step is sent again (with the same draws).
"""
from __future__ import annotations

from typing import Hashable, Iterable

START, STEP, RESEND, WAIT = 'start', 'step', 'resend', 'wait'


class Lockstep:
    """
    When a lockstep simulator steps, from its messages and the wall clock (s).

    Parameters
    ----------
    timeout : float
        Wall s to wait for the answers to a step before stepping on.
    settle : float
        Wall s the listeners must stay connected before the first step.

    """

    def __init__(self, timeout: float, settle: float) -> None:
        self.timeout, self.settle = timeout, settle
        self.started = False
        self.answered = False  # a step of the run has been answered
        self.waiting: set[int] = set()  # robots sent a range, not answered yet
        self.stamp: Hashable | None = None  # the stamp of the step in wait
        self._connected_at: float | None = None
        self._sent_at = 0.0

    def poll(self, now: float, connected: bool) -> str:
        """
        Return what to do at wall time ``now``: START, STEP, RESEND or WAIT.

        ``connected``: the listeners are there (only asked before the start).
        """
        if not self.started:
            if not connected:
                self._connected_at = None
            elif self._connected_at is None:
                self._connected_at = now
            elif now - self._connected_at > self.settle:
                self.started = True
                return START
            return WAIT
        if self.waiting and now - self._sent_at > self.timeout:
            return STEP if self.answered else RESEND
        return WAIT

    def sent(self, robots: Iterable[int], stamp: Hashable, now: float) -> bool:
        """
        Note a step gone out at ``now`` with a range for each of ``robots``.

        Return whether there is an answer to wait for (False: every range was dropped, so
        the simulator steps on at once, as it would in real time).
        """
        self.waiting = set(robots)
        self.stamp = stamp
        self._sent_at = now
        return bool(self.waiting)

    def answer(self, robot: int, stamp: Hashable | None = None) -> bool:
        """
        Take a command of ``robot`` (``stamp``: a TwistStamped's; None: a plain Twist).

        Return True when it was the last answer the step waited for: step now.
        """
        if robot not in self.waiting or (stamp is not None and stamp != self.stamp):
            return False
        self.answered = True
        self.waiting.discard(robot)
        return not self.waiting
