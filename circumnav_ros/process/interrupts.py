"""
SIGINT and SIGTERM as an exception that unwinds every ``with`` block, or held back a while.

The offline tools and the demo run under ``with INTERRUPTS:``. The first SIGINT or SIGTERM
raises ``Interrupted`` (exit status 128 + signum by convention); the next ones are ignored,
so that the clean-up runs once. Within ``INTERRUPTS.held()`` the first one waits for the end
of the block (outputs move in together or not at all; a process started is a process
known). The ROS nodes use ``ros.executor.StopRequest`` instead: a stop request, never an
exception inside a callback.
"""
from __future__ import annotations

from contextlib import contextmanager
import ctypes
import os
import signal
import sys
import threading
from types import FrameType
from typing import Any, Iterator, Mapping

PARENT_ENV = 'CIRCUMNAV_STOP_WITH_PARENT'
"""Set to its pid by a process that starts nodes (``make demo``): they stop when it dies."""
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived (``signum``)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class Interrupts:
    """The handlers of SIGINT and SIGTERM while installed (``with INTERRUPTS:``)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.holding = 0
        self.pending: int | None = None
        self.previous: dict[int, Any] = {}

    def __enter__(self) -> 'Interrupts':
        """Install the handlers (in the main thread; elsewhere signals are not ours)."""
        self.pending = None
        if threading.current_thread() is threading.main_thread():
            self.previous = {sig: signal.signal(sig, self.interrupt) for sig in self.SIGNALS}
        return self

    def __exit__(self, *exc: object) -> None:
        """Restore the previous handlers."""
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        self.previous = {}

    def interrupt(self, signum: int, frame: FrameType | None) -> None:
        """Handle SIGINT or SIGTERM: raise now, or when the held block ends."""
        for sig in self.SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
        self.pending = signum
        if not self.holding:
            raise Interrupted(signum)

    def check(self) -> None:
        """Raise ``Interrupted`` if a signal arrived (a point in a held block where it may)."""
        if self.pending is not None:
            raise Interrupted(self.pending)

    @contextmanager
    def held(self, raise_pending: bool = True) -> Iterator[None]:
        """Hold an interrupt back until the end of the block (then raise it, if asked)."""
        self.holding += 1
        try:
            yield
        finally:
            self.holding -= 1
        if raise_pending and not self.holding and self.pending is not None:
            raise Interrupted(self.pending)


INTERRUPTS = Interrupts()


def stop_with_parent(environ: Mapping[str, str] | None = None) -> bool:
    """
    Ask for SIGTERM when the starting process dies, if it asked (``PARENT_ENV``).

    Call with the ``StopRequest`` installed: the signal then stops the node like a Ctrl-C
    (zero twist first), so a supervisor killed with SIGKILL leaves no robot moving and no
    node behind (``stop_with``). Return whether the death signal is armed.
    """
    wanted = (os.environ if environ is None else environ).get(PARENT_ENV, '')
    return wanted.isdigit() and stop_with(int(wanted))


def stop_with(parent: int) -> bool:
    """
    Ask for SIGTERM when ``parent``, the process that started this one, dies.

    The demo asks it of the process that started it (``make``) as its nodes ask it of the
    demo: a SIGKILL anywhere up the chain stops everything below, each the way a Ctrl-C
    would. Linux (``prctl(PR_SET_PDEATHSIG)``); elsewhere nothing happens. A parent already
    gone before the call is caught by comparing ``os.getppid()`` with ``parent``. Return
    whether the death signal is armed.
    """
    if not sys.platform.startswith('linux'):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
        return False
    if os.getppid() != parent:  # it died between fork and here
        os.kill(os.getpid(), signal.SIGTERM)
    return True
