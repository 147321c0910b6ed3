"""The final values of a node's parameters: ``--ros-args`` read as the user meant them.

rcl merges params files and ``-p`` overrides into one value per name but keeps the first type it
saw (``-p steps:=abc`` after a file with ``steps: 1200`` gives the node 1200, silently); these
functions read the same arguments in order, the later winning, and check every value against the
whole schema. Used by the nodes (``uwoc_ros.nodes.ros_params``) and by the graph runner before it
starts anything (``uwoc_ros.graph.args.check_ros_args``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import re
from typing import Any

from uwoc_ros.core.schema import SCHEMA_BY_NAME
from uwoc_ros.params import (
    NODE_PARAMETER_SPECS,
    _suggestion,
    is_known_parameter,
    known_parameter_names,
    parse_ros_value,
    read_params_sections,
)

#: The ``--ros-args`` flags that take one argument (rcl).
_ROS_FLAGS_WITH_ARGUMENT = ('-r', '--remap', '-e', '--enclave', '--log-level',
                            '--log-config-file', '--log-file-name')


def ros_argument_tokens(argv: Sequence[str]) -> list[str]:
    """The tokens of ``argv`` inside ``--ros-args`` sections (up to ``--``), as rcl sees them."""
    tokens, inside = [], False
    for token in argv:
        if token == '--ros-args':
            inside = True
        elif token == '--':
            inside = False
        elif inside:
            tokens.append(token)
    return tokens


def section_matches(section: str, node_name: str | None) -> bool:
    """Whether a params-file section applies to the node ``node_name`` (fully qualified), as
    rcl matches it: ``/**`` any number of namespace tokens, ``*`` one token; a name without
    a leading ``/`` is absolute (``channel:`` is the root namespace's channel only)."""
    if section == '/**':
        return True
    if not node_name:
        return False
    pattern = ''.join('(/[^/]+)*' if token == '**' else '/[^/]+' if token == '*'
                      else '/' + re.escape(token) for token in section.strip('/').split('/'))
    return re.fullmatch(pattern, '/' + node_name.strip('/')) is not None


def given_parameters(argv: Sequence[str], node_name: str | None = None
                     ) -> dict[str, tuple[Any, str]]:
    """The final value of every parameter given to a node, and where it came from.

    Params files (``--params-file``, the sections that match the node as rcl matches them:
    :func:`section_matches`) and overrides (``-p name:=value``) in their order, the later
    winning, as the user meant them. rcl merges the same arguments into one value per name,
    but keeps the first type it saw: ``-p steps:=abc`` after a file with ``steps: 1200``
    gives the node 1200, silently. Every file is read by :func:`read_params_sections`
    (unknown keys and sections are errors).

    Returns
    -------
    dict
        Name → (value, source): the file's path or ``-p name:=value``.

    Raises
    ------
    ValueError
        For an unreadable or unknown file content, or a ``-p`` without ``name:=value``.
    """
    given: dict[str, tuple[Any, str]] = {}
    tokens = iter(ros_argument_tokens(argv))
    for token in tokens:
        if token in _ROS_FLAGS_WITH_ARGUMENT:
            next(tokens, None)
        elif token == '--params-file':
            path = next(tokens, '')
            for section, params in read_params_sections(path).items():
                if section_matches(section, node_name):
                    given.update({name: (value, path) for name, value in params.items()})
        elif token in ('-p', '--param'):
            text = next(tokens, '')
            name, sep, value = text.partition(':=')
            node, _, name = name.rpartition(':')      # `-p node:name:=value`: that node only
            if not sep or not name:
                raise ValueError(f'-p {text!r}: expected name:=value')
            if not node or section_matches(node, node_name):
                given[name] = (parse_ros_value(value), f'-p {text}')
    return given


def given_value(name: str, value: Any) -> Any:
    """A given value as its spec reads it: ``-p cpu_affinity:=1`` is the one-CPU list '1'."""
    return str(value) if name == 'cpu_affinity' and isinstance(value, int) else value


def check_given(given: Mapping[str, tuple[Any, str]], where: str = '') -> dict[str, Any]:
    """Check given parameters (:func:`given_parameters`) against the whole schema: each name
    known, each value valid by its spec (scenario or node parameter). The plain values.

    Raises
    ------
    ValueError
        Naming the parameter and its source (file or ``-p``), and ``where`` (a node).
    """
    prefix = f'{where}: ' if where else ''
    values = {}
    for name, (value, source) in given.items():
        if not is_known_parameter(name):
            raise ValueError(f'{prefix}unknown parameter {name!r} (in {source})'
                             f'{_suggestion(name, known_parameter_names())}')
        spec = SCHEMA_BY_NAME.get(name) or NODE_PARAMETER_SPECS.get(name)
        value = given_value(name, value)
        values[name] = value if spec is None else spec.validate(value, source)
    return values
