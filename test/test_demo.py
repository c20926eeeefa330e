"""``circumnav_ros.demo`` when things go wrong: outputs in the way, a failing node, Ctrl-C."""
from __future__ import annotations

import os
from pathlib import Path
import select
import shutil
import signal
import subprocess
import sys
import time

import pytest

from conftest import CONFIG, ROOT
from demo_support import (DEMO_DOMAIN_ID as DOMAIN_ID, demo_command, demo_env, DemoProcess,
                          kill_all, node_processes, private_config, run_demo)


def old_outputs(out: Path) -> dict[str, bytes]:
    """Write stand-ins for an earlier run's bag and plot; return every file under ``out``."""
    (out / 'paper_sim').mkdir(parents=True)
    (out / 'paper_sim' / 'metadata.yaml').write_text('an earlier run\n')
    (out / 'paper_sim.png').write_bytes(b'an earlier plot')
    return tree(out)


def tree(out: Path) -> dict[str, bytes]:
    """Return relative path -> content of every file under ``out`` (hidden ones too)."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob('*'))
            if p.is_file()}


def moving(line: str) -> bool:
    """Return True for a progress line past the start (``t = 1.2 / 600 s``, t > 0)."""
    return line.startswith('t = ') and float(line.split()[2]) > 0.0


@pytest.mark.parametrize('existing', ['paper_sim', 'paper_sim.png'])
def test_existing_outputs_are_refused_without_force(tmp_path, existing):
    out = tmp_path / 'out'
    old_outputs(out)
    for path in out.iterdir():
        if path.name != existing:
            shutil.rmtree(path) if path.is_dir() else path.unlink()
    before = tree(out)
    done = run_demo(out, domain_id=DOMAIN_ID)
    assert done.returncode == 1
    what = 'bag' if existing == 'paper_sim' else 'plot'
    assert done.stderr == (f'error: {what} {out / existing}: exists already, not overwriting '
                           '(--force replaces it)\n')
    assert done.stdout == ''  # refused before anything started
    assert tree(out) == before and sorted(os.listdir(out)) == [existing]


def node_pid(marker: Path, module: str) -> int:
    """Return the pid of the run's ``circumnav_ros.nodes.<module>`` process."""
    name = f'circumnav_ros.nodes.{module}'.encode()
    pids = [pid for pid in node_processes(str(marker))
            if name in Path(f'/proc/{pid}/cmdline').read_bytes()]
    assert len(pids) == 1, pids
    return pids[0]


@pytest.mark.parametrize('who', ['controller', 'sim_robot'])
def test_a_node_that_dies_ends_the_demo_with_one_line(tmp_path, who):
    """The reason in one line; the node's own last output below it, labelled and bounded."""
    config = private_config(tmp_path)
    out = tmp_path / 'out'
    demo = DemoProcess(out, config, '--duration', '600', domain_id=DOMAIN_ID,
                       logs=tmp_path / 'logs')
    try:
        demo.wait_for_line(moving)
        os.kill(node_pid(tmp_path, who), signal.SIGKILL)
        returncode, stdout, stderr = demo.finish()
        first, *rest = stderr.splitlines()
        assert returncode == 1, stderr
        assert first.startswith(f'error: {who} was killed by SIGKILL'), first
        assert len(rest) <= 8 and all(line.startswith(f'  {who}| ') for line in rest), rest
        assert 'Traceback' not in stdout
        assert not out.exists() and not node_processes(str(tmp_path))
    finally:
        kill_all(demo, str(tmp_path))


def test_a_demo_killed_by_sigkill_leaves_no_node_behind(tmp_path):
    """SIGKILL gives the demo no chance to stop its nodes: they stop themselves (SIGTERM)."""
    config = private_config(tmp_path)
    demo = DemoProcess(tmp_path / 'out', config, '--duration', '600', domain_id=DOMAIN_ID,
                       logs=tmp_path / 'logs')
    try:
        demo.wait_for_line(moving)
        pids = node_processes(str(tmp_path))
        assert len(pids) == 2
        exits = [os.pidfd_open(pid) for pid in pids]  # readable once the process exits
        demo.proc.kill()
        demo.proc.wait()
        deadline = time.monotonic() + 60.0
        for fd in exits:
            select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
            os.close(fd)
        assert not node_processes(str(tmp_path))
        # its half-written outputs stay (nothing ran to remove them) until the next run
        out = tmp_path / 'out'
        assert list(out.glob('.paper_sim*circumnav-tmp-*')), sorted(os.listdir(out))
        again = run_demo(out, '--duration', '0.5', domain_id=DOMAIN_ID, config=config)
        assert again.returncode in (0, 1), again.stderr  # 0.5 s: not converged, exit 1
        assert sorted(os.listdir(out)) == ['paper_sim', 'paper_sim.png']
    finally:
        kill_all(demo, str(tmp_path))


def wait_for_exit(pids: list[int], timeout: float = 60.0) -> None:
    """Wait until every process of ``pids`` has exited (or ``timeout`` wall s passed)."""
    exits = []
    for pid in pids:
        try:
            exits.append(os.pidfd_open(pid))  # readable once the process exits
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + timeout
    for fd in exits:
        select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
        os.close(fd)


def running(pid: int) -> bool:
    """Tell whether ``pid`` runs (an exited process nobody has reaped yet does not)."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return False
    return 'State:\tZ' not in status


def test_a_demo_whose_parent_is_killed_stops_and_writes_nothing(tmp_path):
    """
    SIGKILL to make: the demo stops too (SIGTERM from the kernel), its nodes with it.

    It used to run on, orphaned, and write its final bag.
    """
    config = private_config(tmp_path)
    out, logs = tmp_path / 'out', tmp_path / 'logs'
    logs.mkdir()
    # a parent that starts the demo and waits, as make does
    parent = [sys.executable, '-c', 'import subprocess, sys; subprocess.call(sys.argv[1:])',
              *demo_command(out, config, '--duration', '600')]
    with open(logs / 'stdout.txt', 'w') as stdout, open(logs / 'stderr.txt', 'w') as stderr:
        make = subprocess.Popen(parent, cwd=ROOT, env=demo_env(DOMAIN_ID), stdout=stdout,
                                stderr=stderr)
    try:
        deadline = time.monotonic() + 120.0
        while not any(moving(line) for line in (logs / 'stdout.txt').read_text().splitlines()):
            assert make.poll() is None and time.monotonic() < deadline, \
                (logs / 'stderr.txt').read_text()[-500:]
            try:
                make.wait(timeout=0.05)
            except subprocess.TimeoutExpired:
                pass
        demo_pid = int(subprocess.run(['pgrep', '-P', str(make.pid)], capture_output=True,
                                      text=True).stdout.split()[0])
        everything = [demo_pid, *node_processes(str(tmp_path))]
        assert len(everything) == 3
        make.kill()
        make.wait()
        wait_for_exit(everything)
        assert not node_processes(str(tmp_path))
        assert not running(demo_pid)
        assert 'interrupted (SIGTERM): nodes stopped, nothing written' in \
            (logs / 'stderr.txt').read_text()
        assert not out.exists()  # no final outputs, no half-written ones, no folder it made
    finally:
        if make.poll() is None:
            make.kill()
        for pid in node_processes(str(tmp_path)):
            os.kill(pid, signal.SIGKILL)


def test_an_invalid_params_file_is_one_line_before_anything_starts(tmp_path):
    text = (CONFIG / 'paper_sim.yaml').read_text()
    assert '    safe_radius: 0.5\n' in text
    config = private_config(tmp_path, text=text.replace('    safe_radius: 0.5\n',
                                                        '    safe_radius: 0.9\n'))
    done = run_demo(tmp_path / 'out', domain_id=DOMAIN_ID, config=config)
    assert done.returncode == 1 and done.stdout == ''
    assert done.stderr.startswith(f'error: {config}: controller: safe_radius: must be < '
                                  'desired_radius'), done.stderr
    assert done.stderr.count('\n') == 1 and not (tmp_path / 'out').exists()


@pytest.mark.parametrize('signum, status', [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_demo_stops_its_nodes_and_keeps_the_earlier_outputs(
        tmp_path, signum, status):
    config = private_config(tmp_path)
    out = tmp_path / 'out'
    before = old_outputs(out)
    demo = DemoProcess(out, config, '--force', '--duration', '600', domain_id=DOMAIN_ID,
                       logs=tmp_path / 'logs')
    try:
        demo.wait_for_line(moving)
        partial = list(out.glob('.paper_sim.circumnav-tmp-*/*'))
        assert partial, sorted(os.listdir(out))  # the recording under way
        demo.proc.send_signal(signum)
        returncode, stdout, stderr = demo.finish()
        assert returncode == status, stderr
        name = signal.Signals(signum).name
        assert stderr == f'interrupted ({name}): nodes stopped, nothing written\n'
        assert 'Traceback' not in stdout
        assert tree(out) == before and sorted(os.listdir(out)) == ['paper_sim', 'paper_sim.png']
        assert not node_processes(str(tmp_path))
    finally:
        kill_all(demo, str(tmp_path))


def test_a_stalled_run_fails_in_one_line_on_its_progress_deadline(tmp_path):
    """A hung simulator (SIGSTOP): no new range for --stall-timeout s, whatever the pace."""
    config = private_config(tmp_path)
    out = tmp_path / 'out'
    demo = DemoProcess(out, config, '--duration', '600', '--stall-timeout', '3',
                       domain_id=DOMAIN_ID, logs=tmp_path / 'logs')
    try:
        demo.wait_for_line(moving)
        os.kill(node_pid(tmp_path, 'sim_robot'), signal.SIGSTOP)
        returncode, stdout, stderr = demo.finish()
        first, *rest = stderr.splitlines()
        assert returncode == 1, stderr
        assert first.startswith('error: the run stalled at t = ') and first.endswith(
            'no new range for 3 s (--stall-timeout)'), first
        assert all(line.startswith(('  controller| ', '  sim_robot| ')) for line in rest)
        assert not out.exists() and not node_processes(str(tmp_path))
        assert 'Traceback' not in stdout
    finally:
        kill_all(demo, str(tmp_path))


def test_a_step_sent_again_counts_once_and_keeps_its_place():
    """sim_robot sends an unheard step again: one row per stamp, in the order recorded."""
    import numpy as np

    from circumnav_ros.demo.reading import distinct_steps
    odom = np.array([[0.0, 1.3, 0.25, 0.4], [0.0, 1.3, 0.25, 0.4], [0.01, 1.305, 0.252, 0.41],
                     [0.02, 1.31, 0.254, 0.42]])
    np.testing.assert_array_equal(distinct_steps(odom), odom[[0, 2, 3]])


def summary_of(stdout: str) -> dict[str, str]:
    """Return the demo's summary lines (``key: value``, after the progress lines) as text."""
    return dict(line.strip().split(': ', 1) for line in stdout.splitlines()
                if ': ' in line and not line.startswith(('demo: ', 't = ')))


def test_the_moving_target_demo_records_the_targets_path(tmp_path):
    """config/moving_target.yaml over DDS: target_pose in the bag (read by mcap), its circle."""
    import ast
    import math

    import numpy as np

    from bag_support import read_with_mcap
    from circumnav_ros import config
    from circumnav_ros.sim import target

    out = tmp_path / 'out'
    done = run_demo(out, '--duration', '3', domain_id=DOMAIN_ID,
                    config=CONFIG / 'moving_target.yaml')
    # a moving target is judged by the barrier and the duration (it is not converged to)
    assert done.stderr == '', done.stderr
    summary = summary_of(done.stdout)
    assert summary['target_motion'] == 'circle' and summary['simulated_s'] == '3'
    assert summary['barrier_held'] == 'True' and done.returncode == 0
    error = float(summary['radial_error_p95'])
    assert summary['target_speed_estimate'] == 'None'  # the node's: no full turn in 3 s
    assert summary['outcome'] == (f'barrier held, steady radial error {error * 100:.1f} cm '
                                  '(p95 of |r - d| over the last 20 s), the run complete')
    counts = {f'/{topic.lstrip("/")}': n
              for topic, n in ast.literal_eval(summary['messages']).items()}
    schemas = {'/range': 'sensor_msgs/msg/Range', '/cmd_vel': 'geometry_msgs/msg/TwistStamped',
               '/wheel_speeds': 'std_msgs/msg/Float64MultiArray',
               '/odom': 'nav_msgs/msg/Odometry', '/target_pose': 'geometry_msgs/msg/PoseStamped',
               '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
               '/markers': 'visualization_msgs/msg/MarkerArray'}
    messages = read_with_mcap(out / 'moving_target', counts, schemas)
    # the annulus in Foxglove: re-sent as the target moves, about where it is, in its frame
    from circumnav_ros.ros.markers import MOVED
    marks = [m for _, m in messages['/markers']]
    assert len(marks) >= 10 and {m.markers[0].header.frame_id for m in marks} == {'odom'}
    last = marks[-1].markers[-1].pose.position
    end = messages['/target_pose'][-1][1].pose.position
    assert math.hypot(last.x - end.x, last.y - end.y) < MOVED + 1e-9
    poses = [m for _, m in messages['/target_pose']]
    assert len(poses) >= 301 and {m.header.frame_id for m in poses} == {'odom'}
    k = np.array([round((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) * 100.0)
                  for m in poses])
    assert set(k) == set(range(301))
    scenario = config.load(CONFIG / 'moving_target.yaml')[1]
    xs, ys = target.path(target.motion(scenario), 301, 0.01)
    np.testing.assert_allclose([m.pose.position.x for m in poses], xs[k], atol=1e-12)
    np.testing.assert_allclose([m.pose.position.y for m in poses], ys[k], atol=1e-12)
    assert np.hypot(xs[-1] - 0.5, ys[-1]) > 0.25  # 0.3 m along its circle
    # the summary's ranges are to the moving target: odom and target_pose of each stamp
    robot = {(m.header.stamp.sec, m.header.stamp.nanosec): m.pose.pose.position
             for _, m in messages['/odom']}
    r = [math.hypot(robot[key].x - p.pose.position.x, robot[key].y - p.pose.position.y)
         for key, p in {(p.header.stamp.sec, p.header.stamp.nanosec): p
                        for p in poses}.items()]
    assert float(summary['min_range']) == pytest.approx(min(r), rel=1e-5)
    assert float(summary['max_range']) == pytest.approx(max(r), rel=1e-5)
    assert (out / 'moving_target.png').stat().st_size > 20_000


def test_the_summary_pairs_each_step_with_the_target_pose_of_its_stamp():
    """The range of a step is to the target where it was then; a missing pose is an error."""
    import numpy as np

    from circumnav_ros.demo.children import DemoError
    from circumnav_ros.demo.reading import trajectory
    odom = np.array([[0.0, 1.0, 0.0, 0.0], [0.01, 1.0, 0.1, 0.0], [0.01, 1.0, 0.1, 0.0],
                     [0.02, 1.0, 0.2, 0.0]])
    target = np.array([[0.0, 0.0, 0.0], [0.01, 0.1, 0.0], [0.02, 0.2, 0.1],
                       [0.01, 0.1, 0.0]])  # a step sent again, recorded late
    run = {'odom': odom, 'target': target,
           'cmd': np.array([[0.0, 0.5, 1.0], [0.01, 0.5, 1.0], [0.02, 0.5, 1.0]]),
           'range': np.array([[0.0, 1.0], [0.01, 0.9], [0.02, 0.8]])}
    traj = trajectory(run)
    np.testing.assert_array_equal(traj.target_x, [0.0, 0.1, 0.2])
    np.testing.assert_array_equal(traj.target_y, [0.0, 0.0, 0.1])
    np.testing.assert_allclose(traj.range, np.hypot(1.0 - traj.target_x,
                                                    [0.0, 0.1, 0.1]))
    run['target'] = target[[0, 2]]
    with pytest.raises(DemoError, match=r'no target_pose at 1 of its 3 steps \(the first at '
                                        r't = 0\.01 s\)'):
        trajectory(run)


def test_a_lost_range_leaves_its_step_in_the_summary_with_the_command_in_force():
    """Dropout: every step stays, paired with the last command stamped at or before it."""
    import numpy as np

    from circumnav_ros.demo.reading import trajectory
    t = np.arange(5) * 0.01
    odom = np.column_stack([t, 1.0 + t, np.zeros(5), np.zeros(5)])
    target = np.column_stack([t, np.zeros(5), np.zeros(5)])
    # the range of step 2 was lost; step 3's command was recorded before step 1's; the
    # ranges are stamped 2 ms before their step (measurement latency)
    cmd = np.array([[0.0 - 0.002, 0.1, 1.0], [0.03 - 0.002, 0.4, 4.0],
                    [0.01 - 0.002, 0.2, 2.0], [0.04 - 0.002, 0.5, 5.0]])
    ranges = np.array([[s - 0.002, 1.0 + s] for s in (0.0, 0.01, 0.03, 0.04)])
    traj = trajectory({'odom': odom, 'target': target, 'cmd': cmd, 'range': ranges})
    np.testing.assert_array_equal(traj.t, t)
    np.testing.assert_array_equal(traj.linear, [0.1, 0.2, 0.2, 0.4, 0.5])
    np.testing.assert_array_equal(traj.angular, [1.0, 2.0, 2.0, 4.0, 5.0])
    np.testing.assert_allclose(traj.range, 1.0 + t)
    # the range each command in force answered (the stamp it carries), held with it
    np.testing.assert_allclose(traj.measured, [1.0, 1.01, 1.01, 1.03, 1.04])
    plain = trajectory({'odom': odom, 'target': target,
                        'cmd': np.column_stack([np.full(5, np.nan), t, t]), 'range': ranges})
    np.testing.assert_array_equal(plain.linear, t)  # unstamped: lockstep order
    assert np.isnan(plain.measured).all()  # and no stamp to find its range by


@pytest.mark.parametrize('config, args, judged', [
    ('khepera_iv.yaml', ('--set', 'sensor_profile=mocap_wifi'), 'max |r - d|'),
    ('uwb.yaml', (), 'p95 |r - d|')])
def test_a_demo_under_a_real_sensor_model_passes_and_says_what_the_controller_saw(
        tmp_path, config, args, judged):
    """
    Check docs/sensing.md: sim_robot applies the model over DDS, judged by its noise's goal.

    The summary sets the controller's estimates beside the model's values.
    """
    done = run_demo(tmp_path / 'out', *args, domain_id=DOMAIN_ID, config=CONFIG / config)
    assert done.returncode == 0, done.stdout[-800:] + done.stderr[-800:]
    lines = dict(line.strip().split(': ', 1) for line in done.stdout.splitlines()
                 if ': ' in line and not line.startswith(('t = ', 'demo')))
    assert lines['outcome'].startswith(f'barrier held, converged ({judged}')
    sized = [line for line in done.stdout.splitlines() if 'the controller is sized for it' in line]
    # khepera_iv.yaml declares no envelope: the demo sizes it from the model (and says so);
    # uwb.yaml declares its own
    assert len(sized) == (1 if config == 'khepera_iv.yaml' else 0)
    model = {'khepera_iv.yaml': (0.01, 100.0), 'uwb.yaml': (0.062, 10.0)}[config]
    noise = float(lines['sensor'].split()[1])
    rate = float(lines['sensor'].split('rate ')[1].split()[0])
    assert noise == pytest.approx(model[0], rel=0.3)
    assert 0.8 * model[1] <= rate <= model[1]
