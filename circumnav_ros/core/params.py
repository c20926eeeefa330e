"""
Controller parameters: the one definition of names, defaults, units, ranges and rules.

Every other place (ROS parameter declarations, the YAML files in ``config/``, the offline
tools) reads this module; a test keeps them equal.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import math
from typing import Any, Mapping

DESIGN_FUNCTIONS = ('linear', 'power', 'tanh', 'arctan', 'algebraic')
LAWS = ('range_only', 'range_rate')
SATURATIONS = ('scale', 'clip', 'none')
Z_CLOCKS = ('adaptive', 'arc_length', 'time')
Z_INITS = ('steady', 'value')


def _spec(default: Any, description: str, unit: str = '', low: float | None = None,
          high: float | None = None, choices: tuple[str, ...] = ()) -> Any:
    meta = {'description': description, 'unit': unit, 'low': low, 'high': high,
            'choices': choices}
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class ControllerParams:
    """The controller's parameters (SI units, radians); see ``describe()`` for each one."""

    linear_speed: float = _spec(0.5, 'forward speed v of the law (non-zero)', 'm/s', -5.0, 5.0)
    desired_radius: float = _spec(0.75, 'circumnavigation radius d', 'm', 0.0, 100.0)
    safe_radius: float = _spec(0.5, 'inner barrier r_i (safe distance), 0 < r_i < d', 'm',
                               0.0, 100.0)
    sensing_radius: float = _spec(1.4, 'outer barrier r_o (sensing radius), r_o > d', 'm',
                                  0.0, 100.0)
    k1: float = _spec(3.0, 'gain k1 on Omega(beta) (eq. control_2a) or Omega(r rdot)', '1/m^2',
                      0.0, 1.0e4)
    k2: float = _spec(1.0, 'gain k2 on the barrier term (eq. control_2a)', '1/m', 0.0, 1.0e4)
    kappa: float = _spec(4.0, 'gain kappa of the auxiliary state z (eq. control_2b)', '1/s',
                         0.0, 1.0e4)
    design_function: str = _spec('linear', 'design function Omega', '', choices=DESIGN_FUNCTIONS)
    design_power: int = _spec(3, 'odd exponent n of Omega(s) = s^n (design_function power)', '',
                              1, 99)
    initial_z: float = _spec(0.0, 'z(0) when z_init is value', 'm^2', -1.0e6, 1.0e6)
    z_init: str = _spec('steady', 'steady: z(0) = y(0)/kappa so beta(0) = 0; value: initial_z',
                        '', choices=Z_INITS)
    z_clock: str = _spec('adaptive', 'clock of z: time (the paper), arc_length (z advances '
                         'with the saturation factor: a time-rescaled law) or adaptive '
                         '(arc_length, and at least |omega|/kappa so z follows fast turns)',
                         '', choices=Z_CLOCKS)
    barrier_margin: float = _spec(0.005, 'barriers moved inwards by this much in the law', 'm',
                                  0.0, 10.0)
    law: str = _spec('range_only', 'range_only (eq. control_2) or range_rate (eq. control_1)',
                     '', choices=LAWS)
    wheel_base: float = _spec(0.1054, 'distance between the wheels L (Khepera IV)', 'm',
                              0.0, 10.0)
    max_wheel_speed: float = _spec(0.814, 'wheel speed limit (Khepera IV)', 'm/s', 0.0, 100.0)
    saturation: str = _spec('scale', 'scale: v and omega by one factor; clip: omega only; none',
                            '', choices=SATURATIONS)
    max_turn_rate: float = _spec(2.0, 'scale: also scale v and omega so |omega| <= this '
                                 '(0: wheel limit only)', 'rad/s', 0.0, 1.0e4)
    step_guard: float = _spec(0.3, 'scale: also slow down so that one sample period moves the '
                              'robot at most this fraction of its gap to the law\'s nearest '
                              'barrier (0: off)', '', 0.0, 1.0)
    range_timeout: float = _spec(0.5, 'stop when no range arrives for this long', 's',
                                 0.0, 60.0)
    damping_boost: float = _spec(120.0, 'range_only: B of the gain lambda = 1 + B (kappa k2 '
                                 '/ k1) e^2 / (delta^2 - e^2) on Omega\'s argument, which '
                                 'raises damping near the barriers (0: the paper\'s law)', '',
                                 0.0, 1.0e6)
    damping_boost_limit: float = _spec(3000.0, 'upper limit of lambda (>= 1)', '', 1.0, 1.0e9)
    damping_boost_filter: float = _spec(0.5, 'time constant of the low-passed range that '
                                        'lambda is computed from (0: the raw range)', 's',
                                        0.0, 60.0)

    def __post_init__(self) -> None:
        """Validate the whole set; raise ValueError naming the parameter and the rule."""
        problems = validation_errors(self)
        if problems:
            raise ValueError('; '.join(problems))

    @property
    def delta_a(self) -> float:
        """Inner barrier width d - r_i of the law (eq. barriers), margin included."""
        return self.desired_radius - self.safe_radius - self.barrier_margin

    @property
    def delta_b(self) -> float:
        """Outer barrier width r_o - d of the law (eq. barriers), margin included."""
        return self.sensing_radius - self.desired_radius - self.barrier_margin

    def with_changes(self, **changes: Any) -> 'ControllerParams':
        """Return a validated copy with ``changes`` applied (all or nothing)."""
        unknown = sorted(set(changes) - set(names()))
        if unknown:
            raise ValueError(f'unknown parameter(s): {", ".join(unknown)}')
        return replace(self, **{k: coerce(k, v) for k, v in changes.items()})


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def validation_errors(p: ControllerParams) -> list[str]:
    """List every rule ``p`` breaks, each as 'name: rule (got value)'."""
    errs: list[str] = []

    def bad(name: str, rule: str) -> None:
        errs.append(f'{name}: {rule} (got {getattr(p, name)!r})')

    for f in fields(p):
        value = getattr(p, f.name)
        choices = f.metadata['choices']
        if choices:
            if value not in choices:
                bad(f.name, f'must be one of {", ".join(choices)}')
        elif f.type == 'int' or f.type is int:
            if not isinstance(value, int) or isinstance(value, bool):
                bad(f.name, 'must be an integer')
        elif not _is_number(value) or not math.isfinite(value):
            bad(f.name, 'must be a finite number')
    if errs:
        return errs
    for name in ('k1', 'k2', 'kappa', 'wheel_base', 'max_wheel_speed', 'range_timeout',
                 'safe_radius'):
        if not getattr(p, name) > 0.0:
            bad(name, 'must be > 0')
    if p.linear_speed == 0.0:
        bad('linear_speed', 'must be non-zero')
    if not p.safe_radius < p.desired_radius:
        bad('safe_radius', f'must be < desired_radius ({p.desired_radius})')
    if not p.desired_radius < p.sensing_radius:
        bad('sensing_radius', f'must be > desired_radius ({p.desired_radius})')
    if p.design_power < 1 or p.design_power % 2 == 0:
        bad('design_power', 'must be an odd integer >= 1')
    if not 0.0 <= p.step_guard < 1.0:
        bad('step_guard', 'must be in [0, 1)')
    if p.max_turn_rate < 0.0:
        bad('max_turn_rate', 'must be >= 0')
    if p.damping_boost < 0.0:
        bad('damping_boost', 'must be >= 0')
    if not p.damping_boost_limit >= 1.0:
        bad('damping_boost_limit', 'must be >= 1')
    if p.damping_boost_filter < 0.0:
        bad('damping_boost_filter', 'must be >= 0')
    if p.barrier_margin < 0.0:
        bad('barrier_margin', 'must be >= 0')
    elif not errs and (p.delta_a <= 0.0 or p.delta_b <= 0.0):
        bad('barrier_margin', 'must be smaller than d - r_i and r_o - d')
    if p.saturation == 'clip' and abs(p.linear_speed) >= p.max_wheel_speed:
        bad('linear_speed', f'|v| must be < max_wheel_speed ({p.max_wheel_speed}) '
            'for saturation clip, or the robot cannot turn')
    return errs


def names() -> tuple[str, ...]:
    """Return the parameter names in declaration order."""
    return tuple(f.name for f in fields(ControllerParams))


def describe() -> dict[str, dict[str, Any]]:
    """Return name -> {default, type, description, unit, low, high, choices}."""
    out: dict[str, dict[str, Any]] = {}
    for f in fields(ControllerParams):
        kind = {'float': float, 'int': int, 'str': str}[str(f.type)]
        out[f.name] = dict(f.metadata, default=f.default, type=kind)
    return out


def coerce(name: str, value: Any) -> Any:
    """Convert ``value`` to the type of parameter ``name`` (int -> float where float)."""
    kind = describe()[name]['type']
    if kind is float and _is_number(value):
        return float(value)
    return value


def from_mapping(values: Mapping[str, Any], base: ControllerParams | None = None,
                 strict: bool = True) -> ControllerParams:
    """
    Build validated parameters from a mapping (e.g. a params file's ``ros__parameters``).

    Parameters
    ----------
    values : mapping
        Parameter name -> value; names not in ``names()`` are an error when ``strict``.
    base : ControllerParams, optional
        Values not given are taken from here (defaults when None).
    strict : bool
        Reject unknown names.

    """
    known = {k: v for k, v in values.items() if k in names()}
    if strict and len(known) != len(values):
        unknown = sorted(set(values) - set(known))
        raise ValueError(f'unknown parameter(s): {", ".join(unknown)}')
    return (base or ControllerParams()).with_changes(**known)
