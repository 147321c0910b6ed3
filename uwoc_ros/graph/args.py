"""The command lines of a pair's nodes: what the process runner and the container share.

Every node of a pair gets the same ``--ros-args`` whether it runs as a process
(:mod:`uwoc_ros.graph.runner`) or inside the container (:mod:`uwoc_ros.graph.container`):
namespace, ``/clock`` remap, the packaged params files, the user's, ``-p`` overrides.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from uwoc_ros.core.schema import DELEGATED_PREFIXES, SCHEMA_BY_NAME, scenario_from_params
from uwoc_ros.params import default_params_path, graph_params_path, packaged_defaults
from uwoc_ros.params.ros_args import check_given, given_parameters

#: Start order of a pair's nodes (the recorder first, the channel, which starts the run, last).
START_ORDER = ('recorder', 'transmitter', 'estimator', 'controller', 'channel')
#: Stop order (the recorder last, so that it has everything).
STOP_ORDER = ('transmitter', 'estimator', 'controller', 'channel', 'recorder')


def graph_ros_args(node: str, namespace: str = '/', params: Sequence[str | Path] = (),
                   mode: str | None = None, controller: str | None = None,
                   bag_dir: str | Path | None = None, extra: Sequence[str] = ()) -> list[str]:
    """The ``--ros-args`` of ``node`` in a pair under ``namespace``."""
    args = []
    if namespace and namespace != '/':
        args += ['-r', f'__ns:={namespace}', '-r', f'/clock:={namespace.rstrip("/")}/clock']
    args += ['--params-file', str(default_params_path()),
             '--params-file', str(graph_params_path())]
    for path in params:
        args += ['--params-file', str(path)]
    if mode:
        args += ['-p', f'mode:={mode}', '-p',
                 f'use_sim_time:={"true" if mode == "lockstep" else "false"}']
    if controller and node == 'controller':
        args += ['-p', f'controller:={controller}']
    if bag_dir and node == 'recorder':
        args += ['-p', f'bag_dir:={bag_dir}']
    return args + list(extra)


def check_ros_args(node: str, namespace: str, ros_args: Sequence[str]) -> None:
    """Check the final parameters of ``node`` before it starts, as the node will: every params
    file and ``-p`` in order (:func:`uwoc_ros.params.ros_args.given_parameters`), every name
    known to the whole schema, every value valid by its spec, the scenario valid as a whole.

    Raises
    ------
    ValueError
        Naming the node, the parameter and the file or ``-p`` it came from.
    """
    name = f'{namespace.rstrip("/")}/{node}'
    given = given_parameters(['--ros-args', *ros_args], name)
    values = check_given(given)
    scenario = {key: value for key, value in packaged_defaults(name).items()
                if key in SCHEMA_BY_NAME or key.startswith(DELEGATED_PREFIXES)}
    scenario.update({key: value for key, value in values.items()
                     if key in SCHEMA_BY_NAME or key.startswith(DELEGATED_PREFIXES)})
    sources = sorted({source for key, (_, source) in given.items() if key in SCHEMA_BY_NAME})
    scenario_from_params(scenario, f'{name}: ' + ', '.join(sources))


def split_extra_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """``[options] [-- [--ros-args] extra]`` → (options, extra ros args for every node)."""
    argv = list(argv)
    if '--' not in argv:
        return argv, []
    index = argv.index('--')
    extra = argv[index + 1:]
    return argv[:index], extra[1:] if extra[:1] == ['--ros-args'] else extra

