"""
Parameters: the one definition of names, defaults, units, ranges and rules.

Every parameter group of the package (the controller's here; the simulated robot's
``Scenario``; the nodes' own options) is a frozen dataclass whose fields are declared with
``parameter``: default, description, unit, range and choices in one place. ``check``
validates a whole set (each field's type and range, then the group's cross-field
``rules``) and ``build`` makes a validated set from a mapping, naming unknown names with a
did-you-mean. The ROS nodes declare their parameters from ``specs`` (descriptors with the
same ranges) and the offline tools read the YAML files through ``build``: one set of rules
holds in both.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import difflib
from functools import cached_property
import math
from typing import Any, Iterable, Mapping, NamedTuple, TypeVar

from circumnav_ros.core.barrier import barriers

DESIGN_FUNCTIONS = ('linear', 'power', 'tanh', 'arctan', 'algebraic')
LAWS = ('range_only', 'range_rate')
SATURATIONS = ('scale', 'clip', 'none')
Z_CLOCKS = ('adaptive', 'arc_length', 'time')
Z_INITS = ('steady', 'value')
SHOWN = 60  # characters of a rejected value repeated in a message

T = TypeVar('T')


class Spec(NamedTuple):
    """
    One parameter: what a node declares and what every set is checked against.

    ``low`` and ``high`` bound the value (inclusive, None: unbounded); with ``min_abs`` a
    value must also have ``abs(value) >= min_abs``, except zero when ``off`` (zero then
    switches the feature off).
    """

    name: str
    default: Any
    type: type
    description: str
    unit: str
    low: float | None
    high: float | None
    choices: tuple[str, ...]
    min_abs: float
    off: bool
    ros: bool


# s: a moving target's extra law margin per m/s of max_target_speed (docs/design.md, section 5)
TARGET_MARGIN_TIME = 0.25
# the speed floor of a moving target, in units of max_target_speed / |v|
SPEED_FLOOR_GAIN = 1.5
# the law's margin per m of range_noise_std, and the damping floor's growth per s of
# max_delay (docs/design.md, section 7)
NOISE_MARGIN = 3.0
# with range_noise_std: lambda at most this share of the barrier turn over the noise it would
# carry into omega (docs/design.md, section 7)
NOISE_BOOST = 1.0
DELAY_DAMPING = 40.0


def parameter(default: Any, description: str, unit: str = '', low: float | None = None,
              high: float | None = None, choices: tuple[str, ...] = (),
              min_abs: float = 0.0, off: bool = False, ros: bool = True) -> Any:
    """Declare one parameter as a dataclass field (``ros=False``: offline tools only)."""
    meta = {'description': description, 'unit': unit, 'low': low, 'high': high,
            'choices': choices, 'min_abs': min_abs, 'off': off, 'ros': ros}
    return field(default=default, metadata=meta)


def specs(cls: type) -> dict[str, Spec]:
    """Return name -> ``Spec`` of a parameter dataclass, in declaration order."""
    out = {}
    for f in fields(cls):
        kind = {'float': float, 'int': int, 'str': str, 'bool': bool,
                'tuple[str, ...]': tuple}[str(f.type)]
        m = f.metadata
        out[f.name] = Spec(f.name, f.default, kind, m['description'], m['unit'], m['low'],
                           m['high'], m['choices'], m['min_abs'], m['off'], m['ros'])
    return out


def shown(value: Any) -> str:
    """Return ``repr(value)``, cut to ``SHOWN`` characters for messages."""
    text = repr(value)
    return text if len(text) <= SHOWN else text[:SHOWN - 3] + '...'


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _span(spec: Spec) -> str:
    unit = f' {spec.unit}' if spec.unit else ''
    if spec.low is not None and spec.high is not None:
        return f'in [{spec.low:g}, {spec.high:g}]{unit}'
    if spec.low is not None:
        return f'>= {spec.low:g}{unit}'
    return f'<= {spec.high:g}{unit}'


def value_error(spec: Spec, value: Any) -> str | None:
    """Return the rule ``value`` breaks as 'name: rule (got value)', or None."""
    rule = None
    if spec.choices:
        if value not in spec.choices:
            rule = f'must be one of {", ".join(spec.choices)}'
    elif spec.type is bool:
        if not isinstance(value, bool):
            rule = 'must be true or false'
    elif spec.type is str:
        if not isinstance(value, str):
            rule = 'must be a string'
    elif spec.type is tuple:  # a string array: names, each non-empty, none twice
        if not (isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)):
            rule = 'must be a list of strings'
        elif not all(value):
            rule = 'must not hold an empty name'
        elif len(set(value)) != len(value):
            rule = 'must not name one twice'
        return None if rule is None else f'{spec.name}: {rule} (got {shown(value)})'
    elif spec.type is int and not (isinstance(value, int) and not isinstance(value, bool)):
        rule = 'must be an integer'
    elif spec.type is float and not (_is_number(value) and math.isfinite(value)):
        rule = 'must be a finite number'
    elif (spec.low is not None and value < spec.low) or \
            (spec.high is not None and value > spec.high):
        rule = f'must be {_span(spec)}'
    elif abs(value) < spec.min_abs and not (spec.off and value == 0):
        rule = (f'must be 0 (off) or at least {spec.min_abs:g}' if spec.off
                else f'must be non-zero, at least {spec.min_abs:g} in magnitude')
    return None if rule is None else f'{spec.name}: {rule} (got {shown(value)})'


class Parameters:
    """
    Mixin of the parameter dataclasses: validation on construction, ``with_changes``.

    A subclass is a frozen dataclass of ``parameter`` fields and may define ``rules()``,
    its cross-field rules as a list of 'name: rule (got value)' messages. Integers given
    for float parameters are stored as floats.
    """

    def __post_init__(self) -> None:
        """Validate the whole set; raise ValueError naming every broken rule."""
        problems = []
        for spec in specs(type(self)).values():
            value = getattr(self, spec.name)
            problem = value_error(spec, value)
            if problem:
                problems.append(problem)
            elif spec.type is float and isinstance(value, int):
                object.__setattr__(self, spec.name, float(value))
            elif spec.type is tuple and isinstance(value, list):
                object.__setattr__(self, spec.name, tuple(value))
        if not problems:
            problems = self.rules()
        if problems:
            raise ValueError('; '.join(problems))

    def rules(self) -> list[str]:
        """Return the cross-field rules this set breaks (none by default)."""
        return []

    def with_changes(self: T, **changes: Any) -> T:
        """Return a validated copy with ``changes`` applied (all or nothing)."""
        check_names(type(self), changes)
        return replace(self, **changes)  # type: ignore[type-var]


_LOOKALIKE = str.maketrans('lIiOo', '11100')  # kl -> k1: typed from a listing or a paper


def suggestion(name: str, known: Iterable[str]) -> str:
    """Return ' (did you mean X?)' for the closest of ``known`` (look-alikes first), or ''."""
    candidates = list(known)
    plain = {c.translate(_LOOKALIKE): c for c in candidates}
    close = difflib.get_close_matches(name.translate(_LOOKALIKE), list(plain), n=1,
                                      cutoff=0.5)
    return f' (did you mean {plain[close[0]]}?)' if close else ''


def check_names(cls: type, names: Iterable[str], extra: Iterable[str] = ()) -> None:
    """Raise ValueError for names that are neither parameters of ``cls`` nor ``extra``."""
    known = [*specs(cls), *extra]
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError('; '.join(f'unknown parameter {shown(n)}{suggestion(str(n), known)}'
                                   for n in unknown))


def build(cls: type[T], values: Mapping[str, Any], base: T | None = None,
          extra: Iterable[str] = ()) -> T:
    """
    Return a validated ``cls`` from a mapping (e.g. a params file's ``ros__parameters``).

    Parameters
    ----------
    cls : type
        A ``Parameters`` dataclass.
    values : mapping
        Name -> value; names other than ``cls``'s and ``extra`` are an error.
    base : cls, optional
        Values not given are taken from here (the defaults when None).
    extra : iterable of str
        Names allowed in ``values`` but not used (another group's parameters).

    """
    check_names(cls, values, extra)
    mine = {k: v for k, v in values.items() if k in specs(cls)}
    if base is None:
        return cls(**mine)
    return replace(base, **mine)  # type: ignore[type-var]


def names() -> tuple[str, ...]:
    """Return the controller parameter names in declaration order."""
    return tuple(specs(ControllerParams))


@dataclass(frozen=True)
class ControllerParams(Parameters):
    """The controller's parameters (SI units, radians); ``specs(ControllerParams)`` has each."""

    linear_speed: float = parameter(0.5, 'forward speed v of the law (non-zero)', 'm/s',
                                    -5.0, 5.0, min_abs=1e-3)
    desired_radius: float = parameter(0.75, 'circumnavigation radius d', 'm', 0.001, 100.0)
    safe_radius: float = parameter(0.5, 'inner barrier r_i (safe distance), 0 < r_i < d',
                                   'm', 0.001, 100.0)
    sensing_radius: float = parameter(1.4, 'outer barrier r_o (sensing radius), r_o > d',
                                      'm', 0.001, 100.0)
    k1: float = parameter(3.0, 'gain k1 on Omega(beta) (eq. control_2a) or Omega(r rdot)',
                          '1/m^2', 0.001, 1.0e4)
    k2: float = parameter(1.0, 'gain k2 on the barrier term (eq. control_2a)', '1/m',
                          0.001, 1.0e4)
    kappa: float = parameter(4.0, 'gain kappa of the auxiliary state z (eq. control_2b)',
                             '1/s', 0.001, 1.0e4)
    design_function: str = parameter('linear', 'design function Omega',
                                     choices=DESIGN_FUNCTIONS)
    design_power: int = parameter(3, 'odd exponent n of Omega(s) = s^n (design_function '
                                  'power)', '', 1, 99)
    initial_z: float = parameter(0.0, 'z(0) when z_init is value', 'm^2', -1.0e6, 1.0e6)
    z_init: str = parameter('steady', 'steady: z(0) = y(0)/kappa so beta(0) = 0; value: '
                            'initial_z', choices=Z_INITS)
    z_clock: str = parameter('adaptive', 'clock of z: time (the paper), arc_length (z '
                             'advances with the saturation factor: a time-rescaled law) or '
                             'adaptive (arc_length, and at least |omega|/kappa so z follows '
                             'fast turns)', choices=Z_CLOCKS)
    barrier_margin: float = parameter(0.005, 'barriers moved inwards by this much in the law',
                                      'm', 0.0, 10.0)
    law: str = parameter('range_only', 'range_only (eq. control_2) or range_rate (eq. '
                         'control_1)', choices=LAWS)
    wheel_base: float = parameter(0.1054, 'distance between the wheels L (Khepera IV)', 'm',
                                  0.001, 10.0)
    max_wheel_speed: float = parameter(0.814, 'wheel speed limit (Khepera IV)', 'm/s',
                                       0.001, 100.0)
    saturation: str = parameter('scale', 'scale: v and omega by one factor; clip: omega '
                                'only; none', choices=SATURATIONS)
    max_turn_rate: float = parameter(2.0, 'scale: also scale v and omega so |omega| <= this '
                                     '(0: wheel limit only)', 'rad/s', 0.0, 1.0e4,
                                     min_abs=1e-3, off=True)
    step_guard: float = parameter(0.3, 'scale: also slow down so that one sample period '
                                  'moves the robot at most this fraction of its gap to the '
                                  'law\'s nearest barrier (0: off)', '', 0.0, 0.99,
                                  min_abs=1e-3, off=True)
    range_timeout: float = parameter(0.5, 'stop when no range arrives for this long', 's',
                                     0.01, 60.0)
    damping_boost: float = parameter(120.0, 'range_only: B of the gain lambda = 1 + B (kappa '
                                     'k2 / k1) e^2 / (delta^2 - e^2) on Omega\'s argument, '
                                     'which raises damping near the barriers (0: the '
                                     'paper\'s law)', '', 0.0, 1.0e6, min_abs=1e-6, off=True)
    damping_boost_limit: float = parameter(3000.0, 'upper limit of lambda (>= 1)', '', 1.0,
                                           1.0e9)
    damping_boost_filter: float = parameter(0.5, 'time constant of the low-passed range '
                                            'that lambda is computed from (0: the raw '
                                            'range)', 's', 0.0, 60.0, min_abs=1e-3, off=True)
    max_target_speed: float = parameter(0.0, 'the fastest target the design must follow '
                                        '(0: a static target, the paper\'s law)', 'm/s',
                                        0.0, 5.0)
    radial_gain: float = parameter(10.0, 'moving target (max_target_speed > 0): gain k3 of '
                                   'the radial term v k3 (r - d)/r added to omega',
                                   '1/m', 0.0, 1.0e4)
    spacing_gain: float = parameter(1.5, 'fleet: k_s of the speed factor 1 + k_s (gap_ahead - '
                                    'gap_behind) (gaps in rad; 0: no spacing)', '1/rad',
                                    0.0, 100.0)
    min_speed_factor: float = parameter(0.5, 'fleet: the least speed factor of the spacing '
                                        'law (> 0; only overtake_gap holds a robot back '
                                        'further)', '', 0.05, 1.0)
    max_speed_factor: float = parameter(1.5, 'fleet: the largest speed factor (the wheels '
                                        'still bound it)', '', 1.0, 10.0)
    spacing_timeout: float = parameter(1.0, 'fleet: without fresh neighbour data for this '
                                       'long, circle at v alone', 's', 0.01, 60.0)
    clearance: float = parameter(0.3, 'fleet: slow to min_speed_factor while the robot ahead '
                                 'is closer than this (0: off)', 'm', 0.0, 10.0)
    overtake_gap: float = parameter(0.26, 'fleet: below this gap ahead the factor falls '
                                    'from min_speed_factor to 0 at a gap of 0: a robot waits '
                                    'rather than overtake (0: off)', 'rad', 0.0, 3.14)
    spacing_wait_band: float = parameter(0.0, 'fleet, moving target: within this share of '
                                         'the law\'s barrier width on its side of the circle '
                                         'a spacing factor below the speed floor is kept, '
                                         'down to 0 (the robot waits; at most 0.5: released '
                                         'well inside the barriers); 0: the floor holds '
                                         'every robot', '', 0.0, 0.5)
    inter_range_noise_std: float = parameter(0.0, 'fleet: the inter-robot range noise the '
                                             'spacing is sized for: each range to a '
                                             'neighbour a median of three, low-passed; a '
                                             'lower gain near balance (0: the raw ranges)',
                                             'm', 0.0, 1.0)
    make_way_offset: float = parameter(0.0, 'fleet with peers: while a robot of the ring is '
                                       'silent (it left: stopped where it was), circle this '
                                       'much further out (< 0: further in) to pass it (0: '
                                       'off)', 'm', -2.0, 2.0)
    make_way_hop: bool = parameter(False, 'fleet with peers: make way by a radial hop from '
                                   'near the circle (turn in place, straight out '
                                   'make_way_offset, turn back, the law afresh) instead of '
                                   'the law\'s path; false: the law\'s path')
    make_way_speed: float = parameter(0.07, 'fleet with peers: |linear_speed| while making '
                                      'way (a slower law turns off the circle in a shorter '
                                      'arc)', 'm/s', 0.001, 10.0)
    start_probe_radius: float = parameter(0.0, 'before the law\'s first start, drive one loop '
                                          'of this radius (at most a share of the gap to the '
                                          'nearer barrier), find the target\'s bearing from '
                                          'its ranges and turn in place to the circling '
                                          'direction: starts in any heading (0: off)', 'm',
                                          0.0, 1.0)
    range_offset: float = parameter(0.0, 'subtracted from every range: the calibration of a '
                                    'range bias (UWB antenna delay)', 'm', -10.0, 10.0)
    range_noise_std: float = parameter(0.0, 'the range noise the design is sized for: a wider '
                                       'law margin, the outlier gate (0: the law as for exact '
                                       'ranges)', 'm', 0.0, 1.0)
    max_delay: float = parameter(0.0, 'the longest delay from a range to its command taking '
                                 'effect the design is sized for (measurement latency + '
                                 'link): more damping, a step guard over the delay (0: none)',
                                 's', 0.0, 2.0)

    def rules(self) -> list[str]:
        """Return the cross-field rules this set breaks."""
        errs = []
        d, r_i, r_o = self.desired_radius, self.safe_radius, self.sensing_radius
        if not r_i < d:
            errs.append(f'safe_radius: must be < desired_radius ({d:g}) (got {r_i!r})')
        if not d < r_o:
            errs.append(f'sensing_radius: must be > desired_radius ({d:g}) (got {r_o!r})')
        if self.design_power % 2 == 0:
            errs.append(f'design_power: must be an odd integer >= 1 '
                        f'(got {self.design_power!r})')
        if not errs and (self.delta_a <= 0.0 or self.delta_b <= 0.0):
            name = 'barrier_margin' if self.max_target_speed == 0.0 else \
                f'barrier_margin + {TARGET_MARGIN_TIME:g} s * max_target_speed'
            errs.append(f'{name}: must be smaller than d - r_i ({d - r_i:g}) and '
                        f'r_o - d ({r_o - d:g}) (got {self.law_margin!r})')
        if self.max_target_speed >= abs(self.linear_speed):
            errs.append(f'max_target_speed: must be < |linear_speed| ({abs(self.linear_speed):g}'
                        f'): a faster target cannot be circled (got {self.max_target_speed!r})')
        if self.saturation == 'clip' and abs(self.linear_speed) >= self.max_wheel_speed:
            errs.append(f'linear_speed: |v| must be < max_wheel_speed '
                        f'({self.max_wheel_speed:g}) for saturation clip, or the robot '
                        f'cannot turn (got {self.linear_speed!r})')
        if self.z_init == 'steady' and self.initial_z != 0.0:
            errs.append(f'initial_z: is used only with z_init: value (z_init is steady; '
                        f'got {self.initial_z!r})')
        if not errs and self.make_way_offset != 0.0:
            try:
                self.making_way()
            except ValueError as exc:
                errs.append(f'make_way_offset: the circle it makes way on, desired_radius + '
                            f'make_way_offset = {d + self.make_way_offset:g} m at '
                            f'make_way_speed, must be a valid design ({exc}) (got '
                            f'{self.make_way_offset!r})')
        return errs

    def making_way(self, slow: bool = True) -> 'ControllerParams':
        """
        Return the set a fleet's robot makes way with (``make_way_offset``; ``core.ring``).

        The circle ``make_way_offset`` further out, at ``make_way_speed`` (the sign of
        ``linear_speed``) while ``slow``, else at ``linear_speed``; the rest as set. A
        retune, like changing the parameters live.
        """
        speed = math.copysign(self.make_way_speed, self.linear_speed) if slow \
            else self.linear_speed
        return replace(self, desired_radius=self.desired_radius + self.make_way_offset,
                       linear_speed=speed, make_way_offset=0.0)

    @cached_property
    def law_margin(self) -> float:
        """
        How far inside each barrier the law's barrier lies (m).

        ``barrier_margin``, plus ``max_target_speed * TARGET_MARGIN_TIME`` for a moving
        target (how far the target may carry the range while the robot turns its radial
        motion around, docs/design.md, section 5), plus ``NOISE_MARGIN`` sigmas of
        ``range_noise_std`` (a noisy range must not read a robot at the barrier as safe,
        docs/design.md, section 7).
        """
        return self.barrier_margin + self.max_target_speed * TARGET_MARGIN_TIME \
            + NOISE_MARGIN * self.range_noise_std

    @cached_property
    def damping_floor(self) -> float:
        """
        Return the least damping boost lambda: 1, or more for a delayed command.

        1 + ``DELAY_DAMPING`` * ``max_delay`` (docs/design.md, section 7): the loop's damping
        grows with the delay it must ride out; lambda is a boost like the one near the
        barriers, so V2 keeps its argument.
        """
        return 1.0 + DELAY_DAMPING * self.max_delay

    @cached_property
    def delta_a(self) -> float:
        """Inner barrier width d - r_i of the law (eq. barriers), ``law_margin`` included."""
        return self._widths[0]

    @cached_property
    def delta_b(self) -> float:
        """Outer barrier width r_o - d of the law (eq. barriers), ``law_margin`` included."""
        return self._widths[1]

    @cached_property
    def _widths(self) -> tuple[float, float]:
        return barriers(self.desired_radius, self.safe_radius, self.sensing_radius,
                        self.law_margin)

    def paper(self) -> 'ControllerParams':
        """
        Return this set with the paper's law as written (``PAPER_DESIGN``).

        Its gains, radii and speed; no saturation, no damping boost, the time z clock,
        z(0) = 0, no margin, no guards.
        """
        return self.with_changes(**PAPER_DESIGN)

    @cached_property
    def speed_floor(self) -> float:
        """
        Return the least saturation factor for a moving target (SPEED_FLOOR_GAIN ubar / |v|).

        So that the robot, wherever it heads, never moves slower than the target can
        (0 for a static target: the time rescaling may stop the robot).
        """
        return min(SPEED_FLOOR_GAIN * self.max_target_speed / abs(self.linear_speed), 1.0)

    @cached_property
    def boost_scale(self) -> float:
        """B kappa k2 / k1: the coefficient of e^2 / (delta^2 - e^2) in the boost lambda."""
        return self.damping_boost * self.kappa * self.k2 / self.k1


# The paper's law as written (section III): what ``ControllerParams.paper`` sets.
PAPER_DESIGN = dict(saturation='none', z_clock='time', z_init='value', initial_z=0.0,
                    barrier_margin=0.0, max_turn_rate=0.0, step_guard=0.0, damping_boost=0.0,
                    radial_gain=0.0)


def same_as(cls: type, name: str) -> Any:
    """Return a field declared as ``cls``'s parameter ``name``: the same spec and default."""
    same = {f.name: f for f in fields(cls)}[name]
    return field(default=same.default, metadata=same.metadata)


def describe() -> dict[str, dict[str, Any]]:
    """Return name -> {default, type, description, unit, low, high, choices} (controller)."""
    return {name: s._asdict() for name, s in specs(ControllerParams).items()}


def from_mapping(values: Mapping[str, Any], base: ControllerParams | None = None
                 ) -> ControllerParams:
    """Build validated controller parameters from a mapping; unknown names are an error."""
    return build(ControllerParams, values, base)
