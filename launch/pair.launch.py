"""One pair's graph (five nodes) on a full ROS 2 Jazzy install: the launch twin of graph.sh.

``ros2 launch uwoc_ros pair.launch.py [ns:=/pair1] [controller:=mpc|lqr|pid|p]
[params_file:=FILE[,FILE...]] [bag_dir:=DIR] [mode:=lockstep|realtime]``

The arguments are those of ``scripts/graph.sh`` (``--ns``, ``--controller``, ``--params``,
``--bag``, ``--mode``); every node gets ``config/paper.yaml`` and ``config/graph.yaml`` from
the package's share directory (ament index), then the user's files, then the arguments, and
``/clock`` remapped into the pair's namespace. When the channel has finished the run
(``exit_when_done``) the whole launch shuts down. An empty argument keeps the configured value.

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
)


def _given(parameters):
    """The parameters whose value is not empty (an empty argument keeps the configured one)."""
    return {name: value for name, value in parameters.items() if value != ''}


def _pair(context):
    """The five nodes (recorder first, channel last, as graph.sh starts them)."""
    ns, controller, params_file, bag_dir, mode = (
        LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS)
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    files = [os.path.join(config, 'paper.yaml'), os.path.join(config, 'graph.yaml')]
    files += [path for path in params_file.split(',') if path]
    sim_time = mode == 'lockstep'
    clock = ns.rstrip('/') + '/clock'
    recorder = Node(package=PACKAGE, executable='uwoc_recorder', name='recorder', namespace=ns,
                    output='screen', remappings=[('/clock', clock)],
                    parameters=[*files, _given({'mode': mode, 'use_sim_time': sim_time,
                                                'bag_dir': bag_dir})])
    transmitter = Node(package=PACKAGE, executable='uwoc_transmitter', name='transmitter',
                       namespace=ns, output='screen', remappings=[('/clock', clock)],
                       parameters=[*files, _given({'mode': mode, 'use_sim_time': sim_time})])
    estimator = Node(package=PACKAGE, executable='uwoc_estimator', name='estimator',
                     namespace=ns, output='screen', remappings=[('/clock', clock)],
                     parameters=[*files, _given({'mode': mode, 'use_sim_time': sim_time})])
    controller_node = Node(package=PACKAGE, executable='uwoc_controller', name='controller',
                           namespace=ns, output='screen', remappings=[('/clock', clock)],
                           parameters=[*files, _given({'mode': mode, 'use_sim_time': sim_time,
                                                       'controller': controller})])
    channel = Node(package=PACKAGE, executable='uwoc_channel', name='channel', namespace=ns,
                   output='screen', remappings=[('/clock', clock)],
                   parameters=[*files, _given({'mode': mode, 'use_sim_time': sim_time})])
    done = RegisterEventHandler(OnProcessExit(
        target_action=channel,
        on_exit=[EmitEvent(event=Shutdown(reason='the channel finished the run'))]))
    return [recorder, transmitter, estimator, controller_node, channel, done]


def generate_launch_description():
    """The launch arguments and the pair."""
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, default, description in ARGUMENTS),
        OpaqueFunction(function=_pair),
    ])
