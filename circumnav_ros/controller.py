"""
``controller`` node: range (and range rate) in, cmd_vel, wheel speeds and diagnostics out.

One command per accepted Range message, computed by ``core.controller.RangeController``.
Parameters are those of ``core.params`` (validated as a whole on every change) plus
``cmd_vel_stamped``, ``wheel_radius`` and ``frame_id`` (read-only).
"""
from __future__ import annotations

from collections import Counter, deque
from concurrent.futures import Future, ProcessPoolExecutor
import math
import multiprocessing
import os
import statistics
from typing import Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from circumnav_ros import ros_params
from circumnav_ros.core import preflight
from circumnav_ros.core.certificate import Certificate, worst_case
from circumnav_ros.core.controller import Command, RangeController, REASONS
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.diagnostics import status_array
from circumnav_ros.spin import run

# Best effort hears both reliable and best-effort publishers; deep enough for 1 kHz bursts.
SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.BEST_EFFORT)
NODE_SPECS = {
    'cmd_vel_stamped': {'default': False, 'type': bool, 'description':
                        'publish geometry_msgs/TwistStamped on cmd_vel (diff_drive_controller)'},
    'wheel_radius': {'default': 0.021, 'type': float, 'unit': 'm', 'low': 1e-4, 'high': 10.0,
                     'description': 'wheel radius for the wheel_velocities JointState '
                                    '(Khepera IV)'},
    'frame_id': {'default': 'base_link', 'type': str,
                 'description': 'frame_id of TwistStamped and JointState headers'},
}
WHEEL_JOINTS = ['left_wheel_joint', 'right_wheel_joint']
WATCHDOG_PERIOD = 0.05  # s (node clock)
DIAGNOSTICS_PERIOD = 1.0  # s (node clock)
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
PREFLIGHT_SAMPLES = 20  # accepted ranges that set the sample rate for the preflight check


def stamp_seconds(msg: Range) -> float:
    """Return the header stamp of ``msg`` in seconds (0.0 when unset)."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class Controller(Node):
    """The range-only circumnavigation controller as a ROS 2 node."""

    def __init__(self, **kwargs) -> None:
        super().__init__('controller', **kwargs)
        self._ready = False
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.params: ControllerParams = ros_params.declare_controller(self)
        node_values = ros_params.declare(self, NODE_SPECS, read_only=NODE_SPECS)
        self.stamped = bool(node_values['cmd_vel_stamped'])
        self.wheel_radius = float(node_values['wheel_radius'])
        self.frame_id = str(node_values['frame_id'])
        self.core = RangeController(self.params)
        self._ready = True

        self.rejected: Counter[str] = Counter({reason: 0 for reason in REASONS})
        self.accepted = 0
        self.timeouts = 0
        self.retunes = 0
        self.last: Command | None = None
        self.certificate: Certificate | None = None
        self._first_range = math.nan
        self._last_input = self.get_clock().now()
        self._timed_out = False
        self._range_rate = math.nan
        self._level = OK
        self._stamps: deque[float] = deque(maxlen=PREFLIGHT_SAMPLES)
        self._preflight_key: tuple[ControllerParams, float] | None = None
        self._preflight_pool: ProcessPoolExecutor | None = None
        self._preflight_job: Future | None = None
        self.preflight_rate = math.nan
        self.preflight_warnings: list[str] = []

        self.cmd_pub = self.create_publisher(TwistStamped if self.stamped else Twist,
                                             'cmd_vel', 10)
        self.wheel_pub = self.create_publisher(Float64MultiArray, 'wheel_speeds', 10)
        self.joint_pub = self.create_publisher(JointState, 'wheel_velocities', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.range_sub = self.create_subscription(Range, 'range', self.on_range, SENSOR_QOS)
        self.create_subscription(Float64, 'range_rate', self.on_range_rate, SENSOR_QOS)
        self.create_timer(WATCHDOG_PERIOD, self.on_watchdog)
        self.create_timer(DIAGNOSTICS_PERIOD, self.publish_diagnostics)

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
        params, reason = ros_params.retuned(parameters, self.params)
        return SetParametersResult(successful=params is not None, reason=reason)

    def _on_parameters_set(self, parameters: list[Parameter]) -> None:
        """Apply an accepted set atomically: the next range uses all of it."""
        if not self._ready:
            return
        params, _ = ros_params.retuned(parameters, self.params)
        if params is None or params is self.params:
            return
        self.params = params
        self.core.retune(params)
        self.retunes += 1
        self._update_certificate()
        self.get_logger().info(f'retuned: {", ".join(p.name for p in parameters)}')

    def _update_certificate(self) -> None:
        if self.core.started and math.isfinite(self._first_range):
            self.certificate = worst_case(self._first_range, self.core.z, self.params)

    def _configuration_warnings(self) -> list[str]:
        """Return warnings about the configuration: the certificate, then the preflight."""
        out = []
        cert = self.certificate
        if cert is not None and not cert.covers:
            out.append('certified range envelope does not cover the start: the barrier '
                       'guarantee of Theorem 4 does not hold for the worst-case heading')
        return out + self.preflight_warnings

    def _check_configuration(self) -> None:
        """
        Run the preflight grid for the parameters at the measured sample rate.

        Once per (parameters, rate): after PREFLIGHT_SAMPLES accepted ranges and again after
        every retune. It runs in a separate, niced process (no GIL shared with the control
        callbacks); its warnings turn the diagnostics to WARN.
        """
        if len(self._stamps) < PREFLIGHT_SAMPLES:
            return
        periods = [b - a for a, b in zip(self._stamps, list(self._stamps)[1:])]
        rate = float(round(1.0 / statistics.median(periods)))
        key = (self.params, rate)
        if key == self._preflight_key or (self._preflight_job is not None
                                          and not self._preflight_job.done()):
            return
        self._preflight_key = key
        if self._preflight_pool is None:
            self._preflight_pool = ProcessPoolExecutor(
                max_workers=1, mp_context=multiprocessing.get_context('spawn'),
                initializer=os.nice, initargs=(10,))

        def done(job: Future) -> None:
            if self._preflight_key != key or job.cancelled():
                return
            if job.exception() is not None:
                self.get_logger().warn(f'preflight check failed: {job.exception()!r}')
                return
            self.preflight_rate, self.preflight_warnings = rate, job.result()
            for text in self.preflight_warnings:
                self.get_logger().warn(text)

        self._preflight_job = self._preflight_pool.submit(preflight.quick_check,
                                                          self.params, rate)
        self._preflight_job.add_done_callback(done)

    def destroy_node(self) -> None:
        """Stop the preflight process, then destroy the node."""
        if self._preflight_pool is not None:
            self._preflight_pool.shutdown(wait=False, cancel_futures=True)
            self._preflight_pool = None
        super().destroy_node()

    # --- input ------------------------------------------------------------------------------

    def on_range_rate(self, msg: Float64) -> None:
        """Keep the latest range rate (m/s) for the next range (law range_rate)."""
        self._range_rate = msg.data

    def on_range(self, msg: Range) -> None:
        """
        Handle a range, then any others already waiting (oldest first).

        The EventsExecutor takes exactly as many messages as it was told have arrived; should
        it miss one notification, the subscription would lag one range behind for good (its
        last message is then taken only with the next). So every waiting range goes through
        the core in order (z integrates them all), and one command is published: the one
        from the newest accepted range.
        """
        stamp = self.handle_range(msg)
        for _ in range(SENSOR_QOS.depth):
            try:
                with self.range_sub.handle:
                    waiting = self.range_sub.handle.take_message(Range, False)
            except (InvalidHandle, RuntimeError):  # shutting down: nothing more to take
                break
            if waiting is None:
                break
            newer = self.handle_range(waiting[0])
            if newer is not None:
                stamp = newer
        if stamp is not None:
            last = self.last
            self.publish_command(last.linear, last.angular, last.wheel_left, last.wheel_right,
                                 stamp)
        if self._state()[0] != self._level:
            self.publish_diagnostics()

    def handle_range(self, msg: Range):
        """Convert and update the core; return the header stamp if accepted, else None."""
        now = self.get_clock().now()
        stamp = stamp_seconds(msg)
        if stamp == 0.0:
            stamp = now.nanoseconds * 1e-9
        result = self.core.update(stamp, msg.range, self._range_rate,
                                  msg.min_range, msg.max_range)
        if not isinstance(result, Command):
            self.rejected[result.reason] += 1
            self.get_logger().warn(f'range rejected ({result.reason}): {result.range!r} at '
                                   f'{result.stamp!r} s', throttle_duration_sec=1.0)
            return None
        if not (math.isfinite(result.linear) and math.isfinite(result.angular)):
            self.rejected['non_finite'] += 1
            result = result._replace(linear=0.0, angular=0.0, wheel_left=0.0,
                                     wheel_right=0.0, stopped=True)
        first = not math.isfinite(self._first_range) and not result.stopped
        self.accepted += 1
        self._last_input = now
        if self._timed_out:
            self._timed_out = False
            self.get_logger().info('range resumed: z re-initialised')
        if first:
            self._first_range = result.range
            self._update_certificate()
        if not result.stopped:
            self._stamps.append(result.stamp)
            self._check_configuration()
        if result.stopped and not (self.last is not None and self.last.stopped):
            self.get_logger().error(f'range {result.range:.4f} m at or beyond a barrier '
                                    f'({self.params.safe_radius}, {self.params.sensing_radius})'
                                    ': stopped', throttle_duration_sec=1.0)
        self.last = result
        return msg.header.stamp

    def on_watchdog(self) -> None:
        """Publish a zero twist while no range has arrived for ``range_timeout``."""
        now = self.get_clock().now()
        silent = (now - self._last_input).nanoseconds * 1e-9
        if silent <= self.params.range_timeout:
            return
        if not self._timed_out:
            self._timed_out = True
            self.timeouts += 1
            self.core.reset()
            self.publish_diagnostics()
        self.get_logger().warn(f'no range for {silent:.2f} s: zero twist',
                               throttle_duration_sec=1.0)
        self.publish_command(0.0, 0.0, 0.0, 0.0, now.to_msg())

    # --- output -----------------------------------------------------------------------------

    def publish_command(self, linear: float, angular: float, left: float, right: float,
                        stamp) -> None:
        """Publish cmd_vel, wheel_speeds (m/s) and wheel_velocities (rad/s)."""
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

    def _state(self) -> tuple[bytes, str]:
        if self.last is not None and self.last.stopped:
            return ERROR, 'stopped: range at or beyond a barrier'
        if self._timed_out:
            return ERROR, 'stopped: no range for range_timeout'
        if self.last is None:
            return WARN, 'waiting for range'
        warnings = self._configuration_warnings()
        if warnings:
            return WARN, '; '.join(warnings)
        return OK, 'circumnavigating'

    def publish_diagnostics(self) -> None:
        """Publish the state, z, beta, e_r, factor, envelope and input counts."""
        level, message = self._state()
        self._level = level
        last = self.last
        cert = self.certificate
        values = {
            'z': last.z if last else math.nan,
            'beta': last.beta if last else math.nan,
            'damping_boost_gain': last.boost if last else math.nan,
            'e_r': last.e_r if last else math.nan,
            'saturation_factor': last.factor if last else math.nan,
            'linear': last.linear if last else 0.0,
            'angular': last.angular if last else 0.0,
            'certified_range_low': cert.range_low if cert else math.nan,
            'certified_range_high': cert.range_high if cert else math.nan,
            'certificate_covers': cert.covers if cert else False,
            'accepted': self.accepted,
            'timeouts': self.timeouts,
            'retunes': self.retunes,
        }
        values.update({f'rejected_{k}': v for k, v in sorted(self.rejected.items())})
        self.diag_pub.publish(status_array(self, 'circumnavigation', level, message, values))


def main(args: Sequence[str] | None = None) -> int:
    """Run the controller node."""
    return run(Controller, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
