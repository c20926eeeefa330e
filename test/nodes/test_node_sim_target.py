"""sim_robot with a moving target over DDS: target_pose, range and range rate to it."""
from __future__ import annotations

import math

from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.node import Node
from sensor_msgs.msg import Range
from std_msgs.msg import Float64

from circumnav_ros.core.params import ControllerParams
from circumnav_ros.nodes.sim_robot import SimRobot
from circumnav_ros.sim import plant, target
from circumnav_ros.sim.closed_loop import simulate
from circumnav_ros.sim.scenario import Scenario

RATE = 100.0
DURATION = 2.0  # simulated s: 201 steps
STEPS = int(DURATION * RATE) + 1
COMMAND = (0.2, 0.4)  # m/s, rad/s: the driver's answer to every range
START = {'initial_x': 1.3, 'initial_y': 0.0, 'initial_yaw': math.pi / 2, 'noise_std': 0.0,
         'range_rate_hz': RATE}
MOTIONS = {
    'static': {'target_motion': 'static', 'target_x': 0.2, 'target_y': -0.1},
    'constant': {'target_motion': 'constant', 'target_x': 0.1, 'target_y': 0.2,
                 'target_vx': 0.2, 'target_vy': -0.15},
    'circle': {'target_motion': 'circle', 'target_x': 0.0, 'target_y': 0.0,
               'target_orbit_radius': 0.5, 'target_speed': 0.3},
    'random': {'target_motion': 'random', 'target_x': 0.0, 'target_y': 0.0,
               'target_speed': 0.25, 'seed': 7},
}


def stamp(msg) -> float:
    """Return the time of a message's header (s)."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def planar(pose) -> tuple[float, float, float]:
    """Return (x, y, yaw) of a geometry_msgs/Pose."""
    q = pose.orientation
    return pose.position.x, pose.position.y, 2.0 * math.atan2(q.z, q.w)


class Driver:
    """A lockstep peer: answers each range with ``COMMAND``; records what sim_robot says."""

    def __init__(self, ros) -> None:
        self.node = ros.add(Node, node_name='driver')
        self.pub = self.node.create_publisher(TwistStamped, 'cmd_vel', 10)
        self.odom: list[Odometry] = []
        self.targets: list[PoseStamped] = []
        self.ranges: list[Range] = []
        self.rates: list[float] = []
        self.node.create_subscription(Odometry, 'odom', self.odom.append, 1000)
        self.node.create_subscription(PoseStamped, 'target_pose', self.targets.append, 1000)
        self.node.create_subscription(Float64, 'range_rate',
                                      lambda m: self.rates.append(m.data), 1000)
        self.node.create_subscription(Range, 'range', self.on_range, 1000)

    def on_range(self, msg: Range) -> None:
        self.ranges.append(msg)
        cmd = TwistStamped()
        cmd.header.stamp = msg.header.stamp
        cmd.twist.linear.x, cmd.twist.angular.z = COMMAND
        self.pub.publish(cmd)

    def complete(self) -> bool:
        return min(len(self.odom), len(self.targets), len(self.ranges), len(self.rates)) \
            >= STEPS


def run_lockstep(ros, overrides: dict) -> Driver:
    """Run sim_robot in lockstep with a ``Driver`` for ``DURATION`` simulated s."""
    driver = Driver(ros)
    ros.add(SimRobot, dict(overrides, lockstep=True, publish_clock=True, cmd_vel_stamped=True,
                           lockstep_timeout=60.0, stop_after=DURATION))
    assert ros.spin_until(driver.complete, timeout=120.0)
    ros.spin_for(20)  # nothing more comes: stop_after holds the sim still
    return driver


@pytest.mark.parametrize('kind', sorted(MOTIONS))
def test_target_pose_is_the_offline_target_path_and_the_range_is_to_it(ros, kind):
    """Step by step the node's target is ``closed_loop.simulate``'s; range, rate sense it."""
    overrides = dict(START, **MOTIONS[kind])
    d = run_lockstep(ros, overrides)
    assert len(d.odom) == len(d.targets) == len(d.ranges) == len(d.rates) == STEPS
    t = np.array([stamp(m) for m in d.targets])
    np.testing.assert_allclose(t, np.arange(STEPS) / RATE, atol=1e-9)
    assert [stamp(m) for m in d.odom] == [stamp(m) for m in d.targets] \
        == [stamp(m) for m in d.ranges]
    assert {m.header.frame_id for m in d.targets} == {'odom'}
    tx, ty, tyaw = np.array([planar(m.pose) for m in d.targets]).T
    x, y, yaw = np.array([planar(m.pose.pose) for m in d.odom]).T

    scenario = Scenario(**overrides, duration=DURATION)
    traj = simulate(ControllerParams(), scenario)
    np.testing.assert_allclose(tx, traj.target_x, atol=1e-12)
    np.testing.assert_allclose(ty, traj.target_y, atol=1e-12)
    m = MOTIONS[kind]
    if kind == 'static':
        assert set(tx) == {m['target_x']} and set(ty) == {m['target_y']}
    elif kind == 'constant':
        np.testing.assert_allclose(tx, m['target_x'] + m['target_vx'] * t, atol=1e-9)
        np.testing.assert_allclose(ty, m['target_y'] + m['target_vy'] * t, atol=1e-9)
        np.testing.assert_allclose(tyaw, math.atan2(m['target_vy'], m['target_vx']),
                                   atol=1e-9)
    elif kind == 'circle':
        angle = m['target_speed'] / m['target_orbit_radius'] * t
        np.testing.assert_allclose(tx, m['target_orbit_radius'] * np.cos(angle), atol=1e-9)
        np.testing.assert_allclose(ty, m['target_orbit_radius'] * np.sin(angle), atol=1e-9)
        np.testing.assert_allclose(np.cos(tyaw), np.cos(angle + math.pi / 2), atol=1e-9)
        np.testing.assert_allclose(np.sin(tyaw), np.sin(angle + math.pi / 2), atol=1e-9)
    else:  # a random walk at the bound speed, its heading turning from step to step
        steps = np.hypot(np.diff(tx), np.diff(ty))
        assert np.all(steps <= m['target_speed'] / RATE * (1 + 1e-9))
        assert np.all(steps >= 0.9 * m['target_speed'] / RATE)
        assert np.std(np.diff(np.unwrap(tyaw))) > 0.01

    # the range is to the moving target (noise_std 0; Range.range is a float32)
    true_r = np.hypot(x - tx, y - ty)
    np.testing.assert_allclose([msg.range for msg in d.ranges], true_r, rtol=1e-6)
    # the true range rate with the target's velocity: the range's derivative (the command is
    # held from step 1 on; central differences away from the ends; the random walk's turn
    # rate, 10 rad/s rms at 100 Hz, changes every step: a coarser difference)
    rate = np.array(d.rates)
    derivative = (true_r[2:] - true_r[:-2]) * (RATE / 2.0)
    np.testing.assert_allclose(rate[2:-1], derivative[1:], atol=2e-2 if kind == 'random'
                               else 2e-3)
    if kind != 'static':  # the target's velocity matters: without it the rate is wrong
        static = plant.range_rate(x, y, np.cos(yaw), np.sin(yaw), COMMAND[0], tx, ty, true_r)
        assert np.max(np.abs(static[2:-1] - rate[2:-1])) > 0.05


def test_free_running_sim_moves_the_target_on_its_circle(ros):
    """Free-running on its own timer (no commands): target_pose at k dt is the path's k-th."""
    m = MOTIONS['circle']
    sim = ros.add(SimRobot, dict(START, **m, publish_clock=True))
    probe = ros.add(Node, node_name='probe')
    poses: list[PoseStamped] = []
    probe.create_subscription(PoseStamped, 'target_pose', poses.append, 1000)
    assert ros.spin_until(lambda: len(poses) >= 50)
    k = np.array([round(stamp(p) * RATE) for p in poses])
    assert np.all(np.diff(k) == 1)
    xs, ys = target.path(target.motion(sim.scenario), int(k[-1]) + 1, 1.0 / RATE)
    np.testing.assert_allclose([p.pose.position.x for p in poses], xs[k], atol=1e-12)
    np.testing.assert_allclose([p.pose.position.y for p in poses], ys[k], atol=1e-12)
    assert np.ptp(xs[k]) > 0.0  # it moved


def test_moving_target_file_is_the_experiment_around_a_circling_target():
    """config/moving_target.yaml: khepera_iv.yaml's controller but max_target_speed, its start."""
    from circumnav_ros import config
    from circumnav_ros.core.params import names
    from conftest import CONFIG

    moving, khepera = (config.read_sections(CONFIG / name)
                       for name in ('moving_target.yaml', 'khepera_iv.yaml'))
    assert set(moving['controller']) == set(names())
    assert moving['controller'] == dict(khepera['controller'], max_target_speed=0.1)
    params, scenario = config.load(CONFIG / 'moving_target.yaml')
    assert (scenario.target_motion, scenario.target_orbit_radius, scenario.target_speed) \
        == ('circle', 0.5, 0.1)
    assert scenario.target_start == (0.5, 0.0)
    assert 0.75 <= scenario.initial_range <= 0.9
    radial = (scenario.initial_x - 0.5, scenario.initial_y)
    heading = (math.cos(scenario.initial_yaw), math.sin(scenario.initial_yaw))
    assert abs(radial[0] * heading[0] + radial[1] * heading[1]) < 1e-9  # tangential
    assert params.max_target_speed == scenario.target_speed


def test_mocap_range_runs_on_the_simulated_mocap(ros):
    """sim_robot's robot_pose and target_pose through mocap_range: the range to the target."""
    from circumnav_ros.nodes.mocap_range import MocapRange

    m = MOTIONS['constant']
    driver = Driver(ros)
    mocap: list[Range] = []
    ros.add(MocapRange, cli_args=['--ros-args', '-r', 'range:=mocap/range'])
    driver.node.create_subscription(Range, 'mocap/range', mocap.append, 1000)
    ros.add(SimRobot, dict(START, **m, lockstep=True, publish_clock=True, cmd_vel_stamped=True,
                           lockstep_timeout=60.0, stop_after=DURATION))
    # the very first robot_pose may come before mocap_range has heard a target_pose (no
    # order between topics): every later step gives a range
    assert ros.spin_until(lambda: driver.complete() and len(mocap) >= STEPS - 1,
                          timeout=120.0)
    sim = {stamp(msg): msg.range for msg in driver.ranges}
    got = {stamp(msg): msg.range for msg in mocap}
    assert set(got) <= set(sim) and len(got) >= STEPS - 1  # stamped as the step
    # the same distance, to the step's target or (a target pose taken after the robot's, as
    # with real MoCap) the previous step's: at most one step of the target apart
    step = math.hypot(m['target_vx'], m['target_vy']) / RATE
    error = np.abs(np.array([got[t] for t in sorted(got)]) - [sim[t] for t in sorted(got)])
    assert error.max() <= step + 1e-6
    assert np.mean(error < 1e-6) > 0.5  # mostly the same step's (float32 ranges)
