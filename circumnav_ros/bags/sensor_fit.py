"""
A range sensor's error model fitted from a bag: recorded Range against the MoCap distance.

Each link is a Range topic and the two PoseStamped topics of its ends. Every range is matched
to the pose of each end nearest in log time (within ``window`` s; a range without both is
``unmatched``) and its error is the range minus the planar distance of those poses (the
distance this package's MoCap range gives, ``core.pose_range.planar_range``). Per link, and
pooled over the links (weighted by their matched ranges):

- ``bias``: the mean error (m): what the controller's ``range_offset`` calibrates;
- ``std``: the error's standard deviation about its link's mean (m);
- ``lag1``: the lag-1 autocorrelation of the error, at the link's own rate (``rate_hz``), and
  ``time_constant``: the AR(1) time constant it gives, -1 / (rate ln lag1) (s; 0 when lag1 <= 0);
- ``beyond_3sigma``: the fraction of errors more than 3 std from the link's mean, and
  ``beyond_3sigma_longer`` the fraction of those that are longer (NLOS ranges are).

With a controller's parameters (``fit-sensor --config``), each link also gets
``outlier_rule``: the controller's outlier rule (``core.range_controller``, with its
``range_offset`` and ``range_noise_std``) run over the link's ranges in log-time order, as
``circumnav replay`` runs it, and set against the MoCap distance: how many it rejected, how
many of those were more than 3 std off the MoCap distance (the link's mean removed), and how
many such ranges it accepted.

``profile`` restates the pooled figures as the fields of the sensor-and-link model
(``sim.sensing``) at the rate the robot is to use (``rate_hz``, 10 Hz by default): the noise
correlation from one range to the next at that rate is exp(-1 / (rate time_constant)).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from circumnav_ros.bags.errors import BagError
from circumnav_ros.bags.mocap import match_nearest
from circumnav_ros.bags.reader import Bag, POSE_STAMPED, RANGE
from circumnav_ros.core.params import ControllerParams
from circumnav_ros.core.pose_range import pose_sample
from circumnav_ros.core.range_controller import RangeController, Rejection

Link = tuple[str, str, str]  # (Range topic, one end's PoseStamped topic, the other's)
SIGMAS = 3.0  # an error this many std from its link's mean is counted in beyond_3sigma


def error_statistics(t: np.ndarray, error: np.ndarray) -> dict[str, Any]:
    """
    Return the statistics of one link's range errors (``t`` in s, sorted; ``error`` in m).

    Keys: ``matched``, ``rate_hz``, ``bias``, ``std``, ``lag1``, ``time_constant``,
    ``beyond_3sigma``, ``beyond_3sigma_longer`` (module docstring). Fewer than 3 errors
    raise BagError: no statistic of them means anything.
    """
    n = len(error)
    if n < 3:
        raise BagError(f'{n} matched range(s): too few to fit (3 or more)')
    rate = (n - 1) / float(t[-1] - t[0]) if t[-1] > t[0] else math.inf
    bias = float(error.mean())
    centred = error - bias
    std = float(centred.std())
    lag1 = float(np.dot(centred[1:], centred[:-1]) / np.dot(centred, centred)) if std > 0 \
        else 0.0
    tau = -1.0 / (rate * math.log(lag1)) if 0.0 < lag1 < 1.0 and math.isfinite(rate) else 0.0
    far = np.abs(centred) > SIGMAS * std if std > 0 else np.zeros(n, bool)
    return {'matched': n, 'rate_hz': rate, 'bias': bias, 'std': std, 'lag1': lag1,
            'time_constant': tau, 'beyond_3sigma': float(far.mean()),
            'beyond_3sigma_longer': float((centred[far] > 0).mean()) if far.any() else None}


def pooled(links: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Return the links' statistics pooled, each weighted by its matched ranges."""
    w = np.array([s['matched'] for s in links], float)
    mean = lambda key: float(np.dot(w, [s[key] for s in links]) / w.sum())  # noqa: E731
    bias = mean('bias')
    far = np.array([s['beyond_3sigma'] for s in links]) * w
    longer = sum(f * (s['beyond_3sigma_longer'] or 0.0) for f, s in zip(far, links))
    return {'matched': int(w.sum()), 'bias': bias,
            'bias_spread': float(max(s['bias'] for s in links) -
                                 min(s['bias'] for s in links)),
            'std': math.sqrt(float(np.dot(w, [s['std'] ** 2 for s in links]) / w.sum())),
            'time_constant': mean('time_constant'),
            'beyond_3sigma': float(far.sum() / w.sum()),
            'beyond_3sigma_longer': float(longer / far.sum()) if far.sum() else None}


def profile(fit: dict[str, Any], rate_hz: float) -> dict[str, float]:
    """Return the sensor-model fields (``sim.sensing``) of a pooled fit at ``rate_hz``."""
    tau = fit['time_constant']
    return {'range_rate_hz': rate_hz, 'range_bias': fit['bias'], 'noise_std': fit['std'],
            'noise_correlation': math.exp(-1.0 / (rate_hz * tau)) if tau > 0 else 0.0,
            'outlier_probability': fit['beyond_3sigma']}


def _poses(bag: Bag, topics: Sequence[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Return topic -> (log times s, planar positions (n, 2)) of PoseStamped topics."""
    found: dict[str, tuple[list[float], list[tuple[float, float]]]] = {
        t: ([], []) for t in topics}
    for topic, log_ns, msg in bag.messages(list(found)):
        p = pose_sample(msg)
        if math.isfinite(p.x) and math.isfinite(p.y):
            found[topic][0].append(log_ns * 1e-9)
            found[topic][1].append((p.x, p.y))
    return {t: (np.array(ts), np.array(xy).reshape(-1, 2)) for t, (ts, xy) in found.items()}


def outlier_rule(t: np.ndarray, r: np.ndarray, far: np.ndarray,
                 params: ControllerParams) -> dict[str, int]:
    """
    Run the controller's outlier rule over ranges ``r`` at times ``t``; cross it with ``far``.

    ``far``: the ranges known to be more than 3 std off the MoCap distance (False where
    none was matched). Keys: ``ranges``, ``rejected_outlier``, ``rejected_beyond_3sigma``
    (rejected and far), ``accepted_beyond_3sigma`` (far, and not rejected as an outlier),
    ``beyond_3sigma``.
    """
    ctrl = RangeController(params)
    rejected = np.array([isinstance(out, Rejection) and out.reason == 'outlier'
                         for out in (ctrl.update(float(s), float(x)) for s, x in zip(t, r))],
                        dtype=bool).reshape(-1)
    return {'ranges': int(len(r)), 'rejected_outlier': int(rejected.sum()),
            'rejected_beyond_3sigma': int((rejected & far).sum()),
            'accepted_beyond_3sigma': int((~rejected & far).sum()),
            'beyond_3sigma': int(far.sum())}


def fit_sensor(bag_path: str | Path, links: Sequence[Link], window: float = 0.02,
               rate_hz: float = 10.0, params: ControllerParams | None = None
               ) -> dict[str, Any]:
    """
    Fit the range error model of ``links`` in ``bag_path``; return the summary.

    Keys: ``links`` (per link: its topics, ``ranges``, ``unmatched``, the statistics of
    ``error_statistics`` and, with ``params``, ``outlier_rule``), ``pooled`` (``pooled``)
    and ``profile`` (``profile``).
    """
    if not links:
        raise BagError('give at least one --link RANGE_TOPIC POSE_TOPIC POSE_TOPIC')
    if not (window > 0 and math.isfinite(window)):
        raise BagError(f'--window {window}: must be a positive number of seconds')
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise BagError(f'--rate {rate_hz}: must be a positive rate, Hz')
    with Bag(bag_path) as bag:
        for range_topic, a, b in links:
            bag.pick([RANGE], range_topic, '--link')
            bag.pick([POSE_STAMPED], a, '--link')
            bag.pick([POSE_STAMPED], b, '--link')
        poses = _poses(bag, sorted({p for _, a, b in links for p in (a, b)}))
        ranges: dict[str, tuple[list[float], list[float]]] = {r: ([], []) for r, _, _ in links}
        for topic, log_ns, msg in bag.messages(list(ranges)):
            if math.isfinite(msg.range):
                ranges[topic][0].append(log_ns * 1e-9)
                ranges[topic][1].append(float(msg.range))
    report = []
    for range_topic, a, b in links:
        t, r = (np.array(v) for v in ranges[range_topic])
        ia = match_nearest(poses[a][0], t, window)
        ib = match_nearest(poses[b][0], t, window)
        ok = (ia >= 0) & (ib >= 0)
        distance = np.hypot(*(poses[a][1][ia[ok]] - poses[b][1][ib[ok]]).T) if ok.any() \
            else np.zeros(0)
        try:
            stats = error_statistics(t[ok], r[ok] - distance)
        except BagError as exc:
            raise BagError(f'{bag_path}: {range_topic}: {exc}') from None
        report.append({'range_topic': range_topic, 'poses': [a, b], 'ranges': len(r),
                       'unmatched': int((~ok).sum()), **stats})
        if params is not None:
            far = np.zeros(len(r), dtype=bool)
            error = r[ok] - distance
            far[ok] = np.abs(error - stats['bias']) > SIGMAS * stats['std']
            report[-1]['outlier_rule'] = outlier_rule(t, r, far, params)
    fit = pooled(report)
    return {'links': report, 'pooled': fit, 'profile': profile(fit, rate_hz)}
