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
import difflib
import os
from pathlib import Path
import re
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


class _RosLoader(yaml.SafeLoader):
    """YAML as rcl reads a params file or a ``-p`` value: ``1e-3`` is a number (PyYAML's
    YAML 1.1 resolver wants a dot), the rest as :class:`yaml.SafeLoader`."""


_RosLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$'), list('-+0123456789'))


def parse_ros_value(text: str) -> Any:
    """A ``-p name:=value`` value as rcl reads it (YAML: ``abc``, ``3``, ``[1.0, 2.0]``)."""
    try:
        return yaml.load(text, Loader=_RosLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError:
        return text


def _suggestion(name: str, candidates: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.75)
    return f" (did you mean '{close[0]}'?)" if close else ''


def _check_section(path: Path, section: Any) -> None:
    """A section names ``/**`` or a node of the graph (``channel``, ``/**/channel``,
    ``/pair1/channel``, ``/pair1/*``); anything else applies to no node (a typo)."""
    last = str(section).rstrip('/').rsplit('/', 1)[-1]
    if isinstance(section, str) and last in ('*', '**', *NODES):
        return
    raise ValueError(f'{path}: section {section!r} names no node of the graph (nodes: '
                     f'{", ".join(NODES)}){_suggestion(last, NODES)}')


def read_params_sections(path: str | Path) -> dict[str, dict[str, Any]]:
    """The sections of a ROS 2 params file, each flat, checked as
    :func:`read_params_file` says (in the file's order).

    Raises
    ------
    ValueError
        If the file cannot be read, is not in the params-file layout, or has an unknown
        section or key.
    """
    path = Path(path)
    try:
        document = yaml.load(path.read_text(), Loader=_RosLoader)  # noqa: S506 - safe loader
    except (OSError, yaml.YAMLError) as error:
        raise ValueError(f'{path}: cannot read params file: {error}') from error
    if not isinstance(document, Mapping) or not document:
        raise ValueError(f'{path}: not a ROS 2 params file (a mapping of node names, e.g. '
                         "'/**', to sections with ros__parameters)")
    sections: dict[str, dict[str, Any]] = {}
    for section, body in document.items():
        if not isinstance(body, Mapping) or 'ros__parameters' not in body:
            raise ValueError(f'{path}: not a ROS 2 params file: section {section!r} has no '
                             "ros__parameters mapping (expected '/**:' or a node name, then "
                             "'ros__parameters:')")
        params = body['ros__parameters']
        if not isinstance(params, Mapping):
            raise ValueError(f'{path}: {section}.ros__parameters must be a mapping')
        _check_section(path, section)
        sections[section] = flatten_params(params)
        for name in sorted(sections[section]):
            if not is_known_parameter(name):
                raise ValueError(f'unknown parameter {name!r} in {path}'
                                 f'{_suggestion(name, known_parameter_names())} (not in the '
                                 'scenario schema nor a node parameter: see docs/graph.md)')
    return sections


def read_params_file(path: str | Path, node_name: str | None = None) -> dict[str, Any]:
    """Read the parameters a node would get from a ROS 2 params file.

    Every section must name ``/**`` or a node of the graph and hold a ``ros__parameters``
    mapping, and every key of every section must be a parameter of the whole schema (a typo
    is reported with the file, the key and the closest name).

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
        If the file cannot be read, is not in the params-file layout, or has an unknown key.
    """
    sections = read_params_sections(path)
    selected = ['/**']
    if node_name:
        plain = node_name.rsplit('/', 1)[-1]
        selected += [plain, f'/**/{plain}', node_name]
    flat: dict[str, Any] = {}
    for section in selected:
        flat.update(sections.get(section, {}))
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
              '(keeps the executor waking up: signal handling)', 's', min_value=0.0,
              exclusive_min=True),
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
    ParamSpec('robot', 'string', "the node's robot: the prefix of its frame_ids "
              '(<robot>/gimbal, REP-105 style) and the hardware_id of its /diagnostics '
              'statuses (empty: <namespace>/receiver, or <namespace>/transmitter for the '
              'transmitter)'),
    ParamSpec('diagnostics_period_s', 'double', 'period of the /diagnostics updates on the '
              'steady clock (also in lockstep)', 's', min_value=0.0, exclusive_min=True),
    ParamSpec('cpu_affinity', 'string', "CPUs the node's process may run on, as taskset "
              "lists them ('1', '0,2-3'; empty: unchanged); applied to every thread at start "
              '(separate processes only: a container process keeps its own)'),
    ParamSpec('nice', 'integer', "niceness added to every thread of the node's process at "
              'start (0: unchanged; lower priority only, no privilege needed): the nodes off '
              "the loop, so that they do not delay the loop's wake-ups (separate processes "
              'only)', min_value=0, max_value=19),
    ParamSpec('autostart', 'bool', 'a managed (lifecycle) node configures and activates '
              'itself at start (true: a node started by hand); false: it waits unconfigured '
              'for its lifecycle services (the graph runner drives configure, then activate, '
              'of the whole pair)'),
    # some nodes
    ParamSpec('start_time_s', 'double', 'time t_0 of sample 0 in lockstep (sim time); '
              't_k = t_0 + k Δ', 's', min_value=0.0, exclusive_min=True),
    ParamSpec('deferred_publish_s', 'double', 'what a node publishes only for the record '
              "(the channel's truth, the per-step figures on <node>/step) goes out this long "
              'after it was produced, so that the loop does not wait for it (in real time at '
              'least half a sample period: between two samples, with the 1 Hz health update)',
              's', min_value=0.0),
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
    ParamSpec('actuator.hard_limit', 'double', "the actuator's own bound: a received command "
              'that is not finite or beyond ±hard_limit is never applied (rejected, counted '
              'by reason; the step counts as missing its command); must be >= controller.u_max, '
              'whose violations are applied and counted', 'rad/step²', min_value=0.0,
              exclusive_min=True),
    ParamSpec('channel_checkpoint_path', 'string', "file of the channel's run (step, true "
              'state, generator state, counters), written after every sample; a restarted '
              'channel continues the run from it (empty: '
              '$ROS_HOME/uwoc/checkpoints/<namespace>/channel.json; off: none)'),
    ParamSpec('channel_checkpoint_max_age_s', 'double', 'continue a run from the channel '
              'checkpoint only if it was written at most this long ago (wall clock)', 's',
              min_value=0.0),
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
              'every step; a restarted estimator starts from it (empty: '
              '$ROS_HOME/uwoc/checkpoints/<namespace>/estimator.json; off: none, a restart '
              'starts from the prior)'),
    ParamSpec('checkpoint_max_gap_steps', 'integer', 'use the checkpoint only if the first '
              'sample after a restart is at most this many steps newer', 'step',
              min_value=0),
    ParamSpec('restart_rate_variance', 'double', 'a restart in the middle of a lockstep run '
              'without a usable checkpoint starts from the prior with x̂3 = 0 and this P33 '
              '(core/safety.py blind_restart_prior)', '(rad/step)²', min_value=0.0,
              exclusive_min=True),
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
    ParamSpec('covariance_gate.max_rate_variance', 'double', 'an estimate whose P33 exceeds '
              'this is not acted on (safe command on the last trusted estimate instead), once '
              'an estimate was trusted in this run (the cold start from P0 is not gated)',
              '(rad/step)²', min_value=0.0, exclusive_min=True),
    ParamSpec('covariance_gate.max_bearing_variance', 'double', 'the same for P22', 'rad²',
              min_value=0.0, exclusive_min=True),
    # recorder
    ParamSpec('robots', 'string', 'the robots whose /diagnostics statuses the recorder '
              'keeps (by hardware_id), comma-separated (empty: the receiver and transmitter '
              "of the recorder's namespace, as their nodes name them by default)"),
    ParamSpec('bag_dir', 'string', 'bag directory to create (empty: '
              '$ROS_HOME/bags/<namespace>_<date>)'),
    ParamSpec('discovery_period_s', 'double', 'period of topic discovery', 's',
              min_value=0.0, exclusive_min=True),
    ParamSpec('chunk_size', 'integer', 'MCAP chunk size (small: a SIGKILL loses little)',
              'byte', min_value=1),
    ParamSpec('flush_interval_s', 'double', 'flush the bag to the OS at least this often',
              's', min_value=0.0, exclusive_min=True),
    ParamSpec('namespaces', 'string_array', 'namespaces to record, matched exactly (N/<topic> '
              "and N/<node>/<topic>, not deeper): absolute, or relative to the recorder's own "
              "('.' = its own, the pair's)"),
)
NODE_PARAMETER_SPECS: dict[str, ParamSpec] = {spec.name: spec for spec in NODE_PARAMETERS}

#: Node parameters every node declares (the base class uses them).
COMMON_NODE_PARAMETERS = ('mode', 'heartbeat_period_s', 'ack_timeout_s', 'executor',
                          'expected_nodes', 'start_timeout_s', 'cpu_affinity', 'robot',
                          'diagnostics_period_s', 'autostart')
#: Which node declares which node parameters (beyond :data:`COMMON_NODE_PARAMETERS`) and which
#: scenario parameters it uses (names, or prefixes ending in '.'). A node declares only these;
#: the rest of its scenario comes from the packaged defaults and is not used by it.
NODE_PARAMETER_NAMES: dict[str, tuple[str, ...]] = {
    'transmitter': ('start_time_s', 'motion.', 'nice'),
    'channel': ('start_time_s', 'deferred_publish_s', 'command_timeout_s', 'exit_when_done',
                'start_not_before_unix_s', 'missing_command.', 'actuator.', 'fault.',
                'channel_checkpoint_path', 'channel_checkpoint_max_age_s'),
    'estimator': ('start_time_s', 'deferred_publish_s', 'validation.', 'checkpoint_path',
                  'checkpoint_max_gap_steps', 'restart_rate_variance'),
    'controller': ('start_time_s', 'deferred_publish_s', 'controller',
                   'controller_checkpoint_path', 'controller_checkpoint_max_gap_steps',
                   'stale_estimate_timeout_s', 'covariance_gate.'),
    'recorder': ('robots', 'bag_dir', 'discovery_period_s', 'chunk_size', 'flush_interval_s',
                 'namespaces', 'nice'),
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


def known_parameter_names() -> list[str]:
    """Every parameter name of the whole schema (for suggestions)."""
    return [*SCHEMA_BY_NAME, *NODE_PARAMETER_SPECS, *ROS_PARAMETERS]


def unknown_parameters(names: Iterable[str]) -> list[str]:
    """The names that are no parameter of the whole schema (sorted)."""
    return sorted(name for name in set(names) if not is_known_parameter(name))


def check_params_file(path: str | Path, node_name: str | None = None) -> dict[str, Any]:
    """Read a params file and check every section and key against the whole schema (what
    :func:`read_params_file` does); its flat content.

    Raises
    ------
    ValueError
        Naming the file and the unknown key or section (or why the file cannot be read).
    """
    return read_params_file(path, node_name)


# ---- the scenario -----------------------------------------------------------------------------

def _merged(paths: Sequence[str | Path], overrides: Mapping[str, Any] | None,
            node_name: str | None, overrides_source: str) -> tuple[dict[str, Any], dict[str, str]]:
    """The merged scenario parameters and, per name, where its value came from."""
    default = default_params_path()
    params = read_params_file(default, node_name)
    sources = dict.fromkeys(params, str(default))
    for path in paths:
        for name, value in read_params_file(path, node_name).items():
            if name in SCHEMA_BY_NAME or name.startswith(DELEGATED_PREFIXES):
                params[name] = value
                sources[name] = str(path)
    for name, value in (overrides or {}).items():
        params[name] = value
        sources[name] = f'{overrides_source} {name}={value!r}'
    return params, sources


def load_params(paths: Sequence[str | Path] = (), overrides: Mapping[str, Any] | None = None,
                node_name: str | None = None) -> dict[str, Any]:
    """Merge the default scenario, params files (later wins) and overrides, unvalidated.

    Every key of a user file must be known to the whole schema (a typo is reported with the
    file that holds it); node parameters (e.g. ``command_timeout_s`` in a file also given to
    the graph) are left out of the scenario.
    """
    return _merged(paths, overrides, node_name, 'override')[0]


def load_scenario(paths: Sequence[str | Path] = (),
                  overrides: Mapping[str, Any] | None = None,
                  overrides_source: str = 'override') -> Scenario:
    """Load and validate a scenario: ``config/paper.yaml``, then ``paths``, then ``overrides``.

    Each value is checked first with the file or override it came from (``overrides_source``
    names the option, e.g. ``--set``), then the scenario as a whole.

    Raises
    ------
    ValueError
        Naming the file (or override) and key at fault.
    """
    params, sources = _merged(paths, overrides, None, overrides_source)
    for name, value in params.items():
        spec = SCHEMA_BY_NAME.get(name)
        if spec is None and not name.startswith(DELEGATED_PREFIXES):
            raise ValueError(f'unknown parameter {name!r} (in {sources[name]})'
                             f'{_suggestion(name, SCHEMA_BY_NAME)}')
        if spec is not None:
            spec.validate(value, sources[name])
    source = ', '.join(str(p) for p in paths) or str(default_params_path())
    return scenario_from_params(params, source)
