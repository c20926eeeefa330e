"""``circumnav_ros.demo`` with a fleet: fleet_sim and three namespaced controllers over DDS."""
from __future__ import annotations

import ast
import math
import os
from pathlib import Path
import signal

import numpy as np

from bag_support import read_with_mcap
from circumnav_ros import config
from demo_support import (DEMO_DOMAIN_ID as DOMAIN_ID, DemoProcess, kill_all, node_processes,
                          private_config, run_demo)

ROBOTS = 3


def summary_lines(stdout: str) -> dict[str, str]:
    """Return the demo's summary lines (``key: value``, after the progress lines) as text."""
    return dict(line.strip().split(': ', 1) for line in stdout.splitlines()
                if ': ' in line and not line.startswith(('demo: ', 't = ')))


def stamp(msg) -> tuple[int, int]:
    """Return a message's stamp as (sec, nanosec)."""
    return msg.header.stamp.sec, msg.header.stamp.nanosec


def test_the_fleet_demo_records_every_robot_and_judges_the_barrier(tmp_path):
    path = private_config(tmp_path, 'fleet_3.yaml')
    out = tmp_path / 'out'
    done = run_demo(out, '--duration', '3', domain_id=DOMAIN_ID, config=path)
    assert done.stderr == '', done.stderr
    assert done.stdout.startswith(f'demo: {path} at 100 Hz for 3 simulated s, fleet_sim and 3 '
                                  'controllers in lockstep over DDS\n')
    summary = summary_lines(done.stdout)
    assert done.returncode == 0 and summary['barrier_held'] == 'True'
    assert summary['outcome'].startswith('barrier held for every robot, spacing error ')
    assert summary['outcome'].endswith(' m, the run complete')
    counts = ast.literal_eval(summary['messages'])
    for i in range(ROBOTS):
        assert summary[f'robot{i}'].endswith('barrier held')
        assert counts[f'robot{i}/range'] == counts[f'robot{i}/cmd_vel'] == 301  # lockstep
    schemas = {f'/{topic.lstrip("/")}': kind for topic, kind in (
        *((f'robot{i}/{name}', kind) for i in range(ROBOTS) for name, kind in (
            ('range', 'sensor_msgs/msg/Range'), ('cmd_vel', 'geometry_msgs/msg/TwistStamped'),
            ('odom', 'nav_msgs/msg/Odometry'), ('range_ahead', 'sensor_msgs/msg/Range'),
            ('range_behind', 'sensor_msgs/msg/Range'))),
        ('robot0/target_pose', 'geometry_msgs/msg/PoseStamped'),
        ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
        ('/markers', 'visualization_msgs/msg/MarkerArray'))}
    messages = read_with_mcap(out / 'fleet_3', {f'/{t.lstrip("/")}': n
                                                for t, n in counts.items()}, schemas)
    # the one annulus of the fleet, latched: sent once (a static target), recorded
    (markers,) = [m for _, m in messages['/markers']]
    assert [m.ns for m in markers.markers] == ['annulus'] * 3 + ['target']
    odom = [{stamp(m): (m.pose.pose.position.x, m.pose.pose.position.y)
             for _, m in messages[f'/robot{i}/odom']} for i in range(ROBOTS)]
    target = {stamp(m): (m.pose.position.x, m.pose.position.y)
              for _, m in messages['/robot0/target_pose']}
    params = config.load(path)[0]
    for i in range(ROBOTS):
        assert set(odom[i]) == set(target) and len(target) == 301
        r = np.array([math.dist(odom[i][k], target[k]) for k in target])
        assert np.all((r > params.safe_radius) & (r < params.sensing_radius))
        # the inter-robot range to the robot ahead: the distance at the step (noise 1 mm)
        ahead = messages[f'/robot{i}/range_ahead']
        assert len(ahead) > 200
        j = (i + 1) % ROBOTS
        np.testing.assert_allclose([m.range for _, m in ahead],
                                   [math.dist(odom[i][stamp(m)], odom[j][stamp(m)])
                                    for _, m in ahead], atol=0.01)
    # each controller in its namespace heard its neighbours: its speed left 1
    factors: dict[str, set[float]] = {}
    for _, msg in messages['/diagnostics']:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'speed_factor' in values:
                factors.setdefault(status.hardware_id, set()).add(float(values['speed_factor']))
    assert sorted(factors) == [f'/robot{i}' for i in range(ROBOTS)]
    assert all(f != {1.0} for f in factors.values()), factors
    assert (out / 'fleet_3.png').stat().st_size > 20_000
    assert not node_processes(str(tmp_path))


def test_a_controller_that_dies_ends_the_fleet_demo_with_one_line(tmp_path):
    path = private_config(tmp_path, 'fleet_3.yaml')
    out = tmp_path / 'out'
    demo = DemoProcess(out, path, '--duration', '600', domain_id=DOMAIN_ID,
                       logs=tmp_path / 'logs')
    try:
        demo.wait_for_line(lambda line: line.startswith('t = ') and float(line.split()[2]) > 0)
        pids = [pid for pid in node_processes(str(tmp_path))
                if b'__ns:=/robot1' in Path(f'/proc/{pid}/cmdline').read_bytes()]
        assert len(pids) == 1, pids
        os.kill(pids[0], signal.SIGKILL)
        returncode, stdout, stderr = demo.finish()
        assert returncode == 1, stderr
        assert stderr.startswith('error: robot1/controller was killed by SIGKILL'), stderr
        assert not out.exists() and not node_processes(str(tmp_path))
    finally:
        kill_all(demo, str(tmp_path))


def test_the_fleet_plan_gives_all_pairs_peers_and_refuses_a_leave():
    """``--set all_pairs=true``: peers for every controller, no remaps; a leave: refused."""
    import argparse

    import pytest

    from circumnav_ros.demo.children import DemoError
    from circumnav_ros.demo.fleet_run import plan
    from conftest import CONFIG

    path = CONFIG / 'fleet_3.yaml'
    args = argparse.Namespace(config=path)
    _, nodes = plan(args, config.load_run(path, {'all_pairs': True}))
    controllers = [cmd for name, cmd in nodes.nodes if name.endswith('/controller')]
    assert len(controllers) == ROBOTS
    for cmd in controllers:
        assert "peers:=['robot0', 'robot1', 'robot2']" in cmd
        assert not any(arg.startswith('neighbor_') for arg in cmd)
    sim = dict(nodes.nodes)['fleet_sim']
    assert 'lockstep_subscribers:=3' in sim and 'all_pairs:=true' in sim
    with pytest.raises(DemoError, match='leave_robot and join_robot'):
        plan(args, config.load_run(path, {'all_pairs': True, 'leave_robot': 1}))
