"""
ROS parameters from the core's definitions: descriptors, declaration, validated retuning.

The only place where ``core.params`` meets rclpy: every controller parameter is declared with
a ParameterDescriptor (description, unit, range or choices) built from ``describe()``, and a
set of changed rclpy Parameters becomes either a validated ``ControllerParams`` or a reason.
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from circumnav_ros.core.params import ControllerParams, describe, from_mapping, names


def descriptor(name: str, spec: Mapping[str, Any], read_only: bool = False
               ) -> ParameterDescriptor:
    """
    Build the descriptor of one parameter from its spec.

    Parameters
    ----------
    name : str
        Parameter name.
    spec : mapping
        Keys ``description``, ``unit``, ``type`` (float, int, str or bool) and optionally
        ``low``, ``high`` (the range) and ``choices`` (allowed strings).
    read_only : bool
        Settable only at start-up (params file, ``-p``).

    """
    unit = spec.get('unit', '')
    text = spec['description'] + (f' [{unit}]' if unit else '')
    desc = ParameterDescriptor(name=name, description=text, read_only=read_only)
    low, high = spec.get('low'), spec.get('high')
    kind = spec['type']
    if low is not None and high is not None:
        if kind is float:
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(low), to_value=float(high), step=0.0)]
        elif kind is int:
            desc.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    choices = spec.get('choices') or ()
    if choices:
        desc.additional_constraints = 'one of: ' + ', '.join(choices)
    return desc


def declare(node: Node, specs: Mapping[str, Mapping[str, Any]],
            read_only: Iterable[str] = ()) -> dict[str, Any]:
    """Declare every parameter of ``specs`` (name -> spec with ``default``); return the values."""
    fixed = set(read_only)
    out: dict[str, Any] = {}
    for name, spec in specs.items():
        param = node.declare_parameter(name, spec['default'],
                                       descriptor(name, spec, name in fixed))
        out[name] = param.value
    return out


def declare_controller(node: Node) -> ControllerParams:
    """Declare the core's parameters on ``node`` and return them validated (ValueError if not)."""
    return from_mapping(declare(node, describe()))


def retuned(parameters: Iterable[Parameter], base: ControllerParams
            ) -> tuple[ControllerParams | None, str]:
    """
    Validate a set of changes as a whole.

    Returns
    -------
    params, reason : ControllerParams or None, str
        The new parameter set ('' as reason), ``base`` itself when no core parameter is in
        the set, or None and the reason (every broken rule, each naming its parameter).

    """
    known = set(names())
    changes = {p.name: p.value for p in parameters if p.name in known}
    if not changes:
        return base, ''
    try:
        return base.with_changes(**changes), ''
    except ValueError as exc:
        return None, str(exc)
