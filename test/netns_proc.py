"""Commands and processes inside the network namespaces of :mod:`netns` (test-only helper).

:func:`run_in` runs a command to completion in a namespace, :func:`start_in` starts one as a
:class:`NetnsProcess` that :meth:`NetnsProcess.stop` ends with SIGINT, then SIGKILL after a
timeout; :func:`stop_all` stops several at once. :func:`ros_env` builds the environment a ROS 2
process needs to cross the link (domain, RMW, discovery range, static peers, UDP-only
transport, Fast DDS profiles file). ``_run`` runs a host command (``ip``, ``nft``).

:mod:`netns` (namespaces, loss, :class:`netns.TwoHostLink`) re-exports the public names, so
``import netns`` is all a test needs.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
import ipaddress
import os
from pathlib import Path
import re
import signal
import subprocess
import time
from typing import IO

_NS_RE = re.compile(r'^[A-Za-z0-9_.-]{1,64}$')


# ----------------------------------------------------------------------------------- commands
def _run(cmd: Sequence[str], *, check: bool = True, timeout: float = 30.0,
         input_text: str | None = None) -> subprocess.CompletedProcess[str]:
    """Run a host command, capturing its output.

    Parameters
    ----------
    cmd : sequence of str
        Program and arguments.
    check : bool
        Raise on a non-zero exit status.
    timeout : float
        Seconds before the command is killed.
    input_text : str, optional
        Text sent to the command's standard input.

    Returns
    -------
    subprocess.CompletedProcess
        The finished command (text output).

    Raises
    ------
    RuntimeError
        If ``check`` and the command fails, with its standard error in the message.
    """
    proc = subprocess.run(list(cmd), capture_output=True, text=True, timeout=timeout,
                          input=input_text, check=False)
    if check and proc.returncode != 0:
        raise RuntimeError(f'{" ".join(cmd)!r} failed ({proc.returncode}): '
                           f'{proc.stderr.strip() or proc.stdout.strip()}')
    return proc


def _check_ns_name(name: str) -> str:
    """Return ``name`` if it is a safe namespace name, else raise ValueError."""
    if not _NS_RE.match(name):
        raise ValueError(f'invalid network namespace name {name!r}')
    return name



# ------------------------------------------------------------------------------ processes
def ros_env(domain_id: int, *, peers: Iterable[str] = (),
            discovery_range: str = 'LOCALHOST', profiles_file: str | os.PathLike | None = None,
            transports: str | None = 'UDPv4', rmw: str = 'rmw_fastrtps_cpp',
            base: Mapping[str, str] | None = None,
            extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Build the environment of a ROS 2 process that talks across the link.

    Parameters
    ----------
    domain_id : int
        ``ROS_DOMAIN_ID`` (0–101 for Fast DDS's default ports).
    peers : iterable of str
        IPv4 addresses for ``ROS_STATIC_PEERS`` (the other host); empty: variable removed.
    discovery_range : str
        ``ROS_AUTOMATIC_DISCOVERY_RANGE``: ``LOCALHOST`` (with static peers: the explicit
        variant), ``SUBNET`` (multicast on every interface of the namespace), ``OFF`` or
        ``SYSTEM_DEFAULT``.
    profiles_file : path, optional
        ``FASTRTPS_DEFAULT_PROFILES_FILE`` (e.g. ``config/fastdds_lossy_link.xml``); None:
        variable removed (Fast DDS defaults).
    transports : str or None
        ``FASTDDS_BUILTIN_TRANSPORTS`` (``UDPv4`` keeps Fast DDS off the shared memory in
        /dev/shm, which network namespaces share); None: variable removed.
    rmw : str
        ``RMW_IMPLEMENTATION``.
    base : mapping, optional
        Environment to start from (default: ``os.environ``).
    extra : mapping, optional
        Further variables, applied last.

    Returns
    -------
    dict
        The environment.

    Raises
    ------
    ValueError
        On an out-of-range domain, an unknown discovery range or an invalid peer address.
    """
    if not 0 <= domain_id <= 232:
        raise ValueError(f'ROS_DOMAIN_ID must be within [0, 232], got {domain_id}')
    ranges = ('LOCALHOST', 'SUBNET', 'OFF', 'SYSTEM_DEFAULT')
    if discovery_range not in ranges:
        raise ValueError(f'discovery_range must be one of {ranges}, got {discovery_range!r}')
    peer_list = [str(ipaddress.IPv4Address(p)) for p in peers]
    env = dict(os.environ if base is None else base)
    env.update(ROS_DOMAIN_ID=str(domain_id), RMW_IMPLEMENTATION=rmw,
               ROS_AUTOMATIC_DISCOVERY_RANGE=discovery_range)
    _set_or_drop(env, 'ROS_STATIC_PEERS', ';'.join(peer_list) or None)
    _set_or_drop(env, 'FASTRTPS_DEFAULT_PROFILES_FILE',
                 None if profiles_file is None else str(Path(profiles_file).resolve()))
    _set_or_drop(env, 'FASTDDS_BUILTIN_TRANSPORTS', transports)
    env.setdefault('PYTHONUNBUFFERED', '1')
    env.update(extra or {})
    return env


def _set_or_drop(env: dict[str, str], key: str, value: str | None) -> None:
    """Set ``env[key]`` to ``value``, or remove the key when ``value`` is None."""
    if value is None:
        env.pop(key, None)
    else:
        env[key] = value


def netns_command(namespace: str, cmd: Sequence[str]) -> list[str]:
    """Return ``ip netns exec <namespace> <cmd...>`` as an argument list.

    ``ip netns exec`` execs the command in place, so the process id of a started command is
    the command's own (signals reach it directly).
    """
    _check_ns_name(namespace)
    if not cmd:
        raise ValueError('empty command')
    return ['ip', 'netns', 'exec', namespace, *map(str, cmd)]


def run_in(namespace: str, cmd: Sequence[str], *, env: Mapping[str, str] | None = None,
           timeout: float = 60.0, check: bool = True,
           cwd: str | os.PathLike | None = None) -> subprocess.CompletedProcess[str]:
    """Run a command to completion inside ``namespace`` and capture its output.

    Raises
    ------
    RuntimeError
        If ``check`` and the exit status is not zero (standard error in the message).
    subprocess.TimeoutExpired
        If it runs longer than ``timeout``.
    """
    proc = subprocess.run(netns_command(namespace, cmd), capture_output=True, text=True,
                          env=None if env is None else dict(env), timeout=timeout, cwd=cwd,
                          check=False)
    if check and proc.returncode != 0:
        raise RuntimeError(f'{list(cmd)!r} in {namespace} failed ({proc.returncode}): '
                           f'{proc.stderr.strip()[-2000:]}')
    return proc


@dataclass
class NetnsProcess:
    """A command started in a namespace by :func:`start_in`.

    Attributes
    ----------
    namespace : str
        Where it runs.
    cmd : list of str
        The command (without the ``ip netns exec`` prefix).
    popen : subprocess.Popen
        The process; its standard output and error go to ``log_path`` (or are captured).
    log_path : Path or None
        File receiving standard output and error, when given.
    """

    namespace: str
    cmd: list[str]
    popen: subprocess.Popen
    log_path: Path | None = None
    _log: IO[str] | None = field(default=None, repr=False)
    _output: str | None = field(default=None, repr=False)
    _interrupted: bool = field(default=False, repr=False)

    @property
    def pid(self) -> int:
        """Process id (the command itself: ``ip netns exec`` execs in place)."""
        return self.popen.pid

    def poll(self) -> int | None:
        """Exit status, or None while it runs."""
        return self.popen.poll()

    def wait(self, timeout: float) -> int:
        """Wait for the process to exit by itself and return its exit status.

        Raises
        ------
        subprocess.TimeoutExpired
            If it is still running after ``timeout`` seconds (it is left running).
        """
        code = self.popen.wait(timeout=timeout)
        self._close()
        return code

    def interrupt(self) -> None:
        """Send SIGINT once (a second SIGINT during a node's shutdown would abort it)."""
        if self._interrupted or self.popen.poll() is not None:
            return
        self._interrupted = True
        try:
            self.popen.send_signal(signal.SIGINT)
        except ProcessLookupError:
            pass

    def stop(self, timeout: float = 10.0) -> int:
        """Stop the process: SIGINT (once), then SIGKILL to its process group after ``timeout``.

        Returns
        -------
        int
            Exit status (negative signal number when killed by a signal).
        """
        if self.popen.poll() is None:
            self.interrupt()
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self.popen.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.popen.wait(timeout=10.0)
        self._close()
        return self.popen.returncode

    def output(self) -> str:
        """Standard output and error so far (the log file's content, or the captured text)."""
        if self.log_path is not None:
            try:
                return self.log_path.read_text(errors='replace')
            except FileNotFoundError:
                return ''
        return self._output or ''

    def _close(self) -> None:
        """Collect captured output and close the log file once the process has exited."""
        if self._log is not None:
            self._log.close()
            self._log = None
        if self.log_path is None and self._output is None and self.popen.stdout is not None:
            self._output = self.popen.stdout.read()
            self.popen.stdout.close()


def start_in(namespace: str, cmd: Sequence[str], *, env: Mapping[str, str] | None = None,
             log_path: str | os.PathLike | None = None,
             cwd: str | os.PathLike | None = None) -> NetnsProcess:
    """Start a command inside ``namespace`` as a subprocess in its own session.

    Parameters
    ----------
    namespace : str
        Network namespace (e.g. ``link.rx_ns``).
    cmd : sequence of str
        Program and arguments, e.g. ``[sys.executable, '-m', 'uwoc_ros.nodes.channel',
        '--ros-args', '-r', '__ns:=/pair1']``.
    env : mapping, optional
        Its environment (see :func:`ros_env`); default: inherited.
    log_path : path, optional
        File for its standard output and error. Without it the output is captured in a pipe
        and read when it has exited (keep such commands quiet: a full pipe blocks them).
    cwd : path, optional
        Working directory.

    Returns
    -------
    NetnsProcess
        Stop it with :meth:`NetnsProcess.stop` (SIGINT, then SIGKILL).
    """
    full = netns_command(namespace, cmd)
    log = None
    if log_path is not None:
        log_path = Path(log_path)
        log_path.parent.mkdir(parents=True, exist_ok=True)
        log = open(log_path, 'w', buffering=1)  # closed by NetnsProcess._close
    popen = subprocess.Popen(full, env=None if env is None else dict(env), cwd=cwd,
                             stdout=log if log is not None else subprocess.PIPE,
                             stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
                             start_new_session=True)
    return NetnsProcess(namespace=namespace, cmd=list(map(str, cmd)), popen=popen,
                        log_path=log_path, _log=log)


def stop_all(procs: Iterable[NetnsProcess], timeout: float = 10.0) -> dict[str, int]:
    """SIGINT every process at once, then wait and SIGKILL the ones left after ``timeout``.

    Returns
    -------
    dict
        Exit status per command (``' '.join(cmd)``).
    """
    procs = list(procs)
    for proc in procs:
        proc.interrupt()
    deadline = time.monotonic() + timeout
    codes = {}
    for proc in procs:
        codes[' '.join(proc.cmd)] = proc.stop(timeout=max(0.1, deadline - time.monotonic()))
    return codes
