"""The one closed-loop step's world (``sim.world``, ``sim.robot``, ``sim.fleet.Radio``)."""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from circumnav_ros.core.params import ControllerParams
from circumnav_ros.sim import plant, sensing
from circumnav_ros.sim.closed_loop import simulate
from circumnav_ros.sim.fleet import Fleet, links_down, Radio
from circumnav_ros.sim.robot import Robot
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.sim.streams import (BatchDraws, DROPOUT, inter_streams, NOISE, stream,
                                       streams, target_stream)
from circumnav_ros.sim.world import World
from conftest import CONFIG

SCENARIO = Scenario(noise_std=0.01, dropout=0.3, seed=11, duration=1.0)


def test_a_robots_draws_are_its_seeds_streams_one_per_step():
    """The scalar loop, the batch and the nodes draw from these streams, step by step."""
    world = World.single(SCENARIO)
    n = 600  # past a block of draws
    noise = stream(11, NOISE).standard_normal(n) * 0.01
    drop = stream(11, DROPOUT).random(n) < 0.3
    for k in range(n):
        reading = world.sense()[0]
        assert (reading.measured is None) == drop[k]
        if reading.measured is not None:
            assert reading.measured == reading.range + noise[k]
        world.advance()


@pytest.mark.parametrize('key', range(6))
def test_many_streams_are_each_seeds_stream(key):
    """``streams`` hashes seeds as numpy's SeedSequence does: the same generators."""
    seeds = [*range(200), 2**32 - 1, 2**32, 2**40 + 7, 2**64 - 1, 123456789]
    for seed, fast in zip(seeds, streams(seeds, key)):
        assert np.array_equal(fast.random(3), stream(seed, key).random(3)), seed
    assert [g.random() for g in streams([2**64, 5], key)] == \
        [stream(2**64, key).random(), stream(5, key).random()]  # beyond 64 bits: one at a time


@pytest.mark.parametrize('m', [1, 5, 300])
def test_a_batch_draws_each_runs_streams_in_order_and_derives_them(m):
    """Step k's values are what each run's k-th draws give, past a block and a tile."""
    def derive(rows):
        return {'noise': rows['noise'] * 0.5, 'lost': rows['drop'] < 0.3}

    draws = BatchDraws({'noise': ([stream(seed, NOISE) for seed in range(m)], 'standard_normal'),
                        'drop': ([stream(seed, DROPOUT) for seed in range(m)], 'random')},
                       derive)
    n = 2 * draws.block + 10  # past two blocks
    steps = [{name: a.copy() for name, a in draws.next().items()} for _ in range(n)]
    assert all(a.flags.c_contiguous for a in draws.next().values())
    noise = np.stack([stream(seed, NOISE).standard_normal(n) * 0.5 for seed in range(m)], axis=1)
    lost = np.stack([stream(seed, DROPOUT).random(n) < 0.3 for seed in range(m)], axis=1)
    assert np.array_equal(np.array([step['noise'] for step in steps]), noise)
    assert np.array_equal(np.array([step['lost'] for step in steps]), lost)


@pytest.mark.parametrize('m', [1, 37])
def test_a_batch_draws_sparse_name_gives_the_runs_that_have_one_and_their_values(m):
    """A sparse name's step is (indices, values): where the dense array has one, in order."""
    def dense_draws(rows):
        return {'extra': np.where(rows['drop'] < 0.05, rows['drop'] * 7.0, 0.0),
                'lost': rows['drop'] < 0.3}

    def sparse_draws(rows):
        return {'extra': (rows['drop'] < 0.05, rows['drop'] * 7.0), 'lost': rows['drop'] < 0.3}

    def draws(derive, sparse):
        return BatchDraws({'drop': ([stream(seed, DROPOUT) for seed in range(m)], 'random')},
                          derive, sparse)

    dense, sparse = draws(dense_draws, ()), draws(sparse_draws, ('extra',))
    for _ in range(2 * dense.block + 10):
        a, b = dense.next(), sparse.next()
        runs, values = b['extra']
        assert np.array_equal(runs, np.flatnonzero(a['extra']))
        assert np.array_equal(values, a['extra'][runs])
        assert np.array_equal(a['lost'], b['lost'])


def test_a_step_sent_again_reads_the_same_draws():
    world = World.single(SCENARIO)
    first = world.sense()
    assert world.sense(redraw=False) == first
    assert world.sense() != first  # the next draws


def test_a_command_takes_effect_after_the_latency_within_the_step():
    s = Scenario(latency=0.004, range_rate_hz=100.0, initial_x=1.0, initial_y=0.0,
                 initial_yaw=math.pi / 2)
    world = World.single(s)
    assert world.command(0, 0.5, 0.0)
    world.advance()
    x, y = world.robots[0].pose[:2]
    assert (x, y) == pytest.approx((1.0, 0.5 * (0.01 - 0.004)))  # still for 4 ms, then 6 ms


def test_the_robot_limits_its_wheels_refuses_non_finite_commands_and_stops_when_stale():
    robot = Robot(Scenario(cmd_timeout=0.05), plant.pose(1.0, 0.0, 0.0), seed=0)
    target = plant.pose(0.0, 0.0, 0.0)
    assert robot.command(2.0, 0.0, t=0.0)
    assert (robot.v_cmd, robot.w_cmd) == (0.814, 0.0)  # each wheel at its limit
    assert not robot.command(math.nan, 0.0, t=0.0) and robot.commands == 1
    robot.advance(0.0, 0.01, target, 0.0)
    assert (robot.v_held, robot.w_held) == (0.814, 0.0)  # in force from its arrival
    for k in range(1, 6):
        robot.advance(k * 0.01, 0.01, target, 0.0)
    assert robot.commanded(0.05) == (0.814, 0.0)
    assert robot.commanded(0.0501) == (0.0, 0.0)  # no command for cmd_timeout: stop
    robot.advance(0.06, 0.01, target, 0.0)
    assert (robot.v_held, robot.v_cmd) == (0.0, 0.0)


def test_the_range_rate_is_at_the_speed_in_force():
    """At rest the range does not change, whatever the law would command."""
    world = World.single(Scenario(initial_x=1.0, initial_y=0.0, initial_yaw=0.0))
    assert world.sense()[0].rate == 0.0
    world.command(0, 0.4, 0.0)
    world.advance()
    assert world.sense()[0].rate == pytest.approx(0.4)  # heading straight away from it


def test_the_radio_ranges_are_the_distances_with_the_fleets_noise_and_loss():
    fleet = Fleet(robots=3, fleet_seed=5, inter_noise_std=0.02, inter_dropout=0.25,
                  radio_failure_robot=1, radio_failure_start=0.02, radio_failure_end=0.04)
    poses = [plant.pose(math.cos(a), math.sin(a), 0.0) for a in (0.0, 2.0, 4.0)]
    radio = Radio(fleet)
    noise_rng, loss_rng = inter_streams(5)[:2]
    for k in range(300):
        t = k * 0.01
        got = radio.ranges(poses, t)
        noise = noise_rng.standard_normal((3, 2)) * 0.02
        lost = (loss_rng.random((3, 2)) < 0.25) | links_down(fleet, t)
        for i in range(3):
            for side, j in enumerate(((i + 1) % 3, (i - 1) % 3)):
                true = math.hypot(poses[i][0] - poses[j][0], poses[i][1] - poses[j][1])
                if lost[i, side]:
                    assert math.isnan(got[i][side])
                else:
                    assert got[i][side] == pytest.approx(true + noise[i, side], abs=1e-15)
    assert np.isnan(radio.ranges(poses, 0.03)[1]).all()  # robot 1's radio down


def test_the_radio_ranges_each_link_under_the_one_sensor_model():
    """
    Bias, AR(1) noise, NLOS outliers and losses in bursts, per link, at inter_rate_hz.

    The values are sim.sensing's functions of the fleet's inter-robot streams, drawn once
    per measured step (every 10th loop step at 10 Hz): what the target range gets.
    """
    fleet = Fleet(robots=3, fleet_seed=9, inter_noise_std=0.05, inter_noise_correlation=0.6,
                  inter_range_bias=0.2, inter_outlier_probability=0.1,
                  inter_outlier_scale=0.4, inter_dropout=0.2, inter_dropout_burst=3.0,
                  inter_rate_hz=10.0)
    poses = [plant.pose(math.cos(a), math.sin(a), 0.0) for a in (0.0, 2.0, 4.0)]
    radio = Radio(fleet, 0.01)
    assert radio.every == 10
    noise_rng, loss_rng, outlier_rng, size_rng = inter_streams(9)
    gain = sensing.innovation_gain(0.6)
    stay, enter = sensing.burst_chances(0.2, 3.0)
    state = np.zeros((3, 2))
    lost = np.zeros((3, 2), dtype=bool)
    seen = {'lost': 0, 'outlier': 0}
    for k in range(3000):
        got = radio.ranges(poses, k * 0.01)
        if k % 10:
            assert np.isnan(got).all()  # between two ranges of a link: nothing
            continue
        noise = noise_rng.standard_normal((3, 2)) * 0.05
        loss, outlier = loss_rng.random((3, 2)), outlier_rng.random((3, 2))
        size = size_rng.standard_exponential((3, 2))
        state = 0.6 * state + gain * noise
        lost = np.where(lost, loss < stay, loss < enter)
        for i in range(3):
            for side, j in enumerate(((i + 1) % 3, (i - 1) % 3)):
                true = math.hypot(poses[i][0] - poses[j][0], poses[i][1] - poses[j][1])
                extra = 0.4 * size[i, side] if outlier[i, side] < 0.1 else 0.0
                if lost[i, side]:
                    assert math.isnan(got[i][side])
                    seen['lost'] += 1
                else:
                    assert got[i][side] == pytest.approx(true + 0.2 + state[i, side] + extra,
                                                         abs=1e-12)
                    seen['outlier'] += extra > 0.0
    assert radio.ranges(poses, 30.0, redraw=False) == radio._last  # a step sent again
    assert seen['lost'] > 50 and seen['outlier'] > 50


def test_a_fleets_inter_sensor_profile_sets_the_inter_fields_and_fields_override_it(
        tmp_path):
    from circumnav_ros import config
    from circumnav_ros.sim import sensing as model
    uwb = Fleet.profile('uwb')
    assert uwb['inter_rate_hz'] == model.PROFILES['uwb']['range_rate_hz'] == 10.0
    assert uwb['inter_noise_std'] == model.PROFILES['uwb']['noise_std']
    assert Fleet.profile('') == {} and Fleet().model().noise_std == 0.001
    path = CONFIG / 'fleet_3.yaml'
    assert config.load_fleet(path).inter_noise_std == 0.001
    set_uwb = config.load_run(path, [{'inter_sensor_profile': 'uwb'}, {}]).fleet
    assert (set_uwb.inter_noise_std, set_uwb.inter_outlier_probability,
            set_uwb.inter_rate_hz) == (0.062, 0.05, 10.0)
    beside = config.load_run(path, [{'inter_sensor_profile': 'uwb',
                                     'inter_noise_std': 0.1}]).fleet
    assert (beside.inter_noise_std, beside.inter_range_bias) == (0.1, 0.253)
    with pytest.raises(config.ConfigError, match="inter_sensor_profile: must be one of '', "
                                                 "ideal, mocap_wifi, uwb"):
        config.load_run(path, {'inter_sensor_profile': 'lidar'})
    with pytest.raises(ValueError, match='inter_dropout_burst: must be >= inter_dropout'):
        Fleet(inter_dropout=0.6, inter_dropout_burst=1.2)


def test_the_target_walks_on_its_own_stream():
    s = Scenario(target_motion='random', target_speed=0.1, seed=7, duration=0.5)
    world = World.single(s)
    turns = target_stream(7).standard_normal(50)
    pose = world.target
    from circumnav_ros.sim import target
    for k in range(50):
        pose = target.step(world.motion, pose, world.dt, float(turns[k]))
        world.advance()
        assert world.target == pose


def test_the_scalar_loop_is_the_world_stepped_with_the_controller():
    """simulate: each step the world's reading, the controller's command, then advance."""
    from circumnav_ros.core.range_controller import Command, RangeController
    params = ControllerParams()
    s = replace(SCENARIO, dropout=0.0)
    traj = simulate(params, s)
    world, ctrl = World.single(s), RangeController(params)
    for k in range(s.steps):
        reading = world.sense()[0]
        cmd = ctrl.update(world.t, reading.measured, reading.rate)
        assert isinstance(cmd, Command)
        world.command(0, cmd.linear, cmd.angular)
        assert (traj.x[k], traj.y[k]) == world.robots[0].pose[:2]
        world.advance()
