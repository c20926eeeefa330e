"""
Design functions Omega of the paper (preliminaries, properties P1 and P2).

Each is odd, with s Omega(s) > 0 for s != 0 (P1), and an even integral
I(s) = int_0^s Omega that serves as both class-K_inf bounds alpha_1 = alpha_2 of (P2).
``value(s, xp)`` is the one definition of Omega for a float (``xp = core.xp.SCALAR``, the
default) and for a numpy array (``xp = numpy``).
"""
from __future__ import annotations

import math
from typing import Any, Callable, NamedTuple

from circumnav_ros.core.params import DESIGN_FUNCTIONS
from circumnav_ros.core.xp import SCALAR


class DesignFunction(NamedTuple):
    """Omega(s, xp), its integral I(s) = int_0^s Omega and the inverse of I on s >= 0."""

    name: str
    value: Callable[..., Any]
    integral: Callable[[float], float]
    inverse_integral: Callable[[float], float]


def _arctan_integral(s: float) -> float:
    return s * math.atan(s) - 0.5 * math.log1p(s * s)


def _arctan_inverse(c: float) -> float:
    """Solve I(s) = c for s >= 0 by Newton's method (I is convex on s >= 0, I' = atan)."""
    if c <= 0.0:
        return 0.0
    if math.isinf(c):
        return math.inf
    s = max(math.sqrt(2.0 * c), 2.0 * c / math.pi)
    for _ in range(100):
        step = (_arctan_integral(s) - c) / math.atan(s)
        s -= step
        if abs(step) <= 1e-15 * max(1.0, s):
            break
    return s


def _cosh_log(s: float) -> float:
    a = abs(s)
    return a + math.log1p(math.exp(-2.0 * a)) - math.log(2.0)


def _tanh_inverse(c: float) -> float:
    if c <= 0.0:
        return 0.0
    if c > 30.0:
        return c + math.log(2.0) - math.log1p(math.exp(-2.0 * (c + math.log(2.0))))
    return math.acosh(math.exp(c))


def _power(n: int) -> DesignFunction:
    def value(s: Any, xp: Any = SCALAR) -> Any:
        return xp.power(s, n)

    def integral(s: float) -> float:
        try:
            return s ** (n + 1) / (n + 1)
        except OverflowError:
            return math.inf

    return DesignFunction('power', value, integral,
                          lambda c: (max(c, 0.0) * (n + 1)) ** (1.0 / (n + 1)))


def _linear(s: Any, xp: Any = SCALAR) -> Any:
    return s


def _tanh(s: Any, xp: Any = SCALAR) -> Any:
    return xp.tanh(s)


def _arctan(s: Any, xp: Any = SCALAR) -> Any:
    return xp.arctan(s)


def _algebraic(s: Any, xp: Any = SCALAR) -> Any:
    return s / xp.sqrt(1.0 + s * s)


def design_function(name: str, power: int = 3) -> DesignFunction:
    """
    Return the design function Omega called ``name``.

    Parameters
    ----------
    name : str
        One of ``linear`` (s), ``power`` (s^n, n odd), ``tanh``, ``arctan``,
        ``algebraic`` (s / sqrt(1 + s^2)).
    power : int
        The odd exponent n for ``power``.

    Raises
    ------
    ValueError
        For an unknown name or an even or non-positive power.

    """
    if name == 'linear':
        return DesignFunction(name, _linear, lambda s: 0.5 * s * s,
                              lambda c: math.sqrt(2.0 * max(c, 0.0)))
    if name == 'power':
        if not isinstance(power, int) or power < 1 or power % 2 == 0:
            raise ValueError(f'design_power: must be an odd integer >= 1 (got {power!r})')
        return _power(power)
    if name == 'tanh':
        return DesignFunction(name, _tanh, _cosh_log, _tanh_inverse)
    if name == 'arctan':
        return DesignFunction(name, _arctan, _arctan_integral, _arctan_inverse)
    if name == 'algebraic':
        return DesignFunction(name, _algebraic, lambda s: math.sqrt(1.0 + s * s) - 1.0,
                              lambda c: math.sqrt(max(c, 0.0) * (max(c, 0.0) + 2.0)))
    raise ValueError(f'design_function: must be one of {", ".join(DESIGN_FUNCTIONS)} '
                     f'(got {name!r})')
