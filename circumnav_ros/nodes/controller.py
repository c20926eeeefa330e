"""
``controller`` node: range (and range rate) in, cmd_vel, wheel speeds and diagnostics out.

One command per accepted Range message. The rules are ``core.supervisor.Supervisor``'s
around ``core.range_controller.RangeController``; each callback converts the message, makes one
call and publishes what it returns. Parameters are those of ``core.params.ControllerParams``
(validated as a whole on every change) plus the node's read-only
``config.options.ControllerOptions``.

A managed node (``rclpy.lifecycle``; services ``controller/get_state``,
``controller/change_state``): ``on_configure`` validates the parameters and creates the
publishers and subscriptions; ``on_activate`` commands from the next range; ``on_deactivate``
publishes a zero twist twice and commands nothing until activated again; cleanup, shutdown
and error end in a zero twist. With ``autostart`` (the default) the node configures and
activates itself at start. ``enable`` false and ``emergency_stop`` true (std_msgs/Bool,
transient local) hold the robot stopped (``core.motion_gate``).

Fail safe: the robot is sent a zero twist (and zero wheel speeds) whenever no usable range
arrived for ``range_timeout``, by the node clock or by the wall clock (a backstop when the
clock stops: simulated time without ``/clock``), and before the node exits for any reason
(``halt``: SIGINT, SIGTERM, an exception in a callback). ``use_sim_time`` is fixed at
start-up.
"""
from __future__ import annotations

import sys
from typing import Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import Bool, Float64, Float64MultiArray, MultiArrayDimension

from circumnav_ros.ros import parameters as ros_params
from circumnav_ros.core.range_controller import Command
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.samples import stamp_seconds
from circumnav_ros.core.status import summary
from circumnav_ros.core.supervisor import INACTIVE, Supervisor
from circumnav_ros.ros.diagnostics import status_array
from circumnav_ros.ros.qos import LATCHED_QOS
from circumnav_ros.config.options import ControllerOptions
from circumnav_ros.ros.preflight_monitor import PreflightMonitor, ProcessRunner, Runner
from circumnav_ros.ros.executor import run

# Best effort hears both reliable and best-effort publishers. Depth 1: the controller acts on
# the newest range; one that a newer replaced while the node was busy is skipped (z
# integrates over the longer hold), and none can wait behind a missed executor notification.
SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.BEST_EFFORT)
WHEEL_JOINTS = ['left_wheel_joint', 'right_wheel_joint']
WATCHDOG_PERIOD = 0.05  # s (wall clock): the watchdog, the preflight poll, the diagnostics
DIAGNOSTICS_PERIOD = 1.0  # s of the node clock, and at least this often in wall time
HALT_ACK_TIMEOUT = Duration(seconds=0.5)  # wait for subscribers to take the zero twist
SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


class Controller(LifecycleNode):
    """
    The range-only circumnavigation controller as a managed ROS 2 node.

    Parameters
    ----------
    preflight_runner : Runner, optional
        Where the background configuration check runs (default: a worker process at idle
        priority; tests pass ``preflight_monitor.InlineRunner()``).
    **kwargs
        Passed to ``rclpy.lifecycle.LifecycleNode`` (context, parameter_overrides, ...).

    Raises
    ------
    ValueError
        With ``autostart``, when the parameters do not validate (the configure failed).

    """

    NAME = 'controller'
    EVENTS_EXECUTOR = True  # the fast executor: with depth-1 inputs no range waits behind

    def __init__(self, preflight_runner: Runner | None = None, **kwargs) -> None:
        super().__init__(self.NAME, **kwargs)
        self._ready = False
        self._staged: ControllerParams | None = None
        self.supervisor: Supervisor | None = None  # from configure to cleanup
        self.cmd_pub = self.wheel_pub = self.joint_pub = self.diag_pub = None
        self._inputs: list = []  # the configured state's subscriptions (and its timer)
        self.configure_error = ''
        floats = ros_params.float_names(ControllerParams)
        self.add_pre_set_parameters_callback(lambda ps: ros_params.as_doubles(ps, floats))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        ros_params.declare_values(self, ControllerParams)  # validated at configure
        options = ros_params.declare_values(self, ControllerOptions, read_only=True)
        self.monitor = PreflightMonitor(preflight_runner or ProcessRunner())
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_diagnostics = self._now()
        self._level, self._key = -1, ()
        self._ready = True
        if options['autostart']:
            if self.trigger_configure() != SUCCESS:
                error = self.configure_error
                self.destroy_node()  # its state machine too, while the context lives
                raise ValueError(error)
            self.trigger_activate()

    def own_name(self) -> str:
        """Return this robot's name among ``peers``: its namespace's last part."""
        return self.get_namespace().rstrip('/').rsplit('/', 1)[-1]

    @property
    def params(self) -> ControllerParams:
        """Return the parameters in force."""
        return self.supervisor.params

    @property
    def core(self):
        """Return the RangeController."""
        return self.supervisor.core

    def _now(self) -> tuple[float, float]:
        """Return (node clock, wall clock) in s."""
        return (self.get_clock().now().nanoseconds * 1e-9,
                self._steady.now().nanoseconds * 1e-9)

    # --- lifecycle --------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Validate the parameters, then create the publishers and subscriptions."""
        try:
            params = ros_params.current(self, ControllerParams)
            options = ros_params.current(self, ControllerOptions)
        except ValueError as exc:
            self.configure_error = str(exc)
            self.get_logger().error('configure failed, invalid parameters: '
                                    + '; '.join(str(exc).splitlines()))
            return FAILURE
        self.configure_error = ''
        self.stamped = options.cmd_vel_stamped
        self.wheel_radius = options.wheel_radius
        self.frame_id = options.frame_id
        self.peers = options.peers
        self.supervisor = Supervisor(params, self.monitor, lifecycle='inactive',
                                     sim_time=self.get_clock().ros_time_is_active,
                                     peers=self.peers, own=self.own_name())
        self.supervisor.start(*self._now())
        self._level, self._key = -1, ()
        self._create_entities()
        return super().on_configure(state)

    def _create_entities(self) -> None:
        """Create the outputs (commands: lifecycle publishers), the inputs and the timer."""
        self.cmd_pub = self.create_lifecycle_publisher(
            TwistStamped if self.stamped else Twist, 'cmd_vel', 10)
        self.wheel_pub = self.create_lifecycle_publisher(Float64MultiArray, 'wheel_speeds', 10)
        self.joint_pub = self.create_lifecycle_publisher(JointState, 'wheel_velocities', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # range_rate first: of a rate and a range waiting together, the rate is taken first
        subscribe = self.create_subscription
        entities = [subscribe(Float64, 'range_rate', self.on_range_rate, SENSOR_QOS),
                    subscribe(Range, 'range', self.on_range, SENSOR_QOS),
                    subscribe(Bool, 'enable', self.on_enable, LATCHED_QOS),
                    subscribe(Bool, 'emergency_stop', self.on_emergency_stop, LATCHED_QOS)]
        self.range_sub = entities[1]
        # a fleet's ring neighbours, or with ``peers`` every other robot (relative names: a
        # namespace per robot composes); with none of them publishing, the controller is
        # the single robot's
        if self.peers:
            topics = (('range', 'peers/{}/target_range'), ('distance', 'peers/{}/range'))
            sides = self.supervisor.spacing.peers
        else:
            topics = (('range', 'neighbor_{}/range'), ('distance', 'range_{}'))
            sides = ('ahead', 'behind')
        for kind, topic in topics:
            for side in sides:
                entities.append(subscribe(Range, topic.format(side),
                                          self._neighbour_callback(kind, side), SENSOR_QOS))
        self._inputs = entities
        self._timer = self.create_timer(WATCHDOG_PERIOD, self.on_tick, clock=self._steady)

        self._twist = Twist()
        self._twist_stamped = TwistStamped()
        self._twist_stamped.header.frame_id = self.frame_id
        self._wheels = Float64MultiArray()
        self._wheels.layout.dim = [MultiArrayDimension(label='left_right', size=2, stride=2)]
        self._joints = JointState(name=list(WHEEL_JOINTS))
        self._joints.header.frame_id = self.frame_id

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Command from the next range on."""
        result = super().on_activate(state)  # the command publishers go live
        self._enter('active')
        self.get_logger().info('active: commanding from the next range')
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publish a zero twist twice (as nav2's controller server), then command nothing."""
        for _ in range(2):
            self._publish_zero()
        self._enter('inactive')
        self.get_logger().info('inactive: zero twist sent, commanding nothing')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """End in a zero twist; destroy the publishers and subscriptions."""
        self._unconfigure('unconfigured')
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """End in a zero twist (from any state); destroy the publishers and subscriptions."""
        self._unconfigure('finalized')
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """End in a zero twist after a transition raised; go back to unconfigured."""
        self.get_logger().error(f'error in a transition from {state.label}: zero twist')
        self._unconfigure('unconfigured')
        return super().on_error(state)

    def _enter(self, label: str) -> None:
        """Tell the supervisor the new lifecycle state and say so on /diagnostics."""
        self.supervisor.set_lifecycle(label, *self._now())
        self.publish_diagnostics()

    def _unconfigure(self, label: str) -> None:
        """Send a last zero twist whatever the state, say ``label``, destroy the entities."""
        if self.supervisor is None:
            return
        self._publish_zero(force=True)
        self._enter(label)
        self.destroy_timer(self._timer)
        for subscription in self._inputs:
            self.destroy_subscription(subscription)
        for pub in (self.cmd_pub, self.wheel_pub, self.joint_pub):
            self.destroy_lifecycle_publisher(pub)
        self.destroy_publisher(self.diag_pub)
        self._inputs = []
        self.cmd_pub = self.wheel_pub = self.joint_pub = self.diag_pub = None
        self.supervisor = None

    # --- parameters -------------------------------------------------------------------------

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Accept a set of changes only if the whole resulting set is valid."""
        if not self._ready:
            return SetParametersResult(successful=True)  # declaration: checked as a whole after
        refused = ros_params.refuse_fixed(parameters)
        if refused is not None:
            return refused
        if self.supervisor is None:  # unconfigured: configure validates the whole set
            return SetParametersResult(successful=True)
        try:
            params, reason = ros_params.retuned(parameters, self.params)
        except Exception as exc:  # noqa: BLE001 - a refusal, never a dead service
            params, reason = None, f'{type(exc).__name__}: {exc}'
        self._staged = params
        return SetParametersResult(successful=params is not None, reason=reason)

    def _on_parameters_set(self, parameters: list[Parameter]) -> None:
        """Apply an accepted set atomically: the next range uses all of it."""
        params, self._staged = self._staged, None
        if not self._ready or params is None or self.supervisor is None or params is self.params:
            return
        self.supervisor.retune(params)
        self.get_logger().info(f'retuned: {", ".join(p.name for p in parameters)}')

    # --- input ------------------------------------------------------------------------------

    def on_range_rate(self, msg: Float64) -> None:
        """Keep the latest range rate (m/s) for law range_rate."""
        self.supervisor.on_range_rate(msg.data, self._now()[0])

    def _neighbour_callback(self, kind: str, side: str):
        def on_neighbour(msg: Range) -> None:
            """Convert a fleet neighbour's Range and hand it to the supervisor."""
            stamp = msg.header.stamp
            supervisor = self.supervisor
            if not supervisor.on_neighbour(kind, side, stamp_seconds(stamp.sec, stamp.nanosec),
                                           msg.range, self._now()[0], msg.header.frame_id):
                why = supervisor.neighbour_refusal
                self.get_logger().warn(f'{kind} of the neighbour {side} ignored ({why}): '
                                       f'{msg.range!r} from {msg.header.frame_id!r}',
                                       throttle_duration_sec=1.0)
        return on_neighbour

    def on_enable(self, msg: Bool) -> None:
        """Take ``enable``: false holds the robot stopped (a zero twist now) until true."""
        if msg.data != self.supervisor.gate.enabled:
            self.get_logger().warn(f'enable {str(msg.data).lower()}'
                                   + ('' if msg.data else ': zero twist until enabled'))
        if self.supervisor.on_enable(msg.data, *self._now()):
            self._publish_zero()
        self.publish_diagnostics()

    def on_emergency_stop(self, msg: Bool) -> None:
        """Take ``emergency_stop``: true holds the robot until false and a fresh range."""
        if msg.data != self.supervisor.gate.emergency_stop:
            self.get_logger().warn('emergency stop: zero twist' if msg.data else
                                   'emergency stop released: moving from the next range')
        if self.supervisor.on_emergency_stop(msg.data, *self._now()):
            self._publish_zero()
        self.publish_diagnostics()

    def on_range(self, msg: Range) -> None:
        """Convert, hand to the supervisor, publish the command (or nothing if rejected)."""
        stamp = msg.header.stamp
        result = self.supervisor.on_range(stamp_seconds(stamp.sec, stamp.nanosec), msg.range,
                                          msg.min_range, msg.max_range,
                                          msg.header.frame_id, *self._now())
        if isinstance(result, Command):
            self.publish_command(result.linear, result.angular, result.wheel_left,
                                 result.wheel_right, msg.header.stamp)
        elif result.reason != INACTIVE:
            self._log_rejection(result.reason, msg)
        key = self.supervisor.status_key()
        if key != self._key:  # only then can the level have changed
            self._key = key
            self.publish_diagnostics(only_if_changed=True)

    def _log_rejection(self, reason: str, msg: Range) -> None:
        if reason == 'foreign_source' and self.supervisor.rejected[reason] == 1:
            self.get_logger().warn(
                f'range from a second source (frame_id {msg.header.frame_id!r}) refused; '
                f'following {self.core.source!r}')
        self.get_logger().warn(f'range rejected ({reason}): {msg.range!r}',
                               throttle_duration_sec=1.0)

    def on_tick(self) -> None:
        """Wall-clock timer: the watchdog, the preflight poll and the diagnostics cadence."""
        if self.supervisor is None:
            return
        now, wall = self._now()
        stop, warnings = self.supervisor.tick(now, wall)
        for text in warnings:
            self.get_logger().warn(text)
        if stop:
            silent = self.supervisor.silence(now, wall)[0]
            self.get_logger().warn(f'no usable range for {silent:.2f} s: zero twist',
                                   throttle_duration_sec=1.0)
            self._publish_zero()
        last_now, last_wall = self._last_diagnostics
        due = now - last_now >= DIAGNOSTICS_PERIOD or wall - last_wall >= DIAGNOSTICS_PERIOD
        self.publish_diagnostics(only_if_changed=not due)

    def halt(self, reason: str) -> None:
        """
        Stop for good: zero twist and wheel speeds, final diagnostics saying ``reason``.

        Called by ``ros.executor.run`` before the node is destroyed (SIGINT, SIGTERM, an exception
        in a callback); waits up to HALT_ACK_TIMEOUT for reliable subscribers to take it. The
        zero goes out in every configured state (inactive too: it is the last word); an
        unconfigured node has nothing to send.
        """
        if self.supervisor is None:
            self.get_logger().warn(f'halted ({reason}) while unconfigured: nothing to send')
            self.monitor.close()
            return
        if self.supervisor.halted:
            return
        self._publish_zero(force=True)
        self.supervisor.halt(reason)
        try:
            self.publish_diagnostics()
            for pub in (self.cmd_pub, self.wheel_pub, self.joint_pub, self.diag_pub):
                pub.wait_for_all_acked(HALT_ACK_TIMEOUT)
        except Exception as exc:  # noqa: BLE001 - the context may be gone: say so, go on
            print(f'controller: final diagnostics not sent ({exc})', file=sys.stderr)
        self.get_logger().warn(f'halted ({reason}): zero twist sent')
        self.monitor.close()

    def destroy_node(self) -> None:
        """
        Stop the preflight worker, then destroy the lifecycle state machine and the node.

        rclpy 7.1.6's LifecycleNode leaves its state machine to the garbage collector, which
        may free it after the node's handle is gone and crash the process (a forked child of
        a test run, too); it is destroyed here while the handle is valid.
        """
        self.monitor.close()
        self._state_machine.destroy_when_not_in_use()
        super().destroy_node()

    # --- output -----------------------------------------------------------------------------

    def publish_command(self, linear: float, angular: float, left: float, right: float,
                        stamp, force: bool = False) -> None:
        """
        Publish cmd_vel, wheel_speeds (m/s) and wheel_velocities (rad/s).

        Only while active (the publishers are lifecycle publishers), unless ``force``: the
        last zero twist of cleanup, shutdown, error and ``halt`` goes out in every state.
        """
        if self.supervisor.halted:
            return  # the zero twist of ``halt`` is the last command
        send = Publisher.publish if force else type(self.cmd_pub).publish
        if self.stamped:
            msg = self._twist_stamped
            msg.header.stamp = stamp
            msg.twist.linear.x = linear
            msg.twist.angular.z = angular
            send(self.cmd_pub, msg)
        else:
            twist = self._twist  # reused: publish serialises at once
            twist.linear.x = linear
            twist.angular.z = angular
            send(self.cmd_pub, twist)
        self._wheels.data = [left, right]
        send(self.wheel_pub, self._wheels)
        self._joints.header.stamp = stamp
        self._joints.velocity = [left / self.wheel_radius, right / self.wheel_radius]
        send(self.joint_pub, self._joints)

    def _publish_zero(self, force: bool = False) -> None:
        """Publish a zero twist and zero wheel speeds, stamped now."""
        self.publish_command(0.0, 0.0, 0.0, 0.0, self.get_clock().now().to_msg(), force)

    def publish_diagnostics(self, only_if_changed: bool = False) -> None:
        """Publish the status (every reason) and the supervisor's values."""
        level, message = summary(self.supervisor.state(*self._now()))
        if only_if_changed and level == self._level:
            return
        self._level = level
        self._last_diagnostics = self._now()
        self.diag_pub.publish(status_array(self, 'circumnavigation', bytes([level]), message,
                                           self.supervisor.values()))


def main(args: Sequence[str] | None = None) -> int:
    """Run the controller node."""
    return run(Controller, args)


if __name__ == '__main__':
    sys.exit(main())
