"""Node processes of the graph runner: dying with the runner, respawn policy, exit reasons.

* :func:`die_with_parent`: in the child, ``prctl(PR_SET_PDEATHSIG, SIGTERM)`` (Linux), so a
  node stops cleanly (the recorder closes its bag) when the runner dies, even by SIGKILL;
* :class:`RespawnPolicy`: launch's ``respawn`` / ``respawn_delay`` / ``respawn_max_retries``
  per node;
* :func:`first_error_line`, :func:`exit_summary`: what the runner prints about a node that
  failed (its reason, not only "logs in ...").
"""

from __future__ import annotations

from collections.abc import Callable
import ctypes
from dataclasses import dataclass
import os
import re
import signal
import sys

#: ``PR_SET_PDEATHSIG`` of <linux/prctl.h>.
PR_SET_PDEATHSIG = 1
#: The signal a node gets when the runner dies: SIGTERM, a clean stop (bag closed).
DEATH_SIGNAL = signal.SIGTERM
#: Exit code of a node's configuration error (:func:`uwoc_ros.nodes.base.run`): respawning
#: with the same arguments would fail the same way.
CONFIG_ERROR = 2

_PRCTL = ctypes.CDLL(None, use_errno=True).prctl if sys.platform.startswith('linux') else None


def die_with_parent(parent_pid: int) -> Callable[[], None]:
    """A ``preexec_fn``: the child gets :data:`DEATH_SIGNAL` when the runner dies.

    If the runner died between fork and ``prctl``, the child stops itself at once.
    """
    def setup() -> None:
        if _PRCTL is None:
            return
        _PRCTL(PR_SET_PDEATHSIG, int(DEATH_SIGNAL), 0, 0, 0)
        if os.getppid() != parent_pid:
            os.kill(os.getpid(), DEATH_SIGNAL)

    return setup


@dataclass(frozen=True)
class RespawnPolicy:
    """Respawn of one node, like launch's ``respawn=True``.

    Attributes
    ----------
    respawn_delay : float
        Seconds between the death and the new process (launch's ``respawn_delay``).
    respawn_max_retries : int
        At most this many respawns in one run (launch's ``respawn_max_retries``; -1: no
        limit).
    """

    respawn_delay: float = 1.0
    respawn_max_retries: int = 3

    def __post_init__(self) -> None:
        if not self.respawn_delay >= 0.0:
            raise ValueError(f'--respawn-delay must be >= 0, got {self.respawn_delay}')
        if self.respawn_max_retries < -1:
            raise ValueError('--respawn-max-retries must be >= -1 (-1: no limit), got '
                             f'{self.respawn_max_retries}')

    def allows(self, respawns_so_far: int) -> bool:
        """Whether one more respawn is allowed."""
        return self.respawn_max_retries < 0 or respawns_so_far < self.respawn_max_retries


_ERROR = re.compile(r'^(configuration error:|error:)|\[(ERROR|FATAL)\]')


def first_error_line(log: str) -> str | None:
    """A node's reason: its first error line (``configuration error: ...``, ``error: ...``,
    an ``[ERROR]``/``[FATAL]`` log line), else the exception line of a traceback."""
    lines = log.splitlines()
    for line in lines:
        if _ERROR.search(line):
            return line.strip()
    for index, line in enumerate(lines):
        if line.startswith('Traceback'):
            rest = [t for t in lines[index + 1:] if t and not t.startswith(' ')]
            return rest[0].strip() if rest else None
    return None


def signal_name(code: int) -> str:
    """``SIGKILL`` for an exit code of -9."""
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f'signal {-code}'


def exit_summary(node: str, code: int | None, notes: list[str] = (),
                 reason: str | None = None) -> str:
    """One line about a node's end: ``estimator: exit -9 (killed by SIGKILL; no respawn
    left)``, ``recorder: exit 2: configuration error: ...``."""
    if code is None:
        return f'{node}: still running'
    parts = ([f'killed by {signal_name(code)}'] if code < 0 else []) + list(notes)
    line = f'{node}: exit {code}' + (f' ({"; ".join(parts)})' if parts else '')
    return line + (f': {reason}' if reason and code != 0 else '')
