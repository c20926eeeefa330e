"""Controller node under bad and missing input: watchdog, barrier stop, hostile-input fuzz."""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticStatus
from node_support import connect
import numpy as np
import pytest


def test_watchdog_stops_and_z_restarts_on_resume(ros):
    ctrl, peer = connect(ros, range_timeout=0.2)
    peer.send(0.9)  # zero stamp: receive time is used
    assert ros.spin_until(lambda: len(peer.twists) == 1)
    assert peer.twists[0][0] > 0.0
    # no more range: the watchdog publishes zero twists and reports ERROR
    assert ros.spin_until(lambda: ctrl.supervisor.timeouts == 1 and len(peer.twists) > 1
                          and peer.twists[-1] == (0.0, 0.0))
    assert ros.spin_until(lambda: any(lv == DiagnosticStatus.ERROR and 'no usable range' in m
                                      for lv, m in peer.levels))
    assert not ctrl.core.started
    peer.send(0.8)
    assert ros.spin_until(lambda: ctrl.supervisor.accepted == 2)
    assert ctrl.core.z == ctrl.core.initial_z(ctrl.supervisor.last.range)
    assert ros.spin_until(lambda: peer.twists and peer.twists[-1][0] > 0.0)


def test_range_at_a_barrier_stops_until_inside(ros):
    ctrl, peer = connect(ros)
    # one at a time: ranges that wait together give one command, from the newest
    for k, r in enumerate([0.9, 0.5], start=1):  # 0.5: at r_i
        peer.send(r, sec=k)
        assert ros.spin_until(lambda: len(peer.twists) == k)
    assert peer.twists[1] == (0.0, 0.0) and ctrl.supervisor.last.stopped
    assert ros.spin_until(lambda: any(lv == DiagnosticStatus.ERROR and 'barrier' in m
                                      for lv, m in peer.levels))
    for k, r in [(3, 1.5), (4, 0.9)]:  # beyond r_o: still stopped; inside: moving, new z
        peer.send(r, sec=k)
        assert ros.spin_until(lambda: len(peer.twists) == k)
    assert peer.twists[2] == (0.0, 0.0)
    assert peer.twists[3][0] > 0.0 and not ctrl.supervisor.last.stopped
    assert ctrl.core.z == ctrl.core.initial_z(ctrl.supervisor.last.range)


def hostile(rng: np.random.Generator, k: int) -> tuple[float, int, int, float, float]:
    """Return (range, sec, nanosec, min_range, max_range) of a hostile message."""
    choice = rng.integers(8)
    r = [math.nan, math.inf, -math.inf, -rng.random() * 10.0, 3.0e38, 0.0,
         rng.uniform(0.3, 1.6), rng.normal(0.9, 1.0)][choice]
    stamp = [0, k, k // 2, max(k - 1, 0)][rng.integers(4)]
    low, high = [(0.0, 0.0), (0.0, 0.0), (0.6, 1.2), (float(rng.normal()), math.inf),
                 (math.nan, math.nan)][rng.integers(5)]
    return float(r), stamp, int(rng.integers(0, 10 ** 9)), low, high


def test_fuzz_ten_thousand_hostile_ranges(ros):
    ctrl, peer = connect(ros)
    sup = ctrl.supervisor
    rng = np.random.default_rng(7)
    for k in range(10_000):
        r, sec, nanosec, low, high = hostile(rng, k)
        peer.send(r, sec, nanosec, min_range=low, max_range=high)
        # one at a time (the controller keeps only the newest range); best effort may lose one
        ros.spin_until(lambda: sup.accepted + sum(sup.rejected.values()) >= k + 1, 2.0)
    handled = sup.accepted + sum(sup.rejected.values())
    assert 0.99 * 10_000 <= handled <= 10_000
    assert sup.accepted > 500 and sum(sup.rejected.values()) > 5000
    assert {'nan', 'no_return', 'too_close', 'negative', 'out_of_limits', 'stale_stamp'} \
        <= {k for k, v in sup.rejected.items() if v}
    # still alive: a valid range with a newer stamp than any before gets a finite command
    peer.send(0.9, sec=2 ** 31 - 1)
    assert ros.spin_until(lambda: sup.last is not None and sup.last.stamp >= 2 ** 31 - 1)
    assert ros.spin_until(lambda: len(peer.twists) >= sup.accepted)  # one command each
    assert all(math.isfinite(v) and math.isfinite(w) for v, w in peer.twists)


def test_a_burst_of_ranges_is_answered_from_the_newest(ros):
    """Depth 1: ranges a newer one replaced are skipped; the newest is never left waiting."""
    ctrl, peer = connect(ros)
    for k in range(1, 51):
        peer.send(0.9 + 0.001 * k, sec=k)
    assert ros.spin_until(lambda: ctrl.supervisor.last is not None
                          and ctrl.supervisor.last.stamp == 50.0)
    assert 1 <= ctrl.supervisor.accepted <= 50
    assert ros.spin_until(lambda: len(peer.twists) == ctrl.supervisor.accepted)
    assert ctrl.supervisor.last.range == pytest.approx(0.95, abs=1e-6)
    assert peer.twists[-1] == pytest.approx((ctrl.supervisor.last.linear,
                                             ctrl.supervisor.last.angular))


def test_silent_ranges_give_zero_twists_over_and_over_for_a_driver_without_watchdog(ros):
    """docs/real_robot.md: a lost zero (depth 1, no framing) is followed by another."""
    ctrl, peer = connect(ros, range_timeout=0.2)
    peer.send(0.9)
    assert ros.spin_until(lambda: len(peer.twists) == 1 and peer.twists[0][0] > 0.0)
    # every watchdog tick of the silence sends one more zero (one timeout counted)
    assert ros.spin_until(lambda: len(peer.twists) >= 7)
    assert set(peer.twists[1:]) == {(0.0, 0.0)} and ctrl.supervisor.timeouts == 1
