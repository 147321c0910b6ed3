"""ROS 2 parameters from the specs: descriptors, values in rclpy's types, the declaration.

A node is created with ``automatically_declare_parameters_from_overrides``: rcl reads its
params files and ``-p`` arguments once, and every value given for the node shows up as a
parameter (the public ``get_parameters_by_prefix``). :class:`NodeParameters` then checks every
given name against the whole schema (:func:`uwoc_ros.params.unknown_parameters`), declares
the parameters the node uses, each with its descriptor (type, range, unit, description) and a
value validated by its spec (given, else the packaged default), and undeclares the given ones
it does not use, so each node lists only its own.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
import math
import sys
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

from uwoc_ros.core.schema import ParamSpec
from uwoc_ros.params import ROS_PARAMETER_PREFIXES, ROS_PARAMETERS, unknown_parameters
from uwoc_ros.params.ros_args import check_given, given_parameters

_ROS_TYPES = {
    'double': ParameterType.PARAMETER_DOUBLE,
    'integer': ParameterType.PARAMETER_INTEGER,
    'bool': ParameterType.PARAMETER_BOOL,
    'string': ParameterType.PARAMETER_STRING,
    'double_array': ParameterType.PARAMETER_DOUBLE_ARRAY,
    'integer_array': ParameterType.PARAMETER_INTEGER_ARRAY,
    'string_array': ParameterType.PARAMETER_STRING_ARRAY,
}
_INT64_MAX = 2**63 - 1


def descriptor(spec: ParamSpec, read_only: bool = False) -> ParameterDescriptor:
    """A ParameterDescriptor from a spec: type, description with unit, range, read-only."""
    text = spec.description
    if spec.unit and spec.unit != '-':
        text += f' [{spec.unit}]'
    if spec.choices:
        text += f' (one of {", ".join(spec.choices)})'
    if spec.length:
        text += f' ({spec.length} elements)'
    d = ParameterDescriptor(name=spec.name, type=_ROS_TYPES[spec.type], description=text,
                            read_only=read_only)
    if spec.min_value is not None or spec.max_value is not None:
        d.additional_constraints = (
            ('> ' if spec.exclusive_min else '>= ') + f'{spec.min_value}'
            if spec.min_value is not None else '') + (
            f', <= {spec.max_value}' if spec.max_value is not None else '')
        if spec.type == 'double':
            d.floating_point_range = [FloatingPointRange(
                from_value=float(spec.min_value if spec.min_value is not None else -math.inf),
                to_value=float(spec.max_value if spec.max_value is not None else math.inf),
                step=0.0)]
        elif spec.type == 'integer':
            d.integer_range = [IntegerRange(
                from_value=int(spec.min_value if spec.min_value is not None else -_INT64_MAX),
                to_value=int(spec.max_value if spec.max_value is not None else _INT64_MAX),
                step=0)]
    return d


def to_ros_value(spec: ParamSpec, value: Any) -> Any:
    """A validated value in the Python type rclpy expects for the spec's ROS type."""
    if spec.type == 'double':
        return float(value)
    if spec.type == 'integer':
        return int(value)
    if spec.type == 'double_array':
        return [float(v) for v in value]
    if spec.type == 'integer_array':
        return [int(v) for v in value]
    if spec.type == 'string_array':
        return [str(v) for v in value]
    return value


def plain_value(value: Any) -> Any:
    """A parameter value with arrays as tuples (as the core's validated params)."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    return tuple(value)


def command_line(node) -> list[str]:
    """The arguments rcl read a node's parameters from: the node's own ``cli_ros_args`` (the
    container sets them), else the process's ``sys.argv``."""
    own = getattr(node, 'cli_ros_args', None)
    return list(sys.argv if own is None else own)


def is_ros_parameter(name: str) -> bool:
    """A parameter rclpy declares itself (``use_sim_time`` …): not ours to manage."""
    return name in ROS_PARAMETERS or name.startswith(ROS_PARAMETER_PREFIXES)


class NodeParameters:
    """The parameters of one node: what was given, the packaged defaults, the declaration.

    Parameters
    ----------
    node : rclpy.node.Node
        Created with ``automatically_declare_parameters_from_overrides=True``.
    defaults : mapping
        The packaged defaults of the node (:func:`uwoc_ros.params.packaged_defaults`).
    argv : sequence of str, optional
        The node's command line (its ``--ros-args``): the params files and ``-p`` in it
        give the final values (:func:`uwoc_ros.params.ros_args.given_parameters`), checked here.

    Raises
    ------
    ValueError
        If a given parameter is unknown to the whole schema or its final value is invalid
        (names the node, the key and the file or ``-p`` it came from).
    """

    def __init__(self, node, defaults: Mapping[str, Any],
                 argv: Sequence[str] | None = None) -> None:
        self.node = node
        self.defaults = dict(defaults)
        self.given = {name: param.value for name, param in
                      node.get_parameters_by_prefix('').items() if not is_ros_parameter(name)}
        if argv is not None:
            # the final values as given (rcl keeps the first type it saw: `-p steps:=abc`
            # after a file with `steps: 1200` would give 1200), each checked by its spec
            name = node.get_fully_qualified_name()
            final = check_given(given_parameters(argv, name), name)
            self.given.update({key: value for key, value in final.items()
                               if not is_ros_parameter(key)})
        unknown = unknown_parameters(self.given)
        if unknown:
            raise ValueError(f'{node.get_fully_qualified_name()}: unknown parameter(s) '
                             f'{", ".join(unknown)} (not in the scenario schema nor a node '
                             'parameter: see docs/graph.md)')
        self.declared: set[str] = set()

    def value(self, name: str) -> Any:
        """The value given for ``name`` (params files, ``-p``), else the packaged default.

        Raises
        ------
        ValueError
            If neither exists.
        """
        if name in self.given:
            return self.given[name]
        if name in self.defaults:
            return self.defaults[name]
        raise ValueError(f'{self.node.get_name()}: parameter {name!r} has no value (not in '
                         f'--params-file, -p, or the packaged config)')

    def declare(self, spec: ParamSpec, read_only: bool = False, value: Any = None) -> Any:
        """Declare ``spec`` with its descriptor; the value is validated by the spec.

        Raises
        ------
        ValueError
            If the value does not satisfy the spec (or rclpy refuses it), naming the node.
        """
        node = self.node
        raw = self.value(spec.name) if value is None else value
        validated = spec.validate(plain_value(raw), source=node.get_fully_qualified_name())
        if node.has_parameter(spec.name):
            node.undeclare_parameter(spec.name)      # declared from the overrides, untyped
        try:
            node.declare_parameter(spec.name, to_ros_value(spec, validated),
                                   descriptor(spec, read_only), ignore_override=True)
        except (InvalidParameterTypeException, InvalidParameterValueException) as error:
            raise ValueError(f'{node.get_fully_qualified_name()}: parameter {spec.name!r}: '
                             f'{error}') from error
        self.declared.add(spec.name)
        return validated

    def declare_untyped(self, name: str, description: str) -> None:
        """Keep a given parameter that its owner validates later (e.g. ``controller.mpc.*``),
        with a description."""
        node = self.node
        value = self.value(name)
        if node.has_parameter(name):
            node.undeclare_parameter(name)
        node.declare_parameter(name, value, ParameterDescriptor(
            name=name, dynamic_typing=True, description=description), ignore_override=True)
        self.declared.add(name)

    def undeclare_unused(self) -> list[str]:
        """Undeclare every given parameter the node did not declare itself; their names."""
        unused = sorted(name for name in self.given if name not in self.declared)
        for name in unused:
            self.node.undeclare_parameter(name)
        return unused

    def given_names(self, select: Callable[[str], bool]) -> list[str]:
        """The given names (sorted) for which ``select(name)``."""
        return sorted(name for name in self.given if select(name))

    def values(self, names: Iterable[str]) -> dict[str, Any]:
        """Current values of declared parameters as plain values (arrays as tuples)."""
        return {name: plain_value(self.node.get_parameter(name).value) for name in names}


def one_line(error: Exception | str) -> str:
    """An error message on one line (rcl's and YAML's messages span several)."""
    text = ' '.join(str(error).split())
    return text.split(', at /')[0]         # rcl appends its C source locations
