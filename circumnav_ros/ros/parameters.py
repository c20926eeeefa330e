"""
ROS parameters from the parameter groups: descriptors, declaration, validated retuning.

The only place where ``core.params`` meets rclpy. Every parameter of a group is declared
with a ParameterDescriptor (description, unit, range or choices) built from its ``Spec``;
float parameters are declared with dynamic typing so that an integer (``k1: 3`` in a
params file, ``-p k1:=3``) is accepted as rclpy would not, and the group's own rules (the
same ranges as the descriptors) decide, offline and on the node alike. A set of changed
rclpy Parameters becomes either a validated group or the reason it was refused.
"""
from __future__ import annotations

from typing import Any, Iterable, TypeVar

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from circumnav_ros.core.params import build, Spec, specs

T = TypeVar('T')
RUN_TIME_FIXED = ('use_sim_time',)  # refused after start-up: the clock cannot change under us


def descriptor(spec: Spec, read_only: bool = False) -> ParameterDescriptor:
    """Build the descriptor of one parameter from its spec (``read_only``: start-up only)."""
    text = spec.description + (f' [{spec.unit}]' if spec.unit else '')
    desc = ParameterDescriptor(name=spec.name, description=text, read_only=read_only)
    if spec.low is not None and spec.high is not None:
        if spec.type is float:
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
            desc.dynamic_typing = True  # integers too; the group's rules check the type
        elif spec.type is int:
            desc.integer_range = [IntegerRange(from_value=int(spec.low),
                                               to_value=int(spec.high), step=1)]
    elif spec.type is float:
        desc.dynamic_typing = True
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if spec.min_abs:
        desc.additional_constraints = (f'0 (off) or at least {spec.min_abs:g}' if spec.off
                                       else f'non-zero, at least {spec.min_abs:g} in '
                                       'magnitude')
    return desc


def declare(node: Node, group: type[T], read_only: bool = False) -> T:
    """
    Declare every ROS parameter of ``group`` on ``node``; return them validated.

    Raises ValueError (one line per broken rule) when the values a params file or ``-p``
    gave do not make a valid set (``declare_values`` and ``current`` in one).
    """
    return build(group, declare_values(node, group, read_only))


def declare_values(node: Node, group: type, read_only: bool = False) -> dict[str, Any]:
    """
    Declare every ROS parameter of ``group`` on ``node``; return their values, unvalidated.

    Integer values of float parameters are stored back as doubles where the parameter can
    be set. A group with a ``PROFILE_FIELD`` (``Scenario``: ``sensor_profile``) declares it
    first: the fields its profile sets default to the profile's values, and a value given
    for a field overrides it. A managed node validates them at configure (``current``).
    """
    declared = [s for s in specs(group).values() if s.ros]
    values: dict[str, Any] = {}
    profiled: dict[str, Any] = {}  # a profile's values are the defaults of its fields
    field = getattr(group, 'PROFILE_FIELD', None)
    if field is not None:
        spec = specs(group)[field]
        values[field] = node.declare_parameter(field, spec.default,
                                               descriptor(spec, read_only)).value
        profiled = group.profile(values[field])  # type: ignore[attr-defined]
    for spec in declared:
        if spec.name in values:
            continue
        if spec.type is tuple:  # a string array: declared by type (an empty one has none)
            desc = descriptor(spec, read_only)
            desc.type = ParameterType.PARAMETER_STRING_ARRAY
            node.declare_parameter(spec.name, Parameter.Type.STRING_ARRAY, desc)
            values[spec.name] = string_array(node, spec.name)
        else:
            values[spec.name] = node.declare_parameter(
                spec.name, profiled.get(spec.name, spec.default),
                descriptor(spec, read_only)).value
    if not read_only:
        doubles = [Parameter(s.name, Parameter.Type.DOUBLE, float(values[s.name]))
                   for s in declared if s.type is float and isinstance(values[s.name], int)]
        if doubles:
            node.set_parameters(doubles)
    return values


def string_array(node: Node, name: str) -> tuple[str, ...]:
    """Return a declared string array parameter's value (one never given: empty)."""
    try:
        return tuple(node.get_parameter(name).value)
    except ParameterUninitializedException:
        return ()


def current(node: Node, group: type[T]) -> T:
    """Return the declared parameters of ``group`` as ``node`` holds them now, validated."""
    return build(group, {s.name: string_array(node, s.name) if s.type is tuple
                         else node.get_parameter(s.name).value
                         for s in specs(group).values() if s.ros})


def as_doubles(parameters: list[Parameter], names: Iterable[str]) -> list[Parameter]:
    """Return ``parameters`` with integer values of the float parameters ``names`` as doubles."""
    floats = set(names)
    return [Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            if p.name in floats and p.type_ == Parameter.Type.INTEGER else p
            for p in parameters]


def float_names(group: type) -> list[str]:
    """Return the names of the float parameters of ``group``."""
    return [s.name for s in specs(group).values() if s.type is float]


def retuned(parameters: Iterable[Parameter], base: T) -> tuple[T | None, str]:
    """
    Validate a set of changes to the group ``base`` as a whole.

    Returns
    -------
    params, reason : group or None, str
        The new set ('' as reason), ``base`` itself when none of its parameters is in the
        set, or None and the reason (every broken rule, each naming its parameter).

    """
    known = specs(type(base))
    changes = {p.name: p.value for p in parameters if p.name in known}
    if not changes:
        return base, ''
    try:
        return base.with_changes(**changes), ''  # type: ignore[attr-defined]
    except ValueError as exc:
        return None, str(exc)


def refuse_fixed(parameters: Iterable[Parameter]) -> SetParametersResult | None:
    """Return a refusal when ``parameters`` change one fixed at start-up (use_sim_time)."""
    fixed = [p.name for p in parameters if p.name in RUN_TIME_FIXED]
    if fixed:
        return SetParametersResult(successful=False, reason=(
            f'{", ".join(fixed)}: fixed at start-up (restart the node to change the clock)'))
    return None
