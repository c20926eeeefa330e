"""Round trip: a demo recording (nodes over DDS) replayed gives the recorded commands."""
from __future__ import annotations

import json
import os
from pathlib import Path

from circumnav_ros.bags.reader import Bag, POSE_STAMPED
from circumnav_ros.cli import main
from conftest import CONFIG
from bag_support import read_replay_with_mcap
from demo_support import run_demo


def record_demo(out: Path) -> Path:
    """Run ``circumnav_ros.demo`` for 2 simulated s at the file's 1 kHz; return its bag."""
    # a domain apart from the node tests' 100-199
    done = run_demo(out, '--duration', '2', '--rate', '1000', domain_id=200 + os.getpid() % 30)
    assert (out / 'paper_sim' / 'metadata.yaml').exists(), done.stdout[-300:] + done.stderr
    with Bag(out / 'paper_sim') as b:
        assert b.count('/range') >= 1900
    return out / 'paper_sim'


def test_demo_recording_replays_to_the_recorded_commands(capsys, tmp_path):
    bag = record_demo(tmp_path / 'demo')
    # the node's clock is the header stamp; the recorder's log times are the sim clock
    assert main(['replay', str(bag), '--config', str(CONFIG / 'paper_sim.yaml'),
                 '--time', 'header', '--out', str(tmp_path / 'replay'), '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    assert s['read'] >= 1900 and s['accepted'] == s['read']
    # every recorded command the replay meets is the one it computes; on a busy machine the
    # recorder may miss one (the publishers keep the last 10), as it may miss a range
    assert s['recorded_matched'] >= 0.99 * s['read']
    assert s['recorded_omega_rms_diff'] <= 1e-9
    # the pose context (target_pose, once the demo records it) is copied, nothing else
    with Bag(bag) as b:
        context = {t: b.count(t) for name in ('robot_pose', 'target_pose')
                   for t in b.named(POSE_STAMPED, name)}
    assert s['copied'] == context
    read_replay_with_mcap(tmp_path / 'replay', s['accepted'], s['copied'])
    png = tmp_path / 'demo.png'
    assert main(['plot', str(bag), '--config', str(CONFIG / 'paper_sim.yaml'),
                 '--out', str(png), '--json']) == 0
    p = json.loads(capsys.readouterr().out)
    assert p['pose_topic'] == '/odom' and p['range_topic'] == '/range'
    assert p['target_poses'] == context.get(p['target_topic'], 0)
    assert png.stat().st_size > 20_000
