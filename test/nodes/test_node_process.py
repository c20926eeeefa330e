"""Separate processes over DDS: ``circumnav_ros.demo`` runs sim_robot and controller, records."""
from __future__ import annotations

import os
import subprocess
import sys

from bag_support import read_with_mcap
from conftest import ROOT
from demo_support import DEMO_DOMAIN_ID, run_demo


def test_demo_runs_both_nodes_as_processes_and_records_a_bag(tmp_path):
    """A short lockstep run: an MCAP bag of every topic, a PNG, a summary, exit 1 (too short)."""
    from rosbags.rosbag2 import Reader

    out = tmp_path / 'out'
    (out / 'paper_sim').mkdir(parents=True)  # an earlier run's outputs: --force replaces them
    (out / 'paper_sim' / 'metadata.yaml').write_text('an earlier run\n')
    (out / 'paper_sim.png').write_bytes(b'an earlier plot')
    done = run_demo(out, '--duration', '3', '--rate', '100', '--force', domain_id=DEMO_DOMAIN_ID)
    out_text = done.stdout + done.stderr
    assert done.returncode == 1, out_text  # 3 s: inside the barriers but not converged yet
    assert 'barrier_held: True' in out_text and 'converged: False' in out_text
    assert 't = 3.0 / 3 s' in done.stdout.splitlines()  # the progress line at the end
    assert done.stderr == '' and 'Traceback' not in out_text
    assert (out / 'paper_sim.png').stat().st_size > 10_000
    assert sorted(os.listdir(out)) == ['paper_sim', 'paper_sim.png']  # no staging left
    with Reader(out / 'paper_sim') as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
    # the sim stops itself at 3 s (stop_after) and the recorder drains: steps 0..300, each
    # with its answer
    assert counts['/range'] == 301 and counts['/odom'] >= 301, counts
    assert counts['/cmd_vel'] == counts['/wheel_speeds'] == 301, counts
    assert counts['/diagnostics'] >= 2  # >= 1 Hz of simulated time (t = 1, 2 s)
    assert types['/range'] == 'sensor_msgs/msg/Range'
    assert types['/cmd_vel'] == 'geometry_msgs/msg/TwistStamped'  # stamped with its range
    # and the official mcap library reads the same bag: counts, schemas, values
    read = read_with_mcap(out / 'paper_sim', counts, types)
    ranges = [m.range for _, m in read['/range']]
    assert all(0.5 < r < 1.4 for r in ranges)
    stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in read['/range']}
    assert {(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in read['/cmd_vel']} == stamps


def test_invalid_params_file_exits_non_zero_with_the_reason(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('controller:\n  ros__parameters:\n    safe_radius: 0.9\n')
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(os.getpid() % 100 + 100))
    done = subprocess.run([sys.executable, '-m', 'circumnav_ros.nodes.controller', '--ros-args',
                           '--params-file', str(bad)], env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 1
    assert 'safe_radius: must be < desired_radius' in done.stdout + done.stderr


def test_a_node_whose_parent_is_already_gone_stops_at_once():
    """stop_with_parent: the pid it was given is not its parent's (the parent died first)."""
    code = ('import os, signal\n'
            'from circumnav_ros.process.interrupts import PARENT_ENV, stop_with_parent\n'
            'got = []\n'
            'signal.signal(signal.SIGTERM, lambda *a: got.append(a[0]))\n'
            'print(stop_with_parent({}), got)\n'
            'print(stop_with_parent({PARENT_ENV: str(os.getppid())}), got)\n'
            'print(stop_with_parent({PARENT_ENV: "1"}), got)\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60, cwd=ROOT)
    assert done.stdout.splitlines() == ['False []', 'True []', 'True [15]'], done.stderr
