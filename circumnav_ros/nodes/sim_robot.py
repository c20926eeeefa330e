"""
``sim_robot`` node: a simulated differential-drive robot that senses its range to a target.

The node is message glue around the closed-loop step of ``sim.world.World``, the same step
as ``sim.closed_loop.simulate``: the unicycle integrated exactly with the command in force,
each wheel clipped as motor hardware does, a stop after ``cmd_timeout`` without a command,
the target moved by ``sim.target``, the range with the same noise and dropout draws for the
same seed. Every step it publishes odometry, the target's and its own true pose
(``target_pose``, ``robot_pose``: simulated MoCap for ``mocap_range``), the range to the
target, the true range rate and, when ``tf2_msgs`` is importable, the odom -> base_link
TF; and ``markers`` (``ros.markers``: r_i, d, r_o about the target, again when it moves).
It can own simulated time (``publish_clock``) and step in lockstep with the controller
(``sim.lockstep.Lockstep`` decides when). ``fleet_sim`` is this node with N robots
(``make_world``).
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

from circumnav_ros.config.options import AnnulusOptions, SimRobotOptions
from circumnav_ros.ros import parameters as ros_params
from circumnav_ros.ros.executor import run
from circumnav_ros.ros.markers import AnnulusMarkers
from circumnav_ros.sim import plant
from circumnav_ros.sim.lockstep import Lockstep, RESEND, START, STEP
from circumnav_ros.sim.robot import Reading, Robot
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.sim.world import World

try:  # not a wheel here; present on a real Jazzy install
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the install
    TFMessage = None

START_SETTLE = 0.3  # s (wall): lockstep starts once the listeners stayed connected this long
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

    The node is message glue around ``sim.world.World`` (the robots, the target, the step)
    and, in lockstep, ``sim.lockstep.Lockstep`` (when to step). Here the world has one
    robot at the scenario's start with the scenario's seed; a subclass gives more
    (``make_world``, ``prefixes``: one topic prefix each) and publishes more per step
    (``publish_more``).
    """

    NAME = 'sim_robot'
    EVENTS_EXECUTOR = True  # its lockstep recovers a message taken late (ros.executor.run)

    def __init__(self, **kwargs) -> None:
        super().__init__(self.NAME, **kwargs)
        self.scenario = ros_params.declare(self, Scenario, read_only=True)
        options = ros_params.declare(self, SimRobotOptions, read_only=True)
        self.publish_clock = options.publish_clock
        self.lockstep = Lockstep(options.lockstep_timeout, START_SETTLE) \
            if options.lockstep else None
        self.lockstep_subscribers = options.lockstep_subscribers
        self.frame_id = options.frame_id
        self.odom_frame = options.odom_frame
        self.base_frame = options.base_frame
        self.halted = ''
        # the annulus: the markers (and a fleet's starts); the controller section's values
        self.annulus = ros_params.declare(self, AnnulusOptions, read_only=True)
        self.world = self.make_world()
        # the last step published: t = stop_steps * dt (None: run on)
        self.stop_steps = int(round(options.stop_after * self.scenario.range_rate_hz)) \
            if options.stop_after > 0.0 else None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._t0 = 0.0 if self.publish_clock else self.get_clock().now().nanoseconds * 1e-9

        self.clock_pub = self.create_publisher(ClockMsg, '/clock', 10) \
            if self.publish_clock else None
        prefixes = self.prefixes()
        tf_pub = self.create_publisher(TFMessage, '/tf', 10) \
            if TFMessage and prefixes == [''] else None
        self.topics = [RobotTopics(self, prefix, tf_pub) for prefix in prefixes]
        self.markers = AnnulusMarkers(self, self.annulus.radii)
        for i, prefix in enumerate(prefixes):
            self.create_subscription(TwistStamped if options.cmd_vel_stamped else Twist,
                                     prefix + 'cmd_vel', self._cmd_callback(i), 10)
        if self.lockstep is not None:
            self.create_timer(min(options.lockstep_timeout / 4.0, LOCKSTEP_POLL),
                              self.on_lockstep_timer, clock=self._steady)
        else:
            clock = self._steady if self.publish_clock else None
            self.create_timer(self.world.dt, self.on_step_timer, clock=clock)
        self._started = False  # free-running: the first step is published

    def make_world(self) -> World:
        """Return the simulated world: one robot at the scenario's start, with its seed."""
        return World.single(self.scenario)

    def prefixes(self) -> list[str]:
        """Return each robot's topic prefix (one robot: its topics are the node's)."""
        return ['']

    @property
    def robots(self) -> list[Robot]:
        """Return the simulated robots."""
        return self.world.robots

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
    def step_index(self) -> int:
        """Return the index of the current step."""
        return self.world.k

    @property
    def t(self) -> float:
        """Return the time of the current step (s): simulated, or from the node's start."""
        return self._t0 + self.world.t

    def _wall(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    def _cmd_callback(self, i: int):
        def on_cmd_vel(msg: Twist | TwistStamped) -> None:
            """Take the command (wheel-limited); in lockstep, step once all answered."""
            stamped = isinstance(msg, TwistStamped)
            twist = msg.twist if stamped else msg
            if not self.world.command(i, twist.linear.x, twist.angular.z):
                self.get_logger().warn(f'non-finite {self.topics[i].prefix}cmd_vel ignored',
                                       throttle_duration_sec=1.0)
                return
            stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec) if stamped else None
            if self.lockstep is not None and self.lockstep.answer(i, stamp):
                self.advance()
        return on_cmd_vel

    def connected(self) -> bool:
        """Tell whether the controller and the other listeners are connected: lockstep starts."""
        wanted = self.lockstep_subscribers
        return all(t.connected(wanted, wanted - 1) for t in self.topics)

    def on_lockstep_timer(self) -> None:
        """Do what the lockstep says: start, step on, send the step again, or wait."""
        action = self.lockstep.poll(self._wall(), self.lockstep.started or self.connected())
        if action == START:
            if not self.publish_step():
                self.advance()  # step 0's ranges dropped: nothing to wait for
        elif action == RESEND:
            self.publish_step(redraw=False)
        elif action == STEP:
            self.advance()  # the command was lost or the range rejected: the held one

    def on_step_timer(self) -> None:
        """Free-running: one step per timer period."""
        if not self._started:
            self._started = True
            self.publish_step()
            return
        self.advance()

    def halt(self, reason: str) -> None:
        """Stop stepping for good (called by ``ros.executor.run`` before the node is destroyed)."""
        self.halted = reason

    def advance(self) -> None:
        """
        Step the world with the commands in force, then sense and publish.

        In lockstep a step whose ranges were all dropped has no answer to wait for: the
        world steps on with the held commands at once, as it would in real time.
        """
        while not self.halted:
            if self.stop_steps is not None and self.world.k >= self.stop_steps:
                return  # stop_after reached: hold still, publish nothing
            self.world.advance()
            if self.publish_step() or self.lockstep is None:
                return

    def publish_step(self, redraw: bool = True) -> bool:
        """
        Publish /clock, then per robot odom, TF, target_pose, range rate and range.

        A dropped range is not published. Return whether any range went out (in lockstep:
        whether there is an answer to wait for).
        """
        if self.halted or not self.context.ok():
            return True
        stamp = seconds_to_time(self.t).to_msg()
        if self.clock_pub is not None:
            self.clock_pub.publish(ClockMsg(clock=stamp))
        world = self.world
        # the ranges of a step were taken measurement_latency before it, and stamped then
        taken_s = self._t0 + world.t - self.scenario.measurement_latency
        taken = seconds_to_time(taken_s).to_msg() if taken_s >= 0.0 else stamp
        readings = world.sense(redraw)
        self.publish_more(stamp, redraw, readings, taken)
        # the annulus about the target, in the poses' frame (again when the target moved)
        self.markers.update(stamp, self.odom_frame, world.target[0], world.target[1])
        sent = []
        for i, (robot, reading, topics) in enumerate(zip(world.robots, readings, self.topics)):
            if not world.ringed[i]:  # a fleet's robot that left, or not yet set down: silent
                continue
            topics.publish_odom(stamp, robot, self.odom_frame, self.base_frame)
            topics.publish_poses(stamp, world.target, robot.pose, self.odom_frame)
            topics.rate_pub.publish(Float64(data=reading.rate))
            if reading.measured is not None:
                sent.append(i)
                topics.publish_range(taken, reading.measured, self.scenario.noise_std ** 2,
                                     self.frame_id)
        if self.lockstep is not None:
            return self.lockstep.sent(sent, (taken.sec, taken.nanosec), self._wall())
        return bool(sent)

    def publish_more(self, stamp, redraw: bool, readings: list[Reading], taken) -> None:
        """
        Publish what a subclass adds to each step, before the robots' topics (nothing).

        ``readings``: the step's (``World.sense``); ``taken``: the stamp of its ranges.
        """


def main(args: Sequence[str] | None = None) -> int:
    """Run the simulated robot node."""
    return run(SimRobot, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
