"""Recover a bag whose writer was killed: complete, spec-valid MCAP files and ``metadata.yaml``.

A SIGKILLed writer leaves its last file without the data-end record, the summary and the
footer (outside tools refuse it: rosbags says "File end magic is invalid") and ``metadata.yaml``
as it was last rewritten. :func:`recover_bag` reads every record that is complete on disk
(:func:`uwoc_ros.bag.mcap_records.iter_file_records`: the complete records of a cut-off
uncompressed chunk included) and writes them again with the ``mcap`` library's ``Writer``
(chunks, message indexes, statistics, summary, footer), then writes ``metadata.yaml`` for
every file of the bag from their summaries. Complete files are left as they are.

In place (the default) a cut file is replaced atomically (written beside it, then renamed);
with ``out_dir`` the bag is written there and the input is not touched.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import os
from pathlib import Path
import re
import shutil
from typing import Any

from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer
import yaml

from uwoc_ros.bag.mcap_records import MCAP_MAGIC, FileStatus, iter_file_records
from uwoc_ros.bag.metadata import (
    METADATA_FILE,
    bag_metadata,
    file_entry,
    files_from_metadata,
    write_metadata_yaml,
)

#: The library name recovered files carry (the MCAP header's ``library``).
RECOVER_LIBRARY = 'uwoc_ros.bag.recover'
#: Chunk size of a rewritten file (rosbag2's default for MCAP).
RECOVER_CHUNK_SIZE = 768 * 1024
_SPLIT_INDEX = re.compile(r'_(\d+)\.mcap$')


@dataclass
class TopicTotal:
    """One topic of a bag: type, offered QoS profiles, type hash and messages (every file)."""

    name: str
    type_name: str
    qos_profiles: list[dict[str, Any]]
    type_hash: str
    message_count: int = 0


@dataclass
class FileRecovery:
    """What the recovery of one file found and did."""

    path: Path
    complete: bool
    reason: str = ''
    messages: int = 0
    salvaged: int = 0
    start_ns: int | None = None
    end_ns: int | None = None

    def format(self) -> str:
        """One line: the file, and whether and why it was rewritten."""
        if self.complete:
            return f'{self.path.name}: complete ({self.messages} messages), kept'
        return (f'{self.path.name}: {self.reason}; rewritten with {self.messages} messages'
                + (f' ({self.salvaged} from the cut-off chunk)' if self.salvaged else ''))


@dataclass
class BagContents:
    """Every file of a complete bag and its topics, as ``metadata.yaml`` lists them."""

    files: list[dict[str, Any]] = field(default_factory=list)
    topics: dict[str, TopicTotal] = field(default_factory=dict)
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None

    def metadata(self, custom_data: Mapping[str, str] | None = None) -> dict[str, Any]:
        """The rosbag2 v9 metadata of the bag."""
        topics = [{'name': t.name, 'type_name': t.type_name, 'qos_profiles': t.qos_profiles,
                   'type_hash': t.type_hash, 'message_count': t.message_count}
                  for t in self.topics.values()]
        last = self.files[-1]['path'] if self.files else ''
        return bag_metadata(file_name=last, topics=topics, message_count=self.message_count,
                            start_ns=self.start_ns, end_ns=self.end_ns, custom_data=custom_data,
                            files=self.files)


@dataclass
class BagRecovery:
    """The result of :func:`recover_bag`."""

    bag_dir: Path
    out_dir: Path
    files: list[FileRecovery]
    contents: BagContents

    @property
    def recovered(self) -> bool:
        """Whether some file had to be rewritten."""
        return any(not f.complete for f in self.files)

    def format(self) -> str:
        """What was done, file by file, and the bag's total."""
        lines = [f.format() for f in self.files]
        lines.append(f'{self.out_dir}: {len(self.files)} file(s), '
                     f'{self.contents.message_count} messages, metadata.yaml written')
        return '\n'.join(lines)


def split_index(path: Path) -> int | None:
    """The split index of ``<bag>_<i>.mcap`` (None for another name)."""
    match = _SPLIT_INDEX.search(path.name)
    return int(match.group(1)) if match else None


def bag_files(bag_dir: Path) -> list[Path]:
    """The ``.mcap`` files of a bag directory: those ``metadata.yaml`` lists first, then the
    others by split index and name."""
    present = [p for p in bag_dir.glob('*.mcap') if p.is_file()]
    present.sort(key=lambda p: (split_index(p) is None, split_index(p) or 0, p.name))
    listed = [p for p in files_from_metadata(bag_dir) if p in present]
    return listed + [p for p in present if p not in listed]


def _is_complete(path: Path) -> bool:
    """Whether the file ends with a footer and the closing magic and its summary reads."""
    try:
        with open(path, 'rb') as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell() < 2 * len(MCAP_MAGIC) + 29:
                return False
            fh.seek(-len(MCAP_MAGIC), os.SEEK_END)
            if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                return False
            fh.seek(0)
            summary = make_reader(fh).get_summary()
    except Exception:  # noqa: BLE001 - any failure of the mcap reader means "not complete"
        return False
    return summary is not None and summary.statistics is not None


def _rewrite(source: Path, target: Path, status: FileStatus) -> FileRecovery:
    """Write every complete record of ``source`` into a complete MCAP file ``target``."""
    result = FileRecovery(source, complete=False)
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    records = iter_file_records(source, status)
    with open(target, 'wb') as fh:
        writer = Writer(fh, chunk_size=RECOVER_CHUNK_SIZE, compression=CompressionType.NONE)
        writer.start(profile='ros2', library=RECOVER_LIBRARY)
        for record in records:
            if isinstance(record, Schema) and record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(
                    record.name, record.encoding, record.data)
            elif isinstance(record, Channel) and record.id not in channel_ids:
                channel_ids[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schema_ids.get(record.schema_id, 0),
                    dict(record.metadata))
            elif isinstance(record, Message) and record.channel_id in channel_ids:
                writer.add_message(channel_ids[record.channel_id], record.log_time,
                                   record.data, record.publish_time, record.sequence)
                result.messages += 1
                if result.start_ns is None or record.log_time < result.start_ns:
                    result.start_ns = record.log_time
                if result.end_ns is None or record.log_time > result.end_ns:
                    result.end_ns = record.log_time
            elif isinstance(record, Metadata) and record.name != 'rosbag2':
                writer.add_metadata(record.name, dict(record.metadata))
        writer.finish()
        fh.flush()
        os.fsync(fh.fileno())
    result.reason = status.reason or 'incomplete'
    result.salvaged = status.salvaged
    return result


def _add_file(contents: BagContents, path: Path, name: str) -> None:
    """Add a complete file's summary (topics, counts, times) to ``contents``."""
    with open(path, 'rb') as fh:
        summary = make_reader(fh).get_summary()
    stats = summary.statistics if summary is not None else None
    count = stats.message_count if stats is not None else 0
    start = stats.message_start_time if stats is not None and count else None
    end = stats.message_end_time if stats is not None and count else None
    contents.files.append(file_entry(name, count, start, end))
    contents.message_count += count
    if start is not None:
        contents.start_ns = start if contents.start_ns is None else min(contents.start_ns, start)
        contents.end_ns = end if contents.end_ns is None else max(contents.end_ns, end)
    for channel_id, channel in (summary.channels.items() if summary is not None else ()):
        schema = summary.schemas.get(channel.schema_id)
        counted = stats.channel_message_counts.get(channel_id, 0) if stats is not None else 0
        topic = contents.topics.get(channel.topic)
        if topic is None:
            try:
                qos = yaml.safe_load(channel.metadata.get('offered_qos_profiles', '')) or []
            except yaml.YAMLError:
                qos = []
            topic = contents.topics[channel.topic] = TopicTotal(
                channel.topic, schema.name if schema is not None else '',
                qos if isinstance(qos, list) else [], channel.metadata.get('topic_type_hash', ''))
        topic.message_count += counted


def read_contents(bag_dir: Path, files: list[Path] | None = None) -> BagContents:
    """The :class:`BagContents` of a bag whose files are all complete."""
    contents = BagContents()
    for path in bag_files(bag_dir) if files is None else files:
        _add_file(contents, path, path.name)
    return contents


def _custom_data(bag_dir: Path) -> dict[str, str] | None:
    """``custom_data`` of the existing ``metadata.yaml`` (None if absent or unreadable)."""
    try:
        data = yaml.safe_load((bag_dir / METADATA_FILE).read_text(encoding='utf-8'))
        custom = data['rosbag2_bagfile_information'].get('custom_data')
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return None
    if isinstance(custom, dict):
        return {str(k): str(v) for k, v in custom.items()}
    return None


def recover_file(source: Path, target: Path) -> FileRecovery:
    """Make ``target`` a complete copy of the MCAP file ``source`` (``target`` may be
    ``source``: then a cut file is replaced atomically, a complete one left alone).

    Raises
    ------
    ValueError
        If the file is not MCAP (names it) or holds a malformed record.
    """
    source, target = Path(source), Path(target)
    if _is_complete(source):
        with open(source, 'rb') as fh:
            stats = make_reader(fh).get_summary().statistics
        if target != source:
            shutil.copy2(source, target)
        count = stats.message_count
        return FileRecovery(source, True, messages=count,
                            start_ns=stats.message_start_time if count else None,
                            end_ns=stats.message_end_time if count else None)
    tmp = target.with_name(f'.{target.name}.recovering')
    try:
        result = _rewrite(source, tmp, FileStatus(source))
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return result


def recover_bag(bag_dir: str | os.PathLike[str],
                out_dir: str | os.PathLike[str] | None = None) -> BagRecovery:
    """Make a bag directory complete and readable by outside tools (rosbag2, rosbags, mcap).

    Parameters
    ----------
    bag_dir : path-like
        The bag directory (its ``.mcap`` files, ``metadata.yaml`` if any).
    out_dir : path-like, optional
        Write the recovered bag there (created; must not hold a bag) and leave ``bag_dir``
        untouched. Default: recover in place.

    Returns
    -------
    BagRecovery
        Per file what was found and done, and the bag's contents.

    Raises
    ------
    ValueError
        If ``bag_dir`` is not a directory holding ``.mcap`` files, ``out_dir`` holds a bag,
        or a file is not MCAP (the message names it).
    """
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise ValueError(f'bag directory {bag_dir} does not exist or is not a directory')
    files = bag_files(bag_dir)
    if not files:
        raise ValueError(f'bag directory {bag_dir} holds no .mcap file')
    target_dir = bag_dir if out_dir is None else Path(out_dir)
    if target_dir != bag_dir:
        if target_dir.exists() and any(target_dir.glob('*.mcap')):
            raise ValueError(f'output directory {target_dir} already holds a bag')
        target_dir.mkdir(parents=True, exist_ok=True)
    results = []
    for path in files:
        results.append(recover_file(path, target_dir / path.name))
    targets = [target_dir / path.name for path in files]
    contents = read_contents(target_dir, targets)
    write_metadata_yaml(target_dir, contents.metadata(_custom_data(bag_dir)))
    return BagRecovery(bag_dir, target_dir, results, contents)

