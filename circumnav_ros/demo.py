"""
``make demo``: sim_robot and controller as separate processes over DDS, recorded to MCAP.

A params file with a ``fleet_sim`` section runs a fleet instead (``fleet_demo``): fleet_sim
and one namespaced controller per robot.

The simulated robot owns time (/clock) and steps in lockstep with the controller, one DDS
round trip per range sample: the machine's speed changes the wall time, not the run. The
demo runs the params file at 100 Hz by default (6,001 round trips for the paper's 60 s);
``--rate 1000`` is ``config/paper_sim.yaml``'s own rate, the paper-exact run. It records
range, cmd_vel, wheel_speeds, odom, target_pose and /diagnostics to the bag
``OUT/<config>``, reads it back for a summary and the four-panel PNG ``OUT/<config>.png``
(with the target's recorded path when it moves), and prints the simulated time reached
about once a second.

It fails (one line on stderr, exit 1) when a node process exits early, or when no new range
is recorded for ``--stall-timeout`` wall seconds: a deadline on progress, never on the
length of the run. Existing outputs are refused unless ``--force``. Outputs are written
beside their final paths and moved there only when the run finished; SIGINT or SIGTERM
stops the nodes (the simulator first), removes the partial recording and exits 130 or 143.
Exit status 0: the barrier held, the range converged (a moving target: not required) and
the run reached its duration.
"""
from __future__ import annotations

import argparse
from contextlib import contextmanager
import math
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable, IO, Iterator, NamedTuple, Sequence, TYPE_CHECKING

from circumnav_ros.interrupts import Interrupted, INTERRUPTS, PARENT_ENV

if TYPE_CHECKING:  # the rest is imported where it is used: a Ctrl-C at once meets main()
    import numpy as np

    from circumnav_ros.sim.closed_loop import Trajectory

TOPICS = ('range', 'cmd_vel', 'wheel_speeds', 'odom', 'target_pose', '/diagnostics')
# the recorder hears a publisher on each of these before sim_robot may start stepping
HEARD = ('/range', '/odom', '/target_pose', '/clock', '/cmd_vel', '/wheel_speeds')
DEFAULT_RATE_HZ = 100.0
PROGRESS_PERIOD = 1.0  # wall s between progress lines
QUIET = 0.25  # wall s without a new range or odom once every range is answered: recorded
STOP_WAIT = 10.0  # wall s for a node process to exit after SIGINT before it is killed
LOG_LINES = 8  # lines of a failed node's output shown under the error
START_TIMEOUT = 120.0  # wall s: the least time allowed for the nodes to start (the first range)
LOCKSTEP_TIMEOUT = 1.0  # wall s: sim_robot's wait for a late command (see record)
# Fast DDS announces a new participant a few times, then every 3 s: here one node process in
# two missed the first announcements and was discovered 3 s late. Every 0.25 s instead.
FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="circumnav_demo" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
    </discovery_config></builtin></rtps>
  </participant>
</profiles>
"""


class DemoError(Exception):
    """A run that cannot finish, with the reason in one line and the processes to show."""

    def __init__(self, reason: str, children: Sequence['Child'] = ()) -> None:
        super().__init__(reason)
        self.children = tuple(children)


@contextmanager
def ros_environment() -> Iterator[dict[str, str]]:
    """
    Set up DDS for this process and return the node processes' environment.

    Loopback only, one domain id, and (unless the caller has a profile) the quicker
    announcements of ``FASTDDS_PROFILE``, from a file that lasts as long as the context.
    """
    names = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'FASTRTPS_DEFAULT_PROFILES_FILE')
    before = {name: os.environ.get(name) for name in names}
    with tempfile.NamedTemporaryFile('w', prefix='circumnav_demo_', suffix='.xml') as profile:
        profile.write(FASTDDS_PROFILE)
        profile.flush()
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 100))
        os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', profile.name)
        try:
            yield dict(os.environ, PYTHONUNBUFFERED='1')
        finally:
            for name, value in before.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value


def node_command(module: str, params_file: Path, **params: Any) -> list[str]:
    """Return the command line running ``circumnav_ros.<module>`` with a params file."""
    cmd = [sys.executable, '-m', f'circumnav_ros.nodes.{module}', '--ros-args',
           '--params-file', str(params_file)]
    for name, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else repr(value)
        cmd += ['-p', f'{name}:={text}']
    return cmd


class Child:
    """A node process in its own process group, its stdout and stderr in an unnamed file."""

    def __init__(self, name: str, cmd: Sequence[str], env: dict[str, str]) -> None:
        self.name = name
        self.log: IO[bytes] = tempfile.TemporaryFile()
        # its own group: a Ctrl-C reaches the demo only, which stops the nodes in order
        # and it stops (SIGTERM: zero twist, exit) when the demo dies, even by SIGKILL
        env = dict(env, **{PARENT_ENV: str(os.getpid())})
        self.proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=self.log,
                                     stderr=subprocess.STDOUT, process_group=0)
        self.stopped = False

    def tail(self, lines: int = LOG_LINES) -> list[str]:
        """Return the last ``lines`` non-blank lines of the process's output."""
        self.log.flush()
        size = self.log.seek(0, os.SEEK_END)
        self.log.seek(max(0, size - 16_384))
        text = self.log.read().decode(errors='replace')
        return [line.rstrip() for line in text.splitlines() if line.strip()][-lines:]

    def exited(self) -> str | None:
        """Say how the process ended when it exited by itself (None while it runs)."""
        if self.stopped or self.proc.poll() is None:
            return None
        code = self.proc.returncode
        said = (f'{self.name} was killed by {signal.Signals(-code).name}' if code < 0
                else f'{self.name} exited with {code}')
        return ': '.join([said, *self.tail(1)])

    def stop(self) -> None:
        """Interrupt the process (SIGINT, as Ctrl-C), kill it if it does not exit in time."""
        self.stopped = True
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            self.proc.send_signal(signal.SIGCONT)  # a stopped process handles it too
        try:
            self.proc.wait(timeout=STOP_WAIT)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        try:  # the worker processes it leaves behind (the controller's preflight pool)
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


class Watch:
    """
    A run's failure criteria: a node process exited, or no new range for ``stall`` s.

    Only ranges are progress (any of the topics ``ranges``, which ``sim`` publishes and
    the controllers answer on ``cmd``): the controller's watchdog and diagnostics go on
    while the simulator hangs. Until the first range, the start-up (processes, DDS
    discovery) has at least ``START_TIMEOUT`` s.
    """

    def __init__(self, recorder: Any, children: Sequence[Child], stall: float,
                 progress: Callable[[], None], ranges: Sequence[str] = ('range',),
                 sim: str = 'sim_robot', cmd: str = 'cmd_vel') -> None:
        self.recorder, self.children, self.stall = recorder, children, stall
        self.progress = progress
        self.ranges, self.sim, self.cmd = tuple(ranges), sim, cmd
        start = time.monotonic()
        self.seen = dict.fromkeys(recorder.counts, 0)
        self.changed = dict.fromkeys(recorder.counts, start)  # wall time of the last new one
        self.next_check = start

    def poll(self) -> None:
        """Note the new messages; raise on a failure or an interrupt."""
        INTERRUPTS.check()
        now = time.monotonic()
        for topic, count in self.recorder.counts.items():
            if count != self.seen[topic]:
                self.seen[topic], self.changed[topic] = count, now
        if now >= self.next_check:  # called once per message: the rest 20 times a second
            self.next_check = now + 0.05
            for child in self.children:
                reason = child.exited()
                if reason:
                    raise DemoError(reason, [child])
            started = self.ranges_recorded() > 0
            limit = self.stall if started else max(self.stall, START_TIMEOUT)
            if now - max(self.changed[topic] for topic in self.ranges) > limit:
                raise DemoError(self.stalled(), self.children)
            self.progress()

    def since(self, *topics: str) -> float:
        """Return the wall time since the last new message on any of ``topics`` (s)."""
        return time.monotonic() - max(self.changed[topic] for topic in topics)

    def ranges_recorded(self) -> int:
        """Return the number of ranges recorded (every range topic)."""
        return sum(self.recorder.counts[topic] for topic in self.ranges)

    def stalled(self) -> str:
        """Say where the run stopped making progress."""
        ranges = self.ranges_recorded()
        if ranges:
            t = self.recorder.get_clock().now().nanoseconds * 1e-9
            return (f'the run stalled at t = {t:.2f} s after {ranges} ranges: no new range for '
                    f'{self.stall:g} s (--stall-timeout)')
        if self.recorder.count_publishers(self.cmd) == 0:
            what = f'the controller did not appear on {self.cmd}'
        elif self.recorder.count_publishers(self.ranges[0]) == 0:
            what = f'{self.sim} did not appear on {self.ranges[0]}'
        else:
            what = f'{self.sim} published no range (its lockstep start waits for the subscribers)'
        return f'{what} within {max(self.stall, START_TIMEOUT):g} s'


class Progress:
    """Print the simulated time reached, at most once per ``PROGRESS_PERIOD`` of wall time."""

    def __init__(self, clock: Any, duration: float) -> None:
        self.clock, self.duration = clock, duration
        self.next = time.monotonic() + PROGRESS_PERIOD

    def __call__(self, now_due: bool = False) -> None:
        """Print the line when it is due (or ``now_due``)."""
        now = time.monotonic()
        if now_due or now >= self.next:
            self.next = now + PROGRESS_PERIOD
            t = self.clock.now().nanoseconds * 1e-9
            print(f't = {t:.1f} / {self.duration:g} s', flush=True)


def read_run(bag: Path) -> dict[str, Any]:
    """Read the recorded topics back (rosbags, Jazzy typestore) as arrays."""
    return read_runs(bag, ('',))[0]


def read_runs(bag: Path, prefixes: Sequence[str], target: str = '/target_pose'
              ) -> list[dict[str, Any]]:
    """
    Read the recorded topics of each robot (topic prefix, e.g. 'robot0/') back, one pass.

    Every robot's run has the target's poses of the topic ``target`` and every
    /diagnostics status (one list for all).
    """
    import numpy as np
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_JAZZY)
    rows: dict[str, list[Any]] = {'target': [], 'diagnostics': []}
    route = {target: 'target', '/diagnostics': 'diagnostics'}
    for prefix in prefixes:
        for kind in ('odom', 'cmd_vel', 'range'):
            route[f'/{prefix}{kind}'] = f'{prefix}{kind}'
            rows[f'{prefix}{kind}'] = []
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            kind = route.get(conn.topic)
            if kind is None:
                continue
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if kind.endswith('odom'):
                q = msg.pose.pose.orientation
                rows[kind].append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                                   msg.pose.pose.position.x, msg.pose.pose.position.y,
                                   2.0 * math.atan2(q.z, q.w)))
            elif kind == 'target':
                rows[kind].append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                                   msg.pose.position.x, msg.pose.position.y))
            elif kind.endswith('cmd_vel'):
                twist = msg.twist if hasattr(msg, 'twist') else msg
                rows[kind].append((twist.linear.x, twist.angular.z))
            elif kind.endswith('range'):
                rows[kind].append(msg.range)
            else:
                rows[kind].extend({kv.key: kv.value for kv in s.values} for s in msg.status)
    return [{'odom': np.array(rows[f'{p}odom']).reshape(-1, 4),
             'target': np.array(rows['target']).reshape(-1, 3),
             'cmd': np.array(rows[f'{p}cmd_vel']).reshape(-1, 2),
             'range': np.array(rows[f'{p}range']), 'diagnostics': rows['diagnostics']}
            for p in prefixes]


def steps(args: argparse.Namespace) -> int:
    """Return the number of simulation steps of the run, 0 and the last included."""
    return int(round(args.duration * args.rate)) + 1


def distinct_steps(rows: np.ndarray) -> np.ndarray:
    """Return the rows (stamp first) of distinct stamps, in order (sim_robot re-sends a step)."""
    import numpy as np

    _, first = np.unique(rows[:, 0], return_index=True)
    return rows[np.sort(first)]


def trajectory(run: dict[str, Any]) -> Trajectory:
    """
    Pair each odom sample with the command answering its range (lockstep order).

    The target's position is its recorded pose of the same stamp (DemoError when one is
    missing), and the range is the distance to it.
    """
    import numpy as np

    from circumnav_ros.sim.closed_loop import Trajectory

    odom = distinct_steps(run['odom'])
    n = min(len(odom), len(run['cmd']))
    t, x, y, yaw = odom[:n].T
    targets = distinct_steps(run['target'])
    where = dict(zip(targets[:, 0], range(len(targets))))
    missing = [stamp for stamp in t if stamp not in where]
    if missing:
        raise DemoError(f'the recording has no target_pose at {len(missing)} of its {n} steps '
                        f'(the first at t = {missing[0]:.2f} s): the recorder missed messages')
    tx, ty = targets[[where[stamp] for stamp in t], 1:].T
    v, w = run['cmd'][:n].T
    r = np.hypot(x - tx, y - ty)
    nan = np.full(n, math.nan)
    measured = run['range'][:n] if len(run['range']) >= n else r
    return Trajectory(t, x, y, yaw, r, measured, v, w, nan, nan, nan, nan, tx, ty)


class Plan(NamedTuple):
    """The node processes of a recorded run and what the recording waits for."""

    nodes: Sequence[tuple[str, list[str]]]  # (name, command): started in order, stopped reversed
    heard: Sequence[str]  # the recorder hears a publisher on each before the gate subscribes
    gate: dict[str, Any]  # topic -> message type of the gate's subscriptions
    answers: dict[str, Sequence[str]]  # each range topic -> the topics that answer its ranges
    quiet: Sequence[str]  # besides the ranges: quiet once the simulator stopped itself
    sim: str = 'sim_robot'  # the simulator's name (the errors say it)


def record(args: argparse.Namespace, bag: Path) -> dict[str, int]:
    """Run both node processes and record until ``args.duration`` simulated seconds."""
    from circumnav_ros import config

    config.read_sections(args.config)  # a bad file is one line before anything starts
    # the commands go as TwistStamped, stamped with the range they answer: the recording
    # then pairs each command with its range exactly (``circumnav replay``), however late
    # the recorder hears either
    stamped = True
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Range
    from std_msgs.msg import Float64MultiArray
    types = dict(zip(TOPICS, (Range, TwistStamped if stamped else Twist, Float64MultiArray,
                              Odometry, PoseStamped, DiagnosticArray)))
    # lockstep starts once the controller, the recorder and run_nodes' gate are subscribed; the
    # sim stops by itself at the duration and stays up until every message is recorded. Its
    # lockstep
    # timeout (wall s) steps with the held command when an answer is late: 0.2 s was
    # reached beside two CPU hogs, and the run changed (converged at 21.19 s, not 21.18 s).
    sim_params = {'publish_clock': True, 'lockstep': True, 'lockstep_subscribers': 3,
                  'cmd_vel_stamped': stamped,
                  'lockstep_timeout': LOCKSTEP_TIMEOUT, 'stop_after': float(args.duration),
                  'range_rate_hz': float(args.rate)}
    plan = Plan(nodes=[('controller', node_command('controller', args.config,
                                                   use_sim_time=True, cmd_vel_stamped=True)),
                       ('sim_robot', node_command('sim_robot', args.config, **sim_params))],
                heard=HEARD, gate={'range': types['range'], 'odom': types['odom']},
                answers={'range': ('cmd_vel', 'wheel_speeds')}, quiet=('odom',))
    return record_plan(args, bag, types, plan)


def record_plan(args: argparse.Namespace, bag: Path, types: dict[str, Any], plan: Plan
                ) -> dict[str, int]:
    """Record ``types`` (topic -> message type) while the ``plan``'s nodes run."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from circumnav_ros.ros.recorder import Recorder

    expected = steps(args)  # lockstep: one range per step
    # held: an interrupt is raised where the run checks for it, not inside a callback, and
    # never between starting a process and knowing it, nor while stopping the processes
    with ros_environment() as env, INTERRUPTS.held():
        # a private context: no rclpy signal handlers; INTERRUPTS owns SIGINT and SIGTERM
        context = Context()
        rclpy.init(context=context, domain_id=int(env['ROS_DOMAIN_ID']))
        recorder = None
        try:
            recorder = Recorder(bag, types, context=context,
                                parameter_overrides=[Parameter('use_sim_time', value=True)])
            return run_nodes(args, recorder, env, plan, expected)
        finally:
            if recorder is not None:
                recorder.destroy_node()
            context.try_shutdown()


def run_nodes(args: argparse.Namespace, recorder: Any, env: dict[str, str], plan: Plan,
              expected: int) -> dict[str, int]:
    """
    Start the node processes, record ``expected`` ranges (of each range topic), stop them.

    DDS discovery is one-sided: sim_robot can see the recorder's subscriptions before the
    recorder hears sim_robot, and the recording then misses the first steps (once here,
    2.5 simulated s). So sim_robot waits for one more subscriber on range and odom (the
    plan's ``gate``), which subscribes only once the recorder hears every publisher of the
    plan's ``heard``. The gate's node is never spun: it costs nothing per message, and
    the recorder keeps one executor from the first step to the last (a switch of executors
    while the run goes let it fall behind, and its log times drift from the stamps).
    """
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data

    from circumnav_ros.ros.executor import spin_nodes

    children: list[Child] = []
    gates: list[Any] = []
    progress = Progress(recorder.get_clock(), args.duration)
    ranges = tuple(plan.answers)
    watch = Watch(recorder, children, args.stall_timeout, progress, ranges, plan.sim,
                  plan.answers[ranges[0]][0])
    recorded = False
    try:
        # the sim's lockstep starts once the controllers and this recorder are connected
        for name, cmd in plan.nodes:
            children.append(Child(name, cmd, env))

        def hearing() -> bool:
            watch.poll()
            heard = {s.topic_name for s in recorder.subscriptions if s.get_publisher_count()}
            return heard.issuperset(plan.heard)
        spin_nodes([recorder], until=hearing, timeout_sec=0.05, events=True)
        gates.append(Node('demo_gate', context=recorder.context))
        for topic, msg_type in plan.gate.items():
            gates[0].create_subscription(msg_type, topic, lambda _: None,
                                         qos_profile_sensor_data, raw=True)

        def ended() -> bool:
            # every range of the run, or (dropouts) the sim's end and a quiet moment
            watch.poll()
            return all(recorder.counts[r] >= expected for r in ranges) or (
                watch.since(*ranges) > 4 * QUIET
                and recorder.get_clock().now().nanoseconds * 1e-9 >= args.duration)
        spin_nodes([recorder], until=ended, timeout_sec=0.05, events=True)
        progress(now_due=True)

        def settled() -> bool:
            # the answers to the last ranges, then a quiet moment on the sim's topics
            watch.poll()
            counts = recorder.counts
            answered = all(min(counts[a] for a in answers) >= counts[r]
                           for r, answers in plan.answers.items())
            quiet = watch.since(*ranges, *plan.quiet)
            return (answered and quiet > QUIET) or quiet > 8 * QUIET
        # the sim has stopped itself: let the last messages arrive (the wait-set executor)
        spin_nodes([recorder], until=settled, timeout_sec=0.05, events=False)
        recorded = True
    finally:
        for child in reversed(children):  # the sim first: the controller still answers it
            child.stop()
        for node in gates:
            node.destroy_node()
        counts = dict(recorder.counts)
        (recorder.close if recorded else getattr(recorder, 'abort', recorder.close))()
    return counts


class Outputs:
    """The bag and the PNG, written in a staging directory beside them, moved in at the end."""

    def __init__(self, out: Path, stem: str, force: bool) -> None:
        self.bag, self.png = out / stem, out / f'{stem}.png'
        for path in (self.bag, self.png):
            if (path.exists() or path.is_symlink()) and not force:
                raise DemoError(f'{path} exists (--force replaces it)')
        self.created = [p for p in (out, *out.parents) if not p.exists()]
        out.mkdir(parents=True, exist_ok=True)
        self.staging = Path(tempfile.mkdtemp(prefix=f'.{stem}.', suffix='.partial', dir=out))
        self.committed = False

    def staged(self, path: Path) -> Path:
        """Return where ``path`` is written until the run finished."""
        return self.staging / path.name

    def commit(self) -> None:
        """Move the staged outputs in place, replacing earlier ones (interrupts held)."""
        previous = self.staging / 'previous'
        previous.mkdir()
        with INTERRUPTS.held():
            for path in (self.bag, self.png):
                if path.is_dir() and not path.is_symlink():
                    os.rename(path, previous / path.name)  # no rename over a directory
                os.replace(self.staged(path), path)
            self.committed = True
            shutil.rmtree(self.staging)

    def abort(self) -> None:
        """Remove the staged outputs and the directories this run created (unless committed)."""
        if self.committed:
            return
        shutil.rmtree(self.staging, ignore_errors=True)
        for path in self.created:
            try:
                path.rmdir()
            except OSError:
                break


def positive(text: str) -> float:
    """Parse a finite number > 0 (argparse type)."""
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'expected a number > 0, got {text}')
    return value


def parser() -> argparse.ArgumentParser:
    """Return the command line parser."""
    p = argparse.ArgumentParser(prog='circumnav-demo', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--config', type=Path, default=Path('config/paper_sim.yaml'))
    p.add_argument('--out', type=Path, default=Path('demo_out'))
    p.add_argument('--duration', type=positive, default=60.0, help='simulated s (60)')
    p.add_argument('--rate', type=positive, default=DEFAULT_RATE_HZ,
                   help='range rate = simulation steps per simulated s, Hz (default '
                        f'{DEFAULT_RATE_HZ:g}; 1000: paper_sim.yaml\'s own rate, paper-exact)')
    p.add_argument('--stall-timeout', type=positive, default=30.0,
                   help='fail when no new range is recorded for this long, wall s (30; '
                        f'the start-up until the first range has at least {START_TIMEOUT:g} s)')
    p.add_argument('--force', action='store_true',
                   help='replace the outputs of an earlier run (else they are refused)')
    return p


def demo(args: argparse.Namespace, outputs: Outputs) -> tuple[dict[str, Any], bool]:
    """Record a run, write its summary's PNG, commit the outputs; return (summary, success)."""
    from circumnav_ros import config
    from circumnav_ros.sim import target as target_motion
    from circumnav_ros.sim.closed_loop import summarize

    params, scenario = config.load(args.config)  # checked already: this cannot fail
    start = time.monotonic()
    counts = record(args, outputs.staged(outputs.bag))
    wall = time.monotonic() - start
    run = read_run(outputs.staged(outputs.bag))
    recorded = len(distinct_steps(run['odom']))
    if recorded < steps(args):
        first = run['odom'][0, 0] if len(run['odom']) else math.nan
        raise DemoError(f'the recording has {recorded} of the run\'s {steps(args)} steps (the '
                        f'first at t = {first:.2f} s): the recorder missed messages')
    traj = trajectory(run)
    if len(traj.t) < 2:
        raise DemoError(f'too short to summarise: {len(traj.t)} step(s), {counts}')
    summary = summarize(traj, params)
    last = run['diagnostics'][-1] if run['diagnostics'] else {}
    low = float(last.get('certified_range_low', 'nan'))
    high = float(last.get('certified_range_high', 'nan'))
    # the controller's own estimate, as its last diagnostics said it
    estimate = float(last.get('target_speed_estimate', 'nan'))
    summary['target_speed_estimate'] = estimate if math.isfinite(estimate) else None
    moving = target_motion.motion(scenario).speed > 0.0
    from circumnav_ros.figures import four_panels
    four_panels(outputs.staged(outputs.png), traj.t, traj.range, traj.angular, params,
                xy=(traj.x, traj.y),
                target=(traj.target_x, traj.target_y) if moving
                else (scenario.target_x, scenario.target_y),
                # the certificate (Theorem 4) is a static target's
                e_r_bounds=(low - params.desired_radius, high - params.desired_radius)
                if math.isfinite(low) and not moving else None,
                title=f'{args.config.name}: DDS, lockstep, {args.rate:g} Hz')
    outputs.commit()
    summary.update({'target_motion': scenario.target_motion,
                    'target_end': [round(float(traj.target_x[-1]), 4),
                                   round(float(traj.target_y[-1]), 4)],
                    'certified_range': [low, high], 'simulated_s': float(traj.t[-1]),
                    'wall_s': round(wall, 2), 'messages': counts, 'bag': str(outputs.bag),
                    'plot': str(outputs.png)})
    complete = bool(traj.t[-1] >= args.duration - 1.5 / args.rate)
    summary['outcome'] = outcome(summary, complete, moving)
    return summary, bool(summary['barrier_held'] and (summary['converged'] or moving)
                         and complete)


def outcome(summary: dict[str, Any], complete: bool, moving: bool = False) -> str:
    """
    Say in one line what the exit status judges: the barrier, convergence, the duration.

    A moving target is not converged to: its run is judged by the barrier and the duration,
    and the line gives the steady radial error instead.
    """
    from circumnav_ros.sim.closed_loop import (CONVERGED_HOLD, CONVERGED_TOLERANCE,
                                               RADIAL_ERROR_WINDOW)

    if moving:
        error = summary.get('radial_error_p95')
        middle = 'steady radial error ' + (
            'unknown' if error is None or not math.isfinite(error) else
            f'{error * 100:.1f} cm (p95 of |r - d| over the last {RADIAL_ERROR_WINDOW:g} s)')
    elif summary['converged']:
        middle = 'converged'
    else:
        middle = (f'not converged (|r - d| not below {CONVERGED_TOLERANCE:g} m for the last '
                  f'{CONVERGED_HOLD:g} s)')
    return ', '.join([
        'barrier held' if summary['barrier_held'] else 'a barrier reached', middle,
        'the run complete' if complete else f'stopped at {summary["simulated_s"]:g} s'])


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; return the exit status."""
    with INTERRUPTS:
        outputs = None
        try:
            from circumnav_ros import config

            args = parser().parse_args(argv)
            try:
                config.load(args.config)
                fleet = config.load_fleet(args.config)
                with INTERRUPTS.held():
                    outputs = Outputs(args.out, args.config.stem, args.force)
                nodes = ('sim_robot and controller' if fleet is None else
                         f'fleet_sim and {fleet.robots} controllers')
                print(f'demo: {args.config} at {args.rate:g} Hz for {args.duration:g} simulated '
                      f's, {nodes} in lockstep over DDS', flush=True)
                if fleet is None:
                    summary, success = demo(args, outputs)
                else:
                    from circumnav_ros import fleet_demo
                    summary, success = fleet_demo.demo(args, outputs)
            except (config.ConfigError, DemoError, OSError) as exc:
                if outputs is not None:
                    outputs.abort()
                print(f'error: {exc}', file=sys.stderr, flush=True)
                for child in getattr(exc, 'children', ()):
                    for line in child.tail():
                        print(f'  {child.name}| {line}', file=sys.stderr)
                return 1
        except Interrupted as exc:
            if outputs is not None:
                outputs.abort()
            kept = f'{outputs.bag} written' if outputs and outputs.committed else 'nothing written'
            print(f'interrupted ({exc}): nodes stopped, {kept}', file=sys.stderr)
            return 128 + exc.signum
    for key, value in summary.items():
        print(f'{key:>16}: {value:.6g}' if isinstance(value, float) else f'{key:>16}: {value}')
    return 0 if success else 1


if __name__ == '__main__':
    # as the module circumnav_ros.demo, which fleet_demo imports: one DemoError class
    from circumnav_ros.demo import main as module_main
    sys.exit(module_main())
