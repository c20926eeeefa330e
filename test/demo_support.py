"""Helpers for the demo tests: the demo as a process, its output lines, its node processes."""
from __future__ import annotations

import os
from pathlib import Path
import selectors
import shutil
import signal
import subprocess
import sys
import time
from typing import Callable

from conftest import CONFIG, ROOT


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


def start_demo(out: Path, config: Path, *args: str, domain_id: int) -> subprocess.Popen:
    """Start the demo; its stdout and stderr are pipes (text)."""
    return subprocess.Popen(demo_command(out, config, *args), cwd=ROOT,
                            env=demo_env(domain_id), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for_line(proc: subprocess.Popen, wanted: Callable[[str], bool],
                  timeout: float = 120.0) -> str:
    """Return the first stdout line of ``proc`` that is ``wanted`` (AssertionError at timeout)."""
    deadline = time.monotonic() + timeout
    seen: list[str] = []
    with selectors.DefaultSelector() as selector:
        selector.register(proc.stdout, selectors.EVENT_READ)
        while time.monotonic() < deadline:
            if not selector.select(timeout=deadline - time.monotonic()):
                continue
            line = proc.stdout.readline()
            if not line:
                break  # the process closed its stdout: it exited
            if wanted(line):
                return line
            seen.append(line)
    raise AssertionError(f'no such line within {timeout} s: {seen[-5:]}')


def node_processes(marker: str) -> list[int]:
    """Return the pids of node processes (controller, sim_robot) with ``marker`` in their args."""
    pids = []
    for entry in Path('/proc').iterdir():
        try:
            args = (entry / 'cmdline').read_bytes().decode(errors='replace').split('\0')
        except OSError:
            continue  # not a process, or it has exited
        if marker in ' '.join(args) and any(a in args for a in (
                'circumnav_ros.controller', 'circumnav_ros.sim_robot')):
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


def kill_all(proc: subprocess.Popen, marker: str) -> None:
    """Kill the demo and its node processes, if a failed test left them running."""
    if proc.poll() is None:
        proc.kill()
    proc.wait()
    for pid in node_processes(marker):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
