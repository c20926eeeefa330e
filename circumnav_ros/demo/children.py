"""
The demo's node processes: their environment, their command lines, starting and stopping.

Each node runs in its own process group with its output in an unnamed file; the demo stops
them in order (SIGINT, as Ctrl-C, then SIGKILL after ``STOP_WAIT``), and each stops by
itself (SIGTERM: a zero twist, then exit) when the demo dies, even by SIGKILL
(``process.interrupts.PARENT_ENV``).
"""
from __future__ import annotations

from contextlib import contextmanager
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
from typing import Any, IO, Iterator, Sequence

from circumnav_ros.process.interrupts import PARENT_ENV

STOP_WAIT = 10.0  # wall s for a node process to exit after SIGINT before it is killed
LOG_LINES = 8  # lines of a failed node's output shown under the error
# Fast DDS announces a new participant a few times, then every 3 s: here one node process in
# two missed the first announcements and was discovered 3 s late. Every 0.25 s instead.
FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="circumnav_demo" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
    </discovery_config></builtin></rtps>
  </participant>
</profiles>
"""


class DemoError(Exception):
    """A run that cannot finish, with the reason in one line and the processes to show."""

    def __init__(self, reason: str, children: Sequence['Child'] = ()) -> None:
        super().__init__(reason)
        self.children = tuple(children)


@contextmanager
def ros_environment() -> Iterator[dict[str, str]]:
    """
    Set up DDS for this process and return the node processes' environment.

    Loopback only, one domain id, and (unless the caller has a profile) the quicker
    announcements of ``FASTDDS_PROFILE``, from a file that lasts as long as the context.
    """
    names = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'FASTRTPS_DEFAULT_PROFILES_FILE')
    before = {name: os.environ.get(name) for name in names}
    with tempfile.NamedTemporaryFile('w', prefix='circumnav_demo_', suffix='.xml') as profile:
        profile.write(FASTDDS_PROFILE)
        profile.flush()
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 100))
        os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', profile.name)
        try:
            yield dict(os.environ, PYTHONUNBUFFERED='1')
        finally:
            for name, value in before.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value


def node_command(module: str, params_file: Path, **params: Any) -> list[str]:
    """Return the command line running ``circumnav_ros.nodes.<module>`` with a params file."""
    cmd = [sys.executable, '-m', f'circumnav_ros.nodes.{module}', '--ros-args',
           '--params-file', str(params_file)]
    for name, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else repr(value)
        cmd += ['-p', f'{name}:={text}']
    return cmd


class Child:
    """A node process in its own process group, its stdout and stderr in an unnamed file."""

    def __init__(self, name: str, cmd: Sequence[str], env: dict[str, str]) -> None:
        self.name = name
        self.log: IO[bytes] = tempfile.TemporaryFile()
        # its own group: a Ctrl-C reaches the demo only, which stops the nodes in order
        # and it stops (SIGTERM: zero twist, exit) when the demo dies, even by SIGKILL
        env = dict(env, **{PARENT_ENV: str(os.getpid())})
        self.proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=self.log,
                                     stderr=subprocess.STDOUT, process_group=0)
        self.stopped = False

    def tail(self, lines: int = LOG_LINES) -> list[str]:
        """Return the last ``lines`` non-blank lines of the process's output."""
        self.log.flush()
        size = self.log.seek(0, os.SEEK_END)
        self.log.seek(max(0, size - 16_384))
        text = self.log.read().decode(errors='replace')
        return [line.rstrip() for line in text.splitlines() if line.strip()][-lines:]

    def exited(self) -> str | None:
        """Say how the process ended when it exited by itself (None while it runs)."""
        if self.stopped or self.proc.poll() is None:
            return None
        code = self.proc.returncode
        said = (f'{self.name} was killed by {signal.Signals(-code).name}' if code < 0
                else f'{self.name} exited with {code}')
        return ': '.join([said, *self.tail(1)])

    def stop(self) -> None:
        """Interrupt the process (SIGINT, as Ctrl-C), kill it if it does not exit in time."""
        self.stopped = True
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            self.proc.send_signal(signal.SIGCONT)  # a stopped process handles it too
        try:
            self.proc.wait(timeout=STOP_WAIT)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        try:  # the worker processes it leaves behind (the controller's preflight pool)
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
