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
(``publish_clock``) and step in lockstep with the controller. The robot is a
``sim.robot.Robot``; ``fleet_sim`` is this node with N of them (``make_robots``).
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
from circumnav_ros.sim.robot import Robot
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.config.options import SimRobotOptions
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


def range_message(stamp, value: float, variance: float, frame_id: str) -> Range:
    """Return a simulated sensor's Range (m; no limits given: min_range = max_range = 0)."""
    msg = Range(radiation_type=Range.INFRARED, field_of_view=0.0, min_range=0.0,
                max_range=0.0, range=value, variance=variance)
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    return msg


class RobotTopics:
    """
    What one simulated robot publishes, its topic names under ``prefix`` ('' or 'robot0/').

    ``range``, ``range_rate``, ``odom``, ``target_pose``, ``robot_pose`` (and the odom ->
    base_link TF on ``tf_pub`` when given).
    """

    def __init__(self, node: Node, prefix: str, tf_pub=None) -> None:
        self.prefix = prefix
        self.node = node
        self.range_pub = node.create_publisher(Range, prefix + 'range', 10)
        self.rate_pub = node.create_publisher(Float64, prefix + 'range_rate', 10)
        self.odom_pub = node.create_publisher(Odometry, prefix + 'odom', 10)
        self.target_pub = node.create_publisher(PoseStamped, prefix + 'target_pose', 10)
        # the robot's true pose as a MoCap system gives it: mocap_range runs on the sim
        self.robot_pub = node.create_publisher(PoseStamped, prefix + 'robot_pose', 10)
        self.tf_pub = tf_pub

    def publish_odom(self, stamp, robot: Robot, odom_frame: str, base_frame: str) -> None:
        """Publish the ground-truth pose and body twist (and the TF when available)."""
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = odom_frame
        odom.child_frame_id = base_frame
        x, y = robot.pose[:2]
        set_planar_pose(odom.pose.pose, *robot.pose)
        odom.twist.twist.linear.x = robot.v_held
        odom.twist.twist.angular.z = robot.w_held
        self.odom_pub.publish(odom)
        if self.tf_pub is not None:
            tf = TransformStamped()
            tf.header = odom.header
            tf.child_frame_id = base_frame
            tf.transform.translation.x = x
            tf.transform.translation.y = y
            tf.transform.rotation = odom.pose.pose.orientation
            self.tf_pub.publish(TFMessage(transforms=[tf]))

    def publish_poses(self, stamp, target_pose, robot_pose, frame: str) -> None:
        """
        Publish the target's and then the robot's true pose (PoseStamped, odom frame).

        Simulated MoCap: ``target_pose`` (its heading as the orientation) first, so that a
        ``mocap_range`` node has the step's target when the step's ``robot_pose`` comes.
        """
        for pose, pub in ((target_pose, self.target_pub), (robot_pose, self.robot_pub)):
            msg = PoseStamped()
            msg.header.stamp = stamp
            msg.header.frame_id = frame
            set_planar_pose(msg.pose, *pose)
            pub.publish(msg)

    def publish_range(self, stamp, value: float, variance: float, frame_id: str) -> None:
        """Publish a measured range (m)."""
        self.range_pub.publish(range_message(stamp, value, variance, frame_id))

    def connected(self, ranges: int, odoms: int) -> bool:
        """Tell whether range and odom have that many subscribers and cmd_vel a publisher."""
        return (self.range_pub.get_subscription_count() >= ranges
                and self.odom_pub.get_subscription_count() >= odoms
                and self.node.count_publishers(self.prefix + 'cmd_vel') > 0)


class SimRobot(Node):
    """
    Simulated unicycle robot with a range sensor to a (possibly moving) target.

    The node steps ``self.robots`` (``sim.robot.Robot``; here one, with the scenario's start
    pose and seed) together around one target; a subclass gives more (``make_robots``,
    ``prefixes``: one topic prefix each) and publishes more per step (``publish_more``).
    In lockstep a step waits for a command from every robot whose range went out.
    """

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
        self.mover = target.motion(s)
        self.target_pose = self.mover.pose  # (x, y, cos, sin), as the robot's
        # the same per-step draws as core.closed_loop.simulate for the same seed
        self.robots = self.make_robots()
        # one draw per step from the run's target stream (random), as simulate's
        self.target_rng = target.target_stream(s.seed) if self.mover.kind == 'random' else None
        self.step_index = 0
        # the last step published: t = stop_steps * dt (None: run on)
        self.stop_steps = int(round(stop_after * s.range_rate_hz)) if stop_after > 0.0 else None
        self._answered = False
        self._waiting: set[int] = set()  # robots whose range is out, not answered yet
        self._pending: tuple[int, int] | None = None  # stamp of the range in wait
        self._started = False
        self._connected_at: Time | None = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._published_at = self._steady.now()
        self._t0 = 0.0 if self.publish_clock else self.get_clock().now().nanoseconds * 1e-9

        self.clock_pub = self.create_publisher(ClockMsg, '/clock', 10) \
            if self.publish_clock else None
        prefixes = self.prefixes()
        tf_pub = self.create_publisher(TFMessage, '/tf', 10) \
            if TFMessage and prefixes == [''] else None
        self.topics = [RobotTopics(self, prefix, tf_pub) for prefix in prefixes]
        for i, prefix in enumerate(prefixes):
            self.create_subscription(TwistStamped if stamped else Twist, prefix + 'cmd_vel',
                                     self._cmd_callback(i), 10)
        if self.lockstep:
            self.create_timer(min(self.lockstep_timeout / 4.0, LOCKSTEP_POLL),
                              self.on_lockstep_timer,
                              clock=self._steady)
        else:
            clock = self._steady if self.publish_clock else None
            self.create_timer(self.dt, self.on_step_timer, clock=clock)

    def make_robots(self) -> list[Robot]:
        """Return the simulated robots: one, at the scenario's start, with its seed."""
        s = self.scenario
        return [Robot(s, self.cmd_timeout, plant.pose(s.initial_x, s.initial_y, s.initial_yaw),
                      s.seed)]

    def prefixes(self) -> list[str]:
        """Return each robot's topic prefix (one robot: its topics are the node's)."""
        return ['']

    @property
    def pose(self):
        """Return the first robot's pose: x, y, cos yaw, sin yaw."""
        return self.robots[0].pose

    @property
    def v_held(self) -> float:
        """Return the (first) robot's speed over the current step (m/s)."""
        return self.robots[0].v_held

    @property
    def w_held(self) -> float:
        """Return the (first) robot's turn rate over the current step (rad/s)."""
        return self.robots[0].w_held

    @property
    def commands(self) -> int:
        """Return the number of commands taken (every robot)."""
        return sum(robot.commands for robot in self.robots)

    @property
    def t(self) -> float:
        """Return the simulated time of the current step (s)."""
        return self._t0 + self.step_index * self.dt

    def _cmd_callback(self, i: int):
        def on_cmd_vel(msg: Twist | TwistStamped) -> None:
            """Hold the command (wheel-limited); in lockstep, step once all answered."""
            twist = msg.twist if isinstance(msg, TwistStamped) else msg
            if not self.robots[i].command(twist.linear.x, twist.angular.z, self.t):
                self.get_logger().warn(f'non-finite {self.topics[i].prefix}cmd_vel ignored',
                                       throttle_duration_sec=1.0)
                return
            if self.lockstep and i in self._waiting and self._answers(msg):
                self._answered = True
                self._waiting.discard(i)
                if not self._waiting:
                    self.advance()
        return on_cmd_vel

    def _answers(self, msg: Twist | TwistStamped) -> bool:
        """Tell whether a command answers the range in wait (a TwistStamped carries its stamp)."""
        if not isinstance(msg, TwistStamped) or self._pending is None:
            return True
        return (msg.header.stamp.sec, msg.header.stamp.nanosec) == self._pending

    def connected(self) -> bool:
        """Tell whether the controller and the other listeners are connected: lockstep starts."""
        wanted = self.lockstep_subscribers
        return all(t.connected(wanted, wanted - 1) for t in self.topics)

    def on_lockstep_timer(self) -> None:
        """Start once the controller is connected; step if a command is overdue."""
        if not self._started:
            if not self.connected():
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
        Integrate over one step with the held commands, then sense and publish.

        In lockstep a step whose ranges were all dropped has no answer to wait for: the
        robots step on with the held commands at once, as they would in real time.
        """
        self._waiting = set()
        while not self.halted:
            if self.stop_steps is not None and self.step_index >= self.stop_steps:
                return  # stop_after reached: hold still, publish nothing
            for robot in self.robots:
                robot.step(self.t, self.dt)
            draw = 0.0 if self.target_rng is None else float(self.target_rng.standard_normal())
            self.target_pose = target.step(self.mover, self.target_pose, self.dt, draw)
            self.step_index += 1
            if self.publish_step() or not self.lockstep:
                return

    def publish_step(self, redraw: bool = True) -> bool:
        """
        Publish /clock, then per robot odom, TF, target_pose, range rate and range.

        A dropped range is not published. Return whether any range went out.
        """
        if self.halted or not self.context.ok():
            return True
        stamp = seconds_to_time(self.t).to_msg()
        if self.clock_pub is not None:
            self.clock_pub.publish(ClockMsg(clock=stamp))
        self.publish_more(stamp, redraw)
        s = self.scenario
        tx, ty = self.target_pose[:2]
        sent = False
        for i, (robot, topics) in enumerate(zip(self.robots, self.topics)):
            topics.publish_odom(stamp, robot, self.odom_frame, self.base_frame)
            topics.publish_poses(stamp, self.target_pose, robot.pose, self.odom_frame)
            r, measured = robot.sense(tx, ty, redraw)
            rate = robot.range_rate(self.target_pose, self.mover.speed, r)
            topics.rate_pub.publish(Float64(data=rate))
            if measured is not None:
                sent = True
                if self.lockstep:
                    self._waiting.add(i)
                self._pending = (stamp.sec, stamp.nanosec)
                topics.publish_range(stamp, measured, s.noise_std ** 2, self.frame_id)
        self._published_at = self._steady.now()
        return sent

    def publish_more(self, stamp, redraw: bool) -> None:
        """Publish what a subclass adds to each step, before the robots' topics (nothing)."""


def main(args: Sequence[str] | None = None) -> int:
    """Run the simulated robot node."""
    return run(SimRobot, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
