"""
``controller`` node: range (and range rate) in, cmd_vel, wheel speeds and diagnostics out.

One command per accepted Range message, computed by ``core.controller.RangeController``.
Parameters are those of ``core.params.ControllerParams`` (validated as a whole on every
change) plus the node's read-only ``node_options.ControllerOptions``.

Fail safe: the robot is sent a zero twist (and zero wheel speeds) whenever no usable range
arrived for ``range_timeout``, by the node clock or by the wall clock (a backstop when the
clock stops: simulated time without ``/clock``), and before the node exits for any reason
(``halt``: SIGINT, SIGTERM, an exception in a callback). ``use_sim_time`` is fixed at
start-up.
"""
from __future__ import annotations

from collections import Counter
import math
import sys
from typing import Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from circumnav_ros import ros_params
from circumnav_ros.core.certificate import Certificate, worst_case
from circumnav_ros.core.controller import Command, RangeController, REASONS
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.diagnostics import status_array
from circumnav_ros.node_options import ControllerOptions
from circumnav_ros.preflight_monitor import PreflightMonitor, ProcessRunner, Runner
from circumnav_ros.spin import run
from circumnav_ros.status import ControllerState, summary

# Best effort hears both reliable and best-effort publishers; deep enough for 1 kHz bursts.
SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.BEST_EFFORT)
WHEEL_JOINTS = ['left_wheel_joint', 'right_wheel_joint']
WATCHDOG_PERIOD = 0.05  # s (wall clock): the watchdog, the preflight poll, the diagnostics
DIAGNOSTICS_PERIOD = 1.0  # s of the node clock, and at least this often in wall time
HALT_ACK_TIMEOUT = Duration(seconds=0.5)  # wait for subscribers to take the zero twist
SIM_TIME_BACKSTOP = 2.0  # s (wall) without a range that stop the robot under use_sim_time


def stamp_seconds(msg: Range) -> float:
    """Return the header stamp of ``msg`` in seconds (0.0 when unset)."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class Controller(Node):
    """
    The range-only circumnavigation controller as a ROS 2 node.

    Parameters
    ----------
    preflight_runner : Runner, optional
        Where the background configuration check runs (default: a worker process at idle
        priority; tests pass ``preflight_monitor.InlineRunner()``).
    **kwargs
        Passed to ``rclpy.node.Node`` (context, parameter_overrides, ...).

    """

    NAME = 'controller'

    def __init__(self, preflight_runner: Runner | None = None, **kwargs) -> None:
        super().__init__(self.NAME, **kwargs)
        self._ready = False
        self._staged: ControllerParams | None = None
        floats = ros_params.float_names(ControllerParams)
        self.add_pre_set_parameters_callback(lambda ps: ros_params.as_doubles(ps, floats))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.params: ControllerParams = ros_params.declare(self, ControllerParams)
        self.options = ros_params.declare(self, ControllerOptions, read_only=True)
        self.stamped = self.options.cmd_vel_stamped
        self.wheel_radius = self.options.wheel_radius
        self.frame_id = self.options.frame_id
        self.core = RangeController(self.params)
        self._ready = True

        self.rejected: Counter[str] = Counter({reason: 0 for reason in REASONS})
        self.accepted = 0
        self.timeouts = 0
        self.retunes = 0
        self.unsafe_outputs = 0
        self.last: Command | None = None
        self.certificate: Certificate | None = None
        self.halted = ''
        self.foreign_source = ''
        self._last_rejection = ''
        self._first_range = math.nan
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_input = self.get_clock().now()
        self._last_input_wall = self._steady.now()
        self._last_diagnostics = self._last_input
        self._last_diagnostics_wall = self._last_input_wall
        self._timed_out = False
        self._range_rate = math.nan
        self._range_rate_at = self._last_input
        self._level = -1
        self._key: tuple = ()
        self.monitor = PreflightMonitor(preflight_runner or ProcessRunner())

        self.cmd_pub = self.create_publisher(TwistStamped if self.stamped else Twist,
                                             'cmd_vel', 10)
        self.wheel_pub = self.create_publisher(Float64MultiArray, 'wheel_speeds', 10)
        self.joint_pub = self.create_publisher(JointState, 'wheel_velocities', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.range_sub = self.create_subscription(Range, 'range', self.on_range, SENSOR_QOS)
        self.create_subscription(Float64, 'range_rate', self.on_range_rate, SENSOR_QOS)
        self.create_timer(WATCHDOG_PERIOD, self.on_tick, clock=self._steady)

        self._twist = Twist()
        self._twist_stamped = TwistStamped()
        self._twist_stamped.header.frame_id = self.frame_id
        self._wheels = Float64MultiArray()
        self._wheels.layout.dim = [MultiArrayDimension(label='left_right', size=2, stride=2)]
        self._joints = JointState(name=list(WHEEL_JOINTS))
        self._joints.header.frame_id = self.frame_id

    # --- parameters -------------------------------------------------------------------------

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Accept a set of changes only if the whole resulting set is valid."""
        if not self._ready:
            return SetParametersResult(successful=True)  # declaration: checked as a whole after
        refused = ros_params.refuse_fixed(parameters)
        if refused is not None:
            return refused
        try:
            params, reason = ros_params.retuned(parameters, self.params)
        except Exception as exc:  # noqa: BLE001 - a refusal, never a dead service
            params, reason = None, f'{type(exc).__name__}: {exc}'
        self._staged = params
        return SetParametersResult(successful=params is not None, reason=reason)

    def _on_parameters_set(self, parameters: list[Parameter]) -> None:
        """Apply an accepted set atomically: the next range uses all of it."""
        params, self._staged = self._staged, None
        if not self._ready or params is None or params is self.params:
            return
        self.params = params
        self.core.retune(params)
        self.retunes += 1
        self._update_certificate()
        self.get_logger().info(f'retuned: {", ".join(p.name for p in parameters)}')

    def _update_certificate(self) -> None:
        if self.core.started and math.isfinite(self._first_range):
            self.certificate = worst_case(self._first_range, self.core.z, self.params)

    def configuration_warnings(self) -> list[str]:
        """Return warnings about the configuration: the certificate, then the preflight."""
        out = []
        cert = self.certificate
        if cert is not None and not cert.covers:
            out.append('certified range envelope does not cover the start: the barrier '
                       'guarantee of Theorem 4 does not hold for the worst-case heading')
        if self.monitor.error:
            out.append(f'preflight check failed: {self.monitor.error}')
        return out + self.monitor.warnings

    # --- input ------------------------------------------------------------------------------

    def on_range_rate(self, msg: Float64) -> None:
        """Keep the latest range rate (m/s) and when it came (law range_rate)."""
        self._range_rate = msg.data
        self._range_rate_at = self.get_clock().now()

    def on_range(self, msg: Range) -> None:
        """
        Handle a range, then any others already waiting (oldest first).

        The EventsExecutor takes exactly as many messages as it was told have arrived; should
        it miss one notification, the subscription would lag one range behind for good (its
        last message is then taken only with the next). So every waiting range goes through
        the core in order (z integrates them all), and one command is published: the one
        from the newest accepted range.
        """
        if self.halted:
            return
        self._answer([msg])

    def _waiting(self) -> list[Range]:
        """Take the ranges already waiting in the subscription (oldest first)."""
        out = []
        for _ in range(SENSOR_QOS.depth):
            try:
                with self.range_sub.handle:
                    waiting = self.range_sub.handle.take_message(Range, False)
            except (InvalidHandle, RuntimeError):  # shutting down: nothing more to take
                break
            if waiting is None:
                break
            out.append(waiting[0])
        return out

    def _answer(self, ranges: list[Range]) -> None:
        """Run ``ranges`` and those waiting through the core; one command, from the newest."""
        stamp = None
        for msg in ranges + self._waiting():
            newer = self.handle_range(msg)
            if newer is not None:
                stamp = newer
        if stamp is not None:
            last = self.last
            self.publish_command(last.linear, last.angular, last.wheel_left, last.wheel_right,
                                 stamp)
        key = self._status_key()
        if key != self._key:  # only then can the level have changed: check, publish
            self._key = key
            if self.state_level() != self._level:
                self.publish_diagnostics()

    def handle_range(self, msg: Range):
        """Convert and update the core; return the header stamp if accepted, else None."""
        now = self.get_clock().now()
        stamp = stamp_seconds(msg)
        if stamp == 0.0:
            stamp = now.nanoseconds * 1e-9
        rate = None
        if self.params.law == 'range_rate' and \
                (now - self._range_rate_at).nanoseconds * 1e-9 <= self.params.range_timeout:
            rate = self._range_rate  # older than range_timeout: not used (no_range_rate)
        result = self.core.update(stamp, msg.range, rate, msg.min_range, msg.max_range,
                                  msg.header.frame_id)
        if not isinstance(result, Command):
            self.rejected[result.reason] += 1
            self._last_rejection = result.reason
            if result.reason == 'foreign_source' and not self.foreign_source:
                self.foreign_source = msg.header.frame_id
                self.get_logger().warn(
                    f'range from a second source (frame_id {msg.header.frame_id!r}) refused; '
                    f'following {self.core.source!r}')
            self.get_logger().warn(f'range rejected ({result.reason}): {result.range!r} at '
                                   f'{result.stamp!r} s', throttle_duration_sec=1.0)
            return None
        # the wheel speeds are v -+ (L/2) omega: finite joint velocities mean finite all
        if not (math.isfinite(result.wheel_left / self.wheel_radius)
                and math.isfinite(result.wheel_right / self.wheel_radius)):
            self.unsafe_outputs += 1  # cannot happen by the core's rules: stop if it does
            result = result._replace(linear=0.0, angular=0.0, wheel_left=0.0,
                                     wheel_right=0.0, stopped=True)
        first = not math.isfinite(self._first_range) and not result.stopped
        self.accepted += 1
        self._last_input = now
        self._last_input_wall = self._steady.now()
        self._last_rejection = ''
        if self._timed_out:
            self._timed_out = False
            self.get_logger().info('range resumed: z re-initialised')
        if first:
            self._first_range = result.range
            self._update_certificate()
        if not result.stopped:
            self.monitor.on_sample(result.stamp, self.params)
            self._log_new_warnings(self.monitor.poll())
        if result.stopped and not (self.last is not None and self.last.stopped):
            self.get_logger().error(f'range {result.range:.4f} m at or beyond a barrier '
                                    f'({self.params.safe_radius}, {self.params.sensing_radius})'
                                    ': stopped', throttle_duration_sec=1.0)
        self.last = result
        return msg.header.stamp

    def _log_new_warnings(self, warnings: list[str] | None) -> None:
        for text in warnings or ():
            self.get_logger().warn(text)

    def silence(self) -> tuple[float, bool]:
        """
        Return how long no range was accepted (s, the longer clock) and whether that is too long.

        Too long: ``range_timeout`` by the node clock, or by the wall clock as a backstop.
        With ``use_sim_time`` the wall clock only has to catch a clock that stopped, and a
        simulation may run slower than real time, so its bound is at least
        SIM_TIME_BACKSTOP.
        """
        timeout = self.params.range_timeout
        ros = (self.get_clock().now() - self._last_input).nanoseconds * 1e-9
        wall = (self._steady.now() - self._last_input_wall).nanoseconds * 1e-9
        wall_bound = max(timeout, SIM_TIME_BACKSTOP) if self.get_clock().ros_time_is_active \
            else timeout
        return max(ros, wall), ros > timeout or wall > wall_bound

    def on_tick(self) -> None:
        """
        Wall-clock timer: the watchdog, the preflight poll and the diagnostics cadence.

        Once the node has commanded the robot (a range was accepted), a zero twist goes out
        while no range was accepted for ``range_timeout`` (``silence``: by the node clock,
        or by the wall clock, so a stopped simulated clock cannot switch it off).
        Ranges still waiting in the subscription (the process was stalled) are answered
        first. Before the first range the node publishes no command.
        """
        if self.halted:
            return
        waiting = self._waiting()
        if waiting:
            self._answer(waiting)
        self._log_new_warnings(self.monitor.poll())
        silent, too_long = self.silence()
        if self.last is not None and too_long:
            if not self._timed_out:
                self._timed_out = True
                self.timeouts += 1
                self.core.reset()
                self.publish_diagnostics()
            self.get_logger().warn(f'no usable range for {silent:.2f} s: zero twist',
                                   throttle_duration_sec=1.0)
            self.publish_command(0.0, 0.0, 0.0, 0.0, self.get_clock().now().to_msg())
        now, wall = self.get_clock().now(), self._steady.now()
        if ((now - self._last_diagnostics).nanoseconds * 1e-9 >= DIAGNOSTICS_PERIOD
                or (wall - self._last_diagnostics_wall).nanoseconds * 1e-9
                >= DIAGNOSTICS_PERIOD or self.state_level() != self._level):
            self.publish_diagnostics()

    def halt(self, reason: str) -> None:
        """
        Stop for good: zero twist and wheel speeds, final diagnostics saying ``reason``.

        Called by ``spin.run`` before the node is destroyed (SIGINT, SIGTERM, an exception
        in a callback); waits up to HALT_ACK_TIMEOUT for reliable subscribers to take it.
        """
        if self.halted:
            return
        self.publish_command(0.0, 0.0, 0.0, 0.0, self.get_clock().now().to_msg())
        self.halted = reason
        self.core.reset()
        try:
            self.publish_diagnostics()
            for pub in (self.cmd_pub, self.wheel_pub, self.joint_pub, self.diag_pub):
                pub.wait_for_all_acked(HALT_ACK_TIMEOUT)
        except Exception as exc:  # noqa: BLE001 - the context may be gone: say so, go on
            print(f'controller: final diagnostics not sent ({exc})', file=sys.stderr)
        self.get_logger().warn(f'halted ({reason}): zero twist sent')
        self.monitor.close()

    def destroy_node(self) -> None:
        """Stop the preflight worker, then destroy the node."""
        self.monitor.close()
        super().destroy_node()

    # --- output -----------------------------------------------------------------------------

    def publish_command(self, linear: float, angular: float, left: float, right: float,
                        stamp) -> None:
        """Publish cmd_vel, wheel_speeds (m/s) and wheel_velocities (rad/s)."""
        if self.halted:
            return  # the zero twist of ``halt`` is the last command
        if self.stamped:
            msg = self._twist_stamped
            msg.header.stamp = stamp
            msg.twist.linear.x = linear
            msg.twist.angular.z = angular
            self.cmd_pub.publish(msg)
        else:
            twist = self._twist  # reused: publish serialises at once
            twist.linear.x = linear
            twist.angular.z = angular
            self.cmd_pub.publish(twist)
        self._wheels.data = [left, right]
        self.wheel_pub.publish(self._wheels)
        self._joints.header.stamp = stamp
        self._joints.velocity = [left / self.wheel_radius, right / self.wheel_radius]
        self.joint_pub.publish(self._joints)

    def _status_key(self) -> tuple:
        """Return what a range can change of the status (cheap, compared per range)."""
        last = self.last
        return (last is None, last is not None and last.stopped, self._timed_out,
                self.foreign_source, len(self.monitor.warnings), self.monitor.error)

    def state(self) -> ControllerState:
        """Return what the status is computed from."""
        last = self.last
        return ControllerState(
            halted=self.halted, started=last is not None,
            at_barrier=last is not None and last.stopped,
            silent_for=self.silence()[0], timed_out=self._timed_out,
            last_rejection=self._last_rejection, foreign_source=self.foreign_source,
            source=self.core.source or '', warnings=tuple(self.configuration_warnings()))

    def state_level(self) -> int:
        """Return the status level (0 OK, 1 WARN, 2 ERROR)."""
        return summary(self.state())[0]

    def publish_diagnostics(self) -> None:
        """Publish the state, every reason, z, beta, e_r, factor, envelope and input counts."""
        level, message = summary(self.state())
        self._level = level
        self._last_diagnostics = self.get_clock().now()
        self._last_diagnostics_wall = self._steady.now()
        last = self.last
        cert = self.certificate
        values = {
            'z': last.z if last else math.nan,
            'beta': last.beta if last else math.nan,
            'damping_boost_gain': last.boost if last else math.nan,
            'e_r': last.e_r if last else math.nan,
            'saturation_factor': last.factor if last else math.nan,
            'linear': last.linear if last and not self.halted else 0.0,
            'angular': last.angular if last and not self.halted else 0.0,
            'certified_range_low': cert.range_low if cert else math.nan,
            'certified_range_high': cert.range_high if cert else math.nan,
            'certificate_covers': cert.covers if cert else False,
            'preflight_rate': self.monitor.rate,
            'source': self.core.source or '',
            'accepted': self.accepted,
            'timeouts': self.timeouts,
            'retunes': self.retunes,
            'unsafe_outputs': self.unsafe_outputs,
        }
        values.update({f'rejected_{k}': v for k, v in sorted(self.rejected.items())})
        self.diag_pub.publish(status_array(self, 'circumnavigation', bytes([level]), message,
                                           values))


def main(args: Sequence[str] | None = None) -> int:
    """Run the controller node."""
    return run(Controller, args)


if __name__ == '__main__':
    sys.exit(main())
