"""colcon build and test of the package, and a lockstep graph from the install space (issue 13
item 1).

A workspace of its own (``<tmp>/ws/src/uwoc_ros``, a copy of the package) is built with
``colcon build`` (colcon-core, colcon-ros from requirements.txt) against the environment's
ament prefix (the venv: ``AMENT_PREFIX_PATH=$VIRTUAL_ENV``, exported by scripts/env.sh; or a
sourced Jazzy install). Then, in the environment of ``source install/setup.bash``:

* the installed package finds its config through the ament index;
* the five node executables of ``install/uwoc_ros/lib/uwoc_ros`` run a short lockstep pair
  with no params file given (they read ``share/uwoc_ros/config``), and it equals the
  in-process simulator;
* ``scripts/graph.sh`` runs a pair in a shell set up as a sourced Jazzy install (no venv);
* where launch_ros imports (a full install; skipped with the PyPI wheels), the installed
  ``launch/pair.launch.py`` runs a pid pair through launch's LaunchService, equal to the
  simulator too;
* ``colcon test`` runs a quick subset of this suite (:data:`COLCON_TEST_SUBSET`; colcon test
  imports the source tree, the rest of the suite runs in the same CI job anyway) and
  ``colcon test-result`` reports it.

Every command line, its exit code and colcon's and pytest's summary lines are written to the
terminal (``[colcon]`` lines: CI's log shows them); the tail of each output is printed (shown
with a failure).
"""

from __future__ import annotations

import importlib.util
import itertools
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

from graph_helpers import recorded_arrays
import numpy as np
from package_helpers import console_scripts, copy_package
import pytest

from uwoc_ros.contract.topics import STATS_PREFIX
from uwoc_ros.core.sim import simulate
from uwoc_ros.graph.args import START_ORDER, STOP_ORDER
from uwoc_ros.params import graph_params_path, load_scenario, read_params_file

pytestmark = [pytest.mark.colcon, pytest.mark.slow]

#: What ``colcon test`` runs: pure and packaging tests (a few seconds).
COLCON_TEST_SUBSET = ('test/test_core_model.py', 'test/test_package.py')
STEPS = 40
_counter = itertools.count()


def _colcon() -> str:
    path = shutil.which('colcon') or str(Path(sys.executable).with_name('colcon'))
    if not Path(path).is_file():
        pytest.skip('colcon is not installed (requirements.txt pins colcon-core, colcon-ros)')
    return path


@pytest.fixture(scope='module')
def say(request):
    """Write a line to the terminal even while pytest captures output (CI's log shows it)."""
    capture = request.config.pluginmanager.getplugin('capturemanager')
    reporter = request.config.pluginmanager.getplugin('terminalreporter')

    def write(line: str) -> None:
        with capture.global_and_fixture_disabled():
            if reporter is None:
                print(f'[colcon] {line}', flush=True)
            else:   # after the progress dots: a line of its own
                if getattr(reporter._tw, 'width_of_current_line', 0):
                    reporter.write('\n')
                reporter.write_line(f'[colcon] {line}')
    return write


def run_logged(say, command: list[str], cwd: Path, env: dict[str, str],
               timeout: float = 600.0) -> subprocess.CompletedProcess:
    """Run a command; say it, its exit code and its summary lines; print its output's tail
    (shown with a failure)."""
    started = time.monotonic()
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=timeout, stdin=subprocess.DEVNULL)
    output = (result.stdout + result.stderr).strip().splitlines()
    program = Path(command[0])
    shown = [str(program.relative_to(cwd)) if program.is_relative_to(cwd) else program.name,
             *('<code>' if previous == '-c' else arg
               for previous, arg in zip(command, command[1:]))]
    say(f'$ {" ".join(shown)} -> exit {result.returncode} in '
        f'{time.monotonic() - started:.1f} s')
    for line in output:
        if line.startswith('Summary:') or (line.startswith('=' * 10) and ' in ' in line):
            say(f'    {line}')
    for line in output[-25:]:
        print(f'    {line}', flush=True)
    return result


@pytest.fixture(scope='module')
def workspace(tmp_path_factory, say):
    """``colcon build`` of a copy of the package: (workspace, build result)."""
    colcon = _colcon()
    ws = tmp_path_factory.mktemp('colcon_ws')
    copy_package(ws / 'src' / 'uwoc_ros')
    env = dict(os.environ)
    result = run_logged(say, [colcon, 'build', '--event-handlers', 'console_direct+'], ws, env)
    return ws, result


@pytest.fixture(scope='module')
def install_env(workspace):
    """The environment after ``source install/setup.bash`` (on top of this one's, whose
    AMENT_PREFIX_PATH holds the venv or the sourced install: exported first, on purpose)."""
    ws, build = workspace
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    dump = subprocess.run(['bash', '-c', 'source install/setup.bash && env -0'], cwd=ws,
                          env=dict(os.environ), capture_output=True, timeout=60, check=True)
    return dict(item.split('=', 1) for item in dump.stdout.decode().split('\0') if '=' in item)


def test_colcon_build_installs_every_executable_and_the_share_files(workspace):
    """``colcon build`` exits 0 without setuptools warnings (no ``tests_require``) and the
    install space holds every console script, the config, the launch file and the index."""
    ws, result = workspace
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert 'tests_require' not in result.stdout + result.stderr
    prefix = ws / 'install' / 'uwoc_ros'
    installed = sorted(p.name for p in (prefix / 'lib' / 'uwoc_ros').iterdir())
    assert installed == sorted(console_scripts())
    share = prefix / 'share' / 'uwoc_ros'
    for name in ('package.xml', 'config/paper.yaml', 'config/graph.yaml',
                 'launch/pair.launch.py'):
        assert (share / name).is_file(), f'not installed: share/uwoc_ros/{name}'
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'uwoc_ros'
            ).is_file()


def test_install_space_finds_its_config_through_the_ament_index(workspace, install_env, say):
    """After ``source install/setup.bash``: uwoc_ros is imported from the install space, its
    config is ``get_package_share_directory('uwoc_ros')/config``, the message packages of
    the underlay are still in the index, and ``UWOC_CONFIG_DIR`` overrides the lookup."""
    ws, _ = workspace
    prefix = ws / 'install' / 'uwoc_ros'
    probe = ('import uwoc_ros; from uwoc_ros.params import config_dir; '
             'from ament_index_python.packages import get_package_share_directory as share; '
             "print(uwoc_ros.__file__); print(config_dir()); print(share('std_msgs'))")
    result = run_logged(say, [sys.executable, '-c', probe], ws, install_env)
    assert result.returncode == 0, result.stderr
    module, config, std_msgs = result.stdout.split()
    assert Path(module).is_relative_to(prefix)
    assert Path(config) == prefix / 'share' / 'uwoc_ros' / 'config'
    assert Path(std_msgs).is_dir()
    override = ws / 'my_config'
    shutil.copytree(config, override)
    result = run_logged(say, [sys.executable, '-c', probe], ws,
                        dict(install_env, UWOC_CONFIG_DIR=str(override)))
    assert result.returncode == 0 and Path(result.stdout.split()[1]) == override
    result = run_logged(say, [str(prefix / 'lib' / 'uwoc_ros' / 'uwoc_sim'), '--steps', '5'],
                        ws, install_env)
    assert result.returncode == 0, result.stderr


def _start_pair(bin_dir: Path, ns: str, bag: Path, logs: Path, env: dict[str, str]):
    """The five node executables of the install space, as graph.sh orders them, with no
    params file: each node reads the packaged config through the ament index."""
    logs.mkdir(parents=True)
    processes = {}
    for node in START_ORDER:
        args = ['-r', f'__ns:={ns}', '-r', f'/clock:={ns}/clock', '-p', 'mode:=lockstep',
                '-p', 'use_sim_time:=true', '-p', f'steps:={STEPS}']
        if node == 'recorder':
            args += ['-p', f'bag_dir:={bag}']
        with open(logs / f'{node}.log', 'w') as log:
            processes[node] = subprocess.Popen(
                [str(bin_dir / f'uwoc_{node}'), '--ros-args', *args], stdout=log,
                stderr=subprocess.STDOUT, env=env, start_new_session=True)
    return processes


def _stop_pair(processes, timeout: float) -> dict[str, int]:
    """SIGINT in graph.sh's stop order (recorder last); SIGKILL what hangs (exit -9)."""
    for group in (STOP_ORDER[:-1], STOP_ORDER[-1:]):
        for node in group:
            if processes[node].poll() is None:
                processes[node].send_signal(signal.SIGINT)
        for node in group:
            try:
                processes[node].wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                processes[node].kill()
                processes[node].wait()
    return {node: process.returncode for node, process in processes.items()}


def test_lockstep_pair_from_the_install_space_equals_the_simulator(workspace, install_env,
                                                                   tmp_path, say):
    """The installed node executables run a 40-step lockstep pair to completion (every node
    exits 0) and record a bag whose truth, estimate and command equal simulate()."""
    ws, _ = workspace
    ns = f'/colcon_{os.getpid()}'
    domain = 61 + (os.getpid() * 5 + next(_counter)) % 20
    env = dict(install_env, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    graph = read_params_file(graph_params_path())
    timeout = graph['start_timeout_s'] + STEPS * graph['command_timeout_s'] + 60.0
    bag, logs = tmp_path / 'bag', tmp_path / 'logs'
    say(f'$ install/uwoc_ros/lib/uwoc_ros/uwoc_{{{",".join(START_ORDER)}}} --ros-args '
        f'-r __ns:={ns} -r /clock:={ns}/clock -p mode:=lockstep -p use_sim_time:=true '
        f'-p steps:={STEPS} (recorder: -p bag_dir:=...), no params file')
    processes = _start_pair(ws / 'install' / 'uwoc_ros' / 'lib' / 'uwoc_ros', ns, bag, logs,
                            env)
    try:
        processes['channel'].wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass
    codes = _stop_pair(processes, graph['ack_timeout_s'] + 15.0)
    say(f'    exit codes {codes}')
    tails = {node: (logs / f'{node}.log').read_text()[-1500:] for node in processes}
    assert all(code == 0 for code in codes.values()), (codes, tails)
    stats = [line for line in (logs / 'channel.log').read_text().splitlines()
             if line.startswith(STATS_PREFIX)]
    assert stats, tails['channel']
    truth, estimate, command = recorded_arrays(bag, ns, STEPS)
    sim = simulate(load_scenario(overrides={'steps': STEPS}), steps=STEPS)
    error = max(np.abs(truth - sim.truth[0]).max(), np.abs(estimate - sim.estimate[0]).max(),
                np.abs(command - sim.command[0]).max())
    say(f'    {STEPS} steps recorded; max |graph - simulator| = {error:.1e}')
    assert error <= 1e-9


def test_scripts_run_on_the_sourced_install(workspace, install_env, tmp_path, say):
    """scripts/graph.sh in a shell where ROS 2 Jazzy and the workspace are sourced
    (ROS_DISTRO=jazzy, python3 imports rclpy, no venv on PATH): env.sh builds and activates
    no venv, the installed uwoc_graph runs a 20-step lockstep pair to the end, exit 0."""
    ws, _ = workspace
    bin_dir = tmp_path / 'system_bin'
    bin_dir.mkdir()
    (bin_dir / 'python3').write_text(f'#!/bin/sh\nexec {sys.executable} "$@"\n')
    (bin_dir / 'python3').chmod(0o755)
    venv_bin = str(Path(sys.executable).parent)
    path = ':'.join(p for p in install_env['PATH'].split(':') if p != venv_bin)
    env = {name: value for name, value in install_env.items() if name != 'VIRTUAL_ENV'}
    no_venv = tmp_path / 'no_venv'
    ns = f'/colcon_script_{os.getpid()}'
    domain = 61 + (os.getpid() * 5 + next(_counter)) % 20
    env.update(PATH=f'{bin_dir}:{path}', ROS_DISTRO='jazzy', UWOC_VENV=str(no_venv),
               ROS_DOMAIN_ID=str(domain), ROS_HOME=str(tmp_path / 'ros'))
    result = run_logged(say, ['bash', str(ws / 'src' / 'uwoc_ros' / 'scripts' / 'graph.sh'),
                              '--ns', ns, '--bag', str(tmp_path / 'bag'), '--', '-p',
                              'steps:=20'], ws, env, timeout=300.0)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert 'steps: 20' in result.stdout and (tmp_path / 'bag' / 'metadata.yaml').is_file()
    assert not no_venv.exists(), 'env.sh built a venv on a sourced Jazzy install'


LAUNCH_RUNNER = """
import sys
from ament_index_python.packages import get_package_share_directory
from launch import LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
service = LaunchService()
service.include_launch_description(IncludeLaunchDescription(PythonLaunchDescriptionSource(
    get_package_share_directory('uwoc_ros') + '/launch/pair.launch.py'),
    launch_arguments=dict(arg.split(':=', 1) for arg in sys.argv[1:]).items()))
sys.exit(service.run())
"""


@pytest.mark.skipif(importlib.util.find_spec('launch_ros') is None,
                    reason='launch_ros is not on PyPI (full install only)')
def test_launch_file_runs_a_pair_from_the_install_space(workspace, install_env, tmp_path, say):
    """On a full install (launch_ros importable): the installed pair.launch.py, run by
    launch's LaunchService with graph.sh-style arguments, runs a pid pair to the end (the
    launch exits 0 when the channel is done) and its bag equals simulate(). Skipped with the
    PyPI wheels (no launch there)."""
    ws, _ = workspace
    ns = f'/colcon_launch_{os.getpid()}'
    params = tmp_path / 'steps.yaml'
    params.write_text(f'/**:\n  ros__parameters:\n    steps: {STEPS}\n')
    domain = 61 + (os.getpid() * 5 + next(_counter)) % 20
    env = dict(install_env, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    result = run_logged(say, [sys.executable, '-c', LAUNCH_RUNNER, f'ns:={ns}',
                              'controller:=pid', f'params_file:={params}',
                              f'bag_dir:={tmp_path / "bag"}', 'mode:=lockstep'], ws, env,
                        timeout=300.0)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    truth, estimate, command = recorded_arrays(tmp_path / 'bag', ns, STEPS)
    sim = simulate(load_scenario(overrides={'steps': STEPS}), 'pid', steps=STEPS)
    error = max(np.abs(truth - sim.truth[0]).max(), np.abs(estimate - sim.estimate[0]).max(),
                np.abs(command - sim.command[0]).max())
    say(f'    pair.launch.py: {STEPS} steps recorded; max |graph - simulator| = {error:.1e}')
    assert error <= 1e-9


def test_colcon_test_and_test_result(workspace, install_env, say):
    """``colcon test`` (the subset :data:`COLCON_TEST_SUBSET`) and ``colcon test-result``
    exit 0 and count the tests: none failed, none errored."""
    ws, _ = workspace
    colcon = _colcon()
    result = run_logged(say, [colcon, 'test', '--event-handlers', 'console_direct+',
                         '--return-code-on-test-failure', '--pytest-args',
                         *COLCON_TEST_SUBSET], ws, install_env)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    summary = run_logged(say, [colcon, 'test-result', '--verbose'], ws, install_env)
    assert summary.returncode == 0, summary.stdout
    line = next(line for line in summary.stdout.splitlines() if line.startswith('Summary:'))
    tests, errors, failures = [int(word) for word in line.replace(',', ' ').split()
                               if word.isdigit()][:3]
    assert tests >= 10 and errors == 0 and failures == 0, line
