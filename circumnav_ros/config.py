"""
ROS params files (``config/*.yaml``) and ``--ros-args``, read by the same rules as the nodes.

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
from typing import Any, Mapping, Sequence

import yaml

from circumnav_ros.sim.closed_loop import Scenario
from circumnav_ros.sim.fleet import Fleet
from circumnav_ros.core.params import (build, ControllerParams, shown, Spec, specs, suggestion,
                                       value_error)
from circumnav_ros.ros.options import (ControllerOptions, FleetSimOptions, MocapRangeOptions,
                                       SimRobotOptions)

# Parameters every node has under ROS; accepted in any section and ignored offline.
ROS_COMMON = ('use_sim_time', 'start_type_description_service')
# node name -> its parameter groups: the core group first, then the node's own options.
NODES: dict[str, tuple[type, ...]] = {
    'controller': (ControllerParams, ControllerOptions),
    'sim_robot': (Scenario, SimRobotOptions),
    'mocap_range': (MocapRangeOptions,),
    # the fleet (circumnav sim, the fleet_sim node); the node also takes sim_robot's groups
    # and the controllers' barriers, which a params file gives in those sections
    'fleet_sim': (Fleet, Scenario, SimRobotOptions, FleetSimOptions),
}
MAX_FILE_BYTES = 1 << 20  # a params file is a few kB; refuse more than 1 MiB unread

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


def parse_yaml(text: str) -> Any:
    """Parse YAML text with rcl's number rules (``yaml.YAMLError`` when malformed)."""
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


def _yaml_problem(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, 'problem_mark', None)
    where = f' at line {mark.line + 1}' if mark is not None else ''
    problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
    return f'{problem}{where}'


def read_all_sections(path: str | Path) -> dict[str, dict[str, Any]]:
    """Return section name -> ``ros__parameters`` of every section of a params file."""
    try:
        doc = parse_yaml(read_text(path))
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML ({_yaml_problem(exc)})') from None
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


def _last_name(section: str) -> str:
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
        name = _last_name(section)
        if name not in NODES:
            hint = suggestion(name, NODES)
            if hint:
                raise ConfigError(f'{path}: unknown node section {shown(section)}{hint}')
            continue
        check_section(name, params, path)
        out[name] = {**out.get(name, {}), **params}
    return out


def _allowed(node: str) -> dict[str, Spec]:
    """Return name -> spec of every ROS parameter of ``node`` (all its groups)."""
    return {n: s for g in NODES[node] for n, s in specs(g).items() if s.ros}


def check_section(node: str, values: Mapping[str, Any], path: str | Path = '') -> None:
    """Raise ConfigError unless ``values`` are valid parameters of ``node`` (every group)."""
    groups = NODES[node]
    allowed = [*_allowed(node), *ROS_COMMON]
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


def scenario(sections: Mapping[str, Mapping[str, Any]], path: str | Path = '',
             **overrides: Any) -> Scenario:
    """Read the ``sim_robot`` section (+ overrides) as a closed-loop ``Scenario``."""
    values = _strip_common(sections.get('sim_robot', {}))
    known = {f.name for f in fields(Scenario)}
    args = {k: v for k, v in values.items() if k in known}
    args.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return build(Scenario, args, extra=SIM_ROBOT_NODE_ONLY)
    except ValueError as exc:
        raise ConfigError(f'{path}: sim_robot: {exc}') from None


def load(path: str | Path, overrides: Mapping[str, Any] | None = None
         ) -> tuple[ControllerParams, Scenario]:
    """
    Read a params file: (controller parameters, simulated robot scenario).

    ``overrides`` (``--set``) name controller parameters or scenario parameters (the
    ``sim_robot`` section's, e.g. ``target_motion``); a name in both groups
    (``wheel_base``, ``max_wheel_speed``) is the controller's. Any other name is an error.
    """
    sections = read_sections(path)
    overrides = dict(overrides or {})
    mine = specs(ControllerParams)
    theirs = {n for n in specs(Scenario) if n not in mine}
    unknown = [k for k in overrides if k not in mine and k not in theirs]
    if unknown:
        allowed = [*mine, *theirs]
        raise ConfigError('; '.join(f'--set: unknown parameter {shown(k)}'
                                    f'{suggestion(str(k), allowed)}' for k in unknown))
    to_scenario = {k: overrides.pop(k) for k in list(overrides) if k in theirs}
    return (controller_params(sections, path, overrides),
            scenario(sections, path, **to_scenario))


def load_fleet(path: str | Path, overrides: Mapping[str, Any] | None = None
               ) -> Fleet | None:
    """
    Return the ``fleet_sim`` section of a params file as a ``Fleet`` (None without one).

    ``overrides`` (``--set``) may name its fields (e.g. ``fleet_seed``).
    """
    sections = read_sections(path)
    if 'fleet_sim' not in sections:
        if overrides:
            raise ConfigError(f'--set {", ".join(overrides)}: {path} has no fleet_sim section')
        return None
    values = _strip_common(sections['fleet_sim'])
    elsewhere = [k for k in values if k not in specs(Fleet)]
    if elsewhere:  # one place for each value: the offline run reads them there
        raise ConfigError(f'{path}: fleet_sim: {", ".join(elsewhere)}: set in the sim_robot or '
                          'controller section (the fleet_sim node is given them by -p)')
    try:
        return build(Fleet, {**values, **(overrides or {})})
    except ValueError as exc:
        raise ConfigError(f'{path}: fleet_sim: {exc}') from None


def split_fleet(overrides: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split ``--set`` overrides into (the fleet's fields, the rest)."""
    fleet = set(specs(Fleet))
    return ({k: v for k, v in overrides.items() if k in fleet},
            {k: v for k, v in overrides.items() if k not in fleet})


def parse_assignment(text: str) -> tuple[str, Any]:
    """Parse ``name=value`` (value as rcl reads YAML: 1.5, 1e4, true, linear) for ``--set``."""
    name, sep, raw = text.partition('=')
    if not sep or not name.strip():
        raise ConfigError(f'--set {shown(text)}: expected name=value')
    try:
        return name.strip(), parse_yaml(raw)
    except yaml.YAMLError as exc:
        raise ConfigError(f'--set {shown(text)}: not a value ({_yaml_problem(exc)})') from None


# --- --ros-args -----------------------------------------------------------------------------

_WITH_ARGUMENT = {'-r', '--remap', '-e', '--enclave', '--log-level', '--log-config-file',
                  '--log-file-name'}


def _section_applies(section: str, fqn: str) -> bool:
    """
    Tell whether a params file section names the node ``fqn`` (``/ns/node``), as rcl does.

    A section is ``/ns/node``, ``node``, or a pattern with ``*`` (one name) and ``**``
    (any number of names), e.g. ``/**`` or ``/*/controller``.
    """
    pattern = section.strip('/').split('/')
    tokens = fqn.strip('/').split('/')

    def match(p: list[str], t: list[str]) -> bool:
        if not p:
            return not t
        if p[0] == '**':
            return any(match(p[1:], t[k:]) for k in range(len(t) + 1))
        return bool(t) and (p[0] == '*' or p[0] == t[0]) and match(p[1:], t[1:])
    return match(pattern, tokens)


def _ros_arguments(args: Sequence[str]) -> list[tuple[str, str]]:
    """Return the (option, argument) pairs inside ``--ros-args`` ... ``--`` of ``args``."""
    out: list[tuple[str, str]] = []
    ros = False
    tokens = list(args)
    k = 0
    while k < len(tokens):
        tok, k = tokens[k], k + 1
        if tok == '--ros-args':
            ros = True
        elif tok == '--':
            ros = False
        elif ros and (tok in ('-p', '--param', '--params-file', '-r', '--remap')
                      or tok in _WITH_ARGUMENT) and k < len(tokens):
            out.append((tok, tokens[k]))
            k += 1
    return out


def node_arguments(node: str, args: Sequence[str]) -> dict[str, Any]:
    """
    Return the parameters that ``--ros-args`` in ``args`` give the node ``node``, checked.

    Reads every ``--params-file`` (sections that name the node, wildcards included) and
    every ``-p name:=value`` / ``-p node:name:=value``, in order, as rcl does; honours a
    ``-r __node:=`` / ``-r __ns:=`` remap. Raises ConfigError (one line) for an unreadable
    or invalid file, an unknown name (with a did-you-mean) or an invalid value, so that a
    node can refuse to start before rclpy does with a traceback.
    """
    options = _ros_arguments(args)
    name, namespace = node, ''
    for option, remap in options:
        if option in ('-r', '--remap'):
            key, _, value = remap.partition(':=')
            if key.rpartition(':')[2] == '__node':
                name = value
            elif key.rpartition(':')[2] == '__ns':
                namespace = '/' + value.strip('/') if value.strip('/') else ''
    found: list[tuple[str, Any, str]] = []  # (name, value, where)
    for option, item in options:
        if option in ('-p', '--param'):
            key, sep, raw = item.partition(':=')
            if not sep:
                raise ConfigError(f'-p {shown(item)}: expected name:=value')
            target, colon, key = key.rpartition(':')
            if colon and target not in (node, name):
                continue
            try:
                found.append((key, parse_yaml(raw), f'-p {shown(item)}'))
            except yaml.YAMLError as exc:
                raise ConfigError(f'-p {shown(item)}: not a value ({_yaml_problem(exc)})') \
                    from None
        elif option == '--params-file':
            sections = read_all_sections(item)
            for section in sections:
                if '*' not in section and _last_name(section) not in NODES:
                    hint = suggestion(_last_name(section), NODES)
                    if hint:
                        raise ConfigError(f'{item}: unknown node section {shown(section)}'
                                          f'{hint}')
            found.extend((key, value, item) for section, params in sections.items()
                         if _section_applies(section, f'{namespace}/{name}')
                         for key, value in params.items())
    allowed = _allowed(node)
    values: dict[str, Any] = {}
    for key, value, where in found:
        spec = allowed.get(key)
        if key in ROS_COMMON:
            pass
        elif spec is None:
            raise ConfigError(f'{where}: {node}: unknown parameter {shown(key)}'
                              f'{suggestion(key, allowed)}')
        elif value_error(spec, value):
            raise ConfigError(f'{where}: {node}: {value_error(spec, value)}')
        values[key] = value
    check_section(node, values)
    return values
