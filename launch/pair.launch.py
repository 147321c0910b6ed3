"""One pair's graph (five nodes) on a full ROS 2 Jazzy install: the launch twin of graph.sh.

``ros2 launch uwoc_ros pair.launch.py [ns:=/pair1] [controller:=mpc|lqr|pid|p]
[params_file:=FILE[,FILE...]] [bag_dir:=DIR] [mode:=lockstep|realtime]
[respawn:=NODE[,NODE...]] [respawn_delay:=S] [respawn_max_retries:=N]``

The arguments are those of ``scripts/graph.sh`` (``--ns``, ``--controller``, ``--params``,
``--bag``, ``--mode``, ``--respawn``, ``--respawn-delay``, ``--respawn-max-retries``); every
node gets ``config/paper.yaml`` and ``config/graph.yaml`` from the package's share directory
(ament index), then the user's files, then the arguments, and ``/clock`` remapped into the
pair's namespace. An empty argument keeps the configured value. As with graph.sh, the launch
shuts down when the channel has finished the run (``exit_when_done``, exit 0) or when a node
ends that may not be respawned (any node, unless listed in ``respawn``; a listed node is
started again by launch after ``respawn_delay`` s, at most ``respawn_max_retries`` times, -1:
no limit).

``launch`` and ``launch_ros`` are not on PyPI: test/test_package.py checks every executable,
parameter and remapping named here against setup.py and the parameter schema, and loads the
file only where launch_ros is importable.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'uwoc_ros'
ARGUMENTS = (
    ('ns', '/', 'namespace of the pair, e.g. /pair1 (graph.sh --ns)'),
    ('controller', '', 'initial controller: mpc, lqr, pid or p (graph.sh --controller)'),
    ('params_file', '', 'extra params files, comma-separated, after config/paper.yaml and '
     'config/graph.yaml (graph.sh --params)'),
    ('bag_dir', '', 'bag directory of the recorder (graph.sh --bag)'),
    ('mode', 'lockstep', 'timing mode: lockstep or realtime (graph.sh --mode)'),
    ('respawn', '', 'nodes to start again when they die, comma-separated (graph.sh --respawn '
     'NODE, repeated)'),
    ('respawn_delay', '1.0', 'seconds between a death and the respawn (graph.sh '
     '--respawn-delay)'),
    ('respawn_max_retries', '3', 'respawns per node and run, -1: no limit (graph.sh '
     '--respawn-max-retries)'),
)
NODE_NAMES = ('recorder', 'transmitter', 'estimator', 'controller', 'channel')


def _given(parameters):
    """The parameters whose value is not empty (an empty argument keeps the configured one)."""
    return {name: value for name, value in parameters.items() if value != ''}


def _respawn_policy(args):
    """``node → launch's respawn keywords`` for the nodes listed in ``respawn``.

    Raises
    ------
    ValueError
        For an unknown node name or a value that is no number.
    """
    nodes = [name.strip() for name in args['respawn'].split(',') if name.strip()]
    unknown = sorted(set(nodes) - set(NODE_NAMES))
    if unknown:
        raise ValueError(f'respawn: unknown node(s) {", ".join(unknown)}; nodes: '
                         f'{", ".join(NODE_NAMES)}')
    policy = {'respawn': True, 'respawn_delay': float(args['respawn_delay']),
              'respawn_max_retries': int(args['respawn_max_retries'])}
    return {node: policy for node in nodes}


def _stop_when_it_ends(name, node, policy):
    """Event handler of ``node``'s process exit: shut the launch down unless launch respawns
    it (a death it may still be respawned after); the channel's exit 0 ends the run."""
    exits = []

    def on_exit(event, context):
        if context.is_shutdown:
            return None
        exits.append(event.returncode)
        retries = policy.get('respawn_max_retries', 0)
        if event.returncode != 0 and policy and (retries < 0 or len(exits) <= retries):
            return None
        reason = ('the channel finished the run' if name == 'channel' and event.returncode == 0
                  else f'{name} ended with exit {event.returncode}')
        return [EmitEvent(event=Shutdown(reason=reason))]
    return RegisterEventHandler(OnProcessExit(target_action=node, on_exit=on_exit))


def _pair(context):
    """The five nodes (recorder first, channel last, as graph.sh starts them) and their exit
    handlers."""
    args = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    ns, mode, controller = args['ns'], args['mode'], args['controller']
    respawn = _respawn_policy(args)
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    files = [os.path.join(config, 'paper.yaml'), os.path.join(config, 'graph.yaml')]
    files += [path for path in args['params_file'].split(',') if path]
    sim_time = mode == 'lockstep'
    clock = ns.rstrip('/') + '/clock'
    recorder = Node(package=PACKAGE, executable='uwoc_recorder', name='recorder', namespace=ns,
                    output='screen', remappings=[('/clock', clock)],
                    parameters=[*files, _given({'mode': mode, 'use_sim_time': sim_time,
                                                'bag_dir': args['bag_dir']})],
                    **respawn.get('recorder', {}))
    transmitter = Node(package=PACKAGE, executable='uwoc_transmitter', name='transmitter',
                       namespace=ns, output='screen', remappings=[('/clock', clock)],
                       parameters=[*files, _given({'mode': mode, 'use_sim_time': sim_time})],
                       **respawn.get('transmitter', {}))
    estimator = Node(package=PACKAGE, executable='uwoc_estimator', name='estimator',
                     namespace=ns, output='screen', remappings=[('/clock', clock)],
                     parameters=[*files, _given({'mode': mode, 'use_sim_time': sim_time})],
                     **respawn.get('estimator', {}))
    controller_node = Node(package=PACKAGE, executable='uwoc_controller', name='controller',
                           namespace=ns, output='screen', remappings=[('/clock', clock)],
                           parameters=[*files, _given({'mode': mode, 'use_sim_time': sim_time,
                                                       'controller': controller})],
                           **respawn.get('controller', {}))
    channel = Node(package=PACKAGE, executable='uwoc_channel', name='channel', namespace=ns,
                   output='screen', remappings=[('/clock', clock)],
                   parameters=[*files, _given({'mode': mode, 'use_sim_time': sim_time})],
                   **respawn.get('channel', {}))
    nodes = {'recorder': recorder, 'transmitter': transmitter, 'estimator': estimator,
             'controller': controller_node, 'channel': channel}
    return [*nodes.values(), *(_stop_when_it_ends(name, nodes[name], respawn.get(name, {}))
                               for name in NODE_NAMES)]


def generate_launch_description():
    """The launch arguments and the pair."""
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, default, description in ARGUMENTS),
        OpaqueFunction(function=_pair),
    ])
