"""Node parameters: descriptors from the specs, start-up validation, generated docs."""

from __future__ import annotations

import itertools
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from uwoc_ros.core.schema import SCHEMA_BY_NAME
from uwoc_ros.core.world.motion import (
    MotionProfile,
    apply_bearing_change,
    bearing_rad,
    channel_step,
)
from uwoc_ros.core.world.paper_plant import measure, propagate
from uwoc_ros.graph.docs import DOCS_BEGIN, DOCS_END, generated_docs
from uwoc_ros.graph.runner import loop_pinning
from uwoc_ros.nodes.affinity import parse_cpu_list
from uwoc_ros.nodes.ros_params import descriptor
from uwoc_ros.params import NODE_PARAMETERS, packaged_defaults

ROOT = Path(__file__).resolve().parents[1]
_counter = itertools.count()


def test_docs_tables_are_generated_and_current():
    """docs/graph.md holds exactly the generated topic and parameter tables."""
    text = (ROOT / 'docs' / 'graph.md').read_text()
    generated = text.split(DOCS_BEGIN, 1)[1].split(DOCS_END, 1)[0]
    assert generated.strip() == generated_docs().strip(), \
        'run: python -m uwoc_ros.graph.runner --update-docs docs/graph.md'


def test_every_node_parameter_has_a_default_in_config():
    """No numbers in code: every node parameter's default comes from config/graph.yaml."""
    defaults = packaged_defaults('/x')
    for spec in NODE_PARAMETERS:
        if spec.name == 'controller':
            continue  # initialised from controller.name
        assert spec.name in defaults, spec.name
        spec.validate(tuple(defaults[spec.name]) if isinstance(defaults[spec.name], list)
                      else defaults[spec.name])


def test_descriptor_carries_range_unit_and_description():
    """u_max: a double with a range from 0, unit and description from the core schema."""
    d = descriptor(SCHEMA_BY_NAME['controller.u_max'])
    assert d.floating_point_range[0].from_value == 0.0
    assert 'rad/step²' in d.description and '37c' in d.description
    assert d.read_only is False
    assert descriptor(SCHEMA_BY_NAME['steps'], read_only=True).integer_range[0].from_value == 1


def test_motion_profiles_and_channel_step():
    """Bearing schedules, and the channel step with no motion equals propagate + measure."""
    assert bearing_rad(MotionProfile(), 50) == 0.0
    step = MotionProfile('step', start_step=10, amplitude_rad=0.2)
    assert bearing_rad(step, 9) == 0.0 and bearing_rad(step, 10) == 0.2
    ramp = MotionProfile('ramp', start_step=5, rate_rad_per_step=0.01)
    assert bearing_rad(ramp, 15) == pytest.approx(0.1)
    sine = MotionProfile('sine', amplitude_rad=1.0, period_steps=4.0)
    assert bearing_rad(sine, 1) == pytest.approx(1.0)
    assert MotionProfile.from_mapping(step.as_strings()) == step
    with pytest.raises(ValueError):
        MotionProfile('wobble')
    state = np.array([[5.0, 2.0, 3.0]])
    w, v = np.array([[1e-3, -2e-3, 3e-3]]), np.array([0.01])
    new, vd = channel_step(state, np.array([0.5]), w, v, -2.0)
    ref = propagate(state, np.array([0.5]), w)
    assert np.array_equal(new, ref) and np.array_equal(vd, measure(ref, -2.0, v))
    moved, _ = channel_step(state, np.array([0.5]), w, v, -2.0, 0.25)
    assert np.array_equal(moved, apply_bearing_change(ref, 0.25))
    assert moved[0, 1] == ref[0, 1] + 0.25


@pytest.mark.graph
@pytest.mark.parametrize('args, reason', [
    (['-p', 'controller:=foo'], 'foo'),
    (['-p', 'controller.u_max:=-1.0'], 'controller.u_max'),
    (['-p', 'steps:=0'], 'steps'),
    (['-p', 'controller.mpc.horizon:=0'], 'controller.mpc.horizon'),
    (['-p', 'cpu_affinity:=4096'], 'cpu_affinity'),
    (['-p', 'cpu_affinity:=one'], 'cpu_affinity'),
])
def test_controller_node_rejects_bad_start_parameters(args, reason):
    """A bad value given at start ends the node with exit code 2 and the reason."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(40 + (os.getpid() + next(_counter)) % 21),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    done = subprocess.run([sys.executable, '-m', 'uwoc_ros.nodes.controller', '--ros-args',
                           *args], env=env, capture_output=True, text=True, timeout=30,
                          cwd=ROOT)
    assert done.returncode == 2, done.stderr
    assert reason in done.stderr


def test_cpu_lists_and_loop_pinning():
    assert parse_cpu_list('', available=[0, 1]) == frozenset()
    assert parse_cpu_list('1', available=[0, 1]) == {1}
    assert parse_cpu_list('0, 2-3', available=range(4)) == {0, 2, 3}
    for bad, why in (('5', 'not available'), ('x', 'not a CPU number'), ('3-1', 'bad range'),
                     ('-1', 'not a CPU number')):
        with pytest.raises(ValueError, match=why):
            parse_cpu_list(bad, available=range(4))
    pins = loop_pinning([1, 0, 2])
    assert pins['channel'] == pins['estimator'] == pins['controller'] == '2'
    assert pins['recorder'] == pins['transmitter'] == '0,1'
    with pytest.raises(ValueError, match='at least 2 CPUs'):
        loop_pinning([0])


@pytest.mark.graph
@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason='needs two CPUs')
def test_cpu_affinity_parameter_pins_every_thread():
    """``-p cpu_affinity:=1``: every thread of the node's process, DDS threads included."""
    cpu = max(os.sched_getaffinity(0))
    env = dict(os.environ, ROS_DOMAIN_ID=str(40 + (os.getpid() + next(_counter)) % 21),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    node = subprocess.Popen([sys.executable, '-m', 'uwoc_ros.nodes.estimator', '--ros-args',
                             '-p', f'cpu_affinity:={cpu}'], env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines = []
        for line in node.stdout:
            lines.append(line)
            if 'CPU affinity' in line:
                break
        assert 'CPU affinity' in lines[-1], ''.join(lines)
        tids = [int(t) for t in os.listdir(f'/proc/{node.pid}/task')]
        assert len(tids) > 3                          # Python + Fast DDS threads
        assert all(os.sched_getaffinity(t) == {cpu} for t in tids)
    finally:
        node.send_signal(2)
        node.communicate(timeout=30)
    assert node.returncode == 0


def test_nice_parameter_lowers_every_thread_of_a_node_off_the_loop():
    """``-p nice:=3`` (the transmitter, off the loop): every thread of its process 3 nicer,
    DDS threads included; the loop's nodes do not declare it (they keep their priority)."""
    from uwoc_ros.params import node_specs

    base = os.getpriority(os.PRIO_PROCESS, 0)
    env = dict(os.environ, ROS_DOMAIN_ID=str(40 + (os.getpid() + next(_counter)) % 21),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    node = subprocess.Popen([sys.executable, '-m', 'uwoc_ros.nodes.transmitter', '--ros-args',
                             '-p', 'nice:=3'], env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines = []
        for line in node.stdout:
            lines.append(line)
            if 'niceness' in line:
                break
        assert 'niceness +3' in lines[-1], ''.join(lines)
        tids = [int(t) for t in os.listdir(f'/proc/{node.pid}/task')]
        assert len(tids) > 3                          # Python + Fast DDS threads
        assert all(os.getpriority(os.PRIO_PROCESS, t) == min(19, base + 3) for t in tids)
    finally:
        node.send_signal(2)
        node.communicate(timeout=30)
    assert node.returncode == 0
    for loop_node in ('channel', 'estimator', 'controller'):
        assert 'nice' not in {spec.name for spec in node_specs(loop_node)}


@pytest.mark.graph
def test_each_node_declares_only_the_parameters_it_uses():
    """The estimator lists its own and the scenario keys it uses, not the controller's; a key
    of the schema it does not use (``-p controller.u_max``) is accepted and left undeclared."""
    from rcl_interfaces.srv import ListParameters
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from uwoc_ros.params import node_specs, scenario_specs

    domain = 40 + (os.getpid() + next(_counter)) % 21
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    node = subprocess.Popen([sys.executable, '-m', 'uwoc_ros.nodes.estimator', '--ros-args',
                             '-r', '__ns:=/declared', '-p', 'controller.u_max:=2.0',
                             '-p', 'estimator.initial_estimate:=[4.0, 1.0, 0.0]'],
                            env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        probe = rclpy.create_node('probe', context=context)
        client = probe.create_client(ListParameters, '/declared/estimator/list_parameters')
        assert client.wait_for_service(timeout_sec=30.0), 'estimator did not come up'
        future = client.call_async(ListParameters.Request())
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(probe)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        names = set(future.result().result.names)
    finally:
        rclpy.try_shutdown(context=context)
        node.send_signal(2)
        node.communicate(timeout=30)
    own = {spec.name for spec in node_specs('estimator') + scenario_specs('estimator')}
    assert own <= names
    assert not {n for n in names if n.startswith(('controller', 'plant.', 'link.', 'motion.'))}
    assert 'steps' not in names and 'bag_dir' not in names
    assert node.returncode == 0


def test_graph_runner_checks_params_files_before_starting(tmp_path):
    """A key unknown to the whole schema stops ``uwoc_graph`` with exit 2 before any node."""
    bad = tmp_path / 'typo.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    command_timout_s: 1.0\n')
    done = subprocess.run([sys.executable, '-m', 'uwoc_ros.graph.runner', '--params', str(bad),
                           '--log-dir', str(tmp_path / 'logs')], capture_output=True, text=True,
                          timeout=60, cwd=ROOT)
    assert done.returncode == 2, done.stderr
    assert 'command_timout_s' in done.stderr and 'typo.yaml' in done.stderr
    assert not (tmp_path / 'logs').exists()


SECTION_TYPO = '/**/controler:\n  ros__parameters:\n    controller: pid\n'
KEY_TYPO = '/**:\n  ros__parameters:\n    controler: pid\n'


@pytest.mark.parametrize('args, reasons', [
    (['--params', 'config/paper.yaml', '--params', 'config/graph.yaml', '--',
      '-p', 'steps:=abc'], ["'steps'", '-p steps:=abc']),
    (['--', '-p', 'steps:=abc'], ['-p steps:=abc']),
    (['--', '-p', 'steps:=7.5'], ['expected an integer']),
    (['--', '-p', 'controller:=mpx'], ['mpx']),
    (['--', '-p', 'controler:=pid'], ['-p controler:=pid', "did you mean 'controller'"]),
    (['--', '-p', 'setpoint.steps:=[0, 5]'], ['same length']),
    (['--params', '{section}'], ["section '/**/controler'", 'typo.yaml',
                                 "did you mean 'controller'"]),
    (['--', '--params-file', '{section}'], ["section '/**/controler'"]),
    (['--', '--params-file', '{key}'], ["unknown parameter 'controler'", 'typo_key.yaml']),
])
def test_graph_runner_validates_final_values_before_starting(tmp_path, args, reasons):
    """Bad final values (files, then ``-p``, in order) and unknown keys or sections anywhere
    stop ``uwoc_graph`` with exit 2 and one line, before any node starts (issue 12 items 10,
    11: ``-p steps:=abc`` after the standard files ran 1200 steps and exited 0)."""
    (tmp_path / 'typo.yaml').write_text(SECTION_TYPO)
    (tmp_path / 'typo_key.yaml').write_text(KEY_TYPO)
    args = [a.format(section=tmp_path / 'typo.yaml', key=tmp_path / 'typo_key.yaml')
            for a in args]
    done = subprocess.run([sys.executable, '-m', 'uwoc_ros.graph.runner', '--log-dir',
                           str(tmp_path / 'logs'), '--timeout', '60', *args],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 2, done.stdout + done.stderr
    assert all(reason in done.stderr for reason in reasons), done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not (tmp_path / 'logs').exists()


@pytest.mark.graph
@pytest.mark.parametrize('node', ['channel', 'estimator'])
def test_node_validates_final_values_and_params_file_sections(tmp_path, node):
    """A node started on its own checks the same: ``-p steps:=abc`` after the standard
    files (rcl would silently keep the file's 1200), a section typo in a params file."""
    typo = tmp_path / 'typo.yaml'
    typo.write_text(SECTION_TYPO)
    env = dict(os.environ, ROS_DOMAIN_ID=str(40 + (os.getpid() + next(_counter)) % 21),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    standard = ['--params-file', 'config/paper.yaml', '--params-file', 'config/graph.yaml']
    for args, reason in (([*standard, '-p', 'steps:=abc'], '-p steps:=abc'),
                         ([*standard, '-p', 'sample_period_s:=fast'], 'sample_period_s'),
                         ([*standard, '--params-file', str(typo)], "'/**/controler'")):
        done = subprocess.run([sys.executable, '-m', f'uwoc_ros.nodes.{node}', '--ros-args',
                               *args], env=env, capture_output=True, text=True, timeout=60,
                              cwd=ROOT)
        assert done.returncode == 2, done.stderr
        assert reason in done.stderr, done.stderr


@pytest.mark.graph
def test_graph_uses_the_final_value_of_a_parameter(tmp_path, ros_domain_id):
    """``-p steps:=20.0`` after the standard files: rcl keeps the file's integer 1200; the
    nodes take the value as given (20 steps)."""
    done = subprocess.run([sys.executable, '-m', 'uwoc_ros.graph.runner', '--ns', '/final',
                           '--log-dir', str(tmp_path / 'logs'), '--bag', str(tmp_path / 'bag'),
                           '--timeout', '240', '--', '-p', 'steps:=20.0'],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'steps: 20 of 20 in' in done.stdout, done.stdout
