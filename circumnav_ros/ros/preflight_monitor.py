"""
The controller's background configuration check: when to run it, and where.

``PreflightMonitor`` decides: after ``SAMPLES`` accepted ranges, and again after every
retune, it asks its runner for ``sim.preflight.quick_check`` of the parameters at the
measured sample rate, and keeps the warnings. The runner is injected: ``InlineRunner``
computes at once (tests, synchronous); ``ProcessRunner`` hands the job to a worker process
that runs at the lowest CPU priority (``SCHED_IDLE``) and is polled without blocking, so
the check never delays a command (no thread, no lock shared with the control callbacks).
"""
from __future__ import annotations

import os
import pickle
import statistics
import struct
import subprocess
import sys
from collections import deque
from typing import Any, Protocol

from circumnav_ros.core.params import ControllerParams

SAMPLES = 20  # accepted ranges that set the sample rate for the check
_FRAME = struct.Struct('<I')


class Runner(Protocol):
    """Runs one check at a time; ``poll`` returns its result once, when done."""

    def submit(self, params: ControllerParams, rate: float) -> None:
        """Start the check of ``params`` at ``rate`` Hz."""

    def poll(self) -> tuple[list[str], str] | None:
        """Return (warnings, error) of the finished check once, else None."""

    @property
    def busy(self) -> bool:
        """Tell whether a check is running."""

    def close(self) -> None:
        """Stop the runner."""


class InlineRunner:
    """Run the check in this process at ``submit``: for tests and for tools."""

    def __init__(self) -> None:
        self._result: tuple[list[str], str] | None = None
        self.submitted = 0

    def submit(self, params: ControllerParams, rate: float) -> None:
        """Compute the check now."""
        self.submitted += 1
        self._result = _check(params, rate)

    def poll(self) -> tuple[list[str], str] | None:
        """Return the last result once."""
        result, self._result = self._result, None
        return result

    @property
    def busy(self) -> bool:
        """Never busy: ``submit`` finishes the job."""
        return False

    def close(self) -> None:
        """Nothing to stop."""


def _check(params: ControllerParams, rate: float) -> tuple[list[str], str]:
    from circumnav_ros.sim.preflight import quick_check
    try:
        return quick_check(params, rate), ''
    except Exception as exc:  # noqa: BLE001 - reported as a diagnostics warning
        return [], f'{type(exc).__name__}: {exc}'


class ProcessRunner:
    """
    Run checks in a worker process (``python -m circumnav_ros.ros.preflight_monitor``).

    The worker is started at once, so its start-up (interpreter, numpy) is paid before
    ranges flow, and it lowers itself to ``SCHED_IDLE``: it only gets a CPU no one else
    wants. Jobs and results are length-prefixed pickles on its stdin and stdout; ``poll``
    reads what is there without blocking.
    """

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = subprocess.Popen(
            [sys.executable, '-m', 'circumnav_ros.ros.preflight_monitor'],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        os.set_blocking(self._proc.stdout.fileno(), False)  # type: ignore[union-attr]
        self._buffer = b''
        self._busy = False

    def submit(self, params: ControllerParams, rate: float) -> None:
        """Send the job to the worker."""
        if self._proc is None:
            return
        data = pickle.dumps((params, rate))
        try:
            self._proc.stdin.write(_FRAME.pack(len(data)) + data)  # type: ignore[union-attr]
            self._proc.stdin.flush()  # type: ignore[union-attr]
            self._busy = True
        except OSError:  # the worker died: no more checks
            self.close()

    def poll(self) -> tuple[list[str], str] | None:
        """Return the finished job's result once, else None (never blocks)."""
        if self._proc is None or not self._busy:
            return None
        try:
            chunk = os.read(self._proc.stdout.fileno(), 1 << 16)  # type: ignore[union-attr]
        except BlockingIOError:
            chunk = None
        if chunk == b'':
            self.close()
            return [], 'the preflight worker exited'
        self._buffer += chunk or b''
        if len(self._buffer) < _FRAME.size:
            return None
        (size,) = _FRAME.unpack_from(self._buffer)
        if len(self._buffer) < _FRAME.size + size:
            return None
        result = pickle.loads(self._buffer[_FRAME.size:_FRAME.size + size])
        self._buffer = self._buffer[_FRAME.size + size:]
        self._busy = False
        return result

    @property
    def busy(self) -> bool:
        """Tell whether a job is running."""
        return self._busy

    def close(self) -> None:
        """Stop the worker (idempotent)."""
        proc, self._proc = self._proc, None
        self._busy = False
        if proc is None:
            return
        try:
            proc.stdin.close()  # type: ignore[union-attr]
        except OSError:
            pass
        try:
            proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class PreflightMonitor:
    """
    Check the configuration at the measured sample rate, once per (parameters, rate).

    Call ``on_sample(stamp, params)`` for every accepted range and ``poll()`` from a timer;
    ``warnings`` holds the verdict of the last finished check, ``rate`` its rate (NaN
    before).
    """

    def __init__(self, runner: Runner, samples: int = SAMPLES) -> None:
        self.runner = runner
        self.samples = samples
        self._stamps: deque[float] = deque(maxlen=samples)
        self._key: tuple[ControllerParams, float] | None = None
        self._pending: tuple[ControllerParams, float] | None = None
        self._current: ControllerParams | None = None
        self.warnings: list[str] = []
        self.error = ''
        self.rate = float('nan')

    def on_sample(self, stamp: float, params: ControllerParams) -> None:
        """Record an accepted range's stamp; start a check when one is due."""
        self._stamps.append(stamp)
        self._current = params
        if len(self._stamps) < self.samples or self.runner.busy:
            return
        periods = [b - a for a, b in zip(self._stamps, list(self._stamps)[1:])]
        period = statistics.median(periods)
        if not period > 0.0:
            return
        key = (params, float(round(1.0 / period)))
        if key == self._key:
            return
        self._key = self._pending = key
        self.runner.submit(*key)

    def poll(self) -> list[str] | None:
        """Take a finished check's result; return its warnings when they are new, else None."""
        result = self.runner.poll()
        if result is None or self._pending is None:
            return None
        (warnings, error), (params, rate) = result, self._pending
        self._pending = None
        if params != self._current:
            self._key = None  # retuned meanwhile: check the new parameters next
            return None
        if error:
            self.error = error
            return None
        self.error = ''
        self.rate, self.warnings = rate, warnings
        return warnings

    def close(self) -> None:
        """Stop the runner."""
        self.runner.close()


def _worker() -> None:
    """Serve jobs from stdin at the lowest CPU priority until stdin closes."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):  # not Linux: the lowest nice level instead
        os.nice(19)
    source, sink = sys.stdin.buffer, sys.stdout.buffer
    while True:
        head = source.read(_FRAME.size)
        if len(head) < _FRAME.size:
            return
        (size,) = _FRAME.unpack(head)
        job: Any = pickle.loads(source.read(size))
        data = pickle.dumps(_check(*job))
        sink.write(_FRAME.pack(len(data)) + data)
        sink.flush()


if __name__ == '__main__':
    _worker()
