"""``circumnav fit-sensor`` (bags.sensor_fit): a UWB error model from bags 02 and 03."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from circumnav_ros.bags.errors import BagError
from circumnav_ros.bags.sensor_fit import error_statistics, fit_sensor, profile
from circumnav_ros.cli import main
from circumnav_ros.sim.sensing import PROFILES
from test_bags_real import B02, B03

V = '/vrpn_client_node'
LINK02 = ('/uwb/tof/n_2/n_3/distance', f'{V}/turtlebot01_cap/pose', f'{V}/turtlebot03_cap/pose')
# bag 03's UWB nodes n_3, n_4, n_5, n_7 are the MoCap bodies turtlebot3, 4, 5 and 1: the one
# assignment whose six distances are all 0.24-0.40 m below their ranges
BODY = {'3': 'turtlebot3', '4': 'turtlebot4', '5': 'turtlebot5', '7': 'turtlebot1'}
LINKS03 = [(f'/uwb/tof/n_{a}/n_{b}/distance', f'{V}/{BODY[a]}_cap/pose', f'{V}/{BODY[b]}_cap/pose')
           for a, b in (('3', '4'), ('3', '5'), ('3', '7'), ('4', '5'), ('4', '7'), ('7', '5'))]


def test_bag_02_gives_the_measured_uwb_error():
    """Bag 02 (UWB against MoCap): bias +0.25 m, std 6.2 cm, lag-1 0.66, 0.5 % beyond 3 sigma."""
    fit = fit_sensor(B02, [LINK02])
    (link,) = fit['links']
    assert link['ranges'] == 3357 and link['matched'] >= 3300
    assert link['bias'] == pytest.approx(0.25, abs=0.01)
    assert link['std'] == pytest.approx(0.062, abs=0.003)
    assert link['lag1'] == pytest.approx(0.66, abs=0.03)
    assert 0.002 < link['beyond_3sigma'] < 0.01
    assert link['beyond_3sigma_longer'] >= 0.9  # NLOS ranges are longer
    assert 70 < link['rate_hz'] < 80


def test_the_uwb_profile_is_bag_02_fitted_at_10_hz():
    """The shipped ``uwb`` profile states bag 02's fit at 10 Hz (outliers: the literature's)."""
    fit = fit_sensor(B02, [LINK02], rate_hz=10.0)['profile']
    uwb = PROFILES['uwb']
    for key in ('range_rate_hz', 'range_bias', 'noise_std', 'noise_correlation'):
        assert uwb[key] == pytest.approx(fit[key], abs=0.006), key


def test_bag_03_six_static_links_pool():
    """Bag 03: six static links, each biased +0.2 to +0.45 m with a few cm of noise."""
    fit = fit_sensor(B03, LINKS03)
    assert len(fit['links']) == 6
    for link in fit['links']:
        assert 0.2 < link['bias'] < 0.45, link['range_topic']
        assert 0.01 < link['std'] < 0.045, link['range_topic']
    pooled = fit['pooled']
    assert pooled['matched'] == sum(s['matched'] for s in fit['links'])
    assert min(s['bias'] for s in fit['links']) < pooled['bias'] < max(
        s['bias'] for s in fit['links'])
    assert pooled['bias_spread'] > 0.1


def test_error_statistics_recover_an_ar1_noise():
    """A synthetic AR(1) error of known bias, sigma and correlation is fitted back."""
    rng = np.random.default_rng(3)
    rho, sigma, rate, n = 0.66, 0.06, 75.0, 40_000
    e = np.zeros(n)
    z = rng.standard_normal(n) * sigma * math.sqrt(1 - rho * rho)
    for k in range(1, n):
        e[k] = rho * e[k - 1] + z[k]
    s = error_statistics(np.arange(n) / rate, 0.3 + e)
    assert s['bias'] == pytest.approx(0.3, abs=0.003)
    assert s['std'] == pytest.approx(sigma, rel=0.03)
    assert s['lag1'] == pytest.approx(rho, abs=0.02)
    assert s['time_constant'] == pytest.approx(-1 / (rate * math.log(rho)), rel=0.1)
    assert s['beyond_3sigma'] < 0.006
    # at 10 Hz: the correlation of ranges 7.5 samples apart, rho ** 7.5
    assert profile({**s, 'beyond_3sigma': 0.0}, 10.0)['noise_correlation'] == pytest.approx(
        rho ** 7.5, abs=0.02)


def test_too_few_matched_ranges_are_refused():
    with pytest.raises(BagError, match='too few'):
        error_statistics(np.array([0.0, 1.0]), np.array([0.1, 0.2]))
    with pytest.raises(BagError, match='too few'):  # poses 1 s away from every range
        fit_sensor(B02, [LINK02], window=1e-9)


def test_cli_json_and_one_line_errors(capsys):
    assert main(['fit-sensor', str(B02), '--link', *LINK02, '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {'links', 'pooled', 'profile'}
    assert out['profile']['range_rate_hz'] == 10.0
    assert main(['fit-sensor', str(B02), '--link', '/nope', *LINK02[1:]]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and '/nope' in err
    assert main(['fit-sensor', str(B02), '--link', *LINK02, '--rate', '0']) == 2
    assert '--rate' in capsys.readouterr().err
    assert main(['fit-sensor', str(B02), '--link', *LINK02]) == 0
    text = capsys.readouterr().out
    assert 'bias +0.25' in text and 'profile: range_rate_hz=10' in text


UWB02 = ['--config', 'config/uwb.yaml', '--set', 'desired_radius=2.5', '--set',
         'safe_radius=1.0', '--set', 'sensing_radius=4.0', '--set', 'range_offset=0.253']


@pytest.mark.parametrize('sigma, rejected, far_rejected, far_accepted',
                         [(0.062, 0, 0, 18), (0.02, 114, 8, 10)])
def test_the_outlier_rule_on_bag_02_against_the_mocap_distance(
        capsys, tmp_path, monkeypatch, sigma, rejected, far_rejected, far_accepted):
    """docs/sensing.md: the rule rejects what replay rejects; set against the MoCap distance."""
    from conftest import ROOT
    monkeypatch.chdir(ROOT)
    noise = ['--set', f'range_noise_std={sigma}']
    assert main(['fit-sensor', str(B02), '--link', *LINK02, *UWB02, *noise, '--json']) == 0
    (link,) = json.loads(capsys.readouterr().out)['links']
    rule = link['outlier_rule']
    assert rule['ranges'] == 3357 and rule['beyond_3sigma'] == 18
    assert (rule['rejected_outlier'], rule['rejected_beyond_3sigma'],
            rule['accepted_beyond_3sigma']) == (rejected, far_rejected, far_accepted)
    assert main(['replay', str(B02), '--range-topic', LINK02[0], *UWB02, *noise,
                 '--out', str(tmp_path / 'r.mcap'), '--json']) == 0
    assert json.loads(capsys.readouterr().out)['rejected'].get('outlier', 0) == rejected


def test_set_without_a_config_is_a_usage_error(capsys):
    assert main(['fit-sensor', str(B02), '--link', *LINK02, '--set', 'k1=2']) == 2
    assert '--set needs --config' in capsys.readouterr().err
