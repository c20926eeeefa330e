"""
``sim_robot`` node: a simulated differential-drive robot that senses its range to a target.

Integrates the unicycle exactly (``sim.plant.step``) with the held command, clips
each wheel as motor hardware does (``wheel_limit``), stops after ``cmd_timeout`` without a
command, and moves the target by ``sim.target`` (static, constant, circle, random: the
same path as ``sim.closed_loop.simulate`` for the same scenario and seed). Every step it
publishes odometry, the target's and its own true pose (``target_pose``, ``robot_pose``:
simulated MoCap for ``mocap_range``), the range to the target (noise, dropout, latency as
in ``sim.closed_loop``), the true range rate and, when ``tf2_msgs`` is importable, the
odom -> base_link TF. It can own simulated time
(``publish_clock``) and step in lockstep with the controller.
"""
from __future__ import annotations

import math
from typing import Sequence

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Range
from std_msgs.msg import Float64

from circumnav_ros.ros import parameters as ros_params
from circumnav_ros.sim import plant, target
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.ros.options import SimRobotOptions
from circumnav_ros.ros.executor import run

try:  # not a wheel here; present on a real Jazzy install
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the install
    TFMessage = None

START_SETTLE_NS = 300_000_000  # lockstep: wait this long (wall) after the controller connects
LOCKSTEP_POLL = 0.05  # s (wall): lockstep's start and overdue checks at least this often


def seconds_to_time(t: float) -> Time:
    """Return ``t`` (s) as an rclpy Time (ROS time)."""
    return Time(nanoseconds=int(round(t * 1e9)))


def set_planar_pose(pose, x: float, y: float, c: float, s: float) -> None:
    """Fill a geometry_msgs/Pose with a planar pose (heading as cos, sin: a yaw quaternion)."""
    yaw = plant.heading(c, s)
    pose.position.x = x
    pose.position.y = y
    pose.orientation.z = math.sin(0.5 * yaw)
    pose.orientation.w = math.cos(0.5 * yaw)


class SimRobot(Node):
    """Simulated unicycle robot with a range sensor to a (possibly moving) target."""

    NAME = 'sim_robot'
    EVENTS_EXECUTOR = True  # its lockstep recovers a message taken late (spin.run)

    def __init__(self, **kwargs) -> None:
        super().__init__(self.NAME, **kwargs)
        self.scenario = ros_params.declare(self, Scenario, read_only=True)
        options = ros_params.declare(self, SimRobotOptions, read_only=True)
        s = self.scenario
        self.cmd_timeout = options.cmd_timeout
        self.publish_clock = options.publish_clock
        self.lockstep = options.lockstep
        self.lockstep_timeout = options.lockstep_timeout
        self.lockstep_subscribers = options.lockstep_subscribers
        stop_after = options.stop_after
        self.frame_id = options.frame_id
        self.odom_frame = options.odom_frame
        self.base_frame = options.base_frame
        stamped = options.cmd_vel_stamped
        self.halted = ''

        self.dt = 1.0 / s.range_rate_hz
        # the same per-step draws as core.closed_loop.simulate for the same seed
        self.noise_rng, self.drop_rng = plant.noise_streams(s.seed)
        self.pose = plant.pose(s.initial_x, s.initial_y, s.initial_yaw)  # (x, y, cos, sin)
        self.mover = target.motion(s)
        self.target_pose = self.mover.pose  # (x, y, cos, sin), as the robot's
        # one draw per step from the run's target stream (random), as simulate's
        self.target_rng = target.target_stream(s.seed) if self.mover.kind == 'random' else None
        self.step_index = 0
        # the last step published: t = stop_steps * dt (None: run on)
        self.stop_steps = int(round(stop_after * s.range_rate_hz)) if stop_after > 0.0 else None
        self.v_held = self.w_held = 0.0  # applied over the current step
        self.v_cmd = self.w_cmd = 0.0    # latest command (wheel-limited)
        self.commands = 0
        self._last_cmd_t = 0.0
        self._answered = False
        self._waiting = False
        self._pending: tuple[int, int] | None = None  # stamp of the range in wait
        self._started = False
        self._connected_at: Time | None = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._published_at = self._steady.now()
        self._t0 = 0.0 if self.publish_clock else self.get_clock().now().nanoseconds * 1e-9

        self.range_pub = self.create_publisher(Range, 'range', 10)
        self.rate_pub = self.create_publisher(Float64, 'range_rate', 10)
        self.odom_pub = self.create_publisher(Odometry, 'odom', 10)
        self.target_pub = self.create_publisher(PoseStamped, 'target_pose', 10)
        # the robot's true pose as a MoCap system gives it: mocap_range runs on the sim
        self.robot_pub = self.create_publisher(PoseStamped, 'robot_pose', 10)
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', 10) \
            if self.publish_clock else None
        self.tf_pub = self.create_publisher(TFMessage, '/tf', 10) if TFMessage else None
        self.create_subscription(TwistStamped if stamped else Twist, 'cmd_vel',
                                 self.on_cmd_vel, 10)
        if self.lockstep:
            self.create_timer(min(self.lockstep_timeout / 4.0, LOCKSTEP_POLL),
                              self.on_lockstep_timer,
                              clock=self._steady)
        else:
            clock = self._steady if self.publish_clock else None
            self.create_timer(self.dt, self.on_step_timer, clock=clock)

    @property
    def t(self) -> float:
        """Return the simulated time of the current step (s)."""
        return self._t0 + self.step_index * self.dt

    def on_cmd_vel(self, msg: Twist | TwistStamped) -> None:
        """Hold the command (wheel-limited); in lockstep, step once it answers the range."""
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        v, w = twist.linear.x, twist.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self.get_logger().warn('non-finite cmd_vel ignored', throttle_duration_sec=1.0)
            return
        sc = self.scenario
        self.v_cmd, self.w_cmd = plant.executed(v, w, sc.limit_wheels, sc.wheel_base,
                                                sc.max_wheel_speed)
        self.commands += 1
        self._last_cmd_t = self.t
        if self.lockstep and self._waiting and self._answers(msg):
            self._answered = True
            self.advance()

    def _answers(self, msg: Twist | TwistStamped) -> bool:
        """Tell whether a command answers the range in wait (a TwistStamped carries its stamp)."""
        if not isinstance(msg, TwistStamped) or self._pending is None:
            return True
        return (msg.header.stamp.sec, msg.header.stamp.nanosec) == self._pending

    def on_lockstep_timer(self) -> None:
        """Start once the controller is connected; step if a command is overdue."""
        if not self._started:
            wanted = self.lockstep_subscribers
            connected = (self.range_pub.get_subscription_count() >= wanted
                         and self.odom_pub.get_subscription_count() >= wanted - 1
                         and self.count_publishers('cmd_vel') > 0)
            if not connected:
                self._connected_at = None
            elif self._connected_at is None:
                self._connected_at = self._steady.now()
            elif (self._steady.now() - self._connected_at).nanoseconds > START_SETTLE_NS:
                self._started = True  # discovery settled: other listeners hear step 0 too
                if not self.publish_step():
                    self.advance()  # step 0's range dropped: nothing to wait for
            return
        waited = (self._steady.now() - self._published_at).nanoseconds * 1e-9
        if self._waiting and waited > self.lockstep_timeout:
            if self._answered:
                self.advance()      # the command was lost or the range rejected: hold
            else:
                self.publish_step(redraw=False)  # first range not heard yet: send it again

    def on_step_timer(self) -> None:
        """Free-running: one step per timer period."""
        if not self._started:
            self._started = True
            self.publish_step()
            return
        self.advance()

    def halt(self, reason: str) -> None:
        """Stop stepping for good (called by ``spin.run`` before the node is destroyed)."""
        self.halted = reason

    def advance(self) -> None:
        """
        Integrate over one step with the held command, then sense and publish.

        In lockstep a dropped range has no answer to wait for: the robot steps on with the
        held command at once, as it would in real time.
        """
        self._waiting = False
        while not self.halted:
            if self.stop_steps is not None and self.step_index >= self.stop_steps:
                return  # stop_after reached: hold still, publish nothing
            if self.t - self._last_cmd_t > self.cmd_timeout:
                self.v_cmd = self.w_cmd = 0.0
            v_new, w_new = self.v_cmd, self.w_cmd
            self.pose = plant.step(self.pose, (self.v_held, self.w_held), (v_new, w_new),
                                   self.dt, self.scenario.latency)
            self.v_held, self.w_held = v_new, w_new
            draw = 0.0 if self.target_rng is None else float(self.target_rng.standard_normal())
            self.target_pose = target.step(self.mover, self.target_pose, self.dt, draw)
            self.step_index += 1
            if self.publish_step() or not self.lockstep:
                return

    def publish_step(self, redraw: bool = True) -> bool:
        """
        Publish /clock, odom, TF, target_pose, range rate and (unless dropped) range.

        Return whether a range went out.
        """
        if self.halted or not self.context.ok():
            return True
        stamp = seconds_to_time(self.t).to_msg()
        if self.clock_pub is not None:
            self.clock_pub.publish(ClockMsg(clock=stamp))
        self.publish_odom(stamp)
        self.publish_target(stamp)
        s = self.scenario
        x, y, c, sn = self.pose
        tx, ty, tc, ts = self.target_pose
        r = plant.sensed_range(x, y, tx, ty)
        if redraw or not hasattr(self, '_draw'):
            self._draw = (self.noise_rng.standard_normal() * s.noise_std,
                          self.drop_rng.random())
        noise, u = self._draw
        speed = self.mover.speed
        rate = plant.range_rate(x, y, c, sn, self.v_held, tx, ty, r, speed * tc, speed * ts) \
            if r > 0.0 else 0.0
        self.rate_pub.publish(Float64(data=rate))
        self._published_at = self._steady.now()
        if u < s.dropout:
            return False
        msg = Range(radiation_type=Range.INFRARED, field_of_view=0.0, min_range=0.0,
                    max_range=0.0, range=r + noise, variance=s.noise_std ** 2)
        msg.header.stamp = stamp
        msg.header.frame_id = self.frame_id
        self._waiting = self.lockstep
        self._pending = (stamp.sec, stamp.nanosec)
        self.range_pub.publish(msg)
        return True

    def publish_odom(self, stamp) -> None:
        """Publish the ground-truth pose and body twist (and the TF when available)."""
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = self.odom_frame
        odom.child_frame_id = self.base_frame
        x, y = self.pose[:2]
        set_planar_pose(odom.pose.pose, *self.pose)
        odom.twist.twist.linear.x = self.v_held
        odom.twist.twist.angular.z = self.w_held
        self.odom_pub.publish(odom)
        if self.tf_pub is not None:
            tf = TransformStamped()
            tf.header = odom.header
            tf.child_frame_id = self.base_frame
            tf.transform.translation.x = x
            tf.transform.translation.y = y
            tf.transform.rotation = odom.pose.pose.orientation
            self.tf_pub.publish(TFMessage(transforms=[tf]))

    def publish_target(self, stamp) -> None:
        """
        Publish the target's and then the robot's true pose (PoseStamped, odom frame).

        Simulated MoCap: ``target_pose`` (its heading as the orientation) first, so that a
        ``mocap_range`` node has the step's target when the step's ``robot_pose`` comes.
        """
        for pose, pub in ((self.target_pose, self.target_pub), (self.pose, self.robot_pub)):
            msg = PoseStamped()
            msg.header.stamp = stamp
            msg.header.frame_id = self.odom_frame
            set_planar_pose(msg.pose, *pose)
            pub.publish(msg)


def main(args: Sequence[str] | None = None) -> int:
    """Run the simulated robot node."""
    return run(SimRobot, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
