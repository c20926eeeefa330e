"""Helpers for the demo tests: the demo as a process, its output lines, its node processes."""
from __future__ import annotations

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
from typing import Callable

from conftest import CONFIG, ROOT

# the demos' own DDS domain: apart from the in-process node tests (100-199), whose nodes a
# failed test may leave behind, and from test_bags_demo (200-229)
DEMO_DOMAIN_ID = 10 + os.getpid() % 40


def demo_env(domain_id: int) -> dict[str, str]:
    """Return the demo's environment: loopback DDS on ``domain_id``."""
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                ROS_DOMAIN_ID=str(domain_id), MPLBACKEND='Agg')


def demo_command(out: Path, config: Path, *args: str) -> list[str]:
    """Return the command line of ``circumnav_ros.demo`` writing to ``out``."""
    return [sys.executable, '-m', 'circumnav_ros.demo', '--config', str(config),
            '--out', str(out), *args]


def run_demo(out: Path, *args: str, domain_id: int, config: Path = CONFIG / 'paper_sim.yaml'
             ) -> subprocess.CompletedProcess:
    """Run the demo to its end (a generous bound: only a hung demo reaches it)."""
    return subprocess.run(demo_command(out, config, *args), cwd=ROOT, env=demo_env(domain_id),
                          capture_output=True, text=True, timeout=600)


class DemoProcess:
    """The demo started in the background, its stdout and stderr in files under ``logs``."""

    def __init__(self, out: Path, config: Path, *args: str, domain_id: int, logs: Path
                 ) -> None:
        logs.mkdir(parents=True, exist_ok=True)
        self.stdout_path, self.stderr_path = logs / 'stdout.txt', logs / 'stderr.txt'
        with open(self.stdout_path, 'w') as stdout, open(self.stderr_path, 'w') as stderr:
            self.proc = subprocess.Popen(demo_command(out, config, *args), cwd=ROOT,
                                         env=demo_env(domain_id), stdout=stdout, stderr=stderr)

    def lines(self) -> list[str]:
        """Return the complete lines the demo has printed to stdout so far."""
        text = self.stdout_path.read_text()
        return [line for line in text.splitlines(keepends=True) if line.endswith('\n')]

    def wait_for_line(self, wanted: Callable[[str], bool], timeout: float = 120.0) -> str:
        """Return the first stdout line that is ``wanted`` (AssertionError at the deadline)."""
        deadline = time.monotonic() + timeout
        while True:
            found = [line for line in self.lines() if wanted(line)]
            if found:
                return found[0]
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f'no such line: {self.lines()[-5:]} '
                                     f'{self.stderr_path.read_text()[-500:]}')
            try:
                self.proc.wait(timeout=0.05)  # returns early when the demo exits
            except subprocess.TimeoutExpired:
                pass

    def finish(self, timeout: float = 120.0) -> tuple[int, str, str]:
        """Wait for the demo to exit; return (exit status, stdout, stderr)."""
        status = self.proc.wait(timeout=timeout)
        return status, self.stdout_path.read_text(), self.stderr_path.read_text()


def node_processes(marker: str) -> list[int]:
    """Return the pids of node processes (controller, the sims) with ``marker`` in their args."""
    pids = []
    for entry in Path('/proc').iterdir():
        try:
            args = (entry / 'cmdline').read_bytes().decode(errors='replace').split('\0')
        except OSError:
            continue  # not a process, or it has exited
        if marker in ' '.join(args) and any(a in args for a in (
                'circumnav_ros.nodes.controller', 'circumnav_ros.nodes.sim_robot',
                'circumnav_ros.nodes.fleet_sim')):
            pids.append(int(entry.name))
    return pids


def private_config(tmp_path: Path, name: str = 'paper_sim.yaml', text: str | None = None
                   ) -> Path:
    """Copy config/``name`` (or write ``text``) to ``tmp_path/config``: its path marks the run."""
    path = tmp_path / 'config' / name
    path.parent.mkdir(parents=True, exist_ok=True)
    if text is None:
        shutil.copy(CONFIG / name, path)
    else:
        path.write_text(text)
    return path


def kill_all(demo: DemoProcess, marker: str) -> None:
    """Kill the demo and its node processes, if a failed test left them running."""
    if demo.proc.poll() is None:
        demo.proc.kill()
    demo.proc.wait()
    for pid in node_processes(marker):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
