"""fleet_sim over DDS: three controllers in their namespaces around one target, lockstep."""
from __future__ import annotations

import math

from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.node import Node
from sensor_msgs.msg import Range

from circumnav_ros.nodes.controller import Controller
from circumnav_ros.core.ring import namespace, neighbours
from circumnav_ros.nodes.fleet_sim import FleetSim, SIDES
from circumnav_ros.sim import fleet
from conftest import CONFIG
from node_support import sections

ROBOTS = 3
DURATION = 8.0  # simulated s at 100 Hz


def stamp_key(msg) -> tuple[int, int]:
    """Return a message's stamp as (sec, nanosec)."""
    return msg.header.stamp.sec, msg.header.stamp.nanosec


class Probe:
    """Records every robot's range, odom, target pose and inter-robot ranges by stamp."""

    def __init__(self, ros, robots: int) -> None:
        self.node = ros.add(Node, node_name='probe')
        self.ranges: list[dict] = [{} for _ in range(robots)]
        self.odom: list[dict] = [{} for _ in range(robots)]
        self.target: dict = {}
        self.inter: dict[tuple[int, str], dict] = {}
        for i in range(robots):
            ns = namespace(i)
            self._record(Range, f'{ns}/range', self.ranges[i], lambda m: m.range)
            self._record(Odometry, f'{ns}/odom', self.odom[i],
                         lambda m: (m.pose.pose.position.x, m.pose.pose.position.y))
            for side in ('ahead', 'behind'):
                self.inter[i, side] = {}
                self._record(Range, f'{ns}/range_{side}', self.inter[i, side],
                             lambda m: m.range)
        self._record(PoseStamped, 'robot0/target_pose', self.target,
                     lambda m: (m.pose.position.x, m.pose.position.y))

    def _record(self, msg_type, topic: str, into: dict, value) -> None:
        def on_message(msg) -> None:
            into[stamp_key(msg)] = value(msg)
        self.node.create_subscription(msg_type, topic, on_message, 10_000)


def fleet_parameters(**changes) -> dict:
    """Return the fleet_sim node's parameters from config/fleet_3.yaml (all three sections)."""
    s = sections(CONFIG / 'fleet_3.yaml')
    c = s['controller']
    return {**s['sim_robot'], **s['fleet_sim'], 'safe_radius': c['safe_radius'],
            'sensing_radius': c['sensing_radius'], **changes}


def controllers(ros) -> list:
    """Start a controller per robot in its namespace, its neighbours' ranges remapped."""
    s = sections(CONFIG / 'fleet_3.yaml')
    ctrls = []
    for i in range(ROBOTS):
        ahead, behind = neighbours(i, ROBOTS)
        remaps = ['--ros-args', '-r', f'neighbor_ahead/range:=/{namespace(ahead)}/range',
                  '-r', f'neighbor_behind/range:=/{namespace(behind)}/range']
        ctrls.append(ros.add(Controller, dict(s['controller'], use_sim_time=True,
                                              cmd_vel_stamped=True),
                             namespace=namespace(i), cli_args=remaps))
    return ctrls


def lockstep_sim(ros, **changes) -> FleetSim:
    """Start fleet_sim on its own /clock in lockstep with the controllers and a probe."""
    return ros.add(FleetSim, fleet_parameters(publish_clock=True, lockstep=True,
                                              cmd_vel_stamped=True, lockstep_subscribers=4,
                                              **changes))


def test_three_controllers_and_the_fleet_sim_stay_inside_and_space_by_speed(ros):
    ctrls = controllers(ros)
    probe = Probe(ros, ROBOTS)
    sim = lockstep_sim(ros, lockstep_timeout=5.0, stop_after=DURATION)
    departed = set()

    def done() -> bool:
        departed.update(i for i, c in enumerate(ctrls)
                        if abs(c.supervisor.speed_factor - 1.0) > 1e-3)
        steps = sim.stop_steps + 1  # dropout 0: a range per step, each answered
        return (all(len(r) == steps for r in (*probe.ranges, *probe.odom, probe.target))
                and all(c.supervisor.accepted == steps for c in ctrls))
    assert ros.spin_until(done, timeout=300.0), (sim.step_index, [len(r) for r in probe.ranges],
                                                 [c.supervisor.accepted for c in ctrls])
    # a controller's speed changes once its neighbours' data flows
    assert departed == set(range(ROBOTS))
    # every robot's range in its namespace: the distance to the target at that step
    p = ctrls[0].params
    for i in range(ROBOTS):
        keys = sorted(probe.ranges[i])
        true = np.array([math.dist(probe.odom[i][k], probe.target[k]) for k in keys])
        measured = np.array([probe.ranges[i][k] for k in keys])
        np.testing.assert_allclose(measured, true, atol=0.01)  # noise_std 1 mm
        # the barrier held for every robot, from the true poses of every step
        assert np.all((true > p.safe_radius) & (true < p.sensing_radius)), i
    # inter-robot ranges: the true distance to the neighbour (noise 1 mm), about 10 % lost
    for (i, side), heard in probe.inter.items():
        j = neighbours(i, ROBOTS)[0 if side == 'ahead' else 1]
        true = np.array([math.dist(probe.odom[i][k], probe.odom[j][k]) for k in heard])
        np.testing.assert_allclose(list(heard.values()), true, atol=0.01)
        assert 0.6 * sim.stop_steps < len(heard) < sim.stop_steps + 1, (i, side)


def test_lockstep_waits_only_for_the_robots_whose_range_went_out(ros):
    """Dropped ranges (30 %): a step waits for the others' answers, or none at all."""
    ctrls = controllers(ros)
    probe = Probe(ros, ROBOTS)
    sim = lockstep_sim(ros, lockstep_timeout=30.0, stop_after=3.0, dropout=0.3)
    steps = sim.stop_steps + 1

    def done() -> bool:
        return all(len(o) == steps for o in probe.odom) and all(
            c.supervisor.accepted == robot.commands == len(r)
            for c, robot, r in zip(ctrls, sim.robots, probe.ranges))
    # a step that waited for a dropped range's answer would wait out the 30 s timeout:
    # the 301 steps would not end before the deadline
    assert ros.spin_until(done, timeout=240.0), (sim.step_index, [len(r) for r in probe.ranges])
    assert all(0.5 * steps < len(r) < 0.9 * steps for r in probe.ranges)  # about 70 % out


def test_a_failed_radio_drops_the_ranges_to_and_from_its_robot_over_the_window(ros):
    """robot0's radio down over [0.5, 1.5) s: its links (0-1, 0-2) carry nothing then."""
    ctrls = controllers(ros)
    probe = Probe(ros, ROBOTS)
    sim = lockstep_sim(ros, lockstep_timeout=5.0, stop_after=2.0, inter_dropout=0.0,
                       radio_failure_robot=0, radio_failure_start=0.5, radio_failure_end=1.5)
    steps = sim.stop_steps + 1
    assert ros.spin_until(lambda: all(c.supervisor.accepted == steps for c in ctrls),
                          timeout=240.0), [c.supervisor.accepted for c in ctrls]
    expected = {(i, side): steps - 100 if 0 in (i, neighbours(i, ROBOTS)[SIDES.index(side)])
                else steps for i, side in probe.inter}
    # the probe's callbacks may run after the controllers' took the last range: wait for them
    assert ros.spin_until(lambda: all(len(h) >= expected[k] for k, h in probe.inter.items()))
    for (i, side), heard in probe.inter.items():
        times = np.array([sec + 1e-9 * ns for sec, ns in heard])
        in_window = (times >= 0.5 - 1e-9) & (times < 1.5 - 1e-9)
        # a link of robot0 is silent over the window only; robot1 - robot2 carries every step
        assert len(times) == expected[i, side], (i, side)
        assert not in_window.any() or expected[i, side] == steps, (i, side)


def test_the_inter_robot_ranges_follow_the_fleets_sensor_model(ros):
    """
    ``inter_sensor_profile`` uwb: 10 Hz ranges, its bias and outliers; a field beside wins.

    The params file's inter_noise_std (1 mm) overrides the profile's; dropout 0 here, so
    every link carries exactly one range per 10 steps, each the distance plus the bias (or
    an outlier, always longer).
    """
    ctrls = controllers(ros)
    probe = Probe(ros, ROBOTS)
    sim = lockstep_sim(ros, lockstep_timeout=5.0, stop_after=2.0,
                       inter_sensor_profile='uwb', inter_dropout=0.0)
    f = sim.fleet
    assert (f.inter_rate_hz, f.inter_range_bias, f.inter_outlier_probability,
            f.inter_noise_std) == (10.0, 0.253, 0.05, 0.001)
    steps = sim.stop_steps + 1
    assert ros.spin_until(lambda: all(c.supervisor.accepted == steps for c in ctrls),
                          timeout=240.0), [c.supervisor.accepted for c in ctrls]
    measured = -(-steps // 10)
    assert ros.spin_until(lambda: all(len(h) >= measured for h in probe.inter.values()))
    for (i, side), heard in probe.inter.items():
        assert len(heard) == measured, (i, side)
        j = neighbours(i, ROBOTS)[SIDES.index(side)]
        error = np.array([d - math.dist(probe.odom[i][k], probe.odom[j][k])
                          for k, d in heard.items()])
        assert np.median(error) == pytest.approx(0.253, abs=0.005)
        assert np.all(error > 0.253 - 0.005)  # an outlier is longer, never shorter


def test_starts_in_ring_order_and_a_non_finite_command_moves_no_robot(ros):
    sim = ros.add(FleetSim, fleet_parameters(fleet_seed=4, cmd_timeout=5.0))
    s = sections(CONFIG / 'fleet_3.yaml')['controller']
    start = fleet.starts(sim.annulus, sim.fleet)
    np.testing.assert_allclose([r.pose[:2] for r in sim.robots],
                               np.column_stack([start.x, start.y]))  # the target at 0, 0
    # ids counter-clockwise from the angle -pi: i + 1 is ahead
    assert np.all(np.diff(np.arctan2(start.y, start.x)) > 0.0)
    radius = np.hypot(start.x, start.y)
    assert np.all((radius > s['safe_radius']) & (radius < s['sensing_radius']))
    driver = ros.add(Node, node_name='driver')
    pubs = [driver.create_publisher(Twist, f'{namespace(i)}/cmd_vel', 10)
            for i in range(2)]
    assert ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs))
    bad, good = Twist(), Twist()
    bad.linear.x, bad.angular.z = math.nan, 0.5
    good.linear.x, good.angular.z = 0.2, 0.1
    pubs[1].publish(bad)
    pubs[0].publish(good)
    assert ros.spin_until(lambda: sim.robots[0].v_held != 0.0)
    assert sim.robots[0].v_held == pytest.approx(0.2)
    assert sim.robots[1].commands == 0 and sim.robots[1].v_held == 0.0
    assert all(math.isfinite(v) for robot in sim.robots for v in robot.pose)


def test_a_params_file_gives_the_fleet_sim_section_the_fleet_only(tmp_path):
    """The rest of the node's parameters have one place: the sim_robot, controller sections."""
    from circumnav_ros import config

    text = (CONFIG / 'fleet_3.yaml').read_text()
    path = tmp_path / 'fleet.yaml'
    path.write_text(text.replace('    robots: 3\n', '    robots: 3\n    noise_std: 0.01\n'))
    assert config.read_sections(path)['fleet_sim']['noise_std'] == 0.01  # the node's
    with pytest.raises(config.ConfigError, match='fleet_sim: noise_std: set in the sim_robot'):
        config.load_fleet(path)


def test_all_pairs_peers_over_dds_run_as_the_offline_fleet(ros):
    """
    ``all_pairs`` over DDS: the peers' topics, and the fleet moves as offline.

    fleet_sim publishes every robot's peers/<name>/range and target_range; controllers
    with ``peers`` (one list, each finds itself by its namespace) and no remapping move as
    the offline fleet with all pairs does.
    """
    s = sections(CONFIG / 'fleet_3.yaml')
    names = [namespace(i) for i in range(ROBOTS)]
    ctrls = [ros.add(Controller, dict(s['controller'], use_sim_time=True, cmd_vel_stamped=True,
                                      peers=names), namespace=namespace(i))
             for i in range(ROBOTS)]
    assert ctrls[1].supervisor.spacing.peers == ('robot2', 'robot0')
    probe = Probe(ros, ROBOTS)
    peer_ranges: dict[tuple[int, int], dict] = {}
    relays: dict[tuple[int, int], dict] = {}
    for i in range(ROBOTS):
        for j in range(ROBOTS):
            if i != j:
                base = f'{namespace(i)}/peers/{namespace(j)}'
                probe._record(Range, f'{base}/range', peer_ranges.setdefault((i, j), {}),
                              lambda m: m.range)
                probe._record(Range, f'{base}/target_range', relays.setdefault((i, j), {}),
                              lambda m: m.range)
    sim = ros.add(FleetSim, fleet_parameters(publish_clock=True, lockstep=True,
                                             cmd_vel_stamped=True, lockstep_subscribers=2,
                                             lockstep_timeout=5.0, stop_after=3.0,
                                             all_pairs=True))
    steps = sim.stop_steps + 1
    assert ros.spin_until(lambda: all(c.supervisor.accepted == steps for c in ctrls),
                          timeout=240.0), [c.supervisor.accepted for c in ctrls]
    assert ros.spin_until(lambda: all(len(h) == steps for h in relays.values()))
    for (i, j), heard in relays.items():  # robot j's own range, relayed to robot i
        assert heard == probe.ranges[j], (i, j)
    for (i, j), heard in peer_ranges.items():
        true = np.array([math.dist(probe.odom[i][k], probe.odom[j][k]) for k in heard])
        np.testing.assert_allclose(list(heard.values()), true, atol=0.01)
        assert 0.6 * steps < len(heard) < steps + 1, (i, j)
    assert all(c.supervisor.spacing.active(0.75, sim.t) for c in ctrls)
    offline = fleet.simulate_fleet(ctrls[0].params, sim.scenario.with_changes(duration=3.0),
                                   sim.fleet)
    for robot, traj in zip(sim.robots, offline.robots):
        # DDS does not order deliveries across topics: a relay that a busy machine delivers
        # after the range it belongs with acts a step late (a tenth of a millimetre here)
        assert robot.pose[:2] == pytest.approx((traj.x[-1], traj.y[-1]), abs=0.005)


def test_a_controller_refuses_peers_that_name_one_robot_twice(ros):
    with pytest.raises(ValueError, match='peers: must not name one twice'):
        ros.add(Controller, {'peers': ['robot1', 'robot1']}, namespace='robot0')


def test_a_robot_that_leaves_goes_silent_and_one_that_joins_speaks_from_its_time(ros):
    """``leave_robot`` 1 at 0.3 s, ``join_robot`` 2 at 0.5 s: their topics, by stamp."""
    probe = Probe(ros, ROBOTS)
    heard: dict[int, dict] = {}
    for j in (1, 2):  # robot0's peer data of the two
        probe._record(Range, f'robot0/peers/{namespace(j)}/target_range',
                      heard.setdefault(j, {}), lambda m: m.range)
    sim = ros.add(FleetSim, fleet_parameters(all_pairs=True, leave_robot=1, leave_time=0.3,
                                             join_robot=2, join_time=0.5, stop_after=1.0))
    assert ros.spin_until(lambda: sim.world.k >= sim.stop_steps, timeout=120.0)
    assert ros.spin_until(lambda: len(probe.ranges[0]) > 0.9 * sim.stop_steps)
    t0 = min(probe.ranges[0])

    def times(stamps) -> np.ndarray:
        return np.array([(s - t0[0]) + 1e-9 * (n - t0[1]) for s, n in stamps])
    left, late = times(probe.ranges[1]), times(probe.ranges[2])
    assert len(left) and left.max() < 0.3 - 1e-6  # silent from its leave
    assert len(late) and late.min() >= 0.5 - 1e-6  # nothing before it joins
    assert times(probe.odom[1]).max() < 0.3 - 1e-6
    assert times(heard[1]).max() < 0.3 - 1e-6 and times(heard[2]).min() >= 0.5 - 1e-6
    # the robot that left stands where it stopped: commands to it are dropped
    assert sim.robots[1].v_held == 0.0 and not sim.world.ringed[1]
