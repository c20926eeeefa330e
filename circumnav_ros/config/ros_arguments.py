"""
``--ros-args`` of a node executable, read by the package's rules before rclpy starts.

Params files (``--params-file``, wildcard sections included) and ``-p`` in the order rcl
reads them, with ``-r __node:=`` / ``-r __ns:=`` honoured: a node refuses a bad argument
with one line instead of an rcl traceback.
"""
from __future__ import annotations

from typing import Any, Sequence

import yaml

from circumnav_ros.config.params_file import (check_section, ConfigError, node_parameters,
                                              NODES, parse_yaml, read_all_sections,
                                              ROS_COMMON, section_node, yaml_problem)
from circumnav_ros.core.params import shown, suggestion, value_error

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
                raise ConfigError(f'-p {shown(item)}: not a value ({yaml_problem(exc)})') \
                    from None
        elif option == '--params-file':
            sections = read_all_sections(item)
            for section in sections:
                if '*' not in section and section_node(section) not in NODES:
                    hint = suggestion(section_node(section), NODES)
                    if hint:
                        raise ConfigError(f'{item}: unknown node section {shown(section)}'
                                          f'{hint}')
            found.extend((key, value, item) for section, params in sections.items()
                         if _section_applies(section, f'{namespace}/{name}')
                         for key, value in params.items())
    allowed = node_parameters(node)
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
