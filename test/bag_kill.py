"""Kill a bag writer at a chosen instant and measure what its recovered bag holds.

A forked child writes a graph-like stream with the recorder's writer settings (chunk size and
flush interval of ``config/graph.yaml``) and reports every message it handed to the writer on a
pipe (the pipe survives the child); the parent SIGKILLs it after ``kill_after_s``. Shared by
``test/test_bag_recovery.py`` (>= 20 instants) and ``benchmarks/bench_bag_recovery.py`` (1000).
Not a test module (pytest collects ``test_*.py`` only).
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import signal
import struct
import time

from uwoc_ros.bag.writer import BagWriter
from uwoc_ros.params import packaged_defaults

#: Topics of the stream (one message of each per tick), as a pair's recorder sees them.
KILL_TOPICS = ('/pair/truth_value', '/pair/command_value')
KILL_TYPE = 'std_msgs/msg/Float64'
#: Ticks per second (the pair's 10 Hz × its ~12 topics is about the same message rate).
KILL_RATE_HZ = 100.0
_REPORT = struct.Struct('<qq')   # message number, log time (ns)


def recorder_writer_settings() -> dict:
    """chunk_size and flush_interval_s of the recorder (config/graph.yaml)."""
    defaults = packaged_defaults('recorder')
    return {'chunk_size': int(defaults['chunk_size']),
            'flush_interval_s': float(defaults['flush_interval_s'])}


def float64_cdr(value: float) -> bytes:
    """The CDR bytes of a std_msgs/Float64."""
    return struct.pack('<4sd', b'\x00\x01\x00\x00', value)


def _child(bag_dir: Path, report_fd: int, first: int, append: bool) -> None:
    """Write the stream for ever, reporting each message after the writer took it."""
    writer = BagWriter(bag_dir, append=append, **recorder_writer_settings())
    for topic in KILL_TOPICS:
        writer.add_topic(topic, KILL_TYPE)
    period = 1.0 / KILL_RATE_HZ
    start = time.monotonic()
    number = first
    while True:
        for topic in KILL_TOPICS:
            now = time.time_ns()
            writer.write(topic, float64_cdr(float(number)), now)
            os.write(report_fd, _REPORT.pack(number, now))
            number += 1
        time.sleep(max(0.0, start + (number - first) / len(KILL_TOPICS) * period
                       - time.monotonic()))


@dataclass
class Killed:
    """What the killed child had handed to its writer: (number, log time ns) in order."""

    written: list[tuple[int, int]]


def kill_writer(bag_dir: Path, kill_after_s: float, first: int = 0,
                append: bool = False) -> Killed:
    """Fork a writer of ``bag_dir`` and SIGKILL it ``kill_after_s`` after the fork."""
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:    # the child: never returns
        os.close(read_fd)
        try:
            _child(bag_dir, write_fd, first, append)
        finally:
            os._exit(1)
    os.close(write_fd)
    time.sleep(kill_after_s)
    os.kill(pid, signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL, status
    chunks = []
    while True:
        chunk = os.read(read_fd, 1 << 16)
        if not chunk:
            break
        chunks.append(chunk)
    os.close(read_fd)
    data = b''.join(chunks)
    data = data[:len(data) - len(data) % _REPORT.size]
    return Killed([_REPORT.unpack_from(data, i) for i in range(0, len(data), _REPORT.size)])


def lost_seconds(written: list[tuple[int, int]], recovered_log_times: list[int]) -> float:
    """Time span of the messages handed to the writer after the last one recovered."""
    if not written:
        return 0.0
    last_written = written[-1][1]
    if recovered_log_times:
        return max(0.0, (last_written - max(recovered_log_times)) / 1e9)
    return (last_written - written[0][1]) / 1e9 + 1.0 / KILL_RATE_HZ
