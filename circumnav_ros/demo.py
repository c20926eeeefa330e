"""
``make demo``: sim_robot and controller as separate processes over DDS, recorded to MCAP.

The simulated robot owns time (/clock) and steps in lockstep with the controller, so a
60 s run takes seconds and does not depend on CPU load. The demo process records range,
cmd_vel, wheel_speeds, odom and /diagnostics to ``OUT/<config>.mcap``, reads the bag back
for a summary and the four-panel PNG, and exits 1 when the barrier was crossed, the range
did not converge or the run did not finish.
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
from typing import Any, Sequence

import numpy as np

from circumnav_ros import config
from circumnav_ros.sim.closed_loop import summarize, Trajectory

TOPICS = ('range', 'cmd_vel', 'wheel_speeds', 'odom', '/diagnostics')


def ros_environment() -> dict[str, str]:
    """Return the environment for the node processes: loopback DDS, one domain id."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 100))
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


def node_command(module: str, params_file: Path, **params: Any) -> list[str]:
    """Return the command line running ``circumnav_ros.<module>`` with a params file."""
    cmd = [sys.executable, '-m', f'circumnav_ros.nodes.{module}', '--ros-args',
           '--params-file', str(params_file)]
    for name, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else repr(value)
        cmd += ['-p', f'{name}:={text}']
    return cmd


def stop(procs: Sequence[subprocess.Popen]) -> None:
    """Interrupt the node processes (SIGINT, as Ctrl-C), kill those that do not exit."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def drain(recorder: Any, quiet: float = 0.25, limit: float = 3.0) -> None:
    """Spin until ``quiet`` s pass without a new message and every range has its command."""
    from circumnav_ros.ros.executor import spin_nodes

    end = time.monotonic() + limit
    seen, since = -1, time.monotonic()

    def settled() -> bool:
        nonlocal seen, since
        now, total = time.monotonic(), sum(recorder.counts.values())
        if total != seen:
            seen, since = total, now
        answered = recorder.counts['cmd_vel'] >= recorder.counts['range']
        return now > end or (answered and now - since > quiet)
    spin_nodes([recorder], until=settled, timeout_sec=0.05, events=False)


def read_run(bag: Path) -> dict[str, Any]:
    """Read the recorded topics back (rosbags, Jazzy typestore) as arrays."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_JAZZY)
    odom, cmd, ranges, diag = [], [], [], []
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == '/odom':
                q = msg.pose.pose.orientation
                odom.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                             msg.pose.pose.position.x, msg.pose.pose.position.y,
                             2.0 * math.atan2(q.z, q.w)))
            elif conn.topic == '/cmd_vel':
                twist = msg.twist if hasattr(msg, 'twist') else msg
                cmd.append((twist.linear.x, twist.angular.z))
            elif conn.topic == '/range':
                ranges.append(msg.range)
            elif conn.topic == '/diagnostics':
                diag.extend({kv.key: kv.value for kv in s.values} for s in msg.status)
    return {'odom': np.array(odom).reshape(-1, 4), 'cmd': np.array(cmd).reshape(-1, 2),
            'range': np.array(ranges), 'diagnostics': diag}


def trajectory(run: dict[str, Any], target: tuple[float, float]) -> Trajectory:
    """Pair each odom sample with the command answering its range (lockstep order)."""
    n = min(len(run['odom']), len(run['cmd']))
    t, x, y, yaw = run['odom'][:n].T
    v, w = run['cmd'][:n].T
    r = np.hypot(x - target[0], y - target[1])
    nan = np.full(n, math.nan)
    measured = run['range'][:n] if len(run['range']) >= n else r
    return Trajectory(t, x, y, yaw, r, measured, v, w, nan, nan, nan, nan)


def record(args: argparse.Namespace, params_file: Path, bag: Path) -> dict[str, int]:
    """Run both node processes and record until ``args.duration`` simulated seconds."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from circumnav_ros.ros.recorder import Recorder
    from circumnav_ros.ros.executor import spin_nodes

    env = ros_environment()
    os.environ.update({k: env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID')})
    sections = config.read_sections(params_file)
    stamped = bool(sections.get('controller', {}).get('cmd_vel_stamped', False))
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Range
    from std_msgs.msg import Float64MultiArray
    types = dict(zip(TOPICS, (Range, TwistStamped if stamped else Twist, Float64MultiArray,
                              Odometry, DiagnosticArray)))
    # lockstep starts once the controller and this recorder are subscribed
    # the sim stops by itself at the duration and stays up until every message is recorded
    sim_params: dict[str, Any] = {'publish_clock': True, 'lockstep': True,
                                  'lockstep_subscribers': 2,
                                  'stop_after': float(args.duration)}
    if args.rate:
        sim_params['range_rate_hz'] = float(args.rate)
    context = Context()
    rclpy.init(context=context, domain_id=int(env['ROS_DOMAIN_ID']))
    procs: list[subprocess.Popen] = []
    recorder = Recorder(bag, types, context=context,
                        parameter_overrides=[Parameter('use_sim_time', value=True)])
    deadline = time.monotonic() + args.timeout
    try:
        controller = node_command('controller', params_file, use_sim_time=True)
        procs.append(subprocess.Popen(controller, env=env))
        # start the sim only once the controller is discovered (staggered DDS start-up)
        spin_nodes([recorder], until=lambda: recorder.count_publishers('cmd_vel') > 0
                   or time.monotonic() > deadline or procs[0].poll() is not None)
        procs.append(subprocess.Popen(node_command('sim_robot', params_file, **sim_params),
                                      env=env))

        rate = args.rate or config.load(params_file)[1].range_rate_hz
        expected = int(round(args.duration * rate)) + 1  # lockstep: one range per step

        grace_end = math.inf

        def done() -> bool:
            # /clock can arrive ahead of the last ranges: wait for those too (at most 2 s)
            nonlocal grace_end
            now = time.monotonic()
            if math.isinf(grace_end) and \
                    recorder.get_clock().now().nanoseconds * 1e-9 >= args.duration:
                grace_end = now + 2.0
            ended = recorder.counts['range'] >= expected and math.isfinite(grace_end)
            return (ended or now > grace_end or now > deadline
                    or any(p.poll() is not None for p in procs))
        spin_nodes([recorder], until=done, timeout_sec=0.05)
        early = [f'{p.args[2]} exited with {p.returncode}' for p in procs if p.poll() is not None]
        if early:
            raise RuntimeError('; '.join(early))
        drain(recorder)  # the sim has stopped itself: let the last messages arrive
        stop(procs[1:])
    finally:
        stop(procs)
        counts = dict(recorder.counts)
        recorder.close()
        recorder.destroy_node()
        context.try_shutdown()
    if time.monotonic() > deadline:
        raise TimeoutError(f'the run did not reach {args.duration} s within {args.timeout} s')
    return counts


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; return the exit status."""
    parser = argparse.ArgumentParser(prog='circumnav-demo', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--config', type=Path, default=Path('config/paper_sim.yaml'))
    parser.add_argument('--out', type=Path, default=Path('demo_out'))
    parser.add_argument('--duration', type=float, default=60.0, help='simulated s (60)')
    parser.add_argument('--rate', type=float, default=None,
                        help='range rate, Hz (default: the file\'s range_rate_hz)')
    parser.add_argument('--timeout', type=float, default=120.0, help='wall-clock limit, s')
    args = parser.parse_args(argv)
    params, scenario = config.load(args.config)
    args.out.mkdir(parents=True, exist_ok=True)
    bag = args.out / args.config.stem
    if bag.exists():
        shutil.rmtree(bag)
    start = time.monotonic()
    try:
        counts = record(args, args.config, bag)
    except (TimeoutError, RuntimeError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    wall = time.monotonic() - start
    run = read_run(bag)
    traj = trajectory(run, (scenario.target_x, scenario.target_y))
    if len(traj.t) < 2:
        print(f'error: nothing recorded (did the nodes start?) {counts}', file=sys.stderr)
        return 1
    summary = summarize(traj, params)
    last = run['diagnostics'][-1] if run['diagnostics'] else {}
    low = float(last.get('certified_range_low', 'nan'))
    high = float(last.get('certified_range_high', 'nan'))
    summary.update({'certified_range': [low, high], 'simulated_s': float(traj.t[-1]),
                    'wall_s': round(wall, 2), 'messages': counts, 'bag': str(bag)})
    from circumnav_ros.figures import four_panels
    png = four_panels(args.out / (args.config.stem + '.png'), traj.t, traj.range, traj.angular,
                      params, xy=(traj.x, traj.y), target=(scenario.target_x, scenario.target_y),
                      e_r_bounds=(low - params.desired_radius, high - params.desired_radius)
                      if math.isfinite(low) else None,
                      title=f'{args.config.name}: DDS, lockstep')
    for key, value in summary.items():
        print(f'{key:>16}: {value:.6g}' if isinstance(value, float) else f'{key:>16}: {value}')
    print(f'{"plot":>16}: {png}')
    complete = traj.t[-1] >= args.duration - 1.5 / (args.rate or scenario.range_rate_hz)
    return 0 if summary['barrier_held'] and summary['converged'] and complete else 1


if __name__ == '__main__':
    sys.exit(main())
