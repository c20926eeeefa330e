"""A moving target: MoCap range with its poses, replayed with them, plotted with its path."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from circumnav_ros.bags.reader import Bag, POSE_STAMPED, RANGE
from circumnav_ros.bags.replay import replay_bag
from circumnav_ros.bags.writer import fast_available
from circumnav_ros.cli import main
from circumnav_ros.core.params import ControllerParams
from bag_support import ramp, read_replay_with_mcap, read_with_mcap, write_bag
from conftest import BAGS, CONFIG

B05 = BAGS / '05_tiers_uwb_moving_chair_target_galactic_db3' \
    / 'only_chair_camera_uwb_chair_moving_01'
ROBOT, CHAIR = '/vrpn_client_node/turtlebot1_cap/pose', '/vrpn_client_node/chair_final/pose'
PAPER = str(CONFIG / 'paper_sim.yaml')
# radii around the 2.0-2.35 m that turtlebot1 keeps from the chair (checked below)
SAFE, DESIRED, SENSING = 1.5, 2.2, 3.0
BRACKET = ['--set', f'safe_radius={SAFE}', '--set', f'desired_radius={DESIRED}',
           '--set', f'sensing_radius={SENSING}']
S = 1_000_000_000


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _xy(msg) -> tuple[float, float]:
    return msg.pose.position.x, msg.pose.position.y


def _b05_expected(max_age: float = 0.5) -> dict:
    """Compute the MoCap ranges of bag 05 straight from rosbags (not the package's reader)."""
    with AnyReader([B05], default_typestore=get_typestore(Stores.ROS2_GALACTIC)) as reader:
        assert 'depthai_ros_msgs/msg/SpatialDetectionArray' in {
            c.msgtype for c in reader.connections}
        conns = [c for c in reader.connections if c.topic in (ROBOT, CHAIR)]
        rows = [(c.topic, t, reader.deserialize(raw, c.msgtype))
                for c, t, raw in reader.messages(connections=conns)]
    chair = None
    robots, targets, ranges, skipped = [], [], [], {}
    for topic, t, msg in rows:
        if topic == CHAIR:
            chair = (t, msg)
            continue
        reason = 'no_target' if chair is None \
            else 'stale_target' if abs(_stamp(msg) - _stamp(chair[1])) > max_age else None
        if reason:
            skipped[reason] = skipped.get(reason, 0) + 1
            continue
        if not targets or targets[-1] is not chair:
            targets.append(chair)
        robots.append((t, msg))
        (rx, ry), (cx, cy) = _xy(msg), _xy(chair[1])
        ranges.append(math.hypot(rx - cx, ry - cy))
    return {'robots': robots, 'targets': targets, 'ranges': ranges, 'skipped': skipped,
            'robot_count': sum(topic == ROBOT for topic, _, _ in rows)}


def _poses(messages) -> list[tuple[int, int, int, float, float, float, float]]:
    """Return (log ns, sec, nanosec, x, y, z, w) of decoded PoseStamped messages."""
    return [(t, m.header.stamp.sec, m.header.stamp.nanosec, m.pose.position.x,
             m.pose.position.y, m.pose.position.z, m.pose.orientation.w) for t, m in messages]


def test_bag05_skips_the_unknown_detection_type():
    with Bag(B05) as bag:
        assert bag.store == 'ros2_galactic'
        assert not any('Spatial' in t for t in bag.topics)
        assert {t: bag.count(t) for t in bag.of_type(POSE_STAMPED)} == {
            CHAIR: 2030, ROBOT: 2026, '/vrpn_client_node/turtlebot3_cap/pose': 2029}


def test_bag05_mocap_range_to_the_moving_chair_replay_and_plot(capsys, tmp_path):
    want = _b05_expected()
    n, m = len(want['ranges']), len(want['targets'])
    assert n + sum(want['skipped'].values()) == want['robot_count'] == 2026
    assert SAFE < min(want['ranges']) < DESIRED < max(want['ranges']) < SENSING
    mocap = tmp_path / 'mocap'
    assert main(['mocap-range', str(B05), '--robot-topic', ROBOT, '--target-topic', CHAIR,
                 '--out', str(mocap), '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s['written'], s['robot_poses'], s['target_poses']) == (n, n, m)
    assert s['skipped'] == want['skipped']
    assert (s['robot_pose_topic'], s['target_pose_topic']) == ('/robot_pose', '/target_pose')
    assert s['min_range'] == pytest.approx(min(want['ranges']), abs=1e-12)
    out = read_with_mcap(mocap, {'/range': n, '/robot_pose': n, '/target_pose': m},
                         {'/range': RANGE, '/robot_pose': POSE_STAMPED,
                          '/target_pose': POSE_STAMPED})
    # every range is the distance between the recorded robot and chair poses
    np.testing.assert_allclose([r.range for _, r in out['/range']],
                               np.float32(want['ranges']), rtol=1e-7, atol=0)
    assert _poses(out['/robot_pose']) == _poses(want['robots'])
    assert _poses(out['/target_pose']) == _poses(want['targets'])
    assert [t for t, _ in out['/range']] == [t for t, _ in want['robots']]
    assert [(r.header.stamp.sec, r.header.stamp.nanosec) for _, r in out['/range']] \
        == [p[1:3] for p in _poses(want['robots'])]
    # ... and the output alone says so: each range with the target pose logged before it
    t_target = [t for t, _ in out['/target_pose']]
    for (t, r), (_, robot) in zip(out['/range'], out['/robot_pose']):
        target = out['/target_pose'][np.searchsorted(t_target, t, side='right') - 1][1]
        (rx, ry), (tx, ty) = _xy(robot), _xy(target)
        assert r.range == pytest.approx(math.hypot(rx - tx, ry - ty), rel=1e-7)
    copied = {'/robot_pose': n, '/target_pose': m}
    # the paper's radii: every range is beyond r_o, so every command is a stop
    assert main(['replay', str(mocap), '--config', PAPER, '--out', str(tmp_path / 'stop'),
                 '--json']) == 0
    stop = json.loads(capsys.readouterr().out)
    assert stop['accepted'] == stop['stopped'] == n and stop['barrier_held'] is False
    assert stop['copied'] == copied and stop['written'] == 3 * n + n + m
    replayed = read_replay_with_mcap(tmp_path / 'stop', n, copied)
    assert {(c.linear.x, c.angular.z) for _, c in replayed['/cmd_vel']} == {(0.0, 0.0)}
    # radii around the recorded ranges: real commands, and the poses passed through
    assert main(['replay', str(mocap), '--config', PAPER, *BRACKET,
                 '--out', str(tmp_path / 'run'), '--json']) == 0
    run = json.loads(capsys.readouterr().out)
    assert run['accepted'] == n and run['stopped'] == 0 and run['barrier_held'] is True
    assert run['copied'] == copied
    replayed = read_replay_with_mcap(tmp_path / 'run', n, copied)
    v = np.array([c.linear.x for _, c in replayed['/cmd_vel']])
    w = np.array([c.angular.z for _, c in replayed['/cmd_vel']])
    assert (v > 0).all() and np.isfinite(w).all() and np.ptp(w) > 0.1
    assert w[-1] == run['final_omega']
    assert [st.data[0] for _, st in replayed['/controller_state']] \
        == [r.range for _, r in out['/range']]
    for topic in copied:
        assert _poses(replayed[topic]) == _poses(out[topic])
    png = tmp_path / 'run.png'
    assert main(['plot', str(tmp_path / 'run'), '--config', PAPER, *BRACKET,
                 '--out', str(png), '--json']) == 0
    p = json.loads(capsys.readouterr().out)
    assert (p['pose_topic'], p['target_topic'], p['target_poses']) \
        == ('/robot_pose', '/target_pose', m)
    assert p['ranges'] == p['commands'] == n
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_mocap_range_writes_the_poses_it_used(capsys, tmp_path):
    # robot at (k, 0) from 0.5 s; target poses at 1.0 s (0, 1), 2.5 s (0, 2), 2.8 s (0, 3)
    robot = [(int(0.5 * S), 0.0, 0.0)] + [(k * S + S // 10, float(k), 0.0)
                                          for k in range(1, 7)]
    target = [(S, 0.0, 1.0), (int(2.5 * S), 0.0, 2.0), (int(2.8 * S), 0.0, 3.0)]
    bag = write_bag(tmp_path / 'b', {}, poses={'/robot': robot, '/target': target})
    out = tmp_path / 'out'
    assert main(['mocap-range', str(bag), '--robot-topic', '/robot', '--target-topic',
                 '/target', '--max-target-age', '2', '--out-topic', '/r1/range',
                 '--out', str(out), '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    # 0.5 s: no target yet; 5.1 s and 6.1 s: the 2.8 s target is more than 2 s old
    assert s['skipped'] == {'no_target': 1, 'stale_target': 2}
    assert (s['written'], s['robot_poses'], s['target_poses']) == (4, 4, 2)
    assert (s['robot_pose_topic'], s['target_pose_topic']) == ('/r1/robot_pose',
                                                               '/r1/target_pose')
    got = read_with_mcap(out, {'/r1/range': 4, '/r1/robot_pose': 4, '/r1/target_pose': 2},
                         {'/r1/range': RANGE, '/r1/robot_pose': POSE_STAMPED,
                          '/r1/target_pose': POSE_STAMPED})
    np.testing.assert_allclose([m.range for _, m in got['/r1/range']],
                               [math.sqrt(2), math.sqrt(5), math.sqrt(18), 5.0], rtol=1e-7)
    # the 2.5 s pose was replaced before any robot pose used it: not written
    assert [(t, _xy(m)) for t, m in got['/r1/target_pose']] \
        == [(S, (0.0, 1.0)), (int(2.8 * S), (0.0, 3.0))]
    assert [(t, _xy(m)) for t, m in got['/r1/robot_pose']] \
        == [(t, (x, y)) for t, x, y in robot[1:5]]
    assert [m.header.frame_id for _, m in got['/r1/robot_pose']] == ['w'] * 4


@pytest.mark.parametrize('topic', ['/robot_pose', '/a/target_pose'])
def test_mocap_range_out_topic_cannot_be_a_pose_topic(capsys, tmp_path, topic):
    bag = write_bag(tmp_path / 'b', {}, poses={'/p': [(S, 1.0, 0.0)]})
    assert main(['mocap-range', str(bag), '--robot-topic', '/p', '--target-xy', '0', '0',
                 '--out-topic', topic, '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f'--out-topic {topic}' in err[0]
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('fast', [False, *([True] if fast_available() else [])])
def test_replay_copies_the_pose_context_and_nothing_else(tmp_path, fast):
    samples = ramp()
    poses = {'/a/robot_pose': [(t + 1, 0.8, 0.1) for t, _ in samples[::2]],
             '/a/target_pose': [(t + 2, 0.01 * k, 0.0) for k, (t, _) in enumerate(samples)],
             '/other/pose': [(t, 5.0, 5.0) for t, _ in samples[:3]]}
    bag = write_bag(tmp_path / 'b', {'/range': samples}, poses=poses)
    s = replay_bag(bag, tmp_path / 'out', ControllerParams(), fast_writer=fast)
    copied = {'/a/robot_pose': 25, '/a/target_pose': 50}
    assert s['copied'] == copied and s['written'] == 3 * 50 + 75
    got = read_replay_with_mcap(tmp_path / 'out', 50, copied)  # no /other/pose
    for topic in copied:
        assert [(t, _xy(m)) for t, m in got[topic]] == [(t, (x, y)) for t, x, y in poses[topic]]
    with Bag(tmp_path / 'out') as out:  # log-time order holds across the topics
        stamps = [t for _, t, _ in out.raw(list(out.topics))]
    assert stamps == sorted(stamps)


def _plot_bag(tmp_path, targets=('/robot1/target_pose',)):
    samples = ramp()
    poses = {'/robot1/robot_pose': [(t, 0.9, 0.0) for t, _ in samples]}
    for k, name in enumerate(targets):
        poses[name] = [(t + 1, 0.02 * j, float(k)) for j, (t, _) in enumerate(samples[:20])]
    return write_bag(tmp_path / 'b', {'/range': samples}, poses=poses,
                     commands=[(t + 1000, 0.1, 0.2) for t, _ in samples])


def test_plot_draws_the_target_path(capsys, monkeypatch, tmp_path):
    import circumnav_ros.figures as figures
    drawn = {}
    real = figures.four_panels

    def spy(*args, **kwargs):
        drawn.update(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(figures, 'four_panels', spy)
    png = tmp_path / 'p.png'
    assert main(['plot', str(_plot_bag(tmp_path)), '--out', str(png), '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s['pose_topic'], s['target_topic'], s['target_poses']) \
        == ('/robot1/robot_pose', '/robot1/target_pose', 20)
    np.testing.assert_allclose(drawn['target'], [[0.02 * j for j in range(20)], [0.0] * 20])
    np.testing.assert_allclose(drawn['xy'], [[0.9] * 50, [0.0] * 50])
    assert png.read_bytes()[:4] == b'\x89PNG'


def test_plot_target_topic_flag(capsys, tmp_path):
    bag = _plot_bag(tmp_path, ('/robot1/target_pose', '/robot2/target_pose'))
    png = tmp_path / 'p.png'
    assert main(['plot', str(bag), '--out', str(png)]) == 2
    err = capsys.readouterr().err
    assert '2 target_pose topics' in err and '/robot2/target_pose' in err
    assert not png.exists()
    assert main(['plot', str(bag), '--target-topic', '/robot2/target_pose', '--out', str(png),
                 '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s['target_topic'], s['target_poses'], s['pose_topic']) \
        == ('/robot2/target_pose', 20, '/robot1/robot_pose')
    assert main(['plot', str(bag), '--target-topic', '/range', '--out', str(png),
                 '--force']) == 2
    assert 'topic /range is sensor_msgs/msg/Range' in capsys.readouterr().err


def test_plot_without_a_target_keeps_the_origin(capsys, tmp_path):
    bag = write_bag(tmp_path / 'b', {'/range': ramp()}, poses={'/pose': [(1, 0.9, 0.0)]},
                    commands=[(t, 0.1, 0.2) for t, _ in ramp()])
    assert main(['plot', str(bag), '--out', str(tmp_path / 'p.png'), '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s['pose_topic'], s['target_topic'], s['target_poses']) == ('/pose', None, 0)
