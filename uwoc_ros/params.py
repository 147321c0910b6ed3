"""Params files, the packaged configuration and the nodes' parameters (pure data).

The scenario schema and its typed configuration are pure (:mod:`uwoc_ros.core.schema`); this
module is where files are read and where the nodes' parameters are named:

* :func:`read_params_file` flattens a ROS 2 params file as rcl does; :func:`load_scenario`
  merges ``config/paper.yaml``, the user's files and overrides into a validated scenario;
* :func:`config_dir` finds ``config/`` (``$UWOC_CONFIG_DIR``, else the ament index, else the
  source tree); :func:`packaged_defaults` are a node's defaults (no numbers in code);
* :data:`NODE_PARAMETERS` are the node-specific parameter specs, :data:`NODE_PARAMETER_NAMES`
  and :data:`SCENARIO_KEYS_OF` say which node declares which (each node declares only what it
  uses), :func:`unknown_parameters` checks names against the whole schema (the nodes at
  start and the graph runner before it starts anything).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
import os
from pathlib import Path
import sys
from typing import Any

import yaml

from uwoc_ros.contract.topics import NODES
from uwoc_ros.core.safety import MISSING_COMMAND_POLICIES
from uwoc_ros.core.schema import (
    CONTROLLER_NAMES,
    DELEGATED_PREFIXES,
    SCENARIO_SCHEMA,
    SCHEMA_BY_NAME,
    ParamSpec,
    Scenario,
    flatten_params,
    scenario_from_params,
)
from uwoc_ros.core.world.motion import MOTION_KINDS


def read_params_file(path: str | Path, node_name: str | None = None) -> dict[str, Any]:
    """Read the parameters a node would get from a ROS 2 params file.

    Parameters
    ----------
    path : str or Path
        The YAML file.
    node_name : str, optional
        Fully qualified or plain node name; its section is merged over ``/**``.

    Returns
    -------
    dict
        Flat mapping of dotted parameter names to values.

    Raises
    ------
    ValueError
        If the file cannot be read or is not in the params-file layout.
    """
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ValueError(f'{path}: cannot read params file: {error}') from error
    if not isinstance(document, Mapping):
        raise ValueError(f'{path}: a params file is a mapping of node names to sections')
    flat: dict[str, Any] = {}
    sections = ['/**']
    if node_name:
        plain = node_name.rsplit('/', 1)[-1]
        sections += [plain, f'/**/{plain}', node_name]
    for section in sections:
        body = document.get(section)
        if body is None:
            continue
        if not isinstance(body, Mapping) or 'ros__parameters' not in body:
            raise ValueError(f'{path}: section {section!r} has no ros__parameters mapping')
        params = body['ros__parameters']
        if not isinstance(params, Mapping):
            raise ValueError(f'{path}: {section}.ros__parameters must be a mapping')
        flat.update(flatten_params(params))
    return flat


# ---- the packaged configuration ---------------------------------------------------------------

#: Environment variable naming a config directory to use instead of the packaged one.
CONFIG_DIR_ENV = 'UWOC_CONFIG_DIR'
PAPER_CONFIG = 'paper.yaml'
GRAPH_CONFIG = 'graph.yaml'
PACKAGE = 'uwoc_ros'


def _config_candidates() -> list[Path]:
    """Where the config directory may be: the ament index, the source tree, sys.prefix."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(PACKAGE)) / 'config')
    except (ImportError, LookupError, OSError, ValueError):
        pass   # not installed in the ament index (or AMENT_PREFIX_PATH unset)
    candidates.append(Path(__file__).resolve().parents[1] / 'config')
    candidates.append(Path(sys.prefix) / 'share' / PACKAGE / 'config')
    return candidates


def config_dir() -> Path:
    """The directory holding ``paper.yaml`` and ``graph.yaml``.

    ``$UWOC_CONFIG_DIR`` if set; else the package's share directory in the ament index
    (``get_package_share_directory('uwoc_ros')``: a colcon or ``pip install .`` install), else
    the source tree's ``config/``, else ``sys.prefix/share/uwoc_ros/config``.

    Raises
    ------
    ValueError
        If ``$UWOC_CONFIG_DIR`` has no ``paper.yaml``, or no candidate has one (lists them).
    """
    override = os.environ.get(CONFIG_DIR_ENV)
    if override:
        path = Path(override)
        if not (path / PAPER_CONFIG).is_file():
            raise ValueError(f'{CONFIG_DIR_ENV}={override}: no {PAPER_CONFIG} there')
        return path
    candidates = _config_candidates()
    for candidate in candidates:
        if (candidate / PAPER_CONFIG).is_file():
            return candidate
    raise ValueError(f'{PAPER_CONFIG} not found in ' + ', '.join(str(c) for c in candidates)
                     + f' (set {CONFIG_DIR_ENV})')


def default_params_path() -> Path:
    """Path of the embedded default scenario, ``config/paper.yaml``."""
    return config_dir() / PAPER_CONFIG


def graph_params_path() -> Path:
    """Path of the node parameters' defaults, ``config/graph.yaml``."""
    return config_dir() / GRAPH_CONFIG


def packaged_defaults(node_name: str) -> dict[str, Any]:
    """Defaults of a node: ``config/paper.yaml`` merged with ``config/graph.yaml``."""
    defaults = read_params_file(default_params_path(), node_name)
    graph = graph_params_path()
    if graph.is_file():
        defaults.update(read_params_file(graph, node_name))
    return defaults


# ---- the nodes' parameters --------------------------------------------------------------------

#: Timing modes of a graph (``mode``).
MODES = ('lockstep', 'realtime')
#: Executors of a node (``executor``) and of the container (``uwoc_container --executor``).
EXECUTORS = ('events', 'single')
#: Parameters rclpy itself declares on every node (not ours to check).
ROS_PARAMETERS = ('use_sim_time', 'start_type_description_service')
ROS_PARAMETER_PREFIXES = ('qos_overrides.',)

#: Node-specific parameters (beyond the scenario schema), each once; defaults in
#: config/graph.yaml. Which node declares which: :data:`NODE_PARAMETER_NAMES`.
NODE_PARAMETERS: tuple[ParamSpec, ...] = (
    # every node (the base class uses them)
    ParamSpec('mode', 'string', 'timing mode: lockstep (sim time /clock from the channel, '
              'step k+1 only after command k) or realtime (wall-clock period Δ)',
              choices=MODES),
    ParamSpec('heartbeat_period_s', 'double', "period of every node's steady-clock timer "
              '(diagnostics, signal handling)', 's', min_value=0.0, exclusive_min=True),
    ParamSpec('ack_timeout_s', 'double', 'on exit, wait at most this long until every '
              'published message is acknowledged by its subscribers', 's', min_value=0.0),
    ParamSpec('executor', 'string', 'executor of the node: single (rclpy '
              'SingleThreadedExecutor) or events (rclpy.experimental.EventsExecutor, faster; '
              'the recorder always uses single)', choices=EXECUTORS),
    ParamSpec('expected_nodes', 'string_array', 'nodes of the pair: a node subscribes to its '
              'inputs only once its outputs are matched by the expected subscribers, and the '
              'channel starts step 0 only when all are matched, so nothing of the run is lost',
              choices=NODES),
    ParamSpec('start_timeout_s', 'double', 'wait at most this long for the expected matches '
              '(then go on, with a warning)', 's', min_value=0.0),
    ParamSpec('cpu_affinity', 'string', "CPUs the node's process may run on, as taskset "
              "lists them ('1', '0,2-3'; empty: unchanged); applied to every thread at start "
              '(separate processes only: a container process keeps its own)'),
    ParamSpec('autostart', 'bool', 'a managed (lifecycle) node configures and activates '
              'itself at start (true: a node started by hand); false: it waits unconfigured '
              'for its lifecycle services (the graph runner drives configure, then activate, '
              'of the whole pair)'),
    # some nodes
    ParamSpec('start_time_s', 'double', 'time t_0 of sample 0 in lockstep (sim time); '
              't_k = t_0 + k Δ', 's', min_value=0.0, exclusive_min=True),
    ParamSpec('deferred_publish_s', 'double', 'what a node publishes only for the record '
              "(the channel's truth, the per-step figures and diagnostics) goes out this long "
              'after it was produced, so that the loop does not wait for it', 's', min_value=0.0),
    # transmitter
    ParamSpec('motion.kind', 'string', 'transmitter bearing schedule (core/world/motion.py)',
              choices=MOTION_KINDS),
    ParamSpec('motion.start_step', 'integer', 'first step of the motion', 'step', min_value=0),
    ParamSpec('motion.amplitude_rad', 'double', 'step height / sine amplitude', 'rad'),
    ParamSpec('motion.rate_rad_per_step', 'double', 'ramp slope', 'rad/step'),
    ParamSpec('motion.period_steps', 'double', 'sine period', 'step', min_value=0.0,
              exclusive_min=True),
    # channel
    ParamSpec('command_timeout_s', 'double', 'lockstep: wall-clock wait for command k '
              'before step k+1 applies the last command (a deadline miss)', 's',
              min_value=0.0, exclusive_min=True),
    ParamSpec('exit_when_done', 'bool', 'exit after the last step (the graph runner then '
              'stops the other nodes)'),
    ParamSpec('start_not_before_unix_s', 'double', 'step 0 not before this wall-clock time '
              '(Unix seconds; 0: as soon as the graph is ready): pairs started one after '
              'the other begin their loops together', 's', min_value=0.0),
    ParamSpec('missing_command.hold_steps', 'integer', 'a step without its command (a '
              'deadline miss) repeats the last applied command up to this many times in '
              'a row, then missing_command.policy applies', 'step', min_value=0),
    ParamSpec('missing_command.policy', 'string', 'actuator timeout: hold (repeat the last '
              'command), zero (u = 0) or brake (u = −clip(x3, ±u_max) on the true state); '
              'core/safety.missing_command', choices=MISSING_COMMAND_POLICIES),
    # fault injection (issue 6, core/safety.py FaultPlan); 0 steps: off
    ParamSpec('fault.vd_nan_start_step', 'integer', 'fault injection: first sample whose '
              'Vd is replaced by NaN', 'step', min_value=0),
    ParamSpec('fault.vd_nan_steps', 'integer', 'fault injection: number of NaN samples '
              '(0: none)', 'step', min_value=0),
    ParamSpec('fault.fade_start_step', 'integer', 'fault injection: first sample of a '
              'signal fade', 'step', min_value=0),
    ParamSpec('fault.fade_steps', 'integer', 'fault injection: fade length (0: none)',
              'step', min_value=0),
    ParamSpec('fault.fade_gain', 'double', 'fault injection: factor on Vd inside the fade',
              '-', min_value=0.0),
    # estimator
    ParamSpec('validation.vd_min_v', 'double', 'lowest plausible Vd (more negative: '
              'rejected as negative beyond noise)', 'V'),
    ParamSpec('validation.vd_max_v', 'double', 'highest plausible Vd (above: rejected)',
              'V', min_value=0.0, exclusive_min=True),
    ParamSpec('validation.psi_tolerance_rad', 'double', 'allowed difference of ψ from the '
              'scan sequence', 'rad', min_value=0.0),
    ParamSpec('checkpoint_path', 'string', "file of the estimator's last (x̂, P), written "
              'every heartbeat; a restarted estimator starts from it (empty: from the '
              'prior)'),
    ParamSpec('checkpoint_max_gap_steps', 'integer', 'use the checkpoint only if the first '
              'sample after a restart is at most this many steps newer', 'step',
              min_value=0),
    # controller
    ParamSpec('controller', 'string', 'active controller, switchable at run time '
              '(initialised from controller.name)', choices=CONTROLLER_NAMES),
    ParamSpec('controller_checkpoint_path', 'string', "file of the controller's memory "
              '(PID integral, MPC warm start, transfer offset; Controller.state), written '
              'after every command; a restarted controller continues from it (empty: off)'),
    ParamSpec('controller_checkpoint_max_gap_steps', 'integer', 'use the controller '
              'checkpoint only if the first estimate after a restart is at most this many '
              'steps newer', 'step', min_value=0),
    ParamSpec('stale_estimate_timeout_s', 'double', 'no estimate for this long (steady '
              'clock): send the safe command u = −clip(x̂3, ±u_max) on the propagated '
              'last estimate, once per timeout, until estimates return', 's',
              min_value=0.0, exclusive_min=True),
    # recorder
    ParamSpec('bag_dir', 'string', 'bag directory to create (empty: '
              '$ROS_HOME/bags/<namespace>_<date>)'),
    ParamSpec('discovery_period_s', 'double', 'period of topic discovery', 's',
              min_value=0.0, exclusive_min=True),
    ParamSpec('chunk_size', 'integer', 'MCAP chunk size (small: a SIGKILL loses little)',
              'byte', min_value=1),
    ParamSpec('flush_interval_s', 'double', 'flush the bag to the OS at least this often',
              's', min_value=0.0, exclusive_min=True),
)
NODE_PARAMETER_SPECS: dict[str, ParamSpec] = {spec.name: spec for spec in NODE_PARAMETERS}

#: Node parameters every node declares (the base class uses them).
COMMON_NODE_PARAMETERS = ('mode', 'heartbeat_period_s', 'ack_timeout_s', 'executor',
                          'expected_nodes', 'start_timeout_s', 'cpu_affinity', 'autostart')
#: Which node declares which node parameters (beyond :data:`COMMON_NODE_PARAMETERS`) and which
#: scenario parameters it uses (names, or prefixes ending in '.'). A node declares only these;
#: the rest of its scenario comes from the packaged defaults and is not used by it.
NODE_PARAMETER_NAMES: dict[str, tuple[str, ...]] = {
    'transmitter': ('start_time_s', 'motion.'),
    'channel': ('start_time_s', 'deferred_publish_s', 'command_timeout_s', 'exit_when_done',
                'start_not_before_unix_s', 'missing_command.', 'fault.'),
    'estimator': ('start_time_s', 'deferred_publish_s', 'validation.', 'checkpoint_path',
                  'checkpoint_max_gap_steps'),
    'controller': ('start_time_s', 'deferred_publish_s', 'controller',
                   'controller_checkpoint_path', 'controller_checkpoint_max_gap_steps',
                   'stale_estimate_timeout_s'),
    'recorder': ('bag_dir', 'discovery_period_s', 'chunk_size', 'flush_interval_s'),
}
SCENARIO_KEYS_OF: dict[str, tuple[str, ...]] = {
    'transmitter': ('sample_period_s', 'setpoint.', 'link.'),
    'channel': ('sample_period_s', 'steps', 'seed', 'plant.', 'scan.', 'controller.u_max'),
    'estimator': ('sample_period_s', 'scan.', 'estimator.'),
    'controller': ('sample_period_s', 'steps', 'setpoint.', 'link.', 'controller.'),
    'recorder': (),
}


def _selected(name: str, selectors: tuple[str, ...]) -> bool:
    return any(name == s or (s.endswith('.') and name.startswith(s)) for s in selectors)


def node_specs(node: str) -> tuple[ParamSpec, ...]:
    """The node parameters ``node`` declares (the common ones first).

    Raises
    ------
    ValueError
        For an unknown node (lists the nodes).
    """
    if node not in NODE_PARAMETER_NAMES:
        raise ValueError(f'unknown node {node!r}; nodes: {", ".join(NODES)}')
    own = NODE_PARAMETER_NAMES[node]
    return tuple(spec for spec in NODE_PARAMETERS if spec.name in COMMON_NODE_PARAMETERS
                 or _selected(spec.name, own))


def scenario_specs(node: str) -> tuple[ParamSpec, ...]:
    """The scenario parameters ``node`` uses, i.e. declares."""
    if node not in SCENARIO_KEYS_OF:
        raise ValueError(f'unknown node {node!r}; nodes: {", ".join(NODES)}')
    return tuple(spec for spec in SCENARIO_SCHEMA if _selected(spec.name, SCENARIO_KEYS_OF[node]))


def nodes_declaring(name: str) -> tuple[str, ...]:
    """The nodes that declare parameter ``name`` (scenario or node parameter)."""
    return tuple(node for node in NODES
                 if any(spec.name == name for spec in node_specs(node) + scenario_specs(node)))


def is_known_parameter(name: str) -> bool:
    """Whether ``name`` is a parameter of the whole schema: scenario, delegated
    (``controller.mpc.*``, validated by its module), node parameter, or rclpy's own."""
    return (name in SCHEMA_BY_NAME or name.startswith(DELEGATED_PREFIXES)
            or name in NODE_PARAMETER_SPECS or name in ROS_PARAMETERS
            or name.startswith(ROS_PARAMETER_PREFIXES))


def unknown_parameters(names: Iterable[str]) -> list[str]:
    """The names that are no parameter of the whole schema (sorted)."""
    return sorted(name for name in set(names) if not is_known_parameter(name))


def check_params_file(path: str | Path, node_name: str | None = None) -> dict[str, Any]:
    """Read a params file and check every key against the whole schema; its flat content.

    Raises
    ------
    ValueError
        Naming the file and the unknown keys (or why the file cannot be read).
    """
    flat = read_params_file(path, node_name)
    unknown = unknown_parameters(flat)
    if unknown:
        raise ValueError(f'unknown parameter(s) {", ".join(unknown)} in {path} (not in the '
                         'scenario schema nor a node parameter: see docs/graph.md)')
    return flat


# ---- the scenario -----------------------------------------------------------------------------

def load_params(paths: Sequence[str | Path] = (), overrides: Mapping[str, Any] | None = None,
                node_name: str | None = None) -> dict[str, Any]:
    """Merge the default scenario, params files (later wins) and overrides, unvalidated.

    Every key of a user file must be known to the whole schema (a typo is reported with the
    file that holds it); node parameters (e.g. ``command_timeout_s`` in a file also given to
    the graph) are left out of the scenario.
    """
    params = read_params_file(default_params_path(), node_name)
    for path in paths:
        for name, value in read_params_file(path, node_name).items():
            if not is_known_parameter(name):
                raise ValueError(f'unknown parameter {name!r} in {path}')
            if name in SCHEMA_BY_NAME or name.startswith(DELEGATED_PREFIXES):
                params[name] = value
    if overrides:
        params.update(overrides)
    return params


def load_scenario(paths: Sequence[str | Path] = (),
                  overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Load and validate a scenario: ``config/paper.yaml``, then ``paths``, then ``overrides``.

    Raises
    ------
    ValueError
        Naming the file and key at fault.
    """
    source = ', '.join(str(p) for p in paths) or str(default_params_path())
    return scenario_from_params(load_params(paths, overrides), source)
