"""Round trip: a demo recording (nodes over DDS) replayed gives the recorded commands."""
from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys

from circumnav_ros.bags.reader import Bag
from circumnav_ros.cli import main
from conftest import CONFIG, ROOT


def record_demo(out: Path) -> Path:
    """Run ``circumnav_ros.demo`` for 2 simulated s; return its bag (2 attempts)."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(200 + os.getpid() % 30))  # apart from the node tests' 100-199
    logs = []
    for attempt in range(2):
        bag = out / f'try{attempt}' / 'paper_sim'
        done = subprocess.run(
            [sys.executable, '-m', 'circumnav_ros.demo', '--duration', '2', '--config',
             str(CONFIG / 'paper_sim.yaml'), '--out', str(bag.parent), '--timeout', '120'],
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
        logs.append(done.stdout[-300:] + done.stderr[-300:])
        if (bag / 'metadata.yaml').exists():
            with Bag(bag) as b:
                if b.count('/range') >= 1900:
                    return bag
    raise AssertionError(f'the demo recorded no run: {logs}')


def test_demo_recording_replays_to_the_recorded_commands(capsys, tmp_path):
    bag = record_demo(tmp_path)
    # the node's clock is the header stamp; the recorder's log times are the sim clock
    assert main(['replay', str(bag), '--config', str(CONFIG / 'paper_sim.yaml'),
                 '--time', 'header', '--out', str(tmp_path / 'replay'), '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    assert s['read'] >= 1900 and s['accepted'] == s['read'] == s['recorded_matched']
    assert s['recorded_omega_rms_diff'] <= 1e-9
    png = tmp_path / 'demo.png'
    assert main(['plot', str(bag), '--config', str(CONFIG / 'paper_sim.yaml'),
                 '--out', str(png), '--json']) == 0
    p = json.loads(capsys.readouterr().out)
    assert p['pose_topic'] == '/odom' and p['range_topic'] == '/range'
    assert png.stat().st_size > 20_000
