"""
The range input's quality, estimated online: its noise, its age, its rate, its outliers.

The controller sizes its design for a noise (``range_noise_std``) and a delay
(``max_delay``); ``RangeQuality`` tells from the ranges themselves whether the sensor and
the link stay inside that envelope, and says so in words when they do not. Times are
injected (the node clock of each range's arrival, and the range's stamp), so every
estimate is tested without ROS.

- noise: from the second differences of the usable ranges, d2 = r_k - 2 r_(k-1) +
  r_(k-2), whose spread is sqrt(6) sigma for white noise (the robot's own motion adds
  r'' dt^2, far below a millimetre at 10 Hz and above); the median of |d2| over the last
  ``NOISE_SAMPLES`` (robust to outliers) / (0.6745 sqrt(6)). Correlated noise reads lower.
- age: arrival time minus stamp (the measurement latency, as far as both clocks agree),
  its 95th percentile over the last ``WINDOW`` s.
- rate: the ranges that arrived over the last ``WINDOW`` s.
- outliers: the fraction of the last ``OUTLIER_SAMPLES`` ranges that the gate rejected.
"""
from __future__ import annotations

from collections import deque
import math
from typing import Any

WINDOW = 1.0  # s: age and rate over the last this long
NOISE_SAMPLES = 500  # second differences the noise estimate takes the median of
OUTLIER_SAMPLES = 200
_MAD_TO_SIGMA = 1.0 / (0.6744897501960817 * math.sqrt(6.0))
# what the design without an envelope holds (docs/sensing.md): 2 mm of noise, 20 ms of age
NOISE_ALLOWANCE = 0.002
AGE_ALLOWANCE = 0.02
OUTLIER_WARN = 0.1  # a fraction of outliers worth a warning


def percentile_95(values: list[float]) -> float:
    """Return the 95th percentile of ``values`` (nearest rank; NaN when empty)."""
    if not values:
        return math.nan
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, math.ceil(0.95 * len(ordered)) - 1)]


class RangeQuality:
    """Online estimates of a range input, and the warnings when it leaves its envelope."""

    def __init__(self) -> None:
        self._last: tuple[float, float] = (math.nan, math.nan)  # the last two accepted
        self._d2: deque[float] = deque(maxlen=NOISE_SAMPLES)
        self._arrivals: deque[tuple[float, float]] = deque()  # (arrival, age)
        self._gated: deque[bool] = deque(maxlen=OUTLIER_SAMPLES)

    def add(self, stamp: float, r: float, now: float, valid: bool, outlier: bool) -> None:
        """
        Note one range: stamped ``stamp``, arrived at ``now`` (s), its fate.

        ``valid``: a range the noise estimate takes (accepted, or rejected by the outlier
        gate: the median is robust to outliers, and a gate that cut the noise's tails
        would read it low); ``outlier``: the gate rejected it.
        """
        arrivals = self._arrivals
        arrivals.append((now, now - stamp))
        while arrivals and arrivals[0][0] <= now - WINDOW:
            arrivals.popleft()
        self._gated.append(outlier)
        if valid:
            before, last = self._last
            if last == last and before == before:
                self._d2.append(abs(r - 2.0 * last + before))
            self._last = (last, r)

    def noise(self) -> float:
        """Return the estimated range noise sigma (m; NaN before 20 second differences)."""
        if len(self._d2) < 20:
            return math.nan
        ordered = sorted(self._d2)
        return ordered[len(ordered) // 2] * _MAD_TO_SIGMA

    def age(self) -> float:
        """Return the 95th percentile of arrival minus stamp over the last window (s)."""
        return percentile_95([age for _, age in self._arrivals])

    def rate(self, now: float) -> float:
        """Return the ranges per second that arrived over the last window, (now - WINDOW, now]."""
        return sum(1 for t, _ in self._arrivals if t > now - WINDOW) / WINDOW

    def outlier_fraction(self) -> float:
        """Return the fraction of the last ranges the outlier gate rejected (NaN: none yet)."""
        return sum(self._gated) / len(self._gated) if self._gated else math.nan

    def values(self, now: float) -> dict[str, Any]:
        """Return the diagnostic values, in SI units."""
        return {'range_noise_estimate': self.noise(), 'range_age': self.age(),
                'range_rate_hz': self.rate(now), 'outlier_fraction': self.outlier_fraction()}

    def warnings(self, range_noise_std: float, max_delay: float) -> list[str]:
        """
        Return a line for each estimate outside the envelope the parameters declare.

        Noise above 1.5 ``range_noise_std`` (or ``NOISE_ALLOWANCE`` without one); age above
        ``max_delay`` + ``AGE_ALLOWANCE``; outliers above ``OUTLIER_WARN``.
        """
        out = []
        noise = self.noise()
        allowed = max(1.5 * range_noise_std, NOISE_ALLOWANCE)
        if noise > allowed:
            declared = (f'range_noise_std {range_noise_std:.3f} m' if range_noise_std > 0.0
                        else f'what the design holds without range_noise_std '
                             f'({NOISE_ALLOWANCE:.3f} m)')
            out.append(f'range noise about {noise:.3f} m exceeds {declared}')
        age = self.age()
        if age > max_delay + AGE_ALLOWANCE:
            out.append(f'range age about {age:.3f} s exceeds max_delay {max_delay:.3f} s')
        fraction = self.outlier_fraction()
        if len(self._gated) >= 20 and fraction > OUTLIER_WARN:
            out.append(f'outliers: {fraction:.0%} of the last {len(self._gated)} ranges '
                       'rejected')
        return out
