"""
ROS params files (``config/*.yaml``), read by the same rules as the nodes.

A params file has one section per node (``controller``, ``sim_robot``, ``mocap_range``,
``fleet_sim``: the fleet's fields only), each with ``ros__parameters``; the same file
serves ``ros2 run ... --params-file`` and the offline tools. Every key is checked against
the node's parameter groups (``NODES``): an unknown name is an error with a did-you-mean,
and so is a section whose name is close to one of the package's nodes (a typo such as
``controler``). Sections for other nodes, and wildcard sections (``/**``), are left to
those nodes.

Values are parsed as rcl parses them: ``1e4`` is a float (YAML 1.1, and so PyYAML, would
read a string).
"""
from __future__ import annotations

from dataclasses import fields
from pathlib import Path
import re
import stat
from typing import Any, Mapping, NamedTuple, Sequence

import yaml

from circumnav_ros.config.options import (AnnulusOptions, ControllerOptions,
                                          MocapRangeOptions, SimRobotOptions)
from circumnav_ros.core.params import (build, ControllerParams, shown, Spec, specs, suggestion,
                                       value_error)
from circumnav_ros.sim.fleet import Fleet
from circumnav_ros.sim.scenario import Scenario

# Parameters every node has under ROS; accepted in any section and ignored offline.
ROS_COMMON = ('use_sim_time', 'start_type_description_service')
# node name -> its parameter groups: the core group first, then the node's own options.
NODES: dict[str, tuple[type, ...]] = {
    'controller': (ControllerParams, ControllerOptions),
    'sim_robot': (Scenario, SimRobotOptions, AnnulusOptions),
    'mocap_range': (MocapRangeOptions, AnnulusOptions),
    # the fleet (circumnav sim, the fleet_sim node); the node also takes sim_robot's groups
    # and the controllers' barriers, which a params file gives in those sections
    'fleet_sim': (Fleet, Scenario, SimRobotOptions, AnnulusOptions),
}
MAX_FILE_BYTES = 1 << 20  # a params file is a few kB; refuse more than 1 MiB unread

# what a node takes from the controller section: declared once (``shared``): the robot's
# hardware, and the annulus (the markers; fleet_sim's starts)
ANNULUS = tuple(f.name for f in fields(AnnulusOptions))
SHARED = {'sim_robot': ('wheel_base', 'max_wheel_speed', *ANNULUS),
          'fleet_sim': ('wheel_base', 'max_wheel_speed', *ANNULUS),
          'mocap_range': ANNULUS}
# the sections a node's parameters come from, after what it shares
OWN_SECTIONS = {'sim_robot': ('sim_robot',), 'fleet_sim': ('sim_robot', 'fleet_sim'),
                'mocap_range': ('mocap_range',)}

# controller / sim_robot parameters that only the ROS node has (derived from the groups).
CONTROLLER_NODE_ONLY = tuple(specs(ControllerOptions))
SIM_ROBOT_NODE_ONLY = tuple(specs(SimRobotOptions))


class ConfigError(ValueError):
    """A params file or argument that cannot be read or does not validate."""


class _RclLoader(yaml.SafeLoader):
    """PyYAML's safe loader with rcl's floats: ``1e4``, ``-2.5E-3`` and ``.5`` are floats."""


_RclLoader.yaml_implicit_resolvers = {
    key: [(tag, regexp) for tag, regexp in resolvers if tag != 'tag:yaml.org,2002:float']
    for key, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.copy().items()}
_RclLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'''^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$''', re.X),
    list('-+0123456789.'))


class AliasError(yaml.YAMLError):
    """A YAML anchor or alias: rcl refuses them ('Will not support aliasing'), and so do we."""

    def __init__(self, mark: Any) -> None:
        super().__init__('YAML anchors and aliases are not supported (rcl refuses them)')
        self.problem = str(self)
        self.problem_mark = mark


def parse_yaml(text: str) -> Any:
    """
    Parse YAML text with rcl's number rules (``yaml.YAMLError`` when malformed).

    Anchors and aliases are refused (``AliasError``) from the parser's events, before
    anything is built: rcl refuses them too, and an alias bomb (``billion laughs``) is
    never expanded, so the memory stays that of the text (at most ``MAX_FILE_BYTES``).
    """
    for event in yaml.parse(text, Loader=_RclLoader):
        if isinstance(event, yaml.AliasEvent) or getattr(event, 'anchor', None) is not None:
            raise AliasError(event.start_mark)
    return yaml.load(text, Loader=_RclLoader)  # noqa: S506 (a safe loader)


def read_text(path: str | Path) -> str:
    """Return a params file's text; ConfigError for a missing, special or huge file."""
    p = Path(path)
    try:
        info = p.stat()
        if not stat.S_ISREG(info.st_mode):
            raise ConfigError(f'{path}: not a regular file')
        if info.st_size > MAX_FILE_BYTES:
            raise ConfigError(f'{path}: {info.st_size} bytes, larger than a params file can '
                              f'be ({MAX_FILE_BYTES} bytes)')
        with open(p, encoding='utf-8') as fh:
            text = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read ({exc.strerror})') from None
    except UnicodeDecodeError:
        raise ConfigError(f'{path}: not a text file') from None
    if len(text) > MAX_FILE_BYTES:
        raise ConfigError(f'{path}: larger than a params file can be ({MAX_FILE_BYTES} bytes)')
    return text


def yaml_problem(exc: yaml.YAMLError) -> str:
    """Return a YAML error as 'problem at line N'."""
    mark = getattr(exc, 'problem_mark', None)
    where = f' at line {mark.line + 1}' if mark is not None else ''
    problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
    return f'{problem}{where}'


def read_all_sections(path: str | Path) -> dict[str, dict[str, Any]]:
    """Return section name -> ``ros__parameters`` of every section of a params file."""
    try:
        doc = parse_yaml(read_text(path))
    except AliasError as exc:
        raise ConfigError(f'{path}: {yaml_problem(exc)}') from None
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML ({yaml_problem(exc)})') from None
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise ConfigError(f'{path}: expected a mapping of node names')
    out: dict[str, dict[str, Any]] = {}
    for node, body in doc.items():
        params = body.get('ros__parameters') if isinstance(body, dict) else None
        if not isinstance(params, dict):
            raise ConfigError(f'{path}: section {shown(node)} has no ros__parameters mapping')
        out[str(node)] = params
    return out


def section_node(section: str) -> str:
    """Return the node name a section names (``/robot1/controller`` -> ``controller``)."""
    return section.strip('/').rsplit('/', 1)[-1]


def read_sections(path: str | Path) -> dict[str, dict[str, Any]]:
    """
    Return node name -> ``ros__parameters`` of the package's nodes in a params file.

    Every key of those sections is checked (``check_section``). A section whose name is
    close to one of the package's nodes but none of them is an error; other sections and
    wildcard sections are skipped. A leading namespace is dropped (``/robot1/controller``
    gives ``controller``).
    """
    out: dict[str, dict[str, Any]] = {}
    for section, params in read_all_sections(path).items():
        if '*' in section:
            continue
        name = section_node(section)
        if name not in NODES:
            hint = suggestion(name, NODES)
            if hint:
                raise ConfigError(f'{path}: unknown node section {shown(section)}{hint}')
            continue
        check_section(name, params, path)
        out[name] = {**out.get(name, {}), **params}
    return out


def node_parameters(node: str) -> dict[str, Spec]:
    """Return name -> spec of every ROS parameter of ``node`` (all its groups)."""
    return {n: s for g in NODES[node] for n, s in specs(g).items() if s.ros}


def check_section(node: str, values: Mapping[str, Any], path: str | Path = '') -> None:
    """Raise ConfigError unless ``values`` are valid parameters of ``node`` (every group)."""
    groups = NODES[node]
    allowed = [*node_parameters(node), *ROS_COMMON]
    prefix = f'{path}: {node}' if path else node
    unknown = [k for k in values if k not in allowed]
    if unknown:
        raise ConfigError(prefix + ': ' + '; '.join(
            f'unknown parameter {shown(k)}{suggestion(str(k), allowed)}' for k in unknown))
    for group in groups:
        mine = {k: v for k, v in values.items() if k in specs(group)}
        try:
            build(group, mine)
        except ValueError as exc:
            raise ConfigError(f'{prefix}: {exc}') from None


def _strip_common(values: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in values.items() if k not in ROS_COMMON}


def controller_params(sections: Mapping[str, Mapping[str, Any]], path: str | Path = '',
                      overrides: Mapping[str, Any] | None = None) -> ControllerParams:
    """Validate the ``controller`` section (+ overrides) into controller parameters."""
    values = _strip_common(sections.get('controller', {}))
    values = {k: v for k, v in values.items() if k not in CONTROLLER_NODE_ONLY}
    values.update(overrides or {})
    try:
        return build(ControllerParams, values)
    except ValueError as exc:
        raise ConfigError(f'{path}: controller: {exc}') from None


def shared(node: str, sections: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """
    Return what ``node`` (a simulator) takes from the controller section: ``SHARED[node]``.

    The robot's hardware (and, for fleet_sim, the barriers its starts lie between) is
    declared once, as the controller's parameters; a simulator's own section may still
    give its own value (a simulated robot unlike the controller's model of it).
    """
    ctrl = sections.get('controller', {})
    defaults = specs(ControllerParams)
    return {name: ctrl.get(name, defaults[name].default) for name in SHARED.get(node, ())}


def simulator_parameters(node: str, sections: Mapping[str, Mapping[str, Any]]
                         ) -> dict[str, Any]:
    """
    Return the parameters a params file gives ``node`` (sim_robot, fleet_sim, mocap_range).

    Its section over the values it shares with the controller section (``shared``);
    ``fleet_sim``: the sim_robot section's too, and its own section. For the demo and the
    launch files.
    """
    values = shared(node, sections)
    for section in OWN_SECTIONS[node]:
        values.update(_strip_common(sections.get(section, {})))
    return values


def scenario(sections: Mapping[str, Mapping[str, Any]], path: str | Path = '',
             *layers: Mapping[str, Any], **overrides: Any) -> Scenario:
    """
    Read the ``sim_robot`` section, then ``layers`` of overrides, as a closed-loop ``Scenario``.

    The robot's hardware comes from the controller section where the sim_robot section
    does not give it (``shared``). A layer (the section, ``--set``, the flags, in that
    order) that names a ``sensor_profile`` starts the sensor-and-link model afresh from
    that profile (``sim.sensing.PROFILES``) before its own fields apply: the model of the
    last layer to name one, with every field given after it.
    """
    section = {**shared('sim_robot', sections), **_strip_common(sections.get('sim_robot', {}))}
    args = profiled(Scenario, (section, *layers, overrides), f'{path}: sim_robot')
    try:
        return build(Scenario, args, extra=SIM_ROBOT_NODE_ONLY)
    except ValueError as exc:
        raise ConfigError(f'{path}: sim_robot: {exc}') from None


class Run(NamedTuple):
    """What a params file and a command line's overrides give an offline tool or the demo."""

    params: ControllerParams
    scenario: Scenario
    fleet: Fleet | None  # the fleet_sim section, None without one
    sections: dict[str, dict[str, Any]]


def overridable() -> dict[str, Spec]:
    """Return name -> spec of every name ``--set`` takes (controller, scenario, fleet)."""
    return {**specs(Fleet), **specs(Scenario), **specs(ControllerParams)}


def load_run(path: str | Path,
             overrides: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None) -> Run:
    """
    Read a params file under one override rule: the file, then ``overrides``.

    ``overrides`` are a command line's ``--set`` and then its explicit flags, by parameter
    name (``command_overrides``: a list of those two layers, or one mapping): a controller
    parameter, a scenario parameter (the sim_robot section's, e.g. ``target_motion``,
    ``sensor_profile``; ``duration``) or, for a file with a fleet_sim section, a fleet
    parameter (``fleet_seed``). The robot's hardware (``wheel_base``, ``max_wheel_speed``)
    is the controller's and the simulated robot's at once. Any other name is an error with
    a did-you-mean over all of them.
    """
    sections = read_sections(path)
    layers = [dict(overrides or {})] if overrides is None or isinstance(overrides, Mapping) \
        else [dict(layer) for layer in overrides]
    merged = {k: v for layer in layers for k, v in layer.items()}
    known = overridable()
    unknown = [k for k in merged if k not in known]
    if unknown:
        raise ConfigError('; '.join(f'--set: unknown parameter {shown(k)}'
                                    f'{suggestion(str(k), known)}' for k in unknown))
    mine, fleet = specs(ControllerParams), specs(Fleet)
    to_fleet = {k: v for k, v in merged.items() if k in fleet}
    if to_fleet and 'fleet_sim' not in sections:
        raise ConfigError(f'--set {", ".join(to_fleet)}: {path} has no fleet_sim section')
    return Run(controller_params(sections, path, {k: v for k, v in merged.items()
                                                  if k in mine}),
               scenario(sections, path, *layers), _fleet(sections, path, to_fleet), sections)


def _fleet(sections: Mapping[str, Mapping[str, Any]], path: str | Path,
           overrides: Mapping[str, Any]) -> Fleet | None:
    if 'fleet_sim' not in sections:
        return None
    values = _strip_common(sections['fleet_sim'])
    elsewhere = [k for k in values if k not in specs(Fleet)]
    if elsewhere:  # one place for each value: the offline run reads them there
        raise ConfigError(f'{path}: fleet_sim: {", ".join(elsewhere)}: set in the sim_robot or '
                          'controller section (the fleet_sim node is given them by -p)')
    args = profiled(Fleet, (values, overrides), f'{path}: fleet_sim')
    try:
        return build(Fleet, args)
    except ValueError as exc:
        raise ConfigError(f'{path}: fleet_sim: {exc}') from None


def profiled(group: type, layers: Sequence[Mapping[str, Any]], where: str) -> dict[str, Any]:
    """
    Return the values of ``layers`` in turn, for a group with a sensor profile field.

    A layer that names a profile (the group's ``PROFILE_FIELD``: ``Scenario``'s
    ``sensor_profile``, ``Fleet``'s ``inter_sensor_profile``) starts the fields it sets
    afresh from that profile (``sim.sensing.PROFILES``) before its own fields apply: the
    profile of the last layer to name one, with every field given after it. Names not of
    the group and None values (a flag not given) are left out.
    """
    field = group.PROFILE_FIELD  # type: ignore[attr-defined]
    known = specs(group)
    choices = known[field].choices
    args: dict[str, Any] = {}
    for layer in layers:
        mine = {k: v for k, v in layer.items() if k in known and v is not None}
        name = mine.pop(field, None)
        if name is not None:
            if name not in choices:
                raise ConfigError(f'{where}: {field}: must be one of '
                                  f'{", ".join(repr(c) if not c else c for c in choices)} '
                                  f'(got {shown(name)})')
            args.update(group.profile(name), **{field: name})  # type: ignore[attr-defined]
        args.update(mine)
    return args


def load(path: str | Path, overrides: Mapping[str, Any] | None = None
         ) -> tuple[ControllerParams, Scenario]:
    """Read a params file: (controller parameters, simulated robot scenario); ``load_run``."""
    run = load_run(path, overrides)
    return run.params, run.scenario


def load_fleet(path: str | Path, overrides: Mapping[str, Any] | None = None
               ) -> Fleet | None:
    """Return the ``fleet_sim`` section of a params file as a ``Fleet`` (None without one)."""
    return load_run(path, overrides).fleet


def command_overrides(sets: Sequence[str], flags: Mapping[str, tuple[str, Any]]
                      ) -> list[dict[str, Any]]:
    """
    Return a command line's overrides: the layer of its ``--set``, then its explicit flags.

    ``flags``: flag -> (parameter name, value), None for a flag not given (it keeps the
    file's value). A flag's value is checked against its parameter's rule at once, so that
    the error names the flag (``--rate: must be in [0.1, 10000] Hz (got 0.0)``).
    """
    given = dict(parse_assignment(text) for text in sets)
    known = overridable()
    chosen: dict[str, Any] = {}
    for flag, (name, value) in flags.items():
        if value is None:
            continue
        problem = value_error(known[name], value)
        if problem:
            raise ConfigError(f'{flag}: {problem.split(": ", 1)[1]}')
        chosen[name] = value
    return [given, chosen]


def parse_assignment(text: str) -> tuple[str, Any]:
    """Parse ``name=value`` (value as rcl reads YAML: 1.5, 1e4, true, linear) for ``--set``."""
    name, sep, raw = text.partition('=')
    if not sep or not name.strip():
        raise ConfigError(f'--set {shown(text)}: expected name=value')
    try:
        return name.strip(), parse_yaml(raw)
    except yaml.YAMLError as exc:
        raise ConfigError(f'--set {shown(text)}: not a value ({yaml_problem(exc)})') from None
