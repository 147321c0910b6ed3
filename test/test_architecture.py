"""The house: which part may import which, no import circles, modest modules and functions,
every constant once; and docs/architecture.md draws exactly the arrows enforced here.

The parts and their allowed arrows are the table :data:`ALLOWED`; the picture in
docs/architecture.md (a Mermaid graph) must list the same arrows, so the map stays true.
"""

from __future__ import annotations

import ast
from pathlib import Path
import re
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'uwoc_ros'

#: Part → the parts it may import (besides itself). Nothing imports graph but graph; nothing
#: imports nodes but nodes and graph.
ALLOWED: dict[str, set[str]] = {
    'core': set(),
    'contract': {'core'},
    'params': {'contract', 'core'},
    'bag': {'contract', 'core'},
    'analysis': {'bag', 'contract', 'params', 'core'},
    'nodes': {'bag', 'contract', 'params', 'core'},
    'graph': {'nodes', 'analysis', 'bag', 'contract', 'params', 'core'},
}
#: Third-party packages a part must never import (at any level, lazily included).
ROS = ('rclpy', 'rosidl_runtime_py', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs',
       'sensor_msgs', 'geometry_msgs', 'diagnostic_msgs', 'rosgraph_msgs')
FORBIDDEN: dict[str, tuple[str, ...]] = {
    'core': (*ROS, 'yaml', 'ament_index_python', 'mcap', 'rosbags', 'matplotlib'),
    'contract': ('rclpy', 'yaml', 'mcap', 'rosbags'),
    'params': ('rclpy',),
    'bag': ('rclpy',),
    'analysis': ROS,
}
#: Modules and functions past the size limits, with the reason.
LONG_MODULES: dict[str, str] = {}
#: Long test functions: one scenario end to end (their docstrings say so).
_ONE_SCENARIO = 'one scenario end to end on one running graph: the steps depend on each other'
LONG_FUNCTIONS: dict[str, str] = {
    f'test/{name}': _ONE_SCENARIO for name in (
        'test_faults.py:test_estimator_rejects_bad_samples',
        'test_faults.py:test_stale_estimate_safe_command_and_recovery',
        'test_faults_restart.py:test_sigkill_and_restart_estimator_and_controller',
        'test_faults_restart.py:test_realtime_estimator_sigkill_safe_command_every_sample',
        'test_graph.py:test_controller_swap_bad_parameters_and_truth_isolation',
        'test_recorder.py:'
        'test_recorder_records_its_namespaces_exactly_and_continues_after_a_restart')
}
#: Where the size rule applies: the package, its tests and its benchmarks.
SIZED_DIRS = (PACKAGE, ROOT / 'test', ROOT / 'benchmarks')
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80


def modules() -> dict[str, Path]:
    """Dotted name → path of every module of the package."""
    found = {}
    for path in sorted(PACKAGE.rglob('*.py')):
        parts = path.relative_to(ROOT).with_suffix('').parts
        name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
        found[name] = path
    return found


def part_of(module: str) -> str:
    """The part a module of the package belongs to (``uwoc_ros.core.sim`` → ``core``)."""
    return module.split('.')[1] if module.count('.') else 'package'


def imports_of(path: Path, module: str) -> set[str]:
    """Every module a file imports, at any level (lazy imports in functions included)."""
    found: set[str] = set()
    package = module if path.name == '__init__.py' else module.rsplit('.', 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(anchor + ([base] if base else []))
            found.add(base)
            found.update(f'{base}.{alias.name}' for alias in node.names)
    return found


def internal_graph() -> dict[str, set[str]]:
    """Module → the package's modules it imports."""
    names = modules()
    return {name: {imported for imported in imports_of(path, name)
                   if imported in names and imported != name}
            for name, path in names.items()}


def test_parts_import_only_what_the_map_allows():
    violations = []
    for module, imported in internal_graph().items():
        part = part_of(module)
        for target in imported:
            other = part_of(target)
            if other != part and other not in ALLOWED.get(part, set()) and other != 'package':
                violations.append(f'{module} -> {target}')
    assert not violations, violations


def test_no_forbidden_third_party_imports():
    violations = []
    for module, path in modules().items():
        forbidden = FORBIDDEN.get(part_of(module), ())
        for imported in imports_of(path, module):
            if imported.split('.')[0] in forbidden:
                violations.append(f'{module} imports {imported}')
    assert not violations, violations


@pytest.mark.parametrize('part', ['core', 'contract', 'params', 'bag', 'analysis'])
def test_importing_a_part_leaves_rclpy_out(part):
    """In a fresh interpreter: every module of the part imported, no rclpy (nor a message
    package) in sys.modules."""
    names = [name for name in modules() if part_of(name) == part and not name.endswith(
        '__main__')]
    code = ('import sys\n' + ''.join(f'import {name}\n' for name in names)
            + f"print(sorted(m for m in sys.modules if m.split('.')[0] in {ROS!r}))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    assert names
    assert out.stdout.strip() == '[]', out.stdout


def test_no_import_circles():
    """No two modules of the package reach each other through imports (lazy ones included)."""
    graph = internal_graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles = []

    def visit(node: str) -> None:       # Tarjan's strongly connected components
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in graph[node]:
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for node in graph:
        if node not in index:
            visit(node)
    assert not circles, circles


def test_modules_and_functions_stay_small():
    """A module past 600 lines or a function past 80 is split (or says why it is not), in
    the package, test/ and benchmarks/; every exemption still applies to something."""
    long_modules, long_functions, seen = [], [], set()
    for path in sorted(p for folder in SIZED_DIRS for p in folder.rglob('*.py')):
        name = path.relative_to(ROOT).as_posix()
        lines = len(path.read_text().splitlines())
        if lines > MAX_MODULE_LINES:
            seen.add(name)
            if name not in LONG_MODULES:
                long_modules.append(f'{name}: {lines}')
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    seen.add(f'{name}:{node.name}')
                    if f'{name}:{node.name}' not in LONG_FUNCTIONS:
                        long_functions.append(f'{name}:{node.name}: {length}')
    assert not long_modules and not long_functions, (long_modules, long_functions)
    stale = sorted((set(LONG_MODULES) | set(LONG_FUNCTIONS)) - seen)
    assert not stale, f'exemptions no longer needed: {stale}'


@pytest.mark.parametrize('pattern, home', [
    (r"'UWOC_STATS ", 'uwoc_ros/contract/topics.py'),
    (r"\('transmitter', 'channel', 'estimator', 'controller', 'recorder'\)",
     'uwoc_ros/contract/topics.py'),
    (r"\('mpc', 'lqr', 'pid', 'p'\)", 'uwoc_ros/core/schema.py'),
    (r"\('lockstep', 'realtime'\)", 'uwoc_ros/params/__init__.py'),
    (r"'horizon': 30", None),                    # the MPC's numbers live in config/paper.yaml
])
def test_every_constant_once(pattern, home):
    """Each of these constants is written in one module only (or, None: in none)."""
    holders = [path.relative_to(ROOT).as_posix() for path in modules().values()
               if re.search(pattern, path.read_text())]
    assert holders == ([home] if home else []), holders


def test_architecture_map_draws_the_enforced_arrows():
    """docs/architecture.md's Mermaid picture has exactly the arrows of :data:`ALLOWED`, and
    every part it names is a folder or module of the package."""
    text = (ROOT / 'docs' / 'architecture.md').read_text()
    block = text.split('```mermaid', 1)[1].split('```', 1)[0]
    drawn = set(re.findall(r'^\s*(\w+)\s*-->\s*(\w+)\s*$', block, re.M))
    allowed = {(part, other) for part, others in ALLOWED.items() for other in others}
    assert drawn == allowed, (sorted(drawn - allowed), sorted(allowed - drawn))
    for part in ALLOWED:
        assert (PACKAGE / part).is_dir() or (PACKAGE / f'{part}.py').is_file(), part
