"""Helpers of the packaging tests (test_package, test_colcon): setup.py's console scripts read
with ast (running setup.py would install), a workspace copy of the repository.

Not a test module (pytest collects ``test_*.py`` only); imported as ``package_helpers``.
"""

from __future__ import annotations

import ast
from pathlib import Path
import shutil
import subprocess

ROOT = Path(__file__).resolve().parents[1]
#: What a colcon workspace's ``src/uwoc_ros`` needs when git cannot list the repository.
PACKAGE_FILES = ('setup.py', 'setup.cfg', 'package.xml', 'resource', 'config', 'launch',
                 'uwoc_ros', 'test', 'ruff.toml', 'scripts', 'requirements.txt',
                 'requirements-ros.txt', 'benchmarks')


def console_scripts(setup_py: Path = ROOT / 'setup.py') -> dict[str, str]:
    """``name → module:function`` of setup.py's ``CONSOLE_SCRIPTS`` list."""
    tree = ast.parse(setup_py.read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'CONSOLE_SCRIPTS' for t in node.targets):
            entries = ast.literal_eval(node.value)
            return {name.strip(): target.strip()
                    for name, target in (entry.split('=', 1) for entry in entries)}
    raise AssertionError(f'{setup_py}: no CONSOLE_SCRIPTS list')


def repository_files() -> list[str]:
    """The repository's files as a clone has them: git's tracked and untracked-not-ignored
    files (no .venv, build, caches); :data:`PACKAGE_FILES` without git."""
    try:
        listing = subprocess.run(['git', 'ls-files', '-z', '--cached', '--others',
                                  '--exclude-standard'], cwd=ROOT, capture_output=True,
                                 check=True, timeout=60).stdout.decode()
    except (OSError, subprocess.SubprocessError):
        return list(PACKAGE_FILES)
    return [name for name in listing.split('\0') if name and (ROOT / name).exists()]


def copy_package(destination: Path) -> Path:
    """Copy the repository (:func:`repository_files`) to ``destination``, a workspace's
    ``src/uwoc_ros``."""
    destination.mkdir(parents=True, exist_ok=True)
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '.pytest_cache')
    for name in repository_files():
        source, target = ROOT / name, destination / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.is_dir():
            shutil.copytree(source, target, ignore=ignore, dirs_exist_ok=True)
        else:
            shutil.copy2(source, target)
    return destination
