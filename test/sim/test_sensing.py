"""The sensor-and-link model (``sim.sensing``) as the simulated robot applies it."""
from __future__ import annotations

import math

import numpy as np
import pytest

from circumnav_ros import config
from circumnav_ros.sim import plant, sensing
from circumnav_ros.sim.scenario import Scenario
from circumnav_ros.sim.world import World
from conftest import CONFIG


def errors(scenario: Scenario, steps: int) -> np.ndarray:
    """Return measured minus true range of a robot at rest, NaN where lost."""
    world = World.single(scenario)
    out = np.empty(steps)
    for k in range(steps):
        reading = world.sense()[0]
        out[k] = math.nan if reading.measured is None else reading.measured - reading.range
        world.advance()
    return out


def test_the_noise_has_its_sigma_and_its_correlation_from_one_range_to_the_next():
    e = errors(Scenario(noise_std=0.02, noise_correlation=0.66, seed=4), 20_000)
    assert np.std(e) == pytest.approx(0.02, rel=0.05)
    assert np.corrcoef(e[:-1], e[1:])[0, 1] == pytest.approx(0.66, abs=0.03)
    white = errors(Scenario(noise_std=0.02, seed=4), 20_000)
    assert abs(np.corrcoef(white[:-1], white[1:])[0, 1]) < 0.03


def test_a_bias_shifts_every_range_and_outliers_are_always_longer():
    e = errors(Scenario(range_bias=0.25, outlier_probability=0.1, outlier_scale=0.3, seed=2),
               20_000)
    outlying = e > 0.25 + 1e-12
    assert np.all(e >= 0.25 - 1e-12)  # NLOS: never shorter
    assert outlying.mean() == pytest.approx(0.1, abs=0.01)
    assert np.mean(e[outlying] - 0.25) == pytest.approx(0.3, rel=0.08)  # exponential mean


@pytest.mark.parametrize('burst', [1.0, 5.0])
def test_losses_have_their_probability_and_their_mean_burst(burst):
    lost = np.isnan(errors(Scenario(dropout=0.2, dropout_burst=burst, seed=9), 50_000))
    assert lost.mean() == pytest.approx(0.2, abs=0.01)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], lost.astype(int), [0]])))
    lengths = edges[1::2] - edges[::2]
    expected = 1.0 / 0.8 if burst == 1.0 else burst  # independent: 1 / (1 - p)
    assert lengths.mean() == pytest.approx(expected, rel=0.06)


def moving_out(**changes) -> tuple[World, list]:
    """Send a robot at 0.5 m/s straight away from the target; return its readings."""
    s = Scenario(initial_x=1.0, initial_y=0.0, initial_yaw=0.0, duration=1.0, **changes)
    world = World.single(s)
    readings = []
    for _ in range(60):
        readings.append(world.sense()[0])
        world.command(0, 0.5, 0.0)
        world.advance()
    return world, readings


@pytest.mark.parametrize('latency', [0.02, 0.025, 0.1])
def test_a_range_is_of_the_pose_the_latency_before_and_stamped_then(latency):
    _, readings = moving_out(measurement_latency=latency)
    late, _ = sensing.sensing_offset(latency, 0.01)
    assert all(r.measured is None for r in readings[:late])  # nothing measured that early
    for k, reading in enumerate(readings[late:], start=late):
        t = k * 0.01
        assert reading.stamp == pytest.approx(t - latency)
        assert reading.range == pytest.approx(1.0 + 0.5 * t)  # the true range now
        assert reading.measured == pytest.approx(1.0 + 0.5 * (t - latency), abs=1e-12)


@pytest.mark.parametrize('delay', [0.0, 0.004, 0.05, 0.063])
def test_a_command_takes_effect_the_delay_after_it_was_sent(delay):
    world, readings = moving_out(actuation_delay=delay)
    t = 59 * 0.01
    assert readings[-1].range == pytest.approx(1.0 + 0.5 * (t - delay), abs=1e-12)


def test_of_commands_out_of_order_the_robot_applies_the_last_to_arrive():
    """A command spiked past the next one arrives after it: its older value wins."""
    s = Scenario(initial_x=1.0, initial_y=0.0, initial_yaw=0.0, actuation_delay=0.01,
                 delay_spike_probability=1.0, delay_spike_size=0.025)
    world = World.single(s)
    world.sense()
    world.command(0, 0.5, 0.0)  # step 0: every command is spiked: arrives at 0.035 s
    world.advance()
    robot = world.robots[0]
    robot._step_arrival = robot._arrival  # step 1: this one not spiked: arrives at 0.02 s
    world.command(0, 0.2, 0.0)
    for _ in range(4):
        world.advance()
    # 0.2 m/s over [0.02, 0.035) s, then the older 0.5 m/s, last to arrive, from 0.035 s
    assert robot.pose[0] == pytest.approx(1.0 + 0.2 * 0.015 + 0.5 * 0.015, abs=1e-12)
    assert (robot.v_held, robot.w_held) == (0.5, 0.0)


def test_a_profile_sets_the_whole_model_and_fields_override_it():
    s = Scenario().with_profile('mocap_wifi')
    assert {f: getattr(s, f) for f in sensing.MODEL_FIELDS} == sensing.PROFILES['mocap_wifi']
    assert (s.noise_std, s.measurement_latency, s.actuation_delay, s.dropout) == \
        (0.01, 0.02, 0.05, 0.05)
    assert Scenario().with_profile('ideal') == Scenario()


def test_a_later_layer_naming_a_profile_starts_the_model_afresh(tmp_path):
    """The file's noise_std 1 mm gives way to the profile --set names; a flag then wins."""
    path = CONFIG / 'khepera_iv.yaml'
    file_only = config.load(path)[1]
    assert file_only.noise_std == 0.001 and file_only.sensor_profile == 'ideal'
    wifi = config.load_run(path, [{'sensor_profile': 'mocap_wifi'}, {}]).scenario
    assert (wifi.noise_std, wifi.actuation_delay) == (0.01, 0.05)
    custom = config.load_run(path, [{'sensor_profile': 'mocap_wifi'},
                                    {'actuation_delay': 0.1}]).scenario
    assert (custom.noise_std, custom.actuation_delay) == (0.01, 0.1)
    text = path.read_text().replace('    noise_std: 0.001\n',
                                    '    sensor_profile: uwb\n    noise_std: 0.1\n')
    own = tmp_path / 'uwb_file.yaml'
    own.write_text(text)
    s = config.load(own)[1]  # the section's own fields beside it win (its 100 Hz too)
    assert (s.sensor_profile, s.range_rate_hz, s.noise_std, s.outlier_probability) == \
        ('uwb', 100.0, 0.1, 0.05)


def test_an_exact_number_of_periods_has_no_sliver():
    assert sensing.arrival(0.05, 0.01) == (5, 0.0)
    periods, offset = sensing.arrival(0.063, 0.01)
    assert periods == 6 and offset == pytest.approx(0.003)
    assert sensing.sensing_offset(0.0, 0.01) == (1, 0.01)  # the step itself
    late, offset = sensing.sensing_offset(0.025, 0.01)
    assert late == 3 and offset == pytest.approx(0.005)


def test_the_advance_of_one_period_switches_the_command_at_each_arrival():
    pose = plant.pose(0.0, 0.0, 0.0)
    events = [(0.002, True, 2.0, 0.0), (0.006, False, 9.0, 0.0), (0.008, True, 0.5, 0.0)]
    end, in_force, seen = plant.advance(pose, (1.0, 0.0), events, 0.01, record=0.004)
    assert end[0] == pytest.approx(1.0 * 0.002 + 2.0 * 0.006 + 0.5 * 0.002)
    assert in_force == (0.5, 0.0)
    assert seen[0][0] == pytest.approx(0.002 + 2.0 * 0.002) and seen[1] == (2.0, 0.0)


def _row(path, duration, margin, changes=(), sensor=(), ranges=6, headings=24):
    """One preflight row of a params file with --set changes and a sensor-model layer."""
    from circumnav_ros.sim import preflight
    run = config.load_run(CONFIG / path, [dict(changes), dict(sensor)])
    scenario = run.scenario.with_changes(duration=duration)
    return preflight.summarize(preflight.run(run.params, ('config',), ranges, headings,
                                             scenario, workers=1, margin=margin)[0])


ENVELOPE = {'range_noise_std': 0.01, 'max_delay': 0.13}


def test_under_mocap_wifi_the_envelope_keeps_every_start_inside_and_none_without_it_is():
    """docs/sensing.md: khepera_iv.yaml under mocap_wifi, E 100 % safe, without E not."""
    wifi = {'sensor_profile': 'mocap_wifi'}
    assert _row('khepera_iv.yaml', 60.0, 0.05, ENVELOPE, wifi)['safe_fraction'] == 1.0
    assert _row('khepera_iv.yaml', 60.0, 0.05, (), wifi)['safe_fraction'] < 1.0


def test_the_delay_floor_settles_a_delayed_exact_range_and_without_it_none_does():
    """A 50 ms link (+ spikes) with exact ranges: max_delay settles every start."""
    link = {'sensor_profile': 'mocap_wifi', 'noise_std': 0.0, 'dropout': 0.0}
    held = _row('khepera_iv.yaml', 120.0, 0.05, {'max_delay': 0.13}, link)
    assert held['safe_fraction'] == 1.0 and held['settled_fraction'] == 1.0
    assert _row('khepera_iv.yaml', 120.0, 0.05, (), link)['settled_fraction'] < 0.5


def test_the_uwb_config_keeps_every_start_10_cm_in_inside():
    """config/uwb.yaml under its own uwb profile (bias calibrated): 100 % safe from 10 cm."""
    row = _row('uwb.yaml', 60.0, 0.10)
    assert row['safe_fraction'] == 1.0
    assert _row('uwb.yaml', 60.0, 0.10, {'range_offset': 0.0})['safe_fraction'] < 1.0


def test_the_noise_cap_settles_mocap_wifi_from_5_cm_and_without_it_fewer_do(monkeypatch):
    """docs/design.md, section 7: lambda's noise cap frees the starts a barrier held."""
    from circumnav_ros.core import law
    wifi = {'sensor_profile': 'mocap_wifi'}
    capped = _row('khepera_iv.yaml', 120.0, 0.05, ENVELOPE, wifi)
    monkeypatch.setattr(law, 'NOISE_BOOST', 0.0)  # no cap: section 4's boost as it was
    plain = _row('khepera_iv.yaml', 120.0, 0.05, ENVELOPE, wifi)
    assert capped['safe_fraction'] == plain['safe_fraction'] == 1.0
    assert capped['settled_fraction'] >= 0.97
    assert capped['settled_fraction'] - plain['settled_fraction'] >= 0.05


def test_the_uwb_config_holds_its_goal_from_10_cm_and_without_the_probe_it_does_not(
        monkeypatch):
    """docs/sensing.md: uwb.yaml at bag 02's 6.2 cm, 100 % safe, >= 95 % near (core.probe)."""
    from circumnav_ros.core import probe
    row = _row('uwb.yaml', 120.0, 0.10, ranges=12, headings=48)
    assert row['safe_fraction'] == 1.0 and row['near_fraction'] >= 0.95
    monkeypatch.setattr(probe, 'SETTLE', math.inf)  # never probes: the law at its barrier
    plain = _row('uwb.yaml', 120.0, 0.10, ranges=12, headings=48)
    assert plain['near_fraction'] < 0.9


def test_the_uwb_config_holds_its_goal_at_10_cm_sigma_too():
    """docs/sensing.md: uwb.yaml at 10 cm sigma from 10 cm: 100 % safe, >= 95 % near."""
    row = _row('uwb.yaml', 120.0, 0.10, {'range_noise_std': 0.1}, {'noise_std': 0.1},
               ranges=12, headings=48)
    assert row['safe_fraction'] == 1.0 and row['near_fraction'] >= 0.95


def test_the_probe_settles_mocap_wifi_from_5_cm_and_without_it_fewer_do(monkeypatch):
    """docs/sensing.md: khepera_iv.yaml, mocap_wifi and E from 5 cm, >= 99 % settled."""
    from circumnav_ros.core import probe
    wifi = {'sensor_profile': 'mocap_wifi'}
    row = _row('khepera_iv.yaml', 120.0, 0.05, ENVELOPE, wifi)
    monkeypatch.setattr(probe, 'SETTLE', math.inf)
    plain = _row('khepera_iv.yaml', 120.0, 0.05, ENVELOPE, wifi)
    assert row['safe_fraction'] == plain['safe_fraction'] == 1.0
    assert row['settled_fraction'] >= 0.99 > plain['settled_fraction']


def test_a_model_gives_the_envelope_docs_design_section_7_states():
    """mocap_wifi: 0.01 m, 0.02 + 0.05 + 0.06 s; uwb: its bias as range_offset; ideal: exact."""
    wifi = Scenario().with_changes(**sensing.PROFILES['mocap_wifi'])
    assert sensing.envelope(wifi) == pytest.approx(
        {'range_noise_std': 0.01, 'max_delay': 0.13, 'range_offset': 0.0})
    uwb = Scenario().with_changes(**sensing.PROFILES['uwb'])
    assert sensing.envelope(uwb) == pytest.approx(
        {'range_noise_std': 0.062, 'max_delay': 0.05, 'range_offset': 0.253})
    ideal = Scenario().with_changes(**sensing.PROFILES['ideal'])
    assert sensing.exact(ideal) and sensing.exact(ideal.with_changes(noise_std=0.001))
    assert not sensing.exact(wifi) and not sensing.exact(ideal.with_changes(noise_std=0.005))
    assert not sensing.exact(ideal.with_changes(range_bias=0.1))
    assert not sensing.exact(ideal.with_changes(outlier_probability=0.01))


@pytest.mark.parametrize('noise, kind', [(0.0, 'converged'), (0.002, 'converged'),
                                         (0.01, 'settled'), (0.062, 'near')])
def test_a_run_is_judged_by_what_its_noise_allows(noise, kind):
    from circumnav_ros.sim.closed_loop import goal, judge
    assert goal(noise) == kind
    run = {'converged': False, 'radial_error_max': 0.015, 'radial_error_p95': 0.05}
    assert judge(run, noise)[0] == (kind != 'converged')
    assert not judge({**run, 'radial_error_max': 0.03, 'radial_error_p95': 0.12}, noise)[0]
    assert not judge({**run, 'radial_error_p95': math.nan, 'radial_error_max': math.nan},
                     noise)[0]
