"""A field node's parameters from the specs (:mod:`uwoc_ros.params.field_nodes`).

The node is created with ``automatically_declare_parameters_from_overrides``: every value
given for it (``parameter_overrides``, params files, ``-p``) shows up as a parameter.
:func:`declare_field_parameters` refuses a given name that is no field node parameter,
declares the ones the node uses with their descriptors (type, range, description; read-only
but for :data:`~uwoc_ros.params.field_nodes.FIELD_WRITABLE`) and a value validated by the
spec (given, else the default), and undeclares the given ones it does not use.
:func:`validate_set` is the node's set-parameters callback.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

from uwoc_ros.nodes.ros_params import descriptor, is_ros_parameter, plain_value, to_ros_value
from uwoc_ros.params.field_nodes import (
    FIELD_NODE_DEFAULTS,
    FIELD_NODE_SPECS,
    FIELD_NODE_USES,
    FIELD_WRITABLE,
)


def declare_field_parameters(node, key: str) -> dict[str, Any]:
    """Declare the parameters of field node ``key`` (``world``, ``estimator``, …) on
    ``node``; their validated values.

    Raises
    ------
    ValueError
        Naming the node and the parameter: an unknown one, or a value its spec refuses.
    """
    where = node.get_fully_qualified_name()
    given = {name: param.value for name, param in node.get_parameters_by_prefix('').items()
             if not is_ros_parameter(name)}
    unknown = sorted(set(given) - set(FIELD_NODE_SPECS))
    if unknown:
        raise ValueError(f'{where}: unknown parameter(s) {", ".join(unknown)} (the field '
                         'node parameters: docs/graph.md)')
    values = {}
    for name in FIELD_NODE_USES[key]:
        spec = FIELD_NODE_SPECS[name]
        raw = given.get(name, FIELD_NODE_DEFAULTS[name])
        validated = spec.validate(plain_value(raw), source=where)
        if node.has_parameter(name):
            node.undeclare_parameter(name)          # declared from the overrides, untyped
        try:
            node.declare_parameter(name, to_ros_value(spec, validated),
                                   descriptor(spec, read_only=name not in FIELD_WRITABLE),
                                   ignore_override=True)
        except (InvalidParameterTypeException, InvalidParameterValueException) as error:
            raise ValueError(f'{where}: parameter {name!r}: {error}') from error
        values[name] = validated
    for name in given:
        if name not in values:
            node.undeclare_parameter(name)
    return values


def validate_set(params: Iterable) -> SetParametersResult:
    """A set of field node parameters: each value checked by its spec (the reason on a
    refusal). rclpy has already checked the descriptor (read-only, type, range)."""
    for param in params:
        spec = FIELD_NODE_SPECS.get(param.name)
        if spec is None:
            continue                                  # rclpy's own (use_sim_time, ...)
        try:
            spec.validate(plain_value(param.value))
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
    return SetParametersResult(successful=True)
