"""Checkpoint files of the graph's nodes: where they live, reading one, writing one per step."""

from __future__ import annotations

from collections.abc import Mapping
import json
import os
from pathlib import Path
from typing import Any

_PAGE = 4096   # a checkpoint shorter than this is written with one pwrite (atomic)


class CheckpointFiles:
    """Checkpoint files of :class:`uwoc_ros.nodes.base.UwocNode` (a mixin of a ``Node`` with
    ``node_key`` and ``_checkpoint_fds``)."""

    def checkpoint_path(self, parameter: str) -> Path | None:
        """The checkpoint file of parameter ``parameter``: its value, or for ``''`` the
        default ``$ROS_HOME/uwoc/checkpoints/<namespace>/<node>.json`` (ROS_HOME defaults to
        ``~/.ros``), or None for ``off``."""
        value = self.get_parameter(parameter).value
        if value == 'off':
            return None
        if value:
            return Path(value)
        home = Path(os.environ.get('ROS_HOME') or Path.home() / '.ros')
        label = self.get_namespace().strip('/').replace('/', '_') or 'root'
        path = home / 'uwoc' / 'checkpoints' / label / f'{self.node_key}.json'
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            self.get_logger().warning(f'no checkpoint ({path.parent}: {error})')
            return None
        return path

    def read_checkpoint(self, path: Path | None, stamp: int, dt_ns: int, max_gap_steps: int
                        ) -> tuple[dict[str, Any], int] | None:
        """A checkpoint of :meth:`write_checkpoint_file` that is 1 … ``max_gap_steps`` steps
        older than ``stamp``: (its content, the gap in steps); None (logged why) otherwise."""
        if path is None or not path.is_file():
            return None
        try:
            saved = json.loads(path.read_text())
            gap = int(round((stamp - int(saved['stamp_ns'])) / dt_ns))
        except (OSError, ValueError, KeyError, TypeError) as error:
            self.get_logger().warning(f'checkpoint {path} unusable: {error}')
            return None
        if not 0 < gap <= max_gap_steps:
            self.get_logger().info(f'checkpoint {path} {gap} steps away (limit '
                                   f'{max_gap_steps}): not used')
            return None
        return saved, gap

    def write_checkpoint_file(self, path: Path, stamp: int, content: Mapping[str, Any]) -> None:
        """``{'stamp_ns': stamp, **content}`` as JSON to ``path`` (a throttled warning if it
        cannot be written).

        Written in place with one ``pwrite`` at offset 0 into a file kept open, padded with
        spaces to the file's length: a write of less than a page is never cut short by a
        signal, so a killed node leaves the old or the new checkpoint, never half of one, at
        ~10 µs instead of ~0.7 ms for a temporary file and a rename (measured on the loaded
        2-core machine; it is done every step). Larger contents: temporary file and rename.
        """
        data = json.dumps({'stamp_ns': stamp, **content}).encode()
        try:
            if len(data) >= _PAGE:
                tmp = path.with_name(path.name + '.tmp')
                tmp.write_bytes(data)
                os.replace(tmp, path)
                return
            fd = self._checkpoint_fds.get(path)
            if fd is None:
                fd = self._checkpoint_fds[path] = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            size = os.fstat(fd).st_size
            os.pwrite(fd, data.ljust(min(max(size, len(data)), _PAGE - 1)), 0)
        except OSError as error:
            self.get_logger().warn(f'checkpoint {path} not written: {error}',
                                   throttle_duration_sec=5.0)
