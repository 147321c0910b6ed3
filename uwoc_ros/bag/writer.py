"""Write rosbag2 (Jazzy, MCAP) bags from CDR-serialized messages, crash-safe.

The writer produces what rosbag2 Jazzy (metadata version 9, storage ``mcap``) produces: a bag
directory ``<bag>/`` holding ``<bag>_0.mcap`` (profile ``ros2``, schemas ``ros2msg``, channels
``cdr`` with the channel metadata ``offered_qos_profiles`` and ``topic_type_hash``, a metadata
record ``rosbag2`` with ``serialized_metadata``) and ``metadata.yaml`` beside it. The MCAP
records themselves are written by the ``mcap`` library's ``Writer``.

Durability: the MCAP data is chunked in small chunks and the file is flushed to the operating
system whenever the oldest unflushed message is ``flush_interval_s`` old (by the writing thread
and by a background thread), so a SIGKILLed writer loses at most about that much data.
``metadata.yaml`` is rewritten atomically every ``metadata_interval_s``. What a SIGKILL leaves
is read by :mod:`uwoc_ros.bag.reader` as it is, made complete by
:func:`uwoc_ros.bag.recover.recover_bag` (``uwoc_bag recover``), and continued as the next
split file by a writer opened with ``append=True``. rosbags' rosbag2
``Writer`` keeps 1 MiB chunks in memory and writes ``metadata.yaml`` only at ``close()``: it
loses far more on SIGKILL (measured in ``benchmarks/bench_bag_writers.py``, docs/architecture.md).

Nothing here imports rclpy: messages are given to the writer already CDR-serialized (e.g. by
``rclpy.serialization.serialize_message`` or a raw subscription).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
import math
import os
from pathlib import Path
import threading
import time
from typing import Any

from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from uwoc_ros.bag.metadata import (
    METADATA_FILE,
    bag_metadata,
    dump_yaml,
    file_entry,
    qos_profiles,
    write_metadata_yaml,
)
from uwoc_ros.bag.recover import BagContents, bag_files, recover_bag, split_index
from uwoc_ros.bag.schemas import (
    message_definition,
    normalize_type_name,
    resolve_share_dirs,
    type_hash,
)

LIBRARY = f'uwoc_ros.bag ({LIBRARY_IDENTIFIER})'

_COMPRESSIONS = {
    None: CompressionType.NONE,
    '': CompressionType.NONE,
    'none': CompressionType.NONE,
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
}


@dataclass
class _WriterTopic:
    """Book-keeping of one topic of a :class:`BagWriter`."""

    name: str
    type_name: str
    channel_id: int
    qos_profiles: list[dict[str, Any]]
    type_hash: str
    message_count: int = 0
    sequence_offset: int = 0    # messages of this topic in the bag's earlier split files


#: What a bag directory may hold for :class:`BagWriter` ``append=True`` to continue it.
_BAG_FILES = (METADATA_FILE, f'.{METADATA_FILE}.tmp')


def _check_bag_dir(bag_dir: Path, append: bool) -> None:
    """Raise ValueError if ``bag_dir`` exists and is not an empty directory (with ``append``:
    nor a directory holding only a bag's files)."""
    if not bag_dir.exists():
        return
    if not bag_dir.is_dir():
        raise ValueError(f'bag directory {bag_dir} exists and is not a directory')
    entries = list(bag_dir.iterdir())
    if not append and entries:
        raise ValueError(f'bag directory {bag_dir} exists and is not empty')
    foreign = sorted(p.name for p in entries
                     if p.name not in _BAG_FILES and not p.name.endswith('.mcap')
                     and not p.name.endswith('.recovering'))
    if foreign:
        raise ValueError(f"bag directory {bag_dir} holds files that are not a bag's: "
                         f'{", ".join(foreign[:5])}')


def _previous_files(bag_dir: Path) -> tuple[BagContents, int]:
    """Recover the files already in ``bag_dir`` (a killed writer's last file is completed);
    their contents and the next split index."""
    if not bag_dir.is_dir() or not bag_files(bag_dir):
        return BagContents(), 0
    recovery = recover_bag(bag_dir)
    indices = [split_index(f.path) for f in recovery.files]
    return recovery.contents, 1 + max((i for i in indices if i is not None), default=-1)


def _compression_type(compression: str | None) -> CompressionType:
    """Map ``None``/``'none'``/``'zstd'``/``'lz4'`` to the mcap chunk compression."""
    key = compression.lower() if isinstance(compression, str) else compression
    if key not in _COMPRESSIONS:
        raise ValueError(f'unknown MCAP chunk compression {compression!r}; use None, zstd, lz4')
    return _COMPRESSIONS[key]


def _check_time(name: str, value: Any, topic: str) -> int:
    """Return ``value`` if it is an integer timestamp in MCAP's uint64 range."""
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < 2**64:
        raise ValueError(f'topic {topic!r}: {name} {value!r} is not an integer in [0, 2**64)')
    return value


class BagWriter:
    """Write a rosbag2 (Jazzy, MCAP) bag directory from CDR-serialized messages.

    Parameters
    ----------
    bag_dir : path-like
        The bag directory; created, and it must not exist or be empty (see ``append``). The
        data goes to ``<bag_dir>/<bag_dir.name>_0.mcap``, the bag metadata to
        ``<bag_dir>/metadata.yaml``.
    chunk_size : int
        MCAP chunk size in bytes (rosbag2 uses 768 KiB; small chunks keep a SIGKILLed file
        readable up to its last second).
    compression : {None, 'zstd', 'lz4'}
        MCAP chunk compression (rosbag2's own ``compression_format`` stays ``''``).
    flush_interval_s : float
        The file is flushed to the OS once the oldest unflushed message is this old.
    metadata_interval_s : float
        ``metadata.yaml`` is rewritten (atomically) at most this often while recording.
    background_flush : bool
        Run a daemon thread that applies both intervals even when no message is written.
    custom_data : mapping of str to str, optional
        rosbag2 ``custom_data``.
    share_dirs : iterable of path-like, optional
        Where to find message definitions (see :func:`message_definition`).
    append : bool
        A directory that already holds a bag is continued, as rosbag2 splits a bag: its files
        are recovered (:func:`uwoc_ros.bag.recover.recover_bag`: a killed writer's file is
        completed), the data goes to the next split file ``<name>_<i+1>.mcap``, every topic's
        sequence numbers go on from the earlier files, and ``metadata.yaml`` lists every file.

    Raises
    ------
    ValueError
        If the directory exists and is not empty (with ``append``: holds other files than a
        bag's), or an argument is invalid.
    """

    def __init__(
        self,
        bag_dir: str | os.PathLike[str],
        *,
        chunk_size: int = 4096,
        compression: str | None = None,
        flush_interval_s: float = 0.5,
        metadata_interval_s: float = 2.0,
        background_flush: bool = True,
        custom_data: Mapping[str, str] | None = None,
        share_dirs: Iterable[str | os.PathLike[str]] | None = None,
        append: bool = False,
    ) -> None:
        self.bag_dir = Path(bag_dir)
        if not isinstance(chunk_size, int) or chunk_size < 1:
            raise ValueError(f'bag {self.bag_dir}: chunk_size {chunk_size!r} is not an int >= 1')
        for name, value in (('flush_interval_s', flush_interval_s),
                            ('metadata_interval_s', metadata_interval_s)):
            if not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f'bag {self.bag_dir}: {name} {value!r} is not a number > 0')
        if custom_data is not None and not all(
                isinstance(k, str) and isinstance(v, str) for k, v in custom_data.items()):
            raise ValueError(f'bag {self.bag_dir}: custom_data must map str to str')
        compression_type = _compression_type(compression)
        _check_bag_dir(self.bag_dir, append)
        self._previous, split = _previous_files(self.bag_dir) if append else (BagContents(), 0)
        name = Path(os.path.abspath(self.bag_dir)).name
        self.split_index = split
        self.file_name = f'{name}_{split}.mcap'
        self.path = self.bag_dir / self.file_name
        self._share_dirs = resolve_share_dirs(share_dirs)
        self._custom_data = dict(custom_data) if custom_data else None
        self._flush_interval = float(flush_interval_s)
        self._metadata_interval = float(metadata_interval_s)
        self._topics: dict[str, _WriterTopic] = {}
        self._schemas: dict[str, int] = {}
        self._message_count = 0
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._dirty_since: float | None = None
        self._metadata_count = -1
        self._last_metadata = time.monotonic()
        self._closed = False
        self._error: BaseException | None = None
        self._lock = threading.RLock()
        self._stop = threading.Event()

        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, 'wb')  # closed in close()
        self._writer = Writer(
            self._file, chunk_size=chunk_size, compression=compression_type,
            enable_crcs=True,
        )
        self._writer.start(profile='ros2', library=LIBRARY)
        self._file.flush()
        self._write_metadata_yaml()
        self._thread: threading.Thread | None = None
        if background_flush:
            self._thread = threading.Thread(
                target=self._run_flusher, name=f'BagWriter flusher {name}', daemon=True
            )
            self._thread.start()

    # ---- context manager -------------------------------------------------------------------

    def __enter__(self) -> BagWriter:
        """Return self."""
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close the bag (also on an exception)."""
        self.close()

    # ---- public API ------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._message_count

    def topic_counts(self) -> dict[str, int]:
        """Return messages written so far per topic."""
        with self._lock:
            return {t.name: t.message_count for t in self._topics.values()}

    def add_topic(self, name: str, type_name: str, qos: Any = None) -> None:
        """Register a topic (idempotent for the same name and type).

        Parameters
        ----------
        name : str
            The topic name, e.g. ``'/joint_states'``.
        type_name : str
            E.g. ``'sensor_msgs/msg/JointState'``.
        qos : dict or list of dict or QoSProfile, optional
            The offered QoS profile(s); keys of :data:`DEFAULT_QOS`, missing ones defaulted.

        Raises
        ------
        ValueError
            If the topic exists with another type, the type is unknown or the QoS is invalid.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f'bag {self.bag_dir}: topic name {name!r} is not a non-empty str')
        try:
            canonical = normalize_type_name(type_name)
        except ValueError as exc:
            raise ValueError(f'topic {name!r}: {exc}') from None
        with self._lock:
            self._check_open()
            existing = self._topics.get(name)
            if existing is not None:
                if existing.type_name != canonical:
                    raise ValueError(
                        f'topic {name!r} is already in bag {self.bag_dir} with type '
                        f'{existing.type_name}; cannot add it with type {canonical}'
                    )
                return
            profiles = qos_profiles(qos, name)
            schema_id = self._schemas.get(canonical)
            if schema_id is None:
                try:
                    text = message_definition(canonical, self._share_dirs)
                except ValueError as exc:
                    raise ValueError(f'topic {name!r}: {exc}') from None
                schema_id = self._writer.register_schema(
                    name=canonical, encoding='ros2msg', data=text.encode('utf-8')
                )
                self._schemas[canonical] = schema_id
            try:
                hash_string = type_hash(canonical, self._share_dirs)
            except ValueError:
                hash_string = ''  # rosbag2 also records an empty hash when it has none
            channel_id = self._writer.register_channel(
                topic=name, message_encoding='cdr', schema_id=schema_id,
                metadata={
                    'offered_qos_profiles': dump_yaml(profiles),
                    'topic_type_hash': hash_string,
                },
            )
            earlier = self._previous.topics.get(name)
            self._topics[name] = _WriterTopic(name, canonical, channel_id, profiles, hash_string,
                                              sequence_offset=earlier.message_count
                                              if earlier is not None else 0)

    def write(
        self,
        topic: str,
        serialized: bytes | bytearray | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one CDR-serialized message.

        Parameters
        ----------
        topic : str
            A topic registered with :meth:`add_topic`.
        serialized : bytes-like
            The CDR bytes (with the 4-byte encapsulation header), as rclpy serializes them.
        log_time_ns : int
            Receive/log time in nanoseconds (rosbag2's ``recv_timestamp``).
        publish_time_ns : int, optional
            Publish time; defaults to ``log_time_ns``.

        Raises
        ------
        ValueError
            If the topic is unknown, the bag is closed or an argument is invalid.
        """
        _check_time('log_time_ns', log_time_ns, topic)
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        _check_time('publish_time_ns', publish, topic)
        if not isinstance(serialized, (bytes, bytearray, memoryview)):
            raise ValueError(
                f'topic {topic!r}: serialized message is {type(serialized).__name__}, not bytes'
            )
        data = bytes(serialized)
        with self._lock:
            self._check_open()
            info = self._topics.get(topic)
            if info is None:
                raise ValueError(
                    f'topic {topic!r} is not in bag {self.bag_dir}; call add_topic() first'
                )
            info.message_count += 1
            self._writer.add_message(
                channel_id=info.channel_id, log_time=log_time_ns, data=data,
                publish_time=publish, sequence=info.sequence_offset + info.message_count,
            )
            self._message_count += 1
            if self._start_ns is None or log_time_ns < self._start_ns:
                self._start_ns = log_time_ns
            if self._end_ns is None or log_time_ns > self._end_ns:
                self._end_ns = log_time_ns
            now = time.monotonic()
            if self._dirty_since is None:
                self._dirty_since = now
            self._maybe_flush(now)

    def flush(self) -> None:
        """Finish the current chunk and hand everything written so far to the OS."""
        with self._lock:
            self._check_open()
            self._flush_data()

    def housekeep(self, early_s: float = 0.0) -> tuple[bool, bool]:
        """Apply the flush and ``metadata.yaml`` intervals now, counting an interval as
        elapsed when it elapses within ``early_s``.

        An owner with quiet moments (a real-time recorder, just after a step's last message)
        calls it there with ``early_s`` = the time to its next quiet moment: the flush and the
        rewrite then happen at most ``early_s`` early, never later than their intervals, and
        :meth:`write` and the background thread find nothing left to do. Returns (data
        flushed, ``metadata.yaml`` rewritten).

        Raises
        ------
        ValueError
            If ``early_s`` is negative or not finite, or the bag is closed.
        """
        if not 0.0 <= early_s < math.inf:
            raise ValueError(f'bag {self.bag_dir}: housekeep early_s {early_s!r} is not a '
                             'finite number >= 0')
        with self._lock:
            self._check_open()
            return self._maybe_flush(time.monotonic() + early_s)

    def flush_metadata(self) -> None:
        """Flush the data, then rewrite ``metadata.yaml`` for what is on disk."""
        with self._lock:
            self._check_open()
            self._flush_data()
            self._write_metadata_yaml()

    def close(self) -> None:
        """Write the ``rosbag2`` metadata record, the MCAP summary and footer, and metadata.yaml.

        Safe to call more than once.
        """
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                metadata = self._bag_metadata()
                self._writer.add_metadata(
                    'rosbag2', {'serialized_metadata': dump_yaml(metadata)}
                )
                self._writer.finish()
                self._file.flush()
            finally:
                self._file.close()
            self._write_metadata_yaml()

    # ---- internals -------------------------------------------------------------------------

    def _check_open(self) -> None:
        """Raise ValueError if the bag is closed or the background flush failed."""
        if self._closed:
            raise ValueError(f'bag {self.bag_dir} is closed')
        if self._error is not None:
            raise ValueError(f'bag {self.bag_dir}: background flush failed: {self._error}')

    def _flush_data(self) -> None:
        """Finish the open chunk and flush the file object (no fsync)."""
        self._writer.flush()
        self._dirty_since = None

    def _maybe_flush(self, now: float) -> tuple[bool, bool]:
        """Apply the flush and metadata intervals: (data flushed, metadata.yaml rewritten)."""
        flushed = rewritten = False
        if self._dirty_since is not None and now - self._dirty_since >= self._flush_interval:
            self._flush_data()
            flushed = True
        if (now - self._last_metadata >= self._metadata_interval
                and self._metadata_count != self._message_count):
            self._flush_data()
            self._write_metadata_yaml()
            flushed = rewritten = True
        return flushed, rewritten

    def _run_flusher(self) -> None:
        """Background loop: flush and rewrite metadata.yaml on time while the bag is open."""
        period = min(self._flush_interval, self._metadata_interval) / 4.0
        while not self._stop.wait(period):
            with self._lock:
                if self._closed:
                    return
                try:
                    self._maybe_flush(time.monotonic())
                except Exception as exc:  # reported by the next write()
                    self._error = exc
                    return

    def _bag_metadata(self) -> dict[str, Any]:
        """Return the rosbag2 v9 BagMetadata of what has been written (earlier files too)."""
        previous = self._previous
        topics = {t.name: {'name': t.name, 'type_name': t.type_name,
                           'qos_profiles': t.qos_profiles, 'type_hash': t.type_hash,
                           'message_count': t.message_count}
                  for t in previous.topics.values()}
        for t in self._topics.values():
            earlier = topics.get(t.name, {}).get('message_count', 0)
            topics[t.name] = {'name': t.name, 'type_name': t.type_name,
                              'qos_profiles': t.qos_profiles, 'type_hash': t.type_hash,
                              'message_count': earlier + t.message_count}
        starts = [v for v in (previous.start_ns, self._start_ns) if v is not None]
        ends = [v for v in (previous.end_ns, self._end_ns) if v is not None]
        files = [*previous.files, file_entry(self.file_name, self._message_count,
                                             self._start_ns, self._end_ns)]
        return bag_metadata(file_name=self.file_name, topics=list(topics.values()),
                            message_count=previous.message_count + self._message_count,
                            start_ns=min(starts) if starts else None,
                            end_ns=max(ends) if ends else None, custom_data=self._custom_data,
                            files=files)

    def _write_metadata_yaml(self) -> None:
        """Write ``metadata.yaml`` atomically (temporary file + rename)."""
        write_metadata_yaml(self.bag_dir, self._bag_metadata())
        self._metadata_count = self._message_count
        self._last_metadata = time.monotonic()
