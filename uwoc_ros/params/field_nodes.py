"""The two-robot field graph's node parameters (issue 14 item 8): specs, defaults and which
node declares which.

The field nodes (:mod:`uwoc_ros.nodes.world`, :mod:`uwoc_ros.nodes.field_robot`,
:mod:`uwoc_ros.nodes.field_recorder`) read their scenario from ``params_files`` (the
scenario schema's keys are not ROS parameters of theirs); these are their own parameters.
Each node declares only the ones it uses (:data:`FIELD_NODE_USES`), each with a descriptor
from its spec (:func:`uwoc_ros.nodes.ros_params.descriptor`); a given parameter outside
:data:`FIELD_NODE_PARAMETERS` is refused at start. Only :data:`FIELD_WRITABLE` ones can be
set while the node runs; a set is validated by the spec (refused with the reason, counted).
"""

from __future__ import annotations

from typing import Any

from uwoc_ros.contract import field_topics as ft
from uwoc_ros.core.schema import ParamSpec
from uwoc_ros.params import MODES

FIELD_NODE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('params_files', 'string_array', "the scenario's params files, read over "
              "config/paper.yaml (empty entries are dropped; none left: the package's "
              'config/field.yaml)'),
    ParamSpec('agent', 'string', 'the agent pair (core/control/agent_pairs.py; checked '
              'against the scenario at start)'),
    ParamSpec('steps', 'integer', "samples N of the run (−1: the scenario's steps)", 'sample',
              min_value=-1),
    ParamSpec('run_index', 'integer', "the run's random streams (run r of uwoc_sim)",
              min_value=0),
    ParamSpec('mode', 'string', 'lockstep (the world waits for both robots) or realtime '
              '(the world steps every Δ of the wall clock)', choices=MODES),
    ParamSpec('start_time_s', 'double', 't_0 of the stamps (t_k = t_0 + k Δ)', 's',
              min_value=0.0, exclusive_min=True),
    ParamSpec('start_timeout_s', 'double', 'longest wait for the outputs to be matched '
              '(lockstep: then the world gives up, the robot nodes go on waiting); writable '
              'while waiting', 's', min_value=0.0),
    ParamSpec('record', 'bool', 'a recorder subscribes every topic (each output waits for '
              'it)'),
    ParamSpec('diagnostics_period_s', 'double', 'period of the /diagnostics updates on the '
              'steady clock (also in lockstep)', 's', min_value=0.0, exclusive_min=True),
    ParamSpec('bag_dir', 'string', 'the bag directory (required; new or empty)'),
    ParamSpec('namespaces', 'string_array', 'the namespaces recorded (and /clock)'),
)
FIELD_NODE_SPECS: dict[str, ParamSpec] = {spec.name: spec for spec in FIELD_NODE_PARAMETERS}

#: The default of every field node parameter (bag_dir: none, the recorder requires one).
FIELD_NODE_DEFAULTS: dict[str, Any] = {
    'params_files': ('',), 'agent': 'oracle', 'steps': -1, 'run_index': 0,
    'mode': 'lockstep', 'start_time_s': 1.0, 'start_timeout_s': 120.0, 'record': True,
    'diagnostics_period_s': 1.0, 'bag_dir': '',
    'namespaces': (ft.WORLD_NAMESPACE, *ft.ROBOT_NAMESPACES),
}

_RUN = ('params_files', 'agent', 'mode', 'start_time_s', 'start_timeout_s', 'record',
        'diagnostics_period_s')
#: The parameters each field node declares (its node name → names).
FIELD_NODE_USES: dict[str, tuple[str, ...]] = {
    'world': (*_RUN, 'steps', 'run_index'),
    'estimator': _RUN,
    'controller': _RUN,
    'transmitter': ('mode', 'start_timeout_s', 'record', 'diagnostics_period_s'),
    'recorder': ('params_files', 'agent', 'steps', 'run_index', 'mode', 'bag_dir',
                 'namespaces'),
}
#: The parameters that can be set while a node runs (the rest are read once, read-only).
FIELD_WRITABLE = ('start_timeout_s',)


def field_nodes_declaring(name: str) -> tuple[str, ...]:
    """The field nodes that declare ``name``."""
    return tuple(node for node, names in FIELD_NODE_USES.items() if name in names)
