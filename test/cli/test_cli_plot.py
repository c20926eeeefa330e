"""``figures.four_panels``: a fixed target as a point, a moving one as a path."""
from __future__ import annotations

import numpy as np
import pytest

from circumnav_ros.core.params import ControllerParams
from circumnav_ros.figures import four_panels

T = np.linspace(0.0, 1.0, 11)
R = np.full(11, 0.8)


@pytest.fixture
def trajectory_axes(monkeypatch):
    """Keep the figures four_panels closes; return a function giving the last one's panel."""
    import matplotlib.pyplot as plt
    kept = []
    monkeypatch.setattr(plt, 'close', kept.append)
    return lambda: kept[-1].axes[0]


def _lines(ax) -> dict:
    return {line.get_label(): np.asarray(line.get_xydata()) for line in ax.get_lines()}


def test_point_target(tmp_path, trajectory_axes):
    xy = ([1.0, 1.1], [0.0, 0.1])
    assert four_panels(tmp_path / 'p.png', T, R, R, ControllerParams(), xy=xy,
                       target=(0.5, -0.25)).read_bytes()[:4] == b'\x89PNG'
    lines = _lines(trajectory_axes())
    assert 'target path' not in lines
    np.testing.assert_allclose(lines['target'], [[0.5, -0.25]])
    np.testing.assert_allclose(lines['d'].mean(axis=0), [0.5, -0.25], atol=0.01)
    np.testing.assert_allclose(np.hypot(*(lines['d'] - [0.5, -0.25]).T), 0.75)


def test_path_target_draws_the_path_and_the_radii_around_its_end(tmp_path, trajectory_axes):
    xs, ys = [0.0, 0.1, 0.3], [1.0, 1.2, 1.5]
    four_panels(tmp_path / 'p.png', T, R, R, ControllerParams(), target=(xs, ys))
    lines = _lines(trajectory_axes())
    np.testing.assert_allclose(lines['target path'], np.column_stack((xs, ys)))
    np.testing.assert_allclose(lines['target start'], [[0.0, 1.0]])
    np.testing.assert_allclose(lines['target end'], [[0.3, 1.5]])
    for label, radius in (('r_i (safe)', 0.5), ('d', 0.75), ('r_o (sensing)', 1.4)):
        np.testing.assert_allclose(np.hypot(*(lines[label] - [0.3, 1.5]).T), radius)


@pytest.mark.parametrize('target', [([0.0, 1.0], [0.0]), ([], []), ([[0.0]], [[1.0]])])
def test_a_bad_target_path_is_a_value_error(tmp_path, target):
    with pytest.raises(ValueError, match='target: a point'):
        four_panels(tmp_path / 'p.png', T, R, R, ControllerParams(), target=target)
    assert not (tmp_path / 'p.png').exists()


@pytest.fixture
def error_axes(monkeypatch):
    """Return a function giving the radial error panel of the last four_panels figure."""
    import matplotlib.pyplot as plt
    kept = []
    monkeypatch.setattr(plt, 'close', kept.append)
    return lambda: kept[-1].axes[1]


@pytest.mark.parametrize('margin', [0.0, 0.02])
def test_the_radial_error_panel_names_each_barrier_for_what_it_is(tmp_path, error_axes, margin):
    """r_i - d and r_o - d are the radii's; -delta_a, delta_b the law's, margin inside."""
    p = ControllerParams(barrier_margin=margin)
    four_panels(tmp_path / 'p.png', T, R, R, p)
    lines = _lines(error_axes())
    assert lines['r_i - d (safe)'][0, 1] == pytest.approx(-0.25)
    assert lines['r_o - d (sensing)'][0, 1] == pytest.approx(0.65)
    law = lines.get('-delta_a, delta_b (law)')
    assert (law is None) == (margin == 0.0)
    if law is not None:
        assert law[0, 1] == pytest.approx(-(0.25 - margin))
