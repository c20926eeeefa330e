"""The real bags in ../shared/bags: each opens and gives its documented result."""
from __future__ import annotations

import json

import numpy as np
import pytest

from circumnav_ros.bags import cdr
from circumnav_ros.bags.errors import BagError
from circumnav_ros.bags.reader import Bag, POSE_STAMPED, RANGE
from circumnav_ros.cli import main
from bag_support import read_replay_with_mcap, read_with_mcap, tree
from conftest import BAGS, CONFIG

B02 = BAGS / '02_tiers_uwb_moving_vs_static_galactic_db3' / 'rosbag2_2022_09_07-17_25_41'
B03 = BAGS / '03_tiers_uwb_static_4robots_galactic_db3' / 'rosbag2_2022_10_04-11_30_31'
B04 = BAGS / '04_webots_walker_range_twist_humble_db3' / 'rosbag2_2025_11_25-01_28_41'
B07 = BAGS / '07_ros1_sonar_range_bag' / 'sonar_filter_test.bag'
B08 = BAGS / '08_rosbag2_talker_qos_mismatch_db3' / 'talker'
POSES = {'/robot_pose': POSE_STAMPED, '/target_pose': POSE_STAMPED}
UWB = ['--set', 'desired_radius=2.5', '--set', 'safe_radius=1.0', '--set',
       'sensing_radius=4.0']


def test_the_real_bags_are_beside_the_repository():
    """The real bags are read from ../shared/bags (never copied in); missing is a failure."""
    assert BAGS.is_dir(), f'{BAGS} not found: the real bags must be beside the repository'


@pytest.mark.parametrize('path, store, ranges', [
    (B02, 'ros2_galactic', {'/uwb/tof/n_2/n_3/distance': 3357}),
    (B03, 'ros2_galactic', {'/uwb/tof/n_3/n_4/distance': 120, '/uwb/tof/n_3/n_5/distance': 60,
                            '/uwb/tof/n_3/n_7/distance': 60, '/uwb/tof/n_4/n_5/distance': 60,
                            '/uwb/tof/n_4/n_7/distance': 60, '/uwb/tof/n_7/n_5/distance': 59}),
    (B04, 'ros2_humble', {'/left_sensor': 609, '/right_sensor': 609}),
    (B07, 'embedded', {'/water_uavcan_master/ultrasonic_l1': 199,
                       '/water_uavcan_master/ultrasonic_m': 199,
                       '/water_uavcan_master/ultrasonic_r1': 199}),
])
def test_real_bag_opens_with_matching_typestore(path, store, ranges):
    with Bag(path) as bag:
        assert bag.store == store
        assert {t: bag.count(t) for t in bag.of_type(RANGE)} == ranges
        for topic in ranges:
            msgs = list(bag.messages([topic]))
            assert len(msgs) == ranges[topic]
            if not bag.is_ros1:
                # the fast decoder of the replay agrees with the typestore on every message
                for (_, _, raw), (_, _, msg) in zip(bag.raw([topic]), msgs):
                    ns, frame, low, high, r = cdr.range_fields(raw)
                    assert (frame, low, high) == (msg.header.frame_id, msg.min_range,
                                                  msg.max_range)
                    assert r == msg.range or (np.isnan(r) and np.isnan(msg.range))
                    assert ns == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def test_humble_range_does_not_decode_with_jazzy():
    from rosbags.typesys import get_typestore, Stores
    with Bag(B04) as bag:
        raw = next(bag.raw(['/left_sensor']))[2]
    with pytest.raises(Exception):
        get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(raw, RANGE)


def test_bag08_metadata_disagreeing_with_database_is_one_clear_error(capsys, tmp_path):
    with pytest.raises(BagError, match='metadata.yaml disagrees with its database'):
        Bag(B08).__enter__()
    before = tree(B08)
    assert main(['replay', str(B08), '--config', str(CONFIG / 'paper_sim.yaml'),
                 '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'disagrees' in err[0]
    assert not list(tmp_path.iterdir()) and tree(B08) == before


def _replay(capsys, tmp_path, path, *extra):
    out = tmp_path / 'out'
    status = main(['replay', str(path), '--config', str(CONFIG / 'paper_sim.yaml'),
                   '--out', str(out), '--json', *extra])
    summary = json.loads(capsys.readouterr().out)
    cmds = read_replay_with_mcap(out, summary['accepted'])['/cmd_vel']
    if cmds:
        assert cmds[-1][1].angular.z == summary['final_omega']
    return status, summary, out


def test_bag02_uwb_replays_inside_the_barriers(capsys, tmp_path):
    before = tree(B02)
    status, s, out = _replay(capsys, tmp_path, B02, *UWB)
    assert status == 0 and s['read'] == s['accepted'] == 3357 and s['rejected'] == {}
    assert s['min_range'] == pytest.approx(1.63, abs=1e-6)
    assert s['max_range'] == pytest.approx(3.28, abs=1e-6)
    assert s['barrier_held'] is True and s['written'] == 3 * 3357
    assert 'recorded_omega_rms_diff' not in s
    with Bag(out) as bag:
        assert bag.topics == {'/cmd_vel': 'geometry_msgs/msg/Twist',
                              '/controller_state': 'std_msgs/msg/Float64MultiArray',
                              '/wheel_speeds': 'std_msgs/msg/Float64MultiArray'}
        assert all(bag.count(t) == 3357 for t in bag.topics)
    assert tree(B02) == before


def test_bag02_with_paper_radii_stops_at_the_outer_barrier(capsys, tmp_path):
    status, s, _ = _replay(capsys, tmp_path, B02)
    assert status == 0 and s['stopped'] == 3357 and s['barrier_held'] is False
    assert s['final_omega'] == 0.0


def test_bag03_needs_a_topic_and_takes_one(capsys, tmp_path):
    assert main(['replay', str(B03), '--config', str(CONFIG / 'paper_sim.yaml'),
                 '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert '6 Range topics' in err and '/uwb/tof/n_7/n_5/distance' in err
    status, s, _ = _replay(capsys, tmp_path, B03, '--range-topic',
                           '/uwb/tof/n_3/n_4/distance', '--set', 'desired_radius=3.6',
                           '--set', 'safe_radius=2.0', '--set', 'sensing_radius=5.0')
    assert s['read'] == 120 and s['barrier_held'] is True
    assert 3.5 < s['min_range'] <= s['max_range'] < 3.7


def test_bag04_no_return_at_max_range_is_accepted_and_compared(capsys, tmp_path):
    # 'no return' is recorded as range == max_range (0.15): a valid reading; with the
    # paper radii every reading is inside r_i = 0.5, so every command is a stop
    status, s, _ = _replay(capsys, tmp_path, B04, '--range-topic', '/left_sensor')
    assert status == 0 and s['accepted'] == 609 and s['stopped'] == 609
    assert s['max_range'] == pytest.approx(0.15, abs=1e-7)
    assert s['recorded_topic'] == '/cmd_vel'
    assert s['recorded_matched'] == 609
    assert s['recorded_omega_rms_diff'] == pytest.approx(0.606, abs=0.01)


@pytest.mark.parametrize('topic, accepted, rejected', [
    ('/water_uavcan_master/ultrasonic_l1', 0, {'no_return': 199}),
    ('/water_uavcan_master/ultrasonic_m', 199, {}),
    ('/water_uavcan_master/ultrasonic_r1', 199, {}),
])
def test_bag07_ros1_sonar(capsys, tmp_path, topic, accepted, rejected):
    status, s, _ = _replay(capsys, tmp_path, B07, '--range-topic', topic)
    assert s['accepted'] == accepted and s['rejected'] == rejected
    assert status == (0 if accepted else 1)


def test_bag07_header_time_gives_the_same_commands(capsys, tmp_path):
    topic = '/water_uavcan_master/ultrasonic_r1'
    (tmp_path / 'a').mkdir()
    (tmp_path / 'b').mkdir()
    _, log, _ = _replay(capsys, tmp_path / 'a', B07, '--range-topic', topic)
    _, head, _ = _replay(capsys, tmp_path / 'b', B07, '--range-topic', topic,
                         '--time', 'header')
    assert head['time'] == 'header' and head['accepted'] == log['accepted'] == 199
    assert head['final_omega'] == pytest.approx(log['final_omega'], abs=1e-6)


def test_bag02_mocap_range_minus_uwb(capsys, tmp_path):
    out = tmp_path / 'mocap'
    assert main(['mocap-range', str(B02),
                 '--robot-topic', '/vrpn_client_node/turtlebot01_cap/pose',
                 '--target-topic', '/vrpn_client_node/turtlebot03_cap/pose',
                 '--compare-topic', '/uwb/tof/n_2/n_3/distance',
                 '--out', str(out), '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    assert s['written'] == 5342 and s['matched'] >= 3300
    assert s['bias'] == pytest.approx(0.25, abs=0.03)
    assert s['std'] == pytest.approx(0.06, abs=0.02)
    assert 1.4 < s['min_range'] < s['max_range'] < 3.0
    assert s['robot_poses'] == 5342 and 0 < s['target_poses'] <= 5342
    with Bag(out) as bag:
        assert bag.topics == {'/range': RANGE, **POSES} and bag.count('/range') == 5342
        ranges = [m.range for _, _, m in bag.messages(['/range'])]
    independent = read_with_mcap(
        out, {'/range': 5342, '/robot_pose': 5342, '/target_pose': s['target_poses']},
        {'/range': RANGE, **POSES})['/range']
    assert [m.range for _, m in independent] == ranges


def test_bag03_mocap_range_of_static_bodies_with_fixed_target(capsys, tmp_path):
    assert main(['mocap-range', str(B03), '--robot-topic',
                 '/vrpn_client_node/turtlebot1_cap/pose', '--target-xy', '0', '0',
                 '--out', str(tmp_path / 'm'), '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    assert s['written'] == 483 and s['max_range'] - s['min_range'] < 0.01
    assert s['target_pose_topic'] is None and s['target_poses'] == 0
    read_with_mcap(tmp_path / 'm', {'/range': 483, '/robot_pose': 483},
                   {'/range': RANGE, '/robot_pose': POSE_STAMPED})


def test_plot_real_bag_with_range_and_commands(capsys, tmp_path):
    png = tmp_path / 'p.png'
    assert main(['plot', str(B04), '--range-topic', '/left_sensor', '--out', str(png),
                 '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    assert s['ranges'] == 609 and s['commands'] == 611
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
