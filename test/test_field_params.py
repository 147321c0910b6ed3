"""The field graph's node parameters (issue 14 item 8): each node declares only the ones it
uses, with descriptors from the specs (uwoc_ros/params/field_nodes.py); a bad value at start
is one line naming the node and the parameter (exit 2); a bad set is refused with the
reason, logged and counted.

Each test's nodes are on their own ROS_DOMAIN_ID (the ``ros_domain_id`` fixture).
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import pytest

from uwoc_ros.params import config_dir
from uwoc_ros.params.field_nodes import (
    FIELD_NODE_DEFAULTS,
    FIELD_NODE_PARAMETERS,
    FIELD_NODE_USES,
    FIELD_WRITABLE,
)

FIELD = str(config_dir() / 'field.yaml')
ROOT = Path(__file__).resolve().parents[1]
ROS_OWN = {'use_sim_time', 'start_type_description_service'}


@pytest.fixture
def context(ros_domain_id):
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    yield context
    rclpy.try_shutdown(context=context)


def test_every_field_parameter_has_a_valid_default_and_a_node():
    """No spec without its default (valid by the spec, but bag_dir: required) or a node."""
    for spec in FIELD_NODE_PARAMETERS:
        default = FIELD_NODE_DEFAULTS[spec.name]
        if spec.name != 'bag_dir':
            spec.validate(default)
        assert any(spec.name in names for names in FIELD_NODE_USES.values()), spec.name
    assert set(FIELD_WRITABLE) <= set(FIELD_NODE_DEFAULTS)


def test_each_field_node_declares_only_its_parameters_with_descriptors(context, tmp_path):
    """The same overrides for every node (as the graph gives them): each node lists exactly
    its own parameters (and rclpy's), typed, with a description and the spec's range."""
    from rcl_interfaces.msg import ParameterType

    from uwoc_ros.graph.field_graph import build_nodes, node_parameters

    nodes = build_nodes(context, node_parameters([FIELD], 'oracle', 3, 0, 'lockstep', True),
                        tmp_path / 'bag')
    try:
        for label, node in nodes.items():
            key = label.rsplit('/', 1)[-1]
            names = set(node._parameters) - ROS_OWN
            assert names == set(FIELD_NODE_USES[key]), (label, sorted(names))
            for name in names:
                d = node.describe_parameter(name)
                assert d.description and d.type != ParameterType.PARAMETER_NOT_SET, (label, name)
                assert d.read_only == (name not in FIELD_WRITABLE), (label, name)
        steps = nodes['world'].describe_parameter('steps')
        assert steps.integer_range[0].from_value == -1
        assert nodes['world'].get_parameter('steps').value == 3
    finally:
        for node in nodes.values():
            node.close() if hasattr(node, 'close') else None
            node.destroy_node()


def test_field_node_parameter_sets_refused_with_a_reason_and_counted(context):
    """A read-only parameter, a value out of the range: refused with the reason, logged and
    counted; a valid start_timeout_s is set."""
    from rclpy.parameter import Parameter

    from uwoc_ros.graph.field_graph import node_parameters
    from uwoc_ros.nodes.field_robot import FieldController

    node = FieldController('/robot_a', context=context, parameter_overrides=node_parameters(
        [FIELD], 'oracle', 3, 0, 'lockstep', False))
    try:
        refused = node.set_parameters([Parameter('agent', Parameter.Type.STRING, 'scanning')])
        assert not refused[0].successful and 'read-only' in refused[0].reason
        low = node.set_parameters_atomically(
            [Parameter('start_timeout_s', Parameter.Type.DOUBLE, -1.0)])
        assert not low.successful and low.reason
        assert node.parameter_refusals == 2
        ok = node.set_parameters([Parameter('start_timeout_s', Parameter.Type.DOUBLE, 5.0)])
        assert ok[0].successful and node.get_parameter('start_timeout_s').value == 5.0
        assert node.parameter_refusals == 2 and node.agent_name == 'oracle'
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, value, says', [
    ('steps', '-5', "parameter 'steps' (in /world/world): must be >= -1"),
    ('steps', 'abc', "parameter 'steps' (in /world/world): expected a number, got 'abc'"),
    ('mode', 'fast', "parameter 'mode' (in /world/world): 'fast' is not one of"),
    ('stepz', '3', '/world/world: unknown parameter(s) stepz'),
], ids=['below-range', 'wrong-type', 'not-a-choice', 'unknown'])
def test_field_node_bad_parameter_at_start_one_line_exit_2(context, name, value, says):
    """In process: a ValueError naming the node and the parameter. As a process
    (``field_entry``): that line on stderr, exit 2, no traceback."""
    from rclpy.parameter import Parameter

    from uwoc_ros.nodes.world import WorldNode

    kind = {'steps': Parameter.Type.INTEGER, 'stepz': Parameter.Type.INTEGER}.get(
        name, Parameter.Type.STRING)
    given = int(value) if kind == Parameter.Type.INTEGER and value != 'abc' else value
    if value == 'abc':
        kind = Parameter.Type.STRING
    with pytest.raises(ValueError, match=r'/world/world'):
        WorldNode(context=context, parameter_overrides=[
            Parameter('params_files', Parameter.Type.STRING_ARRAY, [FIELD]),
            Parameter(name, kind, given)])
    done = subprocess.run(
        [sys.executable, '-m', 'uwoc_ros.nodes.field_entry', 'world', '--ros-args',
         '-p', f'params_files:=["{FIELD}"]', '-p', f'{name}:={value}'],
        capture_output=True, text=True, timeout=120, env=dict(os.environ), cwd=ROOT)
    assert done.returncode == 2, done.stdout + done.stderr
    errors = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(errors) == 1 and says in errors[0], done.stderr
    assert 'Traceback' not in done.stderr
