"""Reading a bag for scoring: the contract's topics found by name, decoded, unpacked.

A bag recorded by the graph holds the topics of :mod:`uwoc_ros.contract.topics` under a
namespace (``/pair1/estimate``); topics are matched on their last path components. Messages go
through the one decoder (:class:`uwoc_ros.bag.decode.Decoder`) and the contract's unpack
functions (:mod:`uwoc_ros.contract.messages`), exactly as a node reads them; a per-step topic
whose messages all share one byte layout is read as one numpy view instead, once the one
decoder agrees on its first and last message (:mod:`uwoc_ros.bag.columns`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
import functools
import math
from pathlib import Path
from typing import Any

import numpy as np

from uwoc_ros.bag import columns
from uwoc_ros.bag.decode import Decoder
from uwoc_ros.bag.mcap_records import MCAP_MAGIC
from uwoc_ros.bag.reader import BagReader, bag_info
from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract import topics as contract

#: Per-step topics read into series, by contract name (the diagnostics are not read: every
#: per-step figure has a typed topic of its own).
STEP_TOPICS = (contract.ESTIMATE, contract.TRUTH, contract.PHOTODIODE, contract.COMMAND,
               contract.SETPOINT, contract.CONTROLLER_STEP, contract.ESTIMATOR_STEP,
               contract.CHANNEL_STEP, contract.TRANSMITTER_MOTION)
#: Every topic the scorer reads.
SCORED_TOPICS = (*STEP_TOPICS, contract.TRANSMITTER_LINK)
#: Topics without which a bag cannot be scored.
REQUIRED = (contract.ESTIMATE.name, contract.COMMAND.name)


@dataclass
class TopicSeries:
    """The numeric content of one per-step topic.

    Attributes
    ----------
    topic : str
        Topic name in the bag.
    stamps_ns : ndarray of int64, shape (M,)
    values : ndarray, shape (M, F)
    labels : tuple of str
        JointState names labelling the columns (empty for other types).
    log_times_ns : ndarray of int64, shape (M,), optional
        When the recorder received each message.
    """

    topic: str
    stamps_ns: np.ndarray
    values: np.ndarray
    labels: tuple[str, ...] = ()
    log_times_ns: np.ndarray | None = None

    def last(self, label: str) -> float:
        """The field ``label`` of the last message (NaN without messages): a counter's total."""
        return float(self.column(label)[-1]) if self.stamps_ns.size else math.nan

    def column(self, label: str, fallback: int | None = None) -> np.ndarray:
        """The values of the field named ``label`` (or column ``fallback`` without names).

        Raises
        ------
        ValueError
            If the topic has no such field (names the topic and its fields).
        """
        index = self.labels.index(label) if label in self.labels else fallback
        if index is None or index >= self.values.shape[1]:
            raise ValueError(f'topic {self.topic}: no field {label!r} (names {self.labels})')
        return self.values[:, index]

    def select(self, keep: np.ndarray) -> TopicSeries:
        """The messages where ``keep`` (a boolean mask) is true."""
        return TopicSeries(self.topic, self.stamps_ns[keep], self.values[keep], self.labels,
                           None if self.log_times_ns is None else self.log_times_ns[keep])


def _unpack_rows(topic: str, messages: Sequence[Any],
                 unpack: Callable[[Any], tuple[int, tuple[str, ...], Sequence[float]]]
                 ) -> TopicSeries:
    """A series from messages; every message must carry the names of the first."""
    if not messages:
        return TopicSeries(topic, np.zeros(0, np.int64), np.zeros((0, 0)))
    stamps = np.empty(len(messages), np.int64)
    rows = []
    labels = None
    for index, msg in enumerate(messages):
        stamp, names, row = unpack(msg)
        if labels is None:
            labels = names
        elif names != labels:
            raise ValueError(f'topic {topic}: message {index} has names {names}, the first '
                             f'has {labels}')
        stamps[index] = stamp
        rows.append(row)
    width = len(rows[0])
    values = np.full((len(rows), width), np.nan)
    for index, row in enumerate(rows):
        values[index, :min(width, len(row))] = row[:width]
    return TopicSeries(topic, stamps, values, labels or ())


def _unpack_command(msg: Any) -> tuple[int, tuple[str, ...], Sequence[float]]:
    stamp, command = msgs.unpack_command(msg, 1.0)     # SI as recorded: align converts
    return stamp, (), (command,)


#: How each per-step type becomes rows (stamp, names, values), SI as on the topics.
_ROW_UNPACKERS = {
    'sensor_msgs/msg/JointState': msgs.unpack_named,
    'geometry_msgs/msg/AccelStamped': _unpack_command,
}


def _fast_path_agrees(fast: tuple[np.ndarray, tuple[str, ...], np.ndarray], type_name: str,
                      datas: Sequence[bytes], decoder: Decoder) -> bool:
    """Whether the one decoder reads the columns' stamp, names and values from the first and
    the last message."""
    stamps, labels, values = fast
    unpack = _ROW_UNPACKERS[type_name]
    for index in {0, len(datas) - 1}:
        stamp, names, row = unpack(decoder.decode(type_name, datas[index]))
        if (stamp != stamps[index] or names != labels
                or not np.array_equal(np.asarray(row, dtype=float), values[index],
                                      equal_nan=True)):
            return False
    return True


def decode_series(topic: str, type_name: str, datas: Sequence[bytes],
                  decoder: Decoder) -> TopicSeries:
    """The series of a per-step topic from its CDR bytes: one numpy view when every message
    has the same layout and the one decoder agrees (:mod:`uwoc_ros.bag.columns`), else every
    message through the one decoder and the contract's unpack functions.

    Raises
    ------
    ValueError
        If a message cannot be decoded or the names change (names the topic).
    """
    try:
        fast = columns.vectorised(type_name, datas)
        if fast is not None and _fast_path_agrees(fast, type_name, datas, decoder):
            stamps, labels, values = fast
            return TopicSeries(topic, stamps, values, labels)
        return series_of(topic, type_name, [decoder.decode(type_name, d) for d in datas])
    except ValueError as error:
        raise ValueError(f'topic {topic}: {error}') from error


def _count(rejected: dict[str, int], reason: str, count: int = 1) -> None:
    rejected[reason] = rejected.get(reason, 0) + count


#: What a contract unpack function raises on a message that is not of the topic's form.
_UNPACK_ERRORS = (ValueError, TypeError, IndexError, AttributeError, KeyError)


def tolerant_series(topic: str, type_name: str, datas: Sequence[bytes],
                    log_times_ns: Sequence[int], decoder: Decoder,
                    rejected: dict[str, int]) -> TopicSeries:
    """The series of a per-step topic, skipping what does not belong to it: messages that do
    not decode or unpack (counted as ``malformed``) and messages whose field names are not
    those of most messages of the topic (``field names``); the counts go to ``rejected``.

    Raises
    ------
    ValueError
        If the type is not a per-step type (names the topic).
    """
    unpack = _ROW_UNPACKERS.get(type_name)
    if unpack is None:
        raise ValueError(f'topic {topic}: type {type_name} is not a per-step type '
                         f'({", ".join(_ROW_UNPACKERS)})')
    try:
        series = decode_series(topic, type_name, datas, decoder)
        series.log_times_ns = np.asarray(log_times_ns, dtype=np.int64)
        return series
    except ValueError:
        pass            # some message does not fit: one by one below
    rows: list[tuple[int, int, tuple[str, ...], Sequence[float]]] = []
    for index, data in enumerate(datas):
        try:
            stamp, names, row = unpack(decoder.decode(type_name, data))
            row = [float(v) for v in row]
        except _UNPACK_ERRORS:
            _count(rejected, 'malformed')
            continue
        rows.append((index, int(stamp), tuple(names), row))
    layouts = Counter(names for _, _, names, _ in rows)
    layout = layouts.most_common(1)[0][0] if layouts else ()
    kept = [r for r in rows if r[2] == layout]
    if len(kept) < len(rows):
        _count(rejected, 'field names', len(rows) - len(kept))
    width = max((len(r[3]) for r in kept), default=0)
    values = np.full((len(kept), width), np.nan)
    for place, (_, _, _, row) in enumerate(kept):
        values[place, :len(row)] = row
    return TopicSeries(topic, np.array([r[1] for r in kept], dtype=np.int64), values, layout,
                       np.asarray(log_times_ns, dtype=np.int64)[[r[0] for r in kept]])


def series_of(topic: str, type_name: str, messages: Sequence[Any]) -> TopicSeries:
    """The series of a per-step topic from its decoded messages.

    Raises
    ------
    ValueError
        If the type is not a per-step type or the names change (names the topic).
    """
    unpack = _ROW_UNPACKERS.get(type_name)
    if unpack is None:
        raise ValueError(f'topic {topic}: type {type_name} is not a per-step type '
                         f'({", ".join(_ROW_UNPACKERS)})')
    return _unpack_rows(topic, messages, unpack)


def topic_matches(bag_topic: str, contract_name: str) -> bool:
    """Whether a bag topic is the contract topic under some namespace (last components)."""
    wanted = [part for part in contract_name.split('/') if part]
    parts = [part for part in bag_topic.split('/') if part]
    return len(parts) >= len(wanted) and parts[len(parts) - len(wanted):] == wanted


def match_topics(bag_topics: Iterable[str], namespace: str | None = None) -> dict[str, str]:
    """Map each contract topic name to the bag topic that carries it.

    Parameters
    ----------
    bag_topics : iterable of str
    namespace : str, optional
        Keep only topics under this prefix (a bag holding several pairs).

    Raises
    ------
    ValueError
        If a contract topic matches several bag topics (names them; give a namespace).
    """
    names = sorted(bag_topics)
    if namespace:
        prefix = '/' + namespace.strip('/') + '/'
        names = [t for t in names if t.startswith(prefix) or t == '/diagnostics']
    # The longest contract names first, so 'transmitter/link' is not taken for 'link'.
    found: dict[str, str] = {}
    for name in sorted(contract.TOPICS_BY_NAME, key=lambda n: -n.count('/')):
        candidates = [t for t in names if topic_matches(t, name) and t not in found.values()]
        if len(candidates) > 1:
            raise ValueError(f'topic {name}: several candidates {candidates}; pass '
                             '--namespace to choose one pair')
        if candidates:
            found[name] = candidates[0]
    return found


@dataclass
class BagData:
    """What a bag holds, decoded: per-step series and the link parameters.

    Attributes
    ----------
    path : Path
    series : dict of str to TopicSeries
        Keyed by contract name (``estimate``, ``truth``, ``controller/step``, ...).
    link : dict of str to str
        Last key–values of ``transmitter/link``.
    topics : dict of str to str
        Contract name → bag topic.
    truncated : bool
    reason : str
    message_count : int
    rejected : dict of str to dict of str to int
        Per bag topic, the messages skipped as foreign or malformed, by reason
        (``malformed``, ``field names``, ``type <other type>``).
    files : list of Path
        The MCAP files read, in order (several: split files, e.g. a restarted recorder's).
    step_units : bool
        The series are in the paper's per-step units (converted by
        :func:`uwoc_ros.analysis.score.align.to_step_units`), else SI as recorded.
    """

    path: Path
    series: dict[str, TopicSeries]
    link: dict[str, str]
    topics: dict[str, str]
    truncated: bool = False
    reason: str = ''
    message_count: int = 0
    rejected: dict[str, dict[str, int]] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    step_units: bool = False


def _missing_topics_error(path: Path, missing: Sequence[str], with_messages: Iterable[str],
                          namespace: str | None) -> ValueError:
    """Why a bag cannot be scored: topics absent, or present without a message."""
    try:
        declared = match_topics(bag_info(path).topics, namespace)
    except ValueError:
        declared = {}
    empty = [declared[name] for name in missing if name in declared]
    absent = [name for name in missing if name not in declared]
    parts = [f'no topic {", ".join(absent)} (looked for .../{", .../".join(absent)})'
             ] if absent else []
    parts += [f'topic {name} has no message' for name in empty]
    return ValueError(f'bag {path}: {"; ".join(parts)}; topics with messages: '
                      f'{", ".join(sorted(with_messages)) or "none"}')


@functools.lru_cache(maxsize=256)
def _scored_topic(bag_topic: str) -> bool:
    """Whether the scorer reads this bag topic (the clock and the diagnostics it does not)."""
    return any(topic_matches(bag_topic, topic.name) for topic in SCORED_TOPICS)


def _check_mcap_files(reader: BagReader) -> None:
    """Raise ValueError when no file of the bag is more than an MCAP magic long."""
    sizes = {path: path.stat().st_size for path in reader.files}
    if all(size < len(MCAP_MAGIC) for size in sizes.values()):
        first = reader.files[0]
        raise ValueError(f'{first} is not an MCAP file ({sizes[first]} bytes'
                         + (', and so are the other files of the bag)' if len(sizes) > 1
                            else ')'))


def _main_types(raw: dict[str, dict[str, Any]],
                rejected: dict[str, dict[str, int]]) -> dict[str, str]:
    """The type of each topic: of most of its messages among the types the scorer reads (a
    per-step topic needs a per-step type); the others are counted foreign, and a per-step topic
    without a message of a per-step type is left out (as if not recorded)."""
    types = {}
    for topic, by_type in list(raw.items()):
        step_topic = any(topic_matches(topic, t.name) for t in STEP_TOPICS)
        readable = [name for name in by_type if not step_topic or name in _ROW_UNPACKERS]
        main = max(readable, key=lambda name: len(by_type[name][0])) if readable else None
        for other, (datas, _) in by_type.items():
            if other != main:
                _count(rejected.setdefault(topic, {}), f'type {other}', len(datas))
        if main is None:
            del raw[topic]
        else:
            types[topic] = main
    return types


def read_bag_data(path: str | Path, namespace: str | None = None) -> BagData:
    """Read and decode the topics the scorer needs from a bag directory or ``.mcap`` file.

    A cut file (a killed recorder) is read up to its last complete record, without changing
    it. Messages that are not of their topic's form are skipped and counted
    (:attr:`BagData.rejected`).

    Raises
    ------
    ValueError
        For a missing path, a file that is not MCAP, or a bag without the required topics
        (names them).
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f'bag {path} does not exist')
    reader = BagReader(path)
    _check_mcap_files(reader)
    raw: dict[str, dict[str, tuple[list[bytes], list[int]]]] = {}
    for topic, type_name, log_time, data in reader.read_raw(_scored_topic):
        datas, logs = raw.setdefault(topic, {}).setdefault(type_name, ([], []))
        datas.append(data)
        logs.append(log_time)
    rejected: dict[str, dict[str, int]] = {}
    types = _main_types(raw, rejected)
    decoder = reader.decoder()
    found = match_topics(raw, namespace)
    missing = [name for name in REQUIRED if name not in found]
    if missing:
        raise _missing_topics_error(path, missing, raw, namespace)
    series = {}
    for topic in STEP_TOPICS:
        if topic.name in found:
            name = found[topic.name]
            datas, logs = raw[name][types[name]]
            series[topic.name] = tolerant_series(name, types[name], datas, logs, decoder,
                                                 rejected.setdefault(name, {}))
    link: dict[str, str] = {}
    link_topic = found.get(contract.TRANSMITTER_LINK.name)
    if link_topic is not None:
        for data in raw[link_topic][types[link_topic]][0]:
            try:
                link.update(msgs.unpack_link(decoder.decode(types[link_topic], data)))
            except _UNPACK_ERRORS:
                _count(rejected.setdefault(link_topic, {}), 'malformed')
    rejected = {topic: counts for topic, counts in rejected.items() if counts}
    return BagData(path, series, link, found, reader.truncated, reader.reason,
                   sum(len(d) for by_type in raw.values() for d, _ in by_type.values()),
                   rejected, list(reader.files))
