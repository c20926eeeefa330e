"""
Array namespaces: one equation, evaluated on a float or on a numpy array.

The core writes each equation once with operators (which work on floats and arrays alike)
and takes the few other calls from a namespace argument ``xp``: ``numpy`` for arrays,
``SCALAR`` for floats (``math`` under numpy's names), as array-API code does. ``where``
evaluates both branches on either, so a scalar and a vector run take the same arithmetic
and give the same bits.
"""
from __future__ import annotations

import math
from types import ModuleType


def _power(s: float, n: int) -> float:
    """Return s**n for an odd n, +-inf where it overflows (as numpy gives)."""
    try:
        return s ** n
    except OverflowError:
        return math.copysign(math.inf, s)


def _where(condition: bool, a: float, b: float) -> float:
    return a if condition else b


# numpy.minimum / maximum for two floats, NaN from either side as numpy gives; the builtin
# min and max take several times as long for two arguments
def _minimum(a: float, b: float) -> float:
    return a if a < b or a != a else b


def _maximum(a: float, b: float) -> float:
    return a if a > b or a != a else b


def _clip(a: float, low: float, high: float) -> float:
    """numpy.clip for a float: NaN stays NaN."""
    return low if a < low else (high if a > high else a)


# a module object, not a SimpleNamespace: CPython specialises attribute loads on modules
# (about 35 ns a call less, a tenth of the scalar control step)
SCALAR = ModuleType('circumnav_ros.core.xp.SCALAR', 'math under numpy\'s names, for floats')
SCALAR.__dict__.update(
    exp=math.exp, expm1=math.expm1, sqrt=math.sqrt, sin=math.sin, cos=math.cos,
    tanh=math.tanh, arctan=math.atan, arccos=math.acos, arctan2=math.atan2, copysign=math.copysign,
    isfinite=math.isfinite, isinf=math.isinf, isnan=math.isnan, power=_power,
    minimum=_minimum, maximum=_maximum, clip=_clip, all=bool, any=bool, where=_where)
