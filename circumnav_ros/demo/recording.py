"""
Recording a run while its node processes go: the plan, the watch on progress, the recorder.

A ``Plan`` names the node processes and what the recording waits for; ``record_plan``
starts them, records until every range of the run is in (or the simulator has stopped and
gone quiet), and stops them. The run fails (``DemoError``) when a node process exits early
or no new range arrives for ``--stall-timeout`` wall seconds: a deadline on progress, never
on the length of the run.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import time
from typing import Any, Callable, NamedTuple, Sequence, TYPE_CHECKING

from circumnav_ros.demo.children import Child, DemoError, ros_environment
from circumnav_ros.process.interrupts import INTERRUPTS

if TYPE_CHECKING:
    from circumnav_ros.sim.scenario import Scenario

PROGRESS_PERIOD = 1.0  # wall s between progress lines
QUIET = 0.25  # wall s without a new range or odom once every range is answered: recorded
START_TIMEOUT = 120.0  # wall s: the least time allowed for the nodes to start (the first range)
# wall s: the simulator's wait for a late command before it steps with the held one: 0.2 s
# was reached beside two CPU hogs, and the run changed (converged at 21.19 s, not 21.18 s)
LOCKSTEP_TIMEOUT = 1.0


class Plan(NamedTuple):
    """The node processes of a recorded run and what the recording waits for."""

    nodes: Sequence[tuple[str, list[str]]]  # (name, command): started in order, stopped reversed
    heard: Sequence[str]  # the recorder hears a publisher on each before the gate subscribes
    gate: dict[str, Any]  # topic -> message type of the gate's subscriptions
    answers: dict[str, Sequence[str]]  # each range topic -> the topics that answer its ranges
    quiet: Sequence[str]  # besides the ranges: quiet once the simulator stopped itself
    sim: str = 'sim_robot'  # the simulator's name (the errors say it)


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


def node_parameters(group: Any, **more: Any) -> dict[str, Any]:
    """
    Return a parameter set as a node's ``-p`` values: every ROS parameter of it, resolved.

    The demo resolves the params file, ``--set`` and its flags once (``config.load_run``)
    and hands the nodes the result, so that they run exactly what the summary judges.
    """
    from circumnav_ros.core.params import specs

    values = {name: getattr(group, name) for name, spec in specs(type(group)).items()
              if spec.ros}
    values.update(more)
    return values


def annulus_parameters(params: Any) -> dict[str, float]:
    """Return the controller's r_i, d, r_o as a simulator's ``-p`` values (its markers)."""
    from circumnav_ros.config.params_file import ANNULUS

    return {name: getattr(params, name) for name in ANNULUS}


def record_plan(args: argparse.Namespace, bag: Path, types: dict[str, Any], plan: Plan,
                scenario: Scenario) -> dict[str, int]:
    """Record ``types`` (topic -> message type) while the ``plan``'s nodes run ``scenario``."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from circumnav_ros.demo.recorder import Recorder

    expected = scenario.steps  # lockstep: one range per step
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
            return run_nodes(args, recorder, env, plan, expected, scenario.duration)
        finally:
            if recorder is not None:
                recorder.destroy_node()
            context.try_shutdown()


def run_nodes(args: argparse.Namespace, recorder: Any, env: dict[str, str], plan: Plan,
              expected: int, duration: float) -> dict[str, int]:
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
    progress = Progress(recorder.get_clock(), duration)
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
                and recorder.get_clock().now().nanoseconds * 1e-9 >= duration)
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
