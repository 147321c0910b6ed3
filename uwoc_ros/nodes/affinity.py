"""CPU affinity of a node's process: the ``cpu_affinity`` parameter (taskset-style lists);
its niceness (``nice``, the nodes off the loop)."""

from __future__ import annotations

from collections.abc import Iterable
import os


def parse_cpu_list(text: str, available: Iterable[int] | None = None) -> frozenset[int]:
    """CPUs of a taskset-style list (``'1'``, ``'0,2-3'``); empty text: no CPU (unchanged).

    Raises
    ------
    ValueError
        On a malformed list or a CPU this process may not use (``available``, default: its
        current affinity).
    """
    cpus: set[int] = set()
    for part in (p.strip() for p in text.split(',')):
        if not part:
            continue
        low, _, high = part.partition('-')
        try:
            first, last = int(low), int(high or low)
        except ValueError:
            raise ValueError(f'cpu_affinity {text!r}: {part!r} is not a CPU number or a range '
                             'like 2-3') from None
        if first < 0 or last < first:
            raise ValueError(f'cpu_affinity {text!r}: bad range {part!r}')
        cpus.update(range(first, last + 1))
    allowed = set(os.sched_getaffinity(0) if available is None else available)
    if cpus - allowed:
        raise ValueError(f'cpu_affinity {text!r}: CPU(s) {sorted(cpus - allowed)} not available '
                         f'(this process may use {sorted(allowed)})')
    return frozenset(cpus)


def set_process_affinity(cpus: Iterable[int]) -> int:
    """Restrict every thread of this process to ``cpus`` (threads created later inherit it);
    the number of threads set."""
    cpus = set(cpus)
    done = 0
    for tid in os.listdir('/proc/self/task'):
        try:
            os.sched_setaffinity(int(tid), cpus)
            done += 1
        except (OSError, ValueError):
            pass   # the thread exited meanwhile
    return done


def apply_cpu_affinity(node) -> frozenset[int]:
    """The node's ``cpu_affinity`` for its whole process (nothing when empty)."""
    cpus = parse_cpu_list(node.get_parameter('cpu_affinity').value)
    if cpus:
        threads = set_process_affinity(cpus)
        node.get_logger().info(f'CPU affinity {sorted(cpus)} on {threads} threads')
    return cpus



def apply_nice(node) -> int:
    """The node's ``nice`` (if it declares one) added to every thread of its process (Linux
    niceness is per thread; threads created later inherit it); the niceness added."""
    if not node.has_parameter('nice'):
        return 0
    increment = int(node.get_parameter('nice').value)
    if increment <= 0:
        return 0
    for tid in os.listdir('/proc/self/task'):
        try:
            current = os.getpriority(os.PRIO_PROCESS, int(tid))
            os.setpriority(os.PRIO_PROCESS, int(tid), min(19, current + increment))
        except (OSError, ValueError):
            pass   # the thread exited meanwhile
    node.get_logger().info(f'niceness +{increment} (off the loop)')
    return increment
