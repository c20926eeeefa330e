"""
ROS params files (``config/*.yaml``) for the offline tools.

The same file serves ``ros2 run ... --params-file``: a ``controller`` and a ``sim_robot``
section, each with ``ros__parameters``. Keys a node does not know are an error here.
"""
from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any, Mapping

import yaml

from circumnav_ros.core.closed_loop import Scenario
from circumnav_ros.core.params import ControllerParams, from_mapping

# Parameters every node has under ROS; accepted in any section and ignored offline.
ROS_COMMON = ('use_sim_time',)
# controller parameters that only the ROS node has (see circumnav_ros.controller).
CONTROLLER_NODE_ONLY = ('cmd_vel_stamped', 'wheel_radius', 'frame_id')
# sim_robot parameters that only the ROS node uses (see circumnav_ros.sim_robot).
SIM_ROBOT_NODE_ONLY = ('cmd_timeout', 'cmd_vel_stamped', 'publish_clock', 'lockstep',
                       'lockstep_timeout', 'lockstep_subscribers', 'stop_after',
                       'frame_id', 'odom_frame', 'base_frame')


class ConfigError(ValueError):
    """A params file that cannot be read or does not validate."""


def read_sections(path: str | Path) -> dict[str, dict[str, Any]]:
    """Return node name -> ``ros__parameters`` of a params file (a leading '/' is dropped)."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read ({exc.strerror})') from None
    try:
        doc = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML ({exc})') from None
    if not isinstance(doc, dict):
        raise ConfigError(f'{path}: expected a mapping of node names')
    out: dict[str, dict[str, Any]] = {}
    for node, body in doc.items():
        params = body.get('ros__parameters') if isinstance(body, dict) else None
        if not isinstance(params, dict):
            raise ConfigError(f'{path}: section {node!r} has no ros__parameters mapping')
        out[str(node).lstrip('/')] = params
    return out


def _strip_common(values: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in values.items() if k not in ROS_COMMON}


def controller_params(sections: Mapping[str, Mapping[str, Any]], path: str | Path = '',
                      overrides: Mapping[str, Any] | None = None) -> ControllerParams:
    """Validate the ``controller`` section (+ overrides) into controller parameters."""
    values = _strip_common(sections.get('controller', {}))
    values = {k: v for k, v in values.items()
              if k not in CONTROLLER_NODE_ONLY}
    values.update(overrides or {})
    try:
        return from_mapping(values)
    except ValueError as exc:
        raise ConfigError(f'{path}: controller: {exc}') from None


def scenario(sections: Mapping[str, Mapping[str, Any]], path: str | Path = '',
             **overrides: Any) -> Scenario:
    """Read the ``sim_robot`` section (+ overrides) as a closed-loop ``Scenario``."""
    values = _strip_common(sections.get('sim_robot', {}))
    known = {f.name for f in fields(Scenario)}
    unknown = sorted(set(values) - known - set(SIM_ROBOT_NODE_ONLY))
    if unknown:
        raise ConfigError(f'{path}: sim_robot: unknown parameter(s): {", ".join(unknown)}')
    args = {k: v for k, v in values.items() if k in known}
    args.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return Scenario(**args)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'{path}: sim_robot: {exc}') from None


def load(path: str | Path, overrides: Mapping[str, Any] | None = None
         ) -> tuple[ControllerParams, Scenario]:
    """Read a params file: (controller parameters, simulated robot scenario)."""
    sections = read_sections(path)
    return controller_params(sections, path, overrides), scenario(sections, path)


def parse_assignment(text: str) -> tuple[str, Any]:
    """Parse ``name=value`` (value as YAML: 1.5, true, linear) for ``--set``."""
    name, sep, raw = text.partition('=')
    if not sep or not name:
        raise ConfigError(f'--set {text!r}: expected name=value')
    return name.strip(), yaml.safe_load(raw)
