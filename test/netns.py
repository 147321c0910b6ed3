"""Two "hosts" on one machine: network namespaces joined by a veth pair, with packet loss.

A :class:`TwoHostLink` creates the namespaces ``uwoc_<tag>_tx`` and ``uwoc_<tag>_rx``, brings
up ``lo`` in both and joins them by a veth pair (``veth_tx`` in tx, ``veth_rx`` in rx) with the
addresses ``<subnet>.1/24`` (tx) and ``<subnet>.2/24`` (rx). Both veth ends are created directly
inside the namespaces, so nothing is ever added to (or routed from) the host's own network.
Deleting a namespace deletes its veth end; the context manager always deletes both.

Loss: netem is not in every kernel, nftables is. :func:`set_loss` installs an input-chain rule
``iifname <veth> numgen random mod 100 < N drop`` in the table ``inet uwoc_loss`` of one
namespace (deleting that table first: re-running ``nft -f`` would add a second rule).

Processes (in :mod:`netns_proc`, re-exported here): :func:`run_in` runs a command to completion
in a namespace, :func:`start_in` starts one as a :class:`NetnsProcess` that
:meth:`NetnsProcess.stop` ends with SIGINT, then SIGKILL after a timeout. :func:`ros_env` builds
the environment a ROS 2 process needs to cross the link
(domain, RMW, discovery range, static peers, UDP-only transport, Fast DDS profiles file).

Everything needs root; :func:`skip_reason` says why the harness cannot be used (for pytest
skips) after trying :func:`ensure_tools` (``apt-get install iproute2 nftables``).

Example
-------
>>> with TwoHostLink('demo') as link:                          # doctest: +SKIP
...     link.set_loss('rx', 10)
...     env = ros_env(domain_id=77, peers=[link.tx_addr])
...     rx = start_in(link.rx_ns, ['python', 'pong.py'], env=env)
...     ...
...     rx.stop()
"""

from __future__ import annotations

from collections.abc import Sequence
import ipaddress
import os
import re
import shutil
import signal
import subprocess
import time
from types import TracebackType
from typing import Literal

from netns_proc import (  # test/netns_proc.py: commands and processes in a namespace
    NetnsProcess,
    _check_ns_name,
    _run,
    netns_command,
    ros_env,
    run_in,
    start_in,
    stop_all,
)

PREFIX = 'uwoc_'
LOSS_TABLE = 'uwoc_loss'
TX_IFACE = 'veth_tx'
RX_IFACE = 'veth_rx'
DEFAULT_SUBNET = '10.231.7'
_TAG_RE = re.compile(r'^[a-z0-9]{1,16}$')
_TOOLS = {'ip': 'iproute2', 'nft': 'nftables'}

Side = Literal['tx', 'rx']

__all__ = [
    'DEFAULT_SUBNET',
    'LOSS_TABLE',
    'PREFIX',
    'RX_IFACE',
    'TX_IFACE',
    'NetnsProcess',
    'Side',
    'TwoHostLink',
    'cleanup_leftovers',
    'clear_loss',
    'create_namespace',
    'delete_namespace',
    'dropped_packets',
    'ensure_tools',
    'list_namespaces',
    'loss_counters',
    'loss_ruleset',
    'missing_tools',
    'netns_command',
    'ros_env',
    'run_in',
    'set_loss',
    'skip_reason',
    'start_in',
    'stop_all',
]

# -------------------------------------------------------------------------------- set-up help
def missing_tools() -> list[str]:
    """Return the Debian packages whose programs (``ip``, ``nft``) are not on PATH."""
    return [pkg for prog, pkg in _TOOLS.items() if shutil.which(prog) is None]


def ensure_tools(install: bool = True, timeout: float = 300.0) -> list[str]:
    """Install iproute2 / nftables with apt-get when missing (root only).

    Parameters
    ----------
    install : bool
        Try ``apt-get install -y`` (after ``apt-get update`` if the first attempt fails).
    timeout : float
        Seconds allowed for each apt-get call.

    Returns
    -------
    list of str
        The packages still missing afterwards (empty when everything is there).
    """
    missing = missing_tools()
    if not missing or not install or os.geteuid() != 0 or shutil.which('apt-get') is None:
        return missing
    env = {**os.environ, 'DEBIAN_FRONTEND': 'noninteractive'}
    for update_first in (False, True):
        try:
            if update_first:
                subprocess.run(['apt-get', 'update', '-qq'], capture_output=True, env=env,
                               timeout=timeout, check=False)
            subprocess.run(['apt-get', 'install', '-y', '-qq', *missing], capture_output=True,
                           env=env, timeout=timeout, check=False)
        except (OSError, subprocess.TimeoutExpired):
            pass
        missing = missing_tools()
        if not missing:
            break
    return missing


def skip_reason(install: bool = True) -> str | None:
    """Say why network namespaces cannot be used here, or None when they can.

    Parameters
    ----------
    install : bool
        Try to install missing tools first (:func:`ensure_tools`).

    Returns
    -------
    str or None
        A human-readable reason (not root, tools missing, ``ip netns`` not working).
    """
    if os.geteuid() != 0:
        return f'network namespaces need root (running as uid {os.geteuid()})'
    missing = ensure_tools(install=install)
    if missing:
        return f'missing packages {", ".join(missing)} (apt-get install failed)'
    probe = f'{PREFIX}probe{os.getpid()}'
    try:
        _run(['ip', 'netns', 'add', probe])
        _run(['ip', 'netns', 'exec', probe, 'nft', 'list', 'tables'])
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
        return f'ip netns / nft not usable: {exc}'
    finally:
        _run(['ip', 'netns', 'delete', probe], check=False)
    return None


# ----------------------------------------------------------------------------- namespaces
def list_namespaces(prefix: str = PREFIX) -> list[str]:
    """Return the names of the network namespaces starting with ``prefix``."""
    out = _run(['ip', 'netns', 'list']).stdout
    names = [line.split()[0] for line in out.splitlines() if line.strip()]
    return [name for name in names if name.startswith(prefix)]


def delete_namespace(name: str) -> None:
    """Delete a network namespace (and the veth ends in it); no error if it does not exist.

    Processes still running inside are killed first: a namespace with live processes would
    otherwise survive as a detached network stack.
    """
    _check_ns_name(name)
    pids = _run(['ip', 'netns', 'pids', name], check=False).stdout.split()
    for pid in pids:
        try:
            os.kill(int(pid), signal.SIGKILL)
        except (ProcessLookupError, ValueError):
            pass
    _run(['ip', 'netns', 'delete', name], check=False)
    if name in list_namespaces(prefix=name):
        raise RuntimeError(f'network namespace {name!r} could not be deleted')


def cleanup_leftovers(prefix: str = PREFIX) -> list[str]:
    """Delete every namespace whose name starts with ``prefix`` (leftovers of a crashed run).

    Returns
    -------
    list of str
        The namespaces deleted.
    """
    if not prefix.startswith(PREFIX):
        raise ValueError(f'refusing to clean up namespaces outside {PREFIX!r}: {prefix!r}')
    names = list_namespaces(prefix)
    for name in names:
        delete_namespace(name)
    return names


def create_namespace(name: str) -> None:
    """Create a network namespace with ``lo`` up.

    Raises
    ------
    RuntimeError
        If it already exists or ``ip`` fails.
    """
    _check_ns_name(name)
    _run(['ip', 'netns', 'add', name])
    _run(['ip', '-n', name, 'link', 'set', 'lo', 'up'])


# ----------------------------------------------------------------------------------- loss
def loss_ruleset(percent: float, iface: str) -> str:
    """Return the nftables script that drops ``percent`` % of the packets arriving on ``iface``.

    The script deletes the table first (declaring it empty before so the delete cannot fail),
    so applying it twice leaves one rule. ``percent`` is rounded to whole percent.

    Raises
    ------
    ValueError
        If ``percent`` is outside [0, 100] or ``iface`` is not a plain interface name.
    """
    if not 0.0 <= percent <= 100.0:
        raise ValueError(f'loss must be within [0, 100] %, got {percent}')
    if not re.match(r'^[A-Za-z0-9_.-]{1,15}$', iface):
        raise ValueError(f'invalid interface name {iface!r}')
    rule = f'iifname "{iface}" numgen random mod 100 < {round(percent)} counter drop'
    return (f'table inet {LOSS_TABLE} {{}}\n'
            f'delete table inet {LOSS_TABLE}\n'
            f'table inet {LOSS_TABLE} {{\n'
            f'  chain input {{\n'
            f'    type filter hook input priority 0; policy accept;\n'
            f'    {rule}\n'
            f'  }}\n'
            f'}}\n')


def set_loss(namespace: str, percent: float, iface: str) -> None:
    """Drop ``percent`` % of the packets arriving on ``iface`` inside ``namespace``.

    ``percent == 0`` removes the rule (and table) instead.
    """
    _check_ns_name(namespace)
    if percent == 0:
        clear_loss(namespace)
        return
    _run(['ip', 'netns', 'exec', namespace, 'nft', '-f', '-'],
         input_text=loss_ruleset(percent, iface))


def clear_loss(namespace: str) -> None:
    """Remove the loss table from ``namespace`` (no error if there is none)."""
    _check_ns_name(namespace)
    _run(['ip', 'netns', 'exec', namespace, 'nft', 'delete', 'table', 'inet', LOSS_TABLE],
         check=False)


def loss_counters(namespace: str) -> str:
    """Return ``nft list table inet uwoc_loss`` of ``namespace`` ('' when there is none)."""
    _check_ns_name(namespace)
    return _run(['ip', 'netns', 'exec', namespace, 'nft', 'list', 'table', 'inet', LOSS_TABLE],
                check=False).stdout


def dropped_packets(namespace: str) -> int:
    """Packets dropped so far by the loss rule of ``namespace`` (0 when there is no rule)."""
    match = re.search(r'counter packets (\d+)', loss_counters(namespace))
    return int(match.group(1)) if match else 0


# ----------------------------------------------------------------------------------- link
class TwoHostLink:
    """Two network namespaces joined by a veth pair; a context manager that always cleans up.

    Parameters
    ----------
    tag : str
        Lower-case letters/digits (1–16): namespaces ``uwoc_<tag>_tx`` and ``uwoc_<tag>_rx``.
    subnet : str
        First three octets of a /24 inside 10.0.0.0/8 (default ``10.231.7``): tx gets ``.1``,
        rx ``.2``.
    mtu : int
        MTU of the veth pair.

    Attributes
    ----------
    tx_ns, rx_ns : str
        Namespace names.
    tx_addr, rx_addr : str
        Addresses of ``veth_tx`` (in tx) and ``veth_rx`` (in rx).
    """

    def __init__(self, tag: str, subnet: str = DEFAULT_SUBNET, mtu: int = 1500) -> None:
        if not _TAG_RE.match(tag):
            raise ValueError(f'tag must be 1-16 lower-case letters or digits, got {tag!r}')
        net = ipaddress.IPv4Network(f'{subnet}.0/24', strict=True)
        if not net.subnet_of(ipaddress.IPv4Network('10.0.0.0/8')):
            raise ValueError(f'subnet must lie in 10.0.0.0/8, got {subnet!r}')
        if not 576 <= mtu <= 9000:
            raise ValueError(f'mtu must be within [576, 9000], got {mtu}')
        self.tag = tag
        self.tx_ns = f'{PREFIX}{tag}_tx'
        self.rx_ns = f'{PREFIX}{tag}_rx'
        self.tx_addr = str(net.network_address + 1)
        self.rx_addr = str(net.network_address + 2)
        self.mtu = mtu
        self._up = False

    # names per side
    def namespace(self, side: Side) -> str:
        """Namespace of ``side`` (``'tx'`` or ``'rx'``)."""
        return {'tx': self.tx_ns, 'rx': self.rx_ns}[self._side(side)]

    def iface(self, side: Side) -> str:
        """veth end of ``side``."""
        return {'tx': TX_IFACE, 'rx': RX_IFACE}[self._side(side)]

    def addr(self, side: Side) -> str:
        """IPv4 address of ``side``."""
        return {'tx': self.tx_addr, 'rx': self.rx_addr}[self._side(side)]

    def peer_addr(self, side: Side) -> str:
        """IPv4 address of the other side (what ``side`` puts in ROS_STATIC_PEERS)."""
        return self.addr('rx' if self._side(side) == 'tx' else 'tx')

    @staticmethod
    def _side(side: str) -> str:
        if side not in ('tx', 'rx'):
            raise ValueError(f"side must be 'tx' or 'rx', got {side!r}")
        return side

    # life cycle
    def create(self) -> TwoHostLink:
        """Create both namespaces and the veth pair (removing leftovers of the same tag first).

        On any failure everything created so far is deleted again before the error propagates.
        """
        self.destroy()
        self._up = True
        try:
            create_namespace(self.tx_ns)
            create_namespace(self.rx_ns)
            _run(['ip', 'link', 'add', TX_IFACE, 'netns', self.tx_ns, 'mtu', str(self.mtu),
                  'type', 'veth', 'peer', 'name', RX_IFACE, 'netns', self.rx_ns,
                  'mtu', str(self.mtu)])
            for side in ('tx', 'rx'):
                ns, iface = self.namespace(side), self.iface(side)
                _run(['ip', '-n', ns, 'addr', 'add', f'{self.addr(side)}/24', 'dev', iface])
                _run(['ip', '-n', ns, 'link', 'set', iface, 'up'])
            self.wait_reachable()
        except BaseException:
            self.destroy()
            raise
        return self

    def wait_reachable(self, timeout: float = 5.0) -> None:
        """Wait until tx can ping rx (the veth carrier is up).

        Raises
        ------
        RuntimeError
            If rx does not answer within ``timeout``.
        """
        deadline = time.monotonic() + timeout
        while True:
            proc = _run(['ip', 'netns', 'exec', self.tx_ns, 'ping', '-c', '1', '-W', '1',
                         self.rx_addr], check=False) if shutil.which('ping') else None
            if proc is None:
                # no ping binary: settle for the operational state of both ends
                states = [_run(['ip', '-n', self.namespace(s), '-br', 'link', 'show',
                                self.iface(s)]).stdout for s in ('tx', 'rx')]
                if all(' UP ' in f' {s} ' for s in states):
                    return
            elif proc.returncode == 0:
                return
            if time.monotonic() > deadline:
                raise RuntimeError(f'{self.rx_addr} not reachable from {self.tx_ns}')
            time.sleep(0.1)

    def destroy(self) -> None:
        """Delete both namespaces (and so the veth pair); safe to call repeatedly."""
        errors = []
        for ns in (self.tx_ns, self.rx_ns):
            try:
                delete_namespace(ns)
            except RuntimeError as exc:
                errors.append(str(exc))
        self._up = False
        if errors:
            raise RuntimeError('; '.join(errors))

    def __enter__(self) -> TwoHostLink:
        return self.create()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.destroy()

    # loss and processes
    def set_loss(self, side: Side, percent: float) -> None:
        """Drop ``percent`` % of the packets arriving at ``side`` over the veth (0: no rule)."""
        set_loss(self.namespace(side), percent, self.iface(side))

    def clear_loss(self, side: Side) -> None:
        """Remove the loss rule of ``side``."""
        clear_loss(self.namespace(side))

    def ros_env(self, side: Side, domain_id: int, **kwargs: object) -> dict[str, str]:
        """:func:`ros_env` for a process on ``side`` with the other side as static peer.

        Keyword arguments go to :func:`ros_env` (``peers`` defaults to the other side).
        """
        kwargs.setdefault('peers', [self.peer_addr(side)])
        return ros_env(domain_id, **kwargs)  # type: ignore[arg-type]

    def start(self, side: Side, cmd: Sequence[str], **kwargs: object) -> NetnsProcess:
        """:func:`start_in` in the namespace of ``side``."""
        return start_in(self.namespace(side), cmd, **kwargs)  # type: ignore[arg-type]

    def run(self, side: Side, cmd: Sequence[str], **kwargs: object
            ) -> subprocess.CompletedProcess[str]:
        """:func:`run_in` in the namespace of ``side``."""
        return run_in(self.namespace(side), cmd, **kwargs)  # type: ignore[arg-type]
