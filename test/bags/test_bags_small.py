"""Small bags in tmp_path: every storage format, every bad input, the round trip."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

from circumnav_ros.bags import cdr
from circumnav_ros.bags.reader import Bag
from circumnav_ros.bags.replay import STATE_LABELS
from circumnav_ros.bags.writer import fast_available
from circumnav_ros.cli import main
from circumnav_ros.sim.closed_loop import Scenario, simulate
from circumnav_ros.core.range_controller import Command
from circumnav_ros.core.samples import control, RangeSample, replay_commands
from bag_support import (
    ramp, range_msg, range_raw, read_replay_with_mcap, read_with_mcap, tree, write_bag,
    write_pose_bag, write_raw_bag)
from conftest import CONFIG

PAPER = str(CONFIG / 'paper_sim.yaml')


def replay(tmp_path, bag, *extra):
    """Run ``circumnav replay`` with JSON; return (status, summary or None, out)."""
    out = tmp_path / 'out'
    status = main(['replay', str(bag), '--config', PAPER, '--out', str(out), '--json',
                   *extra])
    return status, out


@pytest.mark.parametrize('storage, store, name, version', [
    ('mcap', Stores.ROS2_JAZZY, 'b', 9),
    ('sqlite3', Stores.ROS2_JAZZY, 'b', 9),
    ('mcap', Stores.ROS2_HUMBLE, 'b', 8),
    ('sqlite3', Stores.ROS2_HUMBLE, 'b', 8),
    ('ros1', Stores.ROS1_NOETIC, 'b.bag', 0),
])
def test_each_storage_format_replays_the_same(capsys, tmp_path, storage, store, name,
                                              version):
    bag = write_bag(tmp_path / name, {'/range': ramp()}, storage, store, version=version)
    status, out = replay(tmp_path, bag)
    s = json.loads(capsys.readouterr().out)
    assert status == 0 and s['read'] == s['accepted'] == 50
    expected = replay_commands([RangeSample(ns // 10**9 + ns % 10**9 * 1e-9, f32(r))
                                for ns, r in ramp()], _paper_params())
    with Bag(out) as b:
        omega = [m.angular.z for _, _, m in b.messages(['/cmd_vel'])]
        state = [m for _, _, m in b.messages(['/controller_state'])]
    np.testing.assert_allclose(omega, [c.angular for c in expected], rtol=0, atol=1e-12)
    assert state[0].layout.dim[0].label == ','.join(STATE_LABELS)
    np.testing.assert_allclose(state[-1].data[0], expected[-1].range, atol=1e-7)
    # the official MCAP reader agrees, message by message
    independent = read_replay_with_mcap(out, 50)
    assert [m.angular.z for _, m in independent['/cmd_vel']] == omega
    assert [t for t, _ in independent['/cmd_vel']] == [ns for ns, _ in ramp()]
    assert [list(m.data) for _, m in independent['/controller_state']] \
        == [list(m.data) for m in state]
    wheels = [list(m.data) for _, m in independent['/wheel_speeds']]
    assert wheels == [[c.wheel_left, c.wheel_right] for c in expected]


def _frames(tmp_path, name, fast):
    """Write 5000 random frames of the replay's layouts (and one plain message)."""
    from circumnav_ros.bags.replay import OUTPUT_TOPICS, WHEEL_LABELS
    from circumnav_ros.bags.writer import BagWriter
    rng = np.random.default_rng(7)
    n = 5000
    stamps = [1_700_000_000_000_000_000 + 10_000_000 * k for k in range(n)]
    ts = get_typestore(Stores.ROS2_JAZZY)
    layouts = (cdr.TWIST, cdr.float64_array_layout(ts, WHEEL_LABELS),
               cdr.float64_array_layout(ts, STATE_LABELS))
    values = [rng.normal(size=(n, lay.count)) for lay in layouts]
    with BagWriter(tmp_path / name, OUTPUT_TOPICS, fast=fast) as w:
        assert w.fast is fast
        for lo in range(0, n, 1500):
            w.write_frames(stamps[lo:lo + 1500], layouts, [v[lo:lo + 1500] for v in values])
        w.write(0, stamps[-1] + 1, cdr.TWIST.encode((1.0, 0, 0, 0, 0, 2.0)))
    return tmp_path / name, stamps, values


@pytest.mark.skipif(not fast_available(), reason='the fast path is for rosbags 0.11.9 only')
def test_both_writer_paths_give_the_same_messages(tmp_path):
    # the packed-records storage and rosbags' public Writer.write: equal bytes per message
    # (rosbags reads both), equal decoded values (the official MCAP reader reads both)
    fast, stamps, values = _frames(tmp_path, 'fast', True)
    public, _, _ = _frames(tmp_path, 'public', False)
    with Bag(fast) as a, Bag(public) as b:
        topics = list(a.topics)
        assert a.topics == b.topics and [a.count(t) for t in topics] == [5001, 5000, 5000]
        assert list(a.raw(topics)) == list(b.raw(topics))
    counts = {'/cmd_vel': 5001, '/wheel_speeds': 5000, '/controller_state': 5000}
    types = dict(zip(counts, ('geometry_msgs/msg/Twist', *['std_msgs/msg/Float64MultiArray'] * 2)))
    decoded = [read_with_mcap(bag, counts, types) for bag in (fast, public)]
    for msgs in decoded:
        cmd = msgs['/cmd_vel']
        assert [t for t, _ in cmd] == [*stamps, stamps[-1] + 1]
        assert [(m.linear.x, m.linear.y, m.linear.z, m.angular.x, m.angular.y, m.angular.z)
                for _, m in cmd[:-1]] == [tuple(row) for row in values[0].tolist()]
        assert [list(m.data) for _, m in msgs['/wheel_speeds']] == values[1].tolist()
        assert [list(m.data) for _, m in msgs['/controller_state']] == values[2].tolist()
        assert msgs['/controller_state'][0][1].layout.dim[0].label == ','.join(STATE_LABELS)


def test_another_rosbags_release_takes_the_public_path(capsys, monkeypatch, tmp_path):
    from circumnav_ros.bags import writer
    monkeypatch.setattr(writer, 'version', lambda name: '0.11.10')
    assert not writer.fast_available()
    with pytest.raises(ValueError, match='needs rosbags 0.11.9, not 0.11.10'):
        writer.BagWriter(tmp_path / 'x', [], fast=True)
    bag = write_bag(tmp_path / 'b', {'/range': ramp()})
    status, out = replay(tmp_path, bag)
    assert status == 0 and json.loads(capsys.readouterr().out)['accepted'] == 50
    omega = [m.angular.z for _, m in read_replay_with_mcap(out, 50)['/cmd_vel']]
    expected = replay_commands([RangeSample(ns // 10**9 + ns % 10**9 * 1e-9, f32(r))
                                for ns, r in ramp()], _paper_params())
    assert omega == [c.angular for c in expected]


@pytest.mark.parametrize('fast', [False, True])
def test_a_failing_bag_writer_aborts_and_leaves_nothing(monkeypatch, tmp_path, fast):
    from rosbags.rosbag2 import Writer
    from circumnav_ros.bags import writer
    if fast and not fast_available():
        pytest.skip('the fast path is for rosbags 0.11.9 only')
    calls = []
    monkeypatch.setattr(Writer, 'abort', lambda self: calls.append('abort'))
    monkeypatch.setattr(Writer, 'close', lambda self: calls.append('close'))
    with pytest.raises(RuntimeError, match='halfway'):
        with writer.BagWriter(tmp_path / 'o', [('/cmd_vel', 'geometry_msgs/msg/Twist')],
                              fast=fast) as w:
            w.write(0, 1, cdr.TWIST.encode((0.1, 0, 0, 0, 0, 0.2)))
            raise RuntimeError('halfway')
    assert calls == ['abort'] and list(tmp_path.iterdir()) == []


def f32(value: float) -> float:
    """Round to float32, as a Range message carries it."""
    return float(np.float32(value))


def _paper_params():
    from circumnav_ros import config
    return config.load(PAPER)[0]


def test_codecs_equal_the_typestore():
    ts = get_typestore(Stores.ROS2_JAZZY)
    assert cdr.TWIST.encode((0.25, 0, 0, 0, 0, -1.5)) == bytes(ts.serialize_cdr(
        ts.types['geometry_msgs/msg/Twist'](
            linear=ts.types['geometry_msgs/msg/Vector3'](x=0.25, y=0.0, z=0.0),
            angular=ts.types['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=-1.5)),
        'geometry_msgs/msg/Twist'))
    for labels in (('left', 'right'), STATE_LABELS, ('a',)):
        values = [0.5 + k for k in range(len(labels))]
        raw = cdr.float64_array_layout(ts, labels).encode(values)
        msg = ts.deserialize_cdr(raw, 'std_msgs/msg/Float64MultiArray')
        assert list(msg.data) == values and msg.layout.dim[0].size == len(labels)
        assert raw == bytes(ts.serialize_cdr(msg, 'std_msgs/msg/Float64MultiArray'))


def test_replay_is_lazy():
    def endless():
        k = 0
        while True:
            yield RangeSample(k * 0.01, 0.8)
            k += 1
    results = control(endless(), _paper_params())
    first = [next(results) for _ in range(3)]
    assert all(isinstance(c, Command) for c in first)


def test_round_trip_recording_reproduces_recorded_commands(capsys, tmp_path):
    # a closed-loop run's ranges as float32 Range messages, and the commands the core
    # gives for exactly those messages (what a live node publishes), 1 ms after each range
    params = _paper_params()
    traj = simulate(params, Scenario(duration=5.0, range_rate_hz=100.0))
    t0 = 1_700_000_000_000_000_000
    ns = [t0 + int(round(t * 1e9)) for t in traj.t]
    live = replay_commands([RangeSample(n // 10**9 + n % 10**9 * 1e-9, f32(r))
                            for n, r in zip(ns, traj.measured)], params)
    assert len({round(c.angular, 3) for c in live}) > 100
    cmds = [(n + 1_000_000, c.linear, c.angular) for n, c in zip(ns, live)]
    bag = write_bag(tmp_path / 'rec', {'/range': list(zip(ns, traj.measured))},
                    commands=cmds)
    status, out = replay(tmp_path, bag)
    s = json.loads(capsys.readouterr().out)
    assert status == 0 and s['accepted'] == len(ns) == len(live)
    assert s['recorded_omega_rms_diff'] <= 1e-9
    cmds = read_replay_with_mcap(out, len(live))['/cmd_vel']
    assert [m.angular.z for _, m in cmds] == [c.angular for c in live]


@pytest.mark.parametrize('make, message', [
    (lambda p: p / 'missing', 'no such file'),
    (lambda p: (p / 'x.txt').write_text('hi') and p / 'x.txt', 'not a bag'),
    (lambda p: (p / 'd').mkdir() or p / 'd', 'not a bag (no metadata.yaml)'),
    (lambda p: _truncated(p, 'sqlite3'), 'bag'),
    (lambda p: _truncated(p, 'mcap'), 'bag'),
    (lambda p: _garbage_db3(p), 'not a readable bag'),
    (lambda p: write_bag(p / 'e', {'/range': []}), 'empty bag'),
    (lambda p: _no_range(p), 'no Range topic'),
    (lambda p: write_bag(p / 'two', {'/a': ramp(3), '/b': ramp(3)}),
     '2 Range topics, choose one with --range-topic: /a, /b'),
])
def test_bad_input_is_one_line_exit_2_and_no_output(capsys, tmp_path, make, message):
    src = tmp_path / 'src'
    src.mkdir()
    bag = make(src)
    before = tree(bag) if bag.exists() else None
    work = tmp_path / 'work'
    work.mkdir()
    png, csv = work / 'p.png', work / 'c.csv'
    status = main(['replay', str(bag), '--config', PAPER, '--out', str(work / 'out'),
                   '--plot', str(png), '--csv', str(csv)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1, err
    assert err[0].startswith('circumnav replay: error:') and message in err[0]
    assert list(work.iterdir()) == []
    if before is not None:
        assert tree(bag) == before


@pytest.mark.parametrize('cut', [0, 3, 10, 15, 20, 39])
def test_a_truncated_range_inside_a_sound_bag_is_one_line_exit_2(capsys, tmp_path, cut):
    # the first message is whole (the typestore check passes); the 11th is cut to ``cut``
    # bytes (a whole one is 48): the header unpack, and the fields after the frame_id
    raws = [(ns, range_raw(ns, r)) for ns, r in ramp(20)]
    raws[10] = (raws[10][0], raws[10][1][:cut])
    bag = write_raw_bag(tmp_path / 'b', '/range', 'sensor_msgs/msg/Range', raws)
    work = tmp_path / 'work'
    work.mkdir()
    status = main(['replay', str(bag), '--config', PAPER, '--out', str(work / 'out'),
                   '--csv', str(work / 'c.csv'), '--plot', str(work / 'p.png')])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1, err
    assert 'cannot decode sensor_msgs/msg/Range on /range' in err[0]
    assert f'message too short ({cut} bytes)' in err[0]
    assert list(work.iterdir()) == []


@pytest.mark.parametrize('frame', ['', 'uwb', 'r\u00e9cepteur_2'])
def test_the_fast_decoder_reads_the_frame_id(frame):
    ns, got, low, high, r = cdr.range_fields(range_raw(123, 0.5, frame_id=frame))
    assert (ns, got, low, high) == (123, frame, 0.0, 0.0) and r == f32(0.5)


def test_a_frame_id_that_is_not_utf8_still_replays():
    raw = bytearray(range_raw(5, 0.5, frame_id='abc'))
    raw[16:19] = b'\xff\xfe\xfd'  # the three characters of the frame_id
    ns, frame, _, _, r = cdr.range_fields(bytes(raw))
    assert (ns, frame, r) == (5, '\ufffd' * 3, f32(0.5))


def test_replay_follows_one_sensor_as_the_node_does(capsys, tmp_path):
    # two sensors' ranges interleaved on one topic: the first frame_id is followed, the
    # other's samples are rejected (foreign_source) instead of mixing two ranges into z
    raws = [(ns, range_raw(ns, r if k % 2 == 0 else r + 0.3,
                           frame_id='uwb' if k % 2 == 0 else 'uwb_2'))
            for k, (ns, r) in enumerate(ramp(40))]
    bag = write_raw_bag(tmp_path / 'b', '/range', 'sensor_msgs/msg/Range', raws)
    status, out = replay(tmp_path, bag)
    s = json.loads(capsys.readouterr().out)
    assert status == 0 and s['read'] == 40 and s['accepted'] == 20
    assert s['rejected'] == {'foreign_source': 20}
    ours = [(ns, r) for k, (ns, r) in enumerate(ramp(40)) if k % 2 == 0]
    expected = replay_commands([RangeSample(ns // 10**9 + ns % 10**9 * 1e-9, f32(r), 0.0,
                                            0.0, 'uwb') for ns, r in ours], _paper_params())
    with Bag(out) as b:
        omega = [m.angular.z for _, _, m in b.messages(['/cmd_vel'])]
    np.testing.assert_allclose(omega, [c.angular for c in expected], rtol=0, atol=1e-12)


def test_unknown_topic_and_wrong_type(capsys, tmp_path):
    bag = write_bag(tmp_path / 'b', {'/range': ramp(3)}, commands=[(1, 0.1, 0.2)])
    assert replay(tmp_path, bag, '--range-topic', '/nope')[0] == 2
    assert 'no topic /nope (topics: /cmd_vel, /range)' in capsys.readouterr().err
    assert replay(tmp_path, bag, '--range-topic', '/cmd_vel')[0] == 2
    assert 'is geometry_msgs/msg/Twist, not Range' in capsys.readouterr().err
    assert not (tmp_path / 'out').exists()


def test_output_never_overwrites_or_lands_in_the_input(capsys, tmp_path):
    bag = write_bag(tmp_path / 'b', {'/range': ramp(3)})
    before = tree(bag)
    (tmp_path / 'out').mkdir()
    assert replay(tmp_path, bag)[0] == 2
    assert 'exists already' in capsys.readouterr().err
    assert main(['replay', str(bag), '--config', PAPER, '--out', str(bag / 'x')]) == 2
    assert 'inside the input bag' in capsys.readouterr().err
    assert tree(bag) == before


def test_rejections_are_counted_not_written(capsys, tmp_path):
    samples = ramp(10)
    samples[3] = (samples[3][0], float('inf'))
    samples[5] = (samples[5][0], float('nan'))
    samples[7] = (samples[6][0], 0.8)  # same stamp as the one before: stale
    bag = write_bag(tmp_path / 'b', {'/range': samples})
    status, out = replay(tmp_path, bag, '--csv', str(tmp_path / 'c.csv'),
                         '--plot', str(tmp_path / 'p.png'))
    s = json.loads(capsys.readouterr().out)
    assert s['rejected'] == {'nan': 1, 'no_return': 1, 'stale_stamp': 1}
    assert s['accepted'] == 7 and s['written'] == 21
    read_replay_with_mcap(out, 7)
    assert len((tmp_path / 'c.csv').read_text().splitlines()) == 8
    assert (tmp_path / 'p.png').stat().st_size > 10_000


def test_plot_of_a_replay_output(capsys, tmp_path):
    bag = write_bag(tmp_path / 'b', {'/range': ramp()})
    _, out = replay(tmp_path, bag)
    capsys.readouterr()
    read_replay_with_mcap(out, 50)
    png = tmp_path / 'p.png'
    assert main(['plot', str(out), '--out', str(png), '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    assert s['range_topic'] == '/controller_state' and s['ranges'] == 50
    assert png.read_bytes()[:4] == b'\x89PNG'


def test_plot_without_commands_is_an_error(capsys, tmp_path):
    bag = write_bag(tmp_path / 'b', {'/range': ramp()})
    assert main(['plot', str(bag), '--out', str(tmp_path / 'p.png')]) == 2
    assert 'no cmd_vel' in capsys.readouterr().err
    assert not (tmp_path / 'p.png').exists()


def _truncated(p, storage):
    bag = write_bag(p / f't_{storage}', {'/range': ramp(3000)}, storage)
    data = next(f for f in bag.iterdir() if f.suffix in ('.db3', '.mcap'))
    content = data.read_bytes()
    data.write_bytes(content[:len(content) // 2])
    return bag


def _garbage_db3(p):
    bag = write_bag(p / 'g', {'/range': ramp(3)}, 'sqlite3')
    db = next(bag.glob('*.db3'))
    db.write_bytes(b'not a database' * 100)
    return bag


def _no_range(p):
    from rosbags.rosbag2 import Writer
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(p / 'n', version=9) as w:
        c = w.add_connection('/chatter', 'std_msgs/msg/String', typestore=ts)
        w.write(c, 1, ts.serialize_cdr(ts.types['std_msgs/msg/String'](data='x'),
                                       'std_msgs/msg/String'))
    return p / 'n'


def test_topics_of_unknown_types_are_skipped(capsys, tmp_path):
    # a bag without embedded definitions (as Galactic/Humble record) with a custom type
    import sqlite3
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import get_types_from_msg
    custom = get_typestore(Stores.ROS2_JAZZY)
    custom.register(get_types_from_msg('int32 a', 'custom_msgs/msg/Foo'))
    path = tmp_path / 'u'
    with Writer(path, version=9) as w:
        c = w.add_connection('/weird', 'custom_msgs/msg/Foo', typestore=custom)
        w.write(c, 5, b'\x00\x01\x00\x00\x01\x00\x00\x00')
        c = w.add_connection('/range', 'sensor_msgs/msg/Range', typestore=custom)
        for ns, r in ramp(5):
            w.write(c, ns, custom.serialize_cdr(range_msg(custom, ns, r),
                                                'sensor_msgs/msg/Range'))
    with sqlite3.connect(next(path.glob('*.db3'))) as db:
        db.execute('DELETE FROM message_definitions')
    with Bag(path) as bag:
        assert bag.store == 'ros2_jazzy' and list(bag.topics) == ['/range']
    status, out = replay(tmp_path, path)
    assert status == 0 and json.loads(capsys.readouterr().out)['accepted'] == 5
    read_replay_with_mcap(out, 5)


@pytest.mark.parametrize('args, message', [
    (['--robot-topic', '/nope', '--target-xy', '0', '0'], 'no topic /nope'),
    (['--robot-topic', '/range', '--target-xy', '0', '0'], 'is sensor_msgs/msg/Range'),
])
def test_mocap_range_errors(capsys, tmp_path, args, message):
    bag = write_bag(tmp_path / 'b', {'/range': ramp(3)})
    out = tmp_path / 'out'
    assert main(['mocap-range', str(bag), *args, '--out', str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith('circumnav mocap-range:')
    assert not out.exists()


def test_mocap_range_fixed_target(capsys, tmp_path):
    path = write_pose_bag(tmp_path / 'p', [(3.0, 4.0 + k, 1.0) for k in range(10)])
    out = tmp_path / 'out'
    assert main(['mocap-range', str(path), '--robot-topic', '/pose', '--target-xy', '0', '0',
                 '--out', str(out), '--json']) == 0
    s = json.loads(capsys.readouterr().out)
    assert s['written'] == 10 and s['min_range'] == 5.0
    with Bag(out) as bag:
        msgs = [m for _, _, m in bag.messages(['/range'])]
    assert [m.range for m in msgs[:2]] == [5.0, pytest.approx(np.hypot(3, 5), rel=1e-7)]
    assert msgs[3].header.stamp.sec == 3 and msgs[0].header.frame_id == 'base_link'
    independent = read_with_mcap(out, {'/range': 10, '/robot_pose': 10},
                                 {'/range': 'sensor_msgs/msg/Range',
                                  '/robot_pose': 'geometry_msgs/msg/PoseStamped'})
    assert [m.range for _, m in independent['/range']] == [m.range for m in msgs]
    assert [(t, m.pose.position.y) for t, m in independent['/robot_pose']] \
        == [(k * 10**9, 4.0 + k) for k in range(10)]
    assert [(m.header.stamp.sec, m.header.frame_id) for _, m in independent['/range']] \
        == [(k, 'base_link') for k in range(10)]


def test_the_recorder_leaves_nothing_when_a_run_is_given_up(tmp_path):
    """The demo's recorder: ``abort`` (or an exception in its with block) removes the bag."""
    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import Range

    from circumnav_ros.demo.recorder import Recorder
    context = Context()
    rclpy.init(context=context, domain_id=os.getpid() % 100 + 100)
    try:
        with pytest.raises(RuntimeError):
            with Recorder(tmp_path / 'failed', {'range': Range}, context=context) as rec:
                rec.writer.write(rec.writer.connections[0], 1, b'\0\1\0\0' + bytes(40))
                raise RuntimeError('the run failed')
        assert not (tmp_path / 'failed').exists()
        with Recorder(tmp_path / 'done', {'range': Range}, context=context):
            pass
        assert (tmp_path / 'done' / 'metadata.yaml').exists()
    finally:
        context.try_shutdown()
