"""Controller and sim_robot nodes in one process over DDS: convergence and the paper's numbers."""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
from node_support import NoCheck, sections
import pytest

from circumnav_ros import config
from circumnav_ros.nodes.controller import Controller
from circumnav_ros.sim.closed_loop import simulate, summarize, Trajectory
from circumnav_ros.nodes.sim_robot import SimRobot
from conftest import CONFIG


class Odometer:
    """Collect (t, x, y, yaw) of every odom message of the sim."""

    def __init__(self, ros) -> None:
        from nav_msgs.msg import Odometry
        from rclpy.node import Node

        self.rows: list[tuple[float, float, float, float]] = []
        self.node = ros.add(Node, node_name='odometer')
        self.node.create_subscription(Odometry, 'odom', self.on_odom, 1000)

    def on_odom(self, msg) -> None:
        q = msg.pose.pose.orientation
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.rows.append((t, msg.pose.pose.position.x, msg.pose.pose.position.y,
                          2.0 * math.atan2(q.z, q.w)))


def run_loop(ros, path, duration, **sim_overrides):
    """
    Run controller + sim (lockstep, /clock) for ``duration`` simulated s.

    The lockstep waits for every command (a lost one would break the equality anyway), so a
    loaded machine only makes the run slower, never different.
    """
    s = sections(path)
    ctrl = ros.add(Controller, dict(s['controller'], use_sim_time=True),
                   preflight_runner=NoCheck())
    sim = ros.add(SimRobot, dict(s['sim_robot'], publish_clock=True, lockstep=True,
                                 lockstep_timeout=60.0, **sim_overrides))
    odom = Odometer(ros)
    assert ros.spin_until(lambda: sim.t >= duration - 1e-9, timeout=300.0)
    assert ros.spin_until(lambda: len(odom.rows) >= round(duration * sim.scenario.range_rate_hz),
                          timeout=10.0)
    return ctrl, sim, np.array(odom.rows)


def test_khepera_config_converges_to_d(ros):
    """The experiment's gains, wheel limits and 1 mm noise: inside the barriers, then at d."""
    ctrl, sim, rows = run_loop(ros, CONFIG / 'khepera_iv.yaml', 90.0)
    r = np.hypot(rows[:, 1], rows[:, 2])
    d = ctrl.params.desired_radius
    assert np.all(np.abs(r[rows[:, 0] >= 80.0] - d) < 0.01)
    assert np.all((r > ctrl.params.safe_radius) & (r < ctrl.params.sensing_radius))
    assert ctrl.supervisor.accepted >= round(90.0 * sim.scenario.range_rate_hz)
    assert sum(ctrl.supervisor.rejected.values()) == 0
    assert ctrl.supervisor.certificate is not None


def test_dds_loop_with_noise_and_wheel_limits_equals_the_offline_simulation(ros):
    """Same seed, same per-step noise draws: the Khepera loop over DDS is the offline loop."""
    ctrl, sim, rows = run_loop(ros, CONFIG / 'khepera_iv.yaml', 20.0)
    params, scenario = config.load(CONFIG / 'khepera_iv.yaml')
    assert scenario.noise_std > 0.0 and scenario.limit_wheels
    traj = simulate(params, replace(scenario, duration=20.0))
    k = np.rint(rows[:, 0] * scenario.range_rate_hz).astype(int)
    np.testing.assert_allclose(rows[:, 1], traj.x[k], atol=1e-6)
    np.testing.assert_allclose(rows[:, 2], traj.y[k], atol=1e-6)


@pytest.mark.parametrize('rate, duration', [(200.0, 60.0), (1000.0, 10.0)])
def test_dds_loop_equals_the_offline_simulation(ros, rate, duration):
    """Lockstep over DDS reproduces ``core.closed_loop.simulate`` (same rate, same scenario)."""
    ctrl, sim, rows = run_loop(ros, CONFIG / 'paper_sim.yaml', duration, range_rate_hz=rate)
    params, scenario = config.load(CONFIG / 'paper_sim.yaml')
    traj = simulate(params, replace(scenario, range_rate_hz=rate, duration=duration))
    n = len(rows)
    assert n >= round(duration * rate) - 1
    k = np.rint(rows[:, 0] * rate).astype(int)
    np.testing.assert_allclose(rows[:, 1], traj.x[k], atol=1e-6)
    np.testing.assert_allclose(rows[:, 2], traj.y[k], atol=1e-6)
    assert sim.pose[0] == pytest.approx(traj.x[-1], abs=1e-6)
    assert sim.pose[1] == pytest.approx(traj.y[-1], abs=1e-6)
    if duration >= 60.0:
        r = np.hypot(rows[:, 1], rows[:, 2])
        t = rows[:, 0]
        omega = np.full_like(r, ctrl.supervisor.last.angular)
        target = np.zeros_like(r)  # paper_sim.yaml: a static target at the origin
        s = summarize(Trajectory(t, rows[:, 1], rows[:, 2], rows[:, 3], r, r, omega, omega,
                                 omega, omega, omega, omega, target, target), params)
        # the paper's numbers (docs/design.md, reference values), tolerances of test_closed_loop
        assert s['final_range'] == pytest.approx(0.750, abs=0.001)
        assert ctrl.supervisor.last.angular == pytest.approx(0.6667, abs=0.001)
        assert s['min_range'] == pytest.approx(0.5251, abs=0.005)
        assert s['max_range'] == pytest.approx(1.3804, abs=0.005)
        assert s['barrier_held'] and s['converged']


def test_lockstep_with_dropouts_runs_on_and_equals_the_offline_simulation(ros):
    """A dropped range has no answer to wait for: the sim steps on with the held command."""
    ctrl, sim, rows = run_loop(ros, CONFIG / 'khepera_iv.yaml', 5.0, dropout=0.2, seed=3)
    params, scenario = config.load(CONFIG / 'khepera_iv.yaml')
    traj = simulate(params, replace(scenario, duration=5.0, dropout=0.2, seed=3))
    k = np.rint(rows[:, 0] * scenario.range_rate_hz).astype(int)
    assert len(rows) >= 500 and 0 < ctrl.supervisor.accepted < 450
    np.testing.assert_allclose(rows[:, 1], traj.x[k], atol=1e-6)
    np.testing.assert_allclose(rows[:, 2], traj.y[k], atol=1e-6)
