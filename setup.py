"""ament_python set-up for uwoc_ros (colcon on a real Jazzy install, or `pip install .`)."""
from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'uwoc_ros'

CONSOLE_SCRIPTS = [
    # nodes (one Node subclass per executable; entry.py: signals handled from the start)
    'uwoc_transmitter = uwoc_ros.nodes.entry:transmitter',
    'uwoc_channel = uwoc_ros.nodes.entry:channel',
    'uwoc_estimator = uwoc_ros.nodes.entry:estimator',
    'uwoc_controller = uwoc_ros.nodes.entry:controller',
    'uwoc_recorder = uwoc_ros.nodes.entry:recorder',
    # running graphs
    'uwoc_container = uwoc_ros.graph.container:main',   # single-process mode (issue 7)
    'uwoc_graph = uwoc_ros.graph.runner:main',
    'uwoc_set_param = uwoc_ros.graph.set_param:main',
    'uwoc_main = uwoc_ros.graph.main_job:main',
    'uwoc_replay = uwoc_ros.graph.replay:main',
    'uwoc_foxglove = uwoc_ros.graph.foxglove_bridge:main',   # live Foxglove bridge (issue 13)
    'uwoc_field_graph = uwoc_ros.graph.field_graph:main',    # two-robot field graph (issue 14)
    'uwoc_sweep = uwoc_ros.graph.sweep_check:main',   # field sweep (+ --graph-check: ROS)
    # offline analysis (no rclpy)
    'uwoc_sim = uwoc_ros.analysis.sim_cli:main',
    'uwoc_score = uwoc_ros.analysis.score.cli:main',
    'uwoc_bag = uwoc_ros.bag.cli:main',              # recover / info (no rclpy)
    'uwoc_ablation = uwoc_ros.analysis.ablation:main',
    'uwoc_reproduce = uwoc_ros.analysis.reproduce.cli:main',
    'uwoc_field_score = uwoc_ros.analysis.field_bag:main',   # field table of a field bag
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'benchmarks']),
    data_files=[
        ('share/ament_index/resource_index/packages', [os.path.join('resource', PACKAGE)]),
        (os.path.join('share', PACKAGE), ['package.xml']),
        (os.path.join('share', PACKAGE, 'config'), glob('config/*.yaml') + glob('config/*.xml')),
        (os.path.join('share', PACKAGE, 'foxglove'), glob('foxglove/*.json')),
        (os.path.join('share', PACKAGE, 'launch'), glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='uwoc_ros developers',
    maintainer_email='uwoc-ros@users.noreply.github.com',
    description='Alignment control of an underwater optical link (EKF + tracking MPC) on ROS 2.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={'console_scripts': CONSOLE_SCRIPTS},
)
