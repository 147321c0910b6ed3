"""Single-process mode (``uwoc_container``): the nodes of two pairs in one process, one executor.

The container instantiates the same node classes with the same ``--ros-args`` as the process
runner; in lockstep each pair's recorded truth, estimate and command must equal the in-process
simulator (which the separate-process graph equals too, test_graph.py) to 1e-9.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from graph_helpers import recorded_arrays  # test/graph_helpers.py
import numpy as np
import pytest

from uwoc_ros.core.sim import simulate
from uwoc_ros.graph.args import graph_ros_args
from uwoc_ros.graph.container import node_specs, pair_namespaces, per_pair
from uwoc_ros.params import load_scenario

STEPS = 200


def test_pair_namespaces_and_per_pair_values():
    """Pure helpers: default namespaces, comma lists cycled over the pairs."""
    assert pair_namespaces(3) == ['/pair1', '/pair2', '/pair3']
    assert pair_namespaces(5, ['a', '/b']) == ['/a', '/b']
    assert per_pair('lqr,mpc', 3) == ['lqr', 'mpc', 'lqr']
    assert per_pair(None, 2) == [None, None]


def test_node_specs_use_the_process_runners_arguments(tmp_path):
    """Each contained node gets exactly the --ros-args of its separate process."""
    specs = node_specs(['/pA', '/pB'], controllers=['lqr', 'mpc'], bag_root=tmp_path,
                       mode='lockstep', extra=['-p', 'steps:=5'])
    assert len(specs) == 10
    by_key = {(s.namespace, s.node): s.ros_args for s in specs}
    assert by_key[('/pB', 'controller')] == tuple(graph_ros_args(
        'controller', '/pB', (), 'lockstep', 'mpc', None, ['-p', 'steps:=5']))
    assert by_key[('/pA', 'recorder')] == tuple(graph_ros_args(
        'recorder', '/pA', (), 'lockstep', 'lqr', tmp_path / 'pA', ['-p', 'steps:=5']))


@pytest.mark.graph
@pytest.mark.parametrize('intra_process', [True, False], ids=['intra_process', 'dds_only'])
def test_container_runs_two_pairs_in_lockstep_like_the_simulator(tmp_path, ros_domain_id,
                                                                 intra_process):
    """Two pairs (lqr, mpc) in one process run to completion; each equals simulate(). With
    intra-process delivery every loop message goes directly and its DDS copy is dropped; the
    recorder (DDS) still gets every message."""
    params = tmp_path / 'scenario.yaml'
    params.write_text('/**:\n  ros__parameters:\n'
                      f'    steps: {STEPS}\n'
                      '    setpoint:\n      steps: [0, 100]\n      values_rad: [0.0, 5.0]\n')
    bags = tmp_path / 'bags'
    env = dict(os.environ, UWOC_SKIP_SETUP='1', PYTHONUNBUFFERED='1')
    command = [sys.executable, '-m', 'uwoc_ros.graph.container', '--ns', '/cA', '--ns', '/cB',
               '--controller', 'lqr,mpc', '--params', str(params), '--mode', 'lockstep',
               '--bag-root', str(bags), '--timeout', '120',
               '--intra-process' if intra_process else '--no-intra-process']
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    stats = {}
    for line in done.stdout.splitlines():
        if line.startswith('UWOC_STATS '):
            entry = json.loads(line[len('UWOC_STATS '):])
            stats[entry['node']] = entry
    assert len(stats) == 10                       # five nodes per pair, one process
    scenario = load_scenario([params])
    for ns, controller in (('/cA', 'lqr'), ('/cB', 'mpc')):
        channel = stats[f'{ns}/channel']
        assert channel['done'] and channel['steps'] == STEPS
        assert channel['deadline_misses'] == 0
        assert stats[f'{ns}/controller']['controller'] == controller
        assert stats[f'{ns}/recorder']['closed']
        for node, topic in (('estimator', 'photodiode'), ('controller', 'estimate'),
                            ('channel', 'command')):
            entry = stats[f'{ns}/{node}']
            if not intra_process:
                assert 'intra_process' not in entry
                continue
            served = entry['intra_process'][f'{ns}/{topic}']
            assert served['local_deliveries'] == entry['received'][topic] >= STEPS
            assert served['dds_copies_dropped'] == served['dds_messages'] \
                == served['local_deliveries']
        sim = simulate(scenario, controller, steps=STEPS)
        truth, estimate, command_u = recorded_arrays(bags / ns[1:], ns, STEPS)
        assert np.abs(truth - sim.truth[0]).max() <= 1e-9
        assert np.abs(estimate - sim.estimate[0]).max() <= 1e-9
        assert np.abs(command_u - sim.command[0]).max() <= 1e-9


@pytest.mark.graph
def test_container_with_the_controller_in_another_process(tmp_path, ros_domain_id):
    """Mixed deployment: transmitter, channel, estimator and recorder in the container, the
    controller as a separate process. The estimate reaches the controller over DDS (published
    after the container's chain), the command comes back over DDS to the channel's
    intra-process subscription (no local publisher: every DDS message is delivered); the run
    still equals simulate() to 1e-9."""
    params = tmp_path / 'scenario.yaml'
    params.write_text(f'/**:\n  ros__parameters:\n    steps: {STEPS}\n')
    bags = tmp_path / 'bags'
    env = dict(os.environ, UWOC_SKIP_SETUP='1', PYTHONUNBUFFERED='1')
    everyone = ['-p', 'expected_nodes:=[transmitter, channel, estimator, controller, recorder]']
    controller = subprocess.Popen(
        [sys.executable, '-m', 'uwoc_ros.nodes.controller', '--ros-args',
         *graph_ros_args('controller', '/mix', [params], 'lockstep', 'mpc', None, everyone)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        done = subprocess.run(
            [sys.executable, '-m', 'uwoc_ros.graph.container', '--ns', '/mix',
             '--nodes', 'transmitter,channel,estimator,recorder', '--controller', 'mpc',
             '--params', str(params), '--mode', 'lockstep', '--bag-root', str(bags),
             '--timeout', '120', '--', *everyone],
            env=env, capture_output=True, text=True, timeout=180)
    finally:
        controller.send_signal(2)
        controller_out, _ = controller.communicate(timeout=30)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert controller.returncode == 0, controller_out[-3000:]
    stats = {}
    for line in done.stdout.splitlines():
        if line.startswith('UWOC_STATS '):
            entry = json.loads(line[len('UWOC_STATS '):])
            stats[entry['node']] = entry
    assert set(stats) == {'/mix/transmitter', '/mix/channel', '/mix/estimator', '/mix/recorder'}
    channel = stats['/mix/channel']
    assert channel['done'] and channel['deadline_misses'] == 0
    served = channel['intra_process']['/mix/command']
    assert served['local_deliveries'] == 0 and served['dds_copies_dropped'] == 0
    assert served['dds_messages'] >= STEPS
    photodiode = stats['/mix/estimator']['intra_process']['/mix/photodiode']
    assert photodiode['local_deliveries'] == photodiode['dds_copies_dropped'] >= STEPS
    scenario = load_scenario([params])
    sim = simulate(scenario, 'mpc', steps=STEPS)
    truth, estimate, command_u = recorded_arrays(bags / 'mix', '/mix', STEPS)
    assert np.abs(truth - sim.truth[0]).max() <= 1e-9
    assert np.abs(estimate - sim.estimate[0]).max() <= 1e-9
    assert np.abs(command_u - sim.command[0]).max() <= 1e-9


@pytest.mark.graph
def test_container_nodes_check_the_final_values_of_their_arguments(tmp_path, ros_domain_id):
    """``-p steps:=abc`` after the standard params files: rcl hands the contained nodes the
    file's 1200 (before: a whole 1200-step run, exit 0); each node reads its own ``cli_args``
    again and stops with exit 2 naming the override."""
    env = dict(os.environ, UWOC_SKIP_SETUP='1', PYTHONUNBUFFERED='1')
    done = subprocess.run([sys.executable, '-m', 'uwoc_ros.graph.container', '--ns', '/cbad',
                           '--bag-root', str(tmp_path / 'bags'), '--timeout', '60', '--',
                           '-p', 'steps:=abc'], env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2, done.stdout[-2000:] + done.stderr[-2000:]
    assert "parameter 'steps' (in -p steps:=abc)" in done.stderr
