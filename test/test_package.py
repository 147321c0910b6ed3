"""The package as a ROS 2 package (issue 13 items 2, 5, 7): package.xml against the code's
imports, requirements-ros.txt, the launch file against setup.py and the parameter schema, and
scripts/env.sh on a sourced Jazzy install as well as in the venv.

``launch`` and ``launch_ros`` are not on PyPI: the launch file is checked statically (ast) and
run against recording stand-ins of the few launch classes it uses; it is loaded by the real
launch only where launch_ros is importable (a full install), else that test is skipped.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path
import re
import subprocess
import sys
import types
import xml.etree.ElementTree as ET

from package_helpers import ROOT, console_scripts
import pytest

from uwoc_ros.contract.topics import CLOCK, NODES, TOPICS_BY_NAME
from uwoc_ros.params import ROS_PARAMETERS, node_specs, scenario_specs

LAUNCH = ROOT / 'launch' / 'pair.launch.py'

# ---- package.xml against the imports -----------------------------------------------------------

#: Dependencies of code merged from other branches of issue 13 (the graph runner's lifecycle
#: client, the Foxglove bridge's WebSocket test): package.xml lists them already; until that
#: code is here they may be unused.
ARRIVING = {'lifecycle_msgs', 'python3-websockets'}
#: Python modules whose rosdep key exists (rosdistro rosdep/python.yaml, measured) → that key.
ROSDEP_KEYS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'numba': 'python3-numba',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib', 'pytest': 'python3-pytest',
    'filterpy': 'python3-filterpy-pip', 'rosbags': 'python3-rosbags-pip',
    'cvxpy': 'python3-cvxpy-pip', 'mcap_ros2': 'mcap-ros2-support',
    'websockets': 'python3-websockets',
}
#: Executables the tests run → their rosdep key.
TOOL_KEYS = {'ruff': 'python3-ruff-pip'}
#: Python modules without a rosdep key → their PyPI distribution (requirements-ros.txt).
NO_KEY = {'osqp': 'osqp', 'mcap': 'mcap', 'dask': 'dask', 'distributed': 'distributed',
          'clarabel': 'clarabel', 'foxglove': 'foxglove-sdk'}
#: ROS packages imported as Python modules (their rosdep key is the package name).
ROS_MODULES = {'rclpy', 'ament_index_python', 'launch', 'launch_ros'}
_ROS_INTERFACE = re.compile(r'^([a-z][a-z0-9_]*)/(?:msg|srv|action)/[A-Z][A-Za-z0-9]*$')


def _local_modules() -> set[str]:
    """Modules of this repository that are not uwoc_ros (test helpers, benchmarks)."""
    return {path.stem for folder in ('test', 'benchmarks') for path in (ROOT / folder).rglob(
        '*.py')} | {'uwoc_ros'}


def _is_ros(module: str) -> bool:
    return module in ROS_MODULES or module.endswith(('_msgs', '_interfaces', '_srvs'))


def used_dependencies(paths, named_types: bool = True) -> dict[str, set[str]]:
    """Top-level third-party modules imported (and, with ``named_types``, ROS interface
    packages named in ``pkg/msg/Type`` strings: the contract loads its message classes by
    name) by the Python files under ``paths`` → the files using them."""
    local = _local_modules()
    used: dict[str, set[str]] = {}
    for path in sorted(p for root in paths for p in (root.rglob('*.py') if root.is_dir()
                                                       else [root])):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            modules = []
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules = [node.module]
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                match = _ROS_INTERFACE.match(node.value) if named_types else None
                modules = [match.group(1)] if match else []
                if node.value in TOOL_KEYS and 'test' in path.parts:
                    modules = [node.value]
            for module in modules:
                top = module.split('.')[0]
                if top not in sys.stdlib_module_names and top not in local:
                    used.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    return used


def rosdep_key(module: str) -> str | None:
    """The rosdep key of a module (None: it has none, see :data:`NO_KEY`)."""
    if _is_ros(module):
        return module
    if module in ROSDEP_KEYS or module in TOOL_KEYS:
        return {**ROSDEP_KEYS, **TOOL_KEYS}[module]
    if module in NO_KEY:
        return None
    raise AssertionError(f'{module}: imported but not mapped to a rosdep key or to NO_KEY in '
                         'test/test_package.py (look the key up in rosdep/python.yaml)')


def package_xml_depends() -> dict[str, list[str]]:
    """Dependency tag → the keys package.xml lists under it."""
    depends: dict[str, list[str]] = {}
    for element in ET.parse(ROOT / 'package.xml').getroot():
        if element.tag.endswith('depend'):
            depends.setdefault(element.tag, []).append(element.text.strip())
    return depends


def _keys_of(used: dict[str, set[str]]) -> dict[str, set[str]]:
    keys: dict[str, set[str]] = {}
    for module, files in used.items():
        key = rosdep_key(module)
        if key is not None:
            keys.setdefault(key, set()).update(files)
    return keys


def test_package_xml_lists_exactly_the_used_dependencies():
    """exec_depend = what uwoc_ros and launch/ import or name; test_depend = what the tests
    use beyond that; every key exists; nothing without a key (osqp, mcap, ...) is listed."""
    depends = package_xml_depends()
    exec_keys = _keys_of(used_dependencies([ROOT / 'uwoc_ros', ROOT / 'launch']))
    used_by_tests = used_dependencies([ROOT / 'test'], named_types=False)
    test_keys = {key: files for key, files in _keys_of(used_by_tests).items()
                 if key not in exec_keys}
    assert depends.pop('buildtool_depend') == ['ament_python']
    listed_exec = depends.pop('exec_depend', [])
    listed_test = depends.pop('test_depend', [])
    assert not depends, f'package.xml: unexpected dependency tags {sorted(depends)}'
    assert len(set(listed_exec)) == len(listed_exec) and len(set(listed_test)) == len(listed_test)
    missing = {key: sorted(files) for key, files in exec_keys.items() if key not in listed_exec}
    assert not missing, f'package.xml lacks <exec_depend> for (key: used in) {missing}'
    missing = {key: sorted(files) for key, files in test_keys.items() if key not in listed_test}
    assert not missing, f'package.xml lacks <test_depend> for (key: used in) {missing}'
    unused = sorted(set(listed_exec) - set(exec_keys) - ARRIVING) + sorted(
        set(listed_test) - set(test_keys) - ARRIVING)
    assert not unused, f'package.xml lists dependencies nothing uses: {unused}'
    known = set(ROSDEP_KEYS.values()) | set(TOOL_KEYS.values())
    for key in listed_exec + listed_test:
        assert _is_ros(key) or key in known, f'package.xml: {key} is no rosdep key'


def _pins(path: Path) -> dict[str, str]:
    """``name → version`` of a requirements file (extras dropped, names normalised)."""
    pins = {}
    for line in path.read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            name, version = line.split('==')
            pins[re.sub(r'\[.*\]', '', name).lower().replace('_', '-')] = version.strip()
    return pins


def test_requirements_ros_lists_what_has_no_rosdep_key():
    """requirements-ros.txt (pip, for a full install) holds every imported module that has no
    rosdep key, only such modules, at the pins of requirements.txt."""
    ros_pins = _pins(ROOT / 'requirements-ros.txt')
    venv_pins = _pins(ROOT / 'requirements.txt')
    used = used_dependencies([ROOT / 'uwoc_ros', ROOT / 'launch', ROOT / 'test'])
    needed = {NO_KEY[m] for m in used if rosdep_key(m) is None}
    # cvxpy's wheel brings clarabel (the tests' reference solver): cvxpy has a key
    needed.discard('clarabel')
    assert needed <= set(ros_pins), f'requirements-ros.txt lacks {sorted(needed - set(ros_pins))}'
    assert set(ros_pins) <= set(NO_KEY.values()), \
        f'requirements-ros.txt: {sorted(set(ros_pins) - set(NO_KEY.values()))} have a rosdep key'
    for name, version in ros_pins.items():
        assert venv_pins.get(name, version) == version, \
            f'{name}: {version} in requirements-ros.txt, {venv_pins[name]} in requirements.txt'


# ---- the launch file ---------------------------------------------------------------------------

def _module_constants(tree: ast.Module) -> dict[str, object]:
    constants = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(
                node.targets[0], ast.Name):
            try:
                constants[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass
    return constants


def _value(node: ast.expr, constants: dict[str, object]):
    if isinstance(node, ast.Name) and node.id in constants:
        return constants[node.id]
    return ast.literal_eval(node)


def launch_nodes(path: Path = LAUNCH) -> list[dict]:
    """Every ``Node(...)`` of a launch file: package, executable, name, the keys of the
    parameter dicts and the remapped topic names (read with ast, nothing imported)."""
    tree = ast.parse(path.read_text())
    constants = _module_constants(tree)
    nodes = []
    for call in ast.walk(tree):
        if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Name)
                and call.func.id == 'Node'):
            continue
        keywords = {k.arg: k.value for k in call.keywords}
        parameters = [key.value for dict_node in ast.walk(keywords.get('parameters', ast.List(
            elts=[]))) if isinstance(dict_node, ast.Dict) for key in dict_node.keys]
        remappings = [_value(pair.elts[0], constants)
                      for pair in getattr(keywords.get('remappings'), 'elts', [])]
        nodes.append({field: _value(keywords[field], constants)
                      for field in ('package', 'executable', 'name')}
                     | {'parameters': parameters, 'remappings': remappings})
    return nodes


def test_launch_file_names_real_executables_parameters_and_topics():
    """Each node of pair.launch.py is a console script of setup.py that runs that node; each
    parameter it sets is declared by that node (schema or rclpy's own); each remapped topic
    is one of the node's topics; its config files exist; setup.py installs it."""
    scripts = console_scripts()
    nodes = launch_nodes()
    assert sorted(node['name'] for node in nodes) == sorted(NODES)
    for node in nodes:
        name = node['name']
        assert node['package'] == 'uwoc_ros'
        assert node['executable'] in scripts, f'{node["executable"]} is not in setup.py'
        module, function = scripts[node['executable']].split(':')
        assert module.startswith('uwoc_ros.nodes.') and name in (module.split('.')[-1],
                                                                  function), \
            f'{node["executable"]} = {scripts[node["executable"]]} does not run the {name} node'
        declared = {spec.name for spec in node_specs(name) + scenario_specs(name)}
        for parameter in node['parameters']:
            assert parameter in declared or parameter in ROS_PARAMETERS, \
                f'{LAUNCH.name}: {name} does not declare parameter {parameter!r}'
        for topic in node['remappings']:
            assert topic in TOPICS_BY_NAME, f'{LAUNCH.name}: {topic} is no topic of the graph'
            spec = TOPICS_BY_NAME[topic]
            assert topic == CLOCK.name or name in (
                spec.publishers + spec.subscribers + spec.optional_subscribers), \
                f'{LAUNCH.name}: {name} neither publishes nor subscribes {topic}'
        assert node['remappings'] == [CLOCK.name], 'every node takes the pair-local /clock'
    for text in re.findall(r"'([a-z_]+\.yaml)'", LAUNCH.read_text()):
        assert (ROOT / 'config' / text).is_file(), f'{LAUNCH.name}: no config/{text}'
    assert "glob('launch/*.launch.py')" in (ROOT / 'setup.py').read_text()


def test_launch_arguments_are_the_graph_scripts():
    """The launch arguments are graph.sh's options (each says which), and every option of
    graph.sh that is about the pair (not the runner's process) has its argument."""
    from uwoc_ros.graph.runner import build_parser

    arguments = _module_constants(ast.parse(LAUNCH.read_text()))['ARGUMENTS']
    options = {action.dest: action for action in build_parser()._actions}
    runner_only = {'help', 'log_dir', 'timeout', 'print_parameter_tables', 'update_docs',
                   'pin_loop', 'single_process'}
    # graph.sh gains --respawn, --respawn-delay, --respawn-max-retries with issue 12 item 4
    # (helper "runner", merged separately); until then their launch arguments stand alone
    arriving = {'respawn', 'respawn_delay', 'respawn_max_retries'}
    mapped = {}
    for name, default, description in arguments:
        match = re.search(r'graph\.sh (--[a-z-]+)', description)
        assert match, f'launch argument {name}: its description names no graph.sh option'
        dest = match.group(1)[2:].replace('-', '_')
        if dest in arriving and dest not in options:
            continue
        assert dest in options, f'launch argument {name}: graph.sh has no {match.group(1)}'
        mapped[dest] = (name, default)
        if options[dest].choices:
            assert default == '' or default in options[dest].choices
        elif options[dest].default not in (None, []):
            assert default == str(options[dest].default), \
                f'launch argument {name} defaults to {default}, graph.sh to ' \
                f'{options[dest].default}'
    missing = sorted(set(options) - runner_only - set(mapped))
    assert not missing, (f'graph.sh options {missing} have no argument in {LAUNCH.name}: add '
                         'them to its ARGUMENTS (or, if they are about the runner process '
                         'only, to runner_only here)')
    assert mapped['mode'][1] == 'lockstep'   # config/graph.yaml's mode


class _Recorded:
    """A stand-in of a launch class: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration(_Recorded):
    def perform(self, context):
        return context[self.args[0]]


def _stand_in_modules() -> dict[str, types.ModuleType]:
    names = {'launch': ['LaunchDescription'],
             'launch.actions': ['DeclareLaunchArgument', 'EmitEvent', 'OpaqueFunction',
                                'RegisterEventHandler'],
             'launch.event_handlers': ['OnProcessExit'], 'launch.events': ['Shutdown'],
             'launch_ros': [], 'launch_ros.actions': ['Node'], 'launch.substitutions': []}
    modules = {}
    for module_name, classes in names.items():
        module = types.ModuleType(module_name)
        for class_name in classes:
            setattr(module, class_name, type(class_name, (_Recorded,), {}))
        modules[module_name] = module
    modules['launch.substitutions'].LaunchConfiguration = _LaunchConfiguration
    return modules


def _run_launch_file(monkeypatch, arguments: dict[str, str]):
    """Execute pair.launch.py against the stand-ins; (node kwargs by name, other actions)."""
    for name, module in _stand_in_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    namespace = {'__name__': 'pair_launch', '__file__': str(LAUNCH)}
    exec(compile(LAUNCH.read_text(), str(LAUNCH), 'exec'), namespace)  # noqa: S102
    description = namespace['generate_launch_description']()
    declared, opaque = {}, []
    for entity in description.args[0]:
        if type(entity).__name__ == 'DeclareLaunchArgument':
            declared[entity.args[0]] = entity.kwargs['default_value']
        else:
            opaque.append(entity)
    context = {**declared, **arguments}
    actions = opaque[0].kwargs['function'](context)
    nodes = {a.kwargs['name']: a.kwargs for a in actions if type(a).__name__ == 'Node'}
    return nodes, [a for a in actions if type(a).__name__ != 'Node']


def test_launch_file_runs_with_the_scripts_defaults_and_arguments(monkeypatch):
    """Executed (against stand-ins of launch's classes): the packaged params files first, the
    arguments as parameters (empty ones left out), /clock into the namespace, and the launch
    shuts down when the channel exits."""
    nodes, others = _run_launch_file(monkeypatch, {})
    share = Path(os.path.dirname(nodes['channel']['parameters'][0]))
    assert [Path(p).name for p in nodes['channel']['parameters'][:2]] == ['paper.yaml',
                                                                        'graph.yaml']
    assert (share / 'paper.yaml').is_file()
    assert nodes['channel']['parameters'][2] == {'mode': 'lockstep', 'use_sim_time': True}
    assert nodes['controller']['parameters'][2] == {'mode': 'lockstep', 'use_sim_time': True}
    assert nodes['recorder']['remappings'] == [('/clock', '/clock')]
    assert not any('respawn' in n for n in nodes.values())
    handlers = {h.args[0].kwargs['target_action'].kwargs['name']: h.args[0].kwargs['on_exit']
                for h in others}
    assert sorted(handlers) == sorted(NODES)
    running, stopping = types.SimpleNamespace(is_shutdown=False), types.SimpleNamespace(
        is_shutdown=True)
    (done,) = handlers['channel'](types.SimpleNamespace(returncode=0), running)
    assert done.kwargs['event'].kwargs['reason'] == 'the channel finished the run'
    (died,) = handlers['estimator'](types.SimpleNamespace(returncode=-9), running)
    assert died.kwargs['event'].kwargs['reason'] == 'estimator ended with exit -9'
    assert handlers['recorder'](types.SimpleNamespace(returncode=0), stopping) is None

    nodes, _ = _run_launch_file(monkeypatch, {
        'ns': '/pair1', 'controller': 'pid', 'params_file': 'a.yaml,b.yaml', 'bag_dir': '/b',
        'mode': 'realtime'})
    assert all(n['namespace'] == '/pair1' and n['remappings'] == [('/clock', '/pair1/clock')]
               for n in nodes.values())
    assert nodes['controller']['parameters'][2:] == ['a.yaml', 'b.yaml', {
        'mode': 'realtime', 'use_sim_time': False, 'controller': 'pid'}]
    assert nodes['recorder']['parameters'][-1]['bag_dir'] == '/b'
    assert 'controller' not in nodes['channel']['parameters'][-1]

    nodes, others = _run_launch_file(monkeypatch, {
        'respawn': 'estimator, controller', 'respawn_delay': '0.5', 'respawn_max_retries': '2'})
    policy = {'respawn': True, 'respawn_delay': 0.5, 'respawn_max_retries': 2}
    assert {name for name in NODES if nodes[name].get('respawn')} == {'estimator', 'controller'}
    assert {key: nodes['estimator'][key] for key in policy} == policy
    handlers = {h.args[0].kwargs['target_action'].kwargs['name']: h.args[0].kwargs['on_exit']
                for h in others}
    died = types.SimpleNamespace(returncode=1)
    running = types.SimpleNamespace(is_shutdown=False)
    # launch respawns the estimator twice; its third death ends the launch
    assert handlers['estimator'](died, running) is None
    assert handlers['estimator'](died, running) is None
    assert handlers['estimator'](died, running) is not None
    with pytest.raises(ValueError, match='respawn: unknown node.*tx'):
        _run_launch_file(monkeypatch, {'respawn': 'tx'})


def test_launch_file_loads_in_real_launch():
    """On a full install (launch_ros importable): the real launch loads the file and its
    OpaqueFunction yields the five nodes. Skipped with the PyPI wheels (no launch there)."""
    pytest.importorskip('launch_ros', reason='launch_ros is not on PyPI (full install only)')
    from launch import LaunchContext
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.launch_description_sources import get_launch_description_from_python_launch_file

    description = get_launch_description_from_python_launch_file(str(LAUNCH))
    context = LaunchContext()
    actions = []
    for entity in description.entities:
        if isinstance(entity, DeclareLaunchArgument):
            entity.execute(context)
        elif isinstance(entity, OpaqueFunction):
            actions += entity.execute(context) or []
    executables = sorted(a.node_executable for a in actions if hasattr(a, 'node_executable'))
    assert executables == sorted(f'uwoc_{node}' for node in NODES)


# ---- scripts/env.sh: a sourced Jazzy install or the venv ---------------------------------------

def _env_sh(tmp_path: Path, path: str, **variables) -> subprocess.CompletedProcess:
    """Source scripts/env.sh in a clean bash with ``PATH`` and ``variables``; print the mode,
    VIRTUAL_ENV, where uwoc_graph resolves, AMENT_PREFIX_PATH."""
    env = {'HOME': str(tmp_path), 'PATH': path, 'ROS_HOME': str(tmp_path / 'ros'), **variables}
    script = ('source scripts/env.sh || exit $?; echo "mode=$UWOC_ENV"; '
              'echo "venv=${VIRTUAL_ENV:-}"; echo "graph=$(command -v uwoc_graph)"; '
              'echo "ament=${AMENT_PREFIX_PATH:-}"')
    return subprocess.run(['bash', '-c', script], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=120)


def _fields(result: subprocess.CompletedProcess) -> dict[str, str]:
    return dict(line.split('=', 1) for line in result.stdout.splitlines() if '=' in line)


def _fake_prefix(tmp_path: Path) -> Path:
    """An ament prefix holding stand-in uwoc_ros executables (as a colcon install has)."""
    prefix = tmp_path / 'ws' / 'install' / 'uwoc_ros'
    bin_dir = prefix / 'lib' / 'uwoc_ros'
    bin_dir.mkdir(parents=True)
    for name in ('uwoc_graph', 'uwoc_main'):
        (bin_dir / name).write_text(f'#!/bin/sh\necho "installed {name} $*"\n')
        (bin_dir / name).chmod(0o755)
    return prefix


def _python_only(tmp_path: Path) -> str:
    """A bin folder whose python3 is this interpreter (it imports rclpy) and nothing else of
    the venv (no uwoc_* on PATH): what a sourced system install looks like."""
    bin_dir = tmp_path / 'system_bin'
    bin_dir.mkdir()
    (bin_dir / 'python3').write_text(f'#!/bin/sh\nexec {sys.executable} "$@"\n')
    (bin_dir / 'python3').chmod(0o755)
    return str(bin_dir)


def test_env_sh_uses_a_sourced_jazzy_install(tmp_path):
    """ROS_DISTRO=jazzy with rclpy importable (here: a python3 on PATH that runs this
    interpreter, as a sourced install has its own): no venv is built or activated, the
    executables come from the ament prefix holding uwoc_ros, and the scripts run them."""
    prefix = _fake_prefix(tmp_path)
    python_bin = _python_only(tmp_path)
    no_venv = tmp_path / 'no_venv'
    variables = {'ROS_DISTRO': 'jazzy', 'AMENT_PREFIX_PATH': f'{prefix}:{sys.prefix}',
                 'UWOC_VENV': str(no_venv)}
    result = _env_sh(tmp_path, f'{python_bin}:/usr/bin:/bin', **variables)
    assert result.returncode == 0, result.stderr
    fields = _fields(result)
    assert fields['mode'] == 'ros' and fields['venv'] == ''
    assert fields['graph'] == str(prefix / 'lib' / 'uwoc_ros' / 'uwoc_graph')
    assert fields['ament'] == f'{prefix}:{sys.prefix}'    # left as the install set it
    assert not no_venv.exists(), 'env.sh built a venv on a sourced Jazzy install'
    script = subprocess.run(['bash', 'scripts/graph.sh', '--ns', '/p'], cwd=ROOT, env={
        'HOME': str(tmp_path), 'PATH': f'{python_bin}:/usr/bin:/bin', **variables},
        capture_output=True, text=True, timeout=120)
    assert script.returncode == 0 and script.stdout.strip() == 'installed uwoc_graph --ns /p'
    assert not no_venv.exists()


def test_env_sh_on_jazzy_without_uwoc_ros_says_what_to_do(tmp_path):
    """A sourced Jazzy without uwoc_ros built into it: one line naming the fix, exit 1."""
    python_bin = _python_only(tmp_path)
    result = _env_sh(tmp_path, f'{python_bin}:/usr/bin:/bin', ROS_DISTRO='jazzy',
                     AMENT_PREFIX_PATH=str(tmp_path / 'empty'), UWOC_VENV=str(tmp_path / 'v'))
    assert result.returncode == 1
    assert result.stderr.count('\n') == 1 and 'colcon build' in result.stderr
    assert not (tmp_path / 'v').exists()


@pytest.mark.parametrize('variables', [{}, {'ROS_DISTRO': 'jazzy', 'UWOC_USE_VENV': '1'},
                                       {'ROS_DISTRO': 'humble'}],
                         ids=['no-ros', 'forced-venv', 'other-distro'])
def test_env_sh_falls_back_to_the_venv(tmp_path, variables):
    """No sourced Jazzy (or UWOC_USE_VENV=1): the venv is activated and its ament index used
    (set-up skipped here: UWOC_SKIP_SETUP, the venv exists)."""
    if sys.prefix == sys.base_prefix:
        pytest.skip('not run from a venv (a sourced Jazzy install)')
    result = _env_sh(tmp_path, '/usr/bin:/bin', UWOC_SKIP_SETUP='1', UWOC_VENV=sys.prefix,
                     **variables)
    assert result.returncode == 0, result.stderr
    fields = _fields(result)
    assert fields['mode'] == 'venv' and Path(fields['venv']) == Path(sys.prefix)
    assert fields['ament'].split(':')[0] == fields['venv']
    assert Path(fields['graph']).parent == Path(sys.prefix) / 'bin'


def test_env_sh_jazzy_without_rclpy_uses_the_venv(tmp_path):
    """ROS_DISTRO=jazzy but python3 cannot import rclpy (a half-sourced shell): the venv."""
    probe = subprocess.run(['/usr/bin/python3', '-c', 'import rclpy'], capture_output=True)
    if probe.returncode == 0:
        pytest.skip('the system python3 imports rclpy here')
    if sys.prefix == sys.base_prefix:
        pytest.skip('not run from a venv (a sourced Jazzy install)')
    result = _env_sh(tmp_path, '/usr/bin:/bin', ROS_DISTRO='jazzy', UWOC_SKIP_SETUP='1',
                     UWOC_VENV=sys.prefix)
    assert result.returncode == 0 and _fields(result)['mode'] == 'venv', result.stderr
