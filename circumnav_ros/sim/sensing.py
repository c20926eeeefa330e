"""
The range sensor and the command link: one model, in the closed-loop step of every simulator.

**The sensor** gives one range per sample period (``range_rate_hz``): the true range of the
pose ``measurement_latency`` s before it is delivered (and stamped when it was taken), plus a
constant ``range_bias``, plus Gaussian noise of standard deviation ``noise_std`` whose
lag-1 autocorrelation from one range to the next is ``noise_correlation`` (an AR(1)
process: n_k = rho n_(k-1) + sqrt(1 - rho^2) sigma z_k), plus, with probability
``outlier_probability``, a non-line-of-sight outlier (always longer: an exponential extra
range of mean ``outlier_scale``). A range is lost with probability ``dropout``, in bursts
of ``dropout_burst`` ranges on average (a two-state Markov chain; 1: independent losses).

**The link** delays each command: it takes effect ``latency + actuation_delay`` s after it
was sent, and ``delay_spike_size`` s later still with probability
``delay_spike_probability`` (a WiFi spike). Commands may then arrive out of order; the
robot applies the last to arrive, as a driver of plain Twists does.

**Profiles** (``sensor_profile``) name a whole model; a field given beside a profile
overrides it (``PROFILES``):

- ``ideal``: exact ranges at 100 Hz, commands at once (the figures of earlier releases);
- ``mocap_wifi``: motion capture over WiFi: 1 cm noise, 20 ms measurement latency, 50 ms
  actuation delay with 5 % spikes of +60 ms, 5 % lost, 100 Hz;
- ``uwb``: DW1000-class UWB ranging, fitted from real bags (``circumnav fit-sensor``,
  docs/sensing.md): the fitted bias, noise and correlation, 5 % NLOS outliers, 10 Hz,
  50 ms actuation delay, 5 % lost.

Every function takes floats or numpy arrays (``xp``): ``sim.robot`` draws for one robot,
``sim.batch`` for many runs at once, from the same streams (``sim.streams``).
"""
from __future__ import annotations

import math
from typing import Any

from circumnav_ros.core.xp import SCALAR

PROFILE_NAMES = ('ideal', 'mocap_wifi', 'uwb')
# the fields of the sensor-and-link model (``Scenario``), each set by every profile
PROFILES: dict[str, dict[str, Any]] = {
    'ideal': dict(range_rate_hz=100.0, noise_std=0.0, noise_correlation=0.0, range_bias=0.0,
                  outlier_probability=0.0, outlier_scale=0.3, dropout=0.0, dropout_burst=1.0,
                  measurement_latency=0.0, latency=0.0, actuation_delay=0.0,
                  delay_spike_probability=0.0, delay_spike_size=0.06),
    'mocap_wifi': dict(range_rate_hz=100.0, noise_std=0.01, noise_correlation=0.0,
                       range_bias=0.0, outlier_probability=0.0, outlier_scale=0.3,
                       dropout=0.05, dropout_burst=1.0, measurement_latency=0.02, latency=0.0,
                       actuation_delay=0.05, delay_spike_probability=0.05,
                       delay_spike_size=0.06),
    # bag 02 (77 Hz): bias +0.253 m, sigma 0.062 m, lag-1 0.66 (a time constant of 0.031 s:
    # 0.04 from one range to the next at 10 Hz); outliers 5 % (the DW1000 literature)
    'uwb': dict(range_rate_hz=10.0, noise_std=0.062, noise_correlation=0.04, range_bias=0.253,
                outlier_probability=0.05, outlier_scale=0.3, dropout=0.05, dropout_burst=1.0,
                measurement_latency=0.0, latency=0.0, actuation_delay=0.05,
                delay_spike_probability=0.0, delay_spike_size=0.06),
}
MODEL_FIELDS = tuple(PROFILES['ideal'])
DEFAULT_PROFILE = 'ideal'
_EXACT = 1e-9  # a delay within this fraction of a whole number of periods is that number
# m: range noise a design needs no envelope for (the default design's 1-2 mm); beyond it a
# run is held to what the noise allows (``closed_loop.goal``)
EXACT_NOISE = 0.002


def innovation_gain(correlation: float) -> float:
    """Return sqrt(1 - rho^2): the AR(1) noise's innovation gain for a stationary sigma."""
    return math.sqrt(1.0 - correlation * correlation)


def noise_step(previous: Any, draw: Any, correlation: float, gain: float) -> Any:
    """
    Return the next noise value: rho n_(k-1) + gain sigma z_k (``draw`` = sigma z_k).

    With rho = 0 it is ``draw`` itself, to the bit (the white noise of ``ideal``).
    """
    return correlation * previous + gain * draw


def burst_chances(dropout: float, burst: float) -> tuple[float, float]:
    """
    Return (stay, enter): a loss continues with ``stay``, starts with ``enter``.

    A two-state Markov chain whose losses have the stationary probability ``dropout`` and
    the mean length ``burst`` (samples): stay = 1 - 1/burst, enter = dropout / ((1 -
    dropout) burst). ``burst`` 1 is independent losses (stay 0, enter = dropout / (1 -
    dropout); ``lost`` then uses ``dropout`` directly).
    """
    return 1.0 - 1.0 / burst, dropout / ((1.0 - dropout) * burst)


def lost(previous: Any, draw: Any, dropout: float, burst: float, stay: float,
         enter: float, xp: Any = SCALAR) -> Any:
    """
    Return whether a range is lost, from the uniform ``draw`` and whether the last was.

    Independent losses (``burst`` 1): ``draw < dropout``, as ever; in bursts: ``draw <
    stay`` after a loss, ``draw < enter`` after a range (``burst_chances``).
    """
    return lost_after(previous, *loss_chances(draw, dropout, burst, stay, enter), xp)


def loss_chances(draw: Any, dropout: float, burst: float, stay: float, enter: float
                 ) -> tuple[Any, Any]:
    """
    Return (after a loss, after a range): whether ``draw`` makes the range lost in each case.

    Independent losses (``burst`` 1) are the same either way: ``draw < dropout``.
    """
    if burst == 1.0:
        alone = draw < dropout
        return alone, alone
    return draw < stay, draw < enter


def lost_after(previous: Any, after_loss: Any, after_range: Any, xp: Any = SCALAR) -> Any:
    """Return whether a range is lost: ``after_loss`` if the last was, else ``after_range``."""
    return xp.where(previous, after_loss, after_range)


def is_outlier(draw: Any, probability: float) -> Any:
    """Return whether a range is an NLOS outlier: its uniform ``draw`` < the probability."""
    return draw < probability


def outlier_range(size: Any, scale: float) -> Any:
    """Return an NLOS outlier's extra range (m): ``scale`` times its exponential ``size``."""
    return scale * size


def outlier(draw: Any, size: Any, probability: float, scale: float, xp: Any = SCALAR) -> Any:
    """Return the extra range of an NLOS outlier: ``outlier_range`` when one, else 0."""
    # size >= 0: the same as a where, cheaper
    return is_outlier(draw, probability) * outlier_range(size, scale)


def errors(noise: float, was_lost: bool, draw: float, u: float, outlier_draw: float | None,
           size: float | None, model: Any, gain: float, stay: float, enter: float
           ) -> tuple[float, bool, float]:
    """
    Return one range's errors from its draws: (AR(1) noise, lost, an outlier's extra range).

    ``noise``, ``was_lost``: the last range's; ``draw``: sigma z, ``u``: the loss's
    uniform, ``outlier_draw``, ``size``: the outlier's (None: a model without outliers);
    ``model``: the sensor model's fields (a ``Scenario``); ``gain``, ``stay``, ``enter``:
    ``innovation_gain`` and ``burst_chances`` of it. A scalar sensor's step: the robot's
    target range and each link of a fleet's radio.
    """
    noise = noise_step(noise, draw, model.noise_correlation, gain)
    now_lost = lost(was_lost, u, model.dropout, model.dropout_burst, stay, enter)
    extra = 0.0 if outlier_draw is None else \
        outlier(outlier_draw, size, model.outlier_probability, model.outlier_scale)
    return noise, now_lost, extra


def measured(true: float, model: Any, noise: float, extra: float) -> float:
    """Return the range a sensor gives for the ``true`` one: bias, noise, outlier added."""
    return true + model.range_bias + noise + extra


def delay(draw: Any, base: float, probability: float, spike: float, xp: Any = SCALAR) -> Any:
    """Return the delay of a command (s): ``base``, plus ``spike`` when draw < probability."""
    return base + xp.where(draw < probability, spike, 0.0)


def arrival(delay_s: float, period: float) -> tuple[int, float]:
    """
    Return (periods, offset) of a delay: that many steps later, ``offset`` s into the period.

    0 <= offset < period. A delay within ``_EXACT`` of a whole number of periods is that
    number (no sliver of a period from rounding): 0.05 s at 100 Hz is 5 periods, offset 0.
    """
    ratio = delay_s / period
    whole = round(ratio)
    if abs(ratio - whole) < _EXACT:
        return whole, 0.0
    periods = math.floor(ratio)
    return periods, min(max(delay_s - periods * period, 0.0), period)


def sensing_offset(latency_s: float, period: float) -> tuple[int, float]:
    """
    Return (periods, offset) of a measurement ``latency_s`` before its delivery.

    A range delivered at step k is of the pose at t_k - latency: ``offset`` s into the
    period that started ``periods`` steps before step k (0 < offset <= period; for
    latency 0: the end of the period before, which is the step itself).
    """
    periods, offset = arrival(latency_s, period)
    return periods + 1, period - offset


def envelope(model: Any) -> dict[str, float]:
    """
    Return the controller's envelope for a sensor-and-link model (a ``Scenario``).

    ``range_noise_std`` its noise, ``max_delay`` the measurement latency plus the link's
    delay plus a spike (when spikes happen), ``range_offset`` its bias: the rule of
    docs/design.md, section 7 (``mocap_wifi``: 0.01 m, 0.02 + 0.05 + 0.06 = 0.13 s, 0 m).
    """
    spike = model.delay_spike_size if model.delay_spike_probability > 0.0 else 0.0
    return {'range_noise_std': float(model.noise_std),
            'max_delay': float(model.measurement_latency + model.latency
                               + model.actuation_delay + spike),
            'range_offset': float(model.range_bias)}


def exact(model: Any) -> bool:
    """Return True for a model a design needs no envelope for: mm ranges, commands at once."""
    return (model.noise_std <= EXACT_NOISE and model.range_bias == 0.0
            and model.outlier_probability == 0.0 and envelope(model)['max_delay'] == 0.0)
