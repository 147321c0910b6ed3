"""rosbag2-compatible MCAP bags, written and read without a ROS graph.

The writer produces what rosbag2 Jazzy (metadata version 9, storage ``mcap``) produces: a bag
directory ``<bag>/`` holding ``<bag>_0.mcap`` (profile ``ros2``, schemas ``ros2msg``, channels
``cdr`` with the channel metadata ``offered_qos_profiles`` and ``topic_type_hash``, a metadata
record ``rosbag2`` with ``serialized_metadata``) and ``metadata.yaml`` beside it.

Durability: the MCAP data is chunked in small chunks and the file is flushed to the operating
system whenever the oldest unflushed message is ``flush_interval_s`` old (by the writing thread
and by a background thread), so a SIGKILLed writer loses at most about that much data.
``metadata.yaml`` is rewritten atomically every ``metadata_interval_s``. The reader yields every
complete message of a truncated file (no footer, last chunk cut off) and flags it as truncated.

Nothing here imports rclpy: the module is used offline. Messages are given to the writer already
CDR-serialized (e.g. by ``rclpy.serialization.serialize_message`` or a raw subscription) and are
decoded on reading by ``mcap_ros2`` from the schema text stored in the bag.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Iterator, Mapping
from dataclasses import dataclass
import functools
import io
import json
import os
from pathlib import Path
import re
import struct
import sys
import threading
import time
from typing import Any, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory
import yaml

__all__ = [
    'BagInfo',
    'BagMessage',
    'BagReader',
    'BagWriter',
    'DEFAULT_QOS',
    'RawMessage',
    'TopicInfo',
    'bag_info',
    'message_definition',
    'read_bag',
    'read_raw',
    'type_hash',
]

ROSBAG2_VERSION = 9
ROS_DISTRO = 'jazzy'
LIBRARY = f'uwoc_ros.tools.bag ({LIBRARY_IDENTIFIER})'
METADATA_FILE = 'metadata.yaml'
MCAP_MAGIC = b'\x89MCAP0\r\n'
DEFINITION_SEPARATOR = '=' * 80

# rmw's RMW_DURATION_INFINITE as rosbag2 writes it.
INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}

# rclpy's default publisher profile (keep_last 10, reliable, volatile), as rosbag2 v9 writes it.
DEFAULT_QOS: dict[str, Any] = {
    'history': 'keep_last',
    'depth': 10,
    'reliability': 'reliable',
    'durability': 'volatile',
    'deadline': dict(INFINITE_DURATION),
    'lifespan': dict(INFINITE_DURATION),
    'liveliness': 'automatic',
    'liveliness_lease_duration': dict(INFINITE_DURATION),
    'avoid_ros_namespace_conventions': False,
}

# rmw enum value -> rosbag2 v9 string (rmw_qos_*_policy_to_str, 'unknown' for UNKNOWN).
_QOS_ENUMS: dict[str, tuple[str, ...]] = {
    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available'),
    'liveliness': (
        'system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
        'best_available',
    ),
}
_QOS_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')

_PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring',
})
_IDENT = r'[A-Za-z][A-Za-z0-9_]*'
_TYPE_NAME_RE = re.compile(rf'^({_IDENT})/(?:msg/)?({_IDENT})$')
_FIELD_TYPE_RE = re.compile(
    rf'^(?P<base>{_IDENT}(?:/{_IDENT})?)(?:<=\d+)?(?:\[(?:<=)?\d*\])?$'
)
_COMPRESSIONS = {
    None: CompressionType.NONE,
    '': CompressionType.NONE,
    'none': CompressionType.NONE,
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
}
_RECORD_SIZE_LIMIT = 4 * 2**30
_CHUNK_FIXED_HEADER = 8 + 8 + 8 + 4  # start, end, uncompressed size, uncompressed crc
_RECORD_HEADER = struct.Struct('<BQ')


# --------------------------------------------------------------------------------------------
# Message definitions and type hashes
# --------------------------------------------------------------------------------------------

def _split_type_name(type_name: str) -> tuple[str, str]:
    """Split ``pkg/msg/Type`` or ``pkg/Type`` into ``(pkg, Type)``.

    Parameters
    ----------
    type_name : str
        A message type name.

    Returns
    -------
    tuple of str
        The package and the type.

    Raises
    ------
    ValueError
        If ``type_name`` is not of either form.
    """
    match = _TYPE_NAME_RE.match(type_name) if isinstance(type_name, str) else None
    if match is None:
        raise ValueError(
            f'message type {type_name!r} is not of the form pkg/msg/Type (or pkg/Type)'
        )
    return match.group(1), match.group(2)


def normalize_type_name(type_name: str) -> str:
    """Return the canonical ``pkg/msg/Type`` form of a message type name.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` or ``pkg/Type``.

    Returns
    -------
    str
        ``pkg/msg/Type``.
    """
    package, name = _split_type_name(type_name)
    return f'{package}/msg/{name}'


def _default_share_dirs() -> tuple[str, ...]:
    """Return ``<prefix>/share`` for every AMENT_PREFIX_PATH entry, then for ``sys.prefix``."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    return _search_dirs(str(Path(p) / 'share') for p in prefixes)


def _search_dirs(dirs: Iterable[str | os.PathLike[str]]) -> tuple[str, ...]:
    """Turn share dirs (or install prefixes) into an ordered, de-duplicated search path."""
    out: list[str] = []
    for entry in dirs:
        base = Path(entry)
        for candidate in (base, base / 'share'):
            text = str(candidate)
            if text not in out and candidate.is_dir():
                out.append(text)
    return tuple(out)


def _resolve_dirs(share_dirs: Iterable[str | os.PathLike[str]] | None) -> tuple[str, ...]:
    """Return the search path for ``share_dirs`` (default: the ament prefixes)."""
    if share_dirs is None:
        return _default_share_dirs()
    if isinstance(share_dirs, (str, os.PathLike)):
        share_dirs = [share_dirs]
    return _search_dirs(share_dirs)


def _find_interface_file(package: str, name: str, suffix: str, dirs: tuple[str, ...]) -> Path:
    """Return the first ``<share>/<package>/msg/<name><suffix>`` along ``dirs``.

    Raises
    ------
    ValueError
        If no such file exists; the message names the type and the directories searched.
    """
    for share in dirs:
        path = Path(share) / package / 'msg' / f'{name}{suffix}'
        if path.is_file():
            return path
    raise ValueError(
        f'unknown message type {package}/msg/{name}: no {package}/msg/{name}{suffix} under '
        f'{list(dirs) or "(no share directories)"}'
    )


def _interface_exists(package: str, name: str, dirs: tuple[str, ...]) -> bool:
    """Tell whether ``package/msg/name.msg`` exists along ``dirs``."""
    return any((Path(share) / package / 'msg' / f'{name}.msg').is_file() for share in dirs)


def _field_dependency(
    token: str, package: str, dirs: tuple[str, ...], where: str
) -> str | None:
    """Return the ``pkg/Type`` a field type token refers to, or None for a builtin.

    Parameters
    ----------
    token : str
        The first token of a field line, e.g. ``float64[3]``, ``string<=10``, ``Header``,
        ``geometry_msgs/Point[<=5]`` (``pkg/msg/Type`` is not valid in a ``.msg`` file).
    package : str
        The package of the ``.msg`` file (for bare names).
    dirs : tuple of str
        The share directories (to resolve a bare ``Header``).
    where : str
        ``file:line`` for error messages.

    Raises
    ------
    ValueError
        If the token is not a field type.
    """
    match = _FIELD_TYPE_RE.match(token)
    if match is None:
        raise ValueError(f'{where}: cannot parse field type {token!r}')
    base = match.group('base')
    if base in _PRIMITIVE_TYPES:
        return None
    if '/' not in base:
        if base == 'Header' and not _interface_exists(package, base, dirs):
            return 'std_msgs/Header'
        return f'{package}/{base}'
    return base


def _parse_dependencies(text: str, package: str, dirs: tuple[str, ...], path: Path) -> list[str]:
    """Return the sorted ``pkg/Type`` names the fields of a ``.msg`` text refer to."""
    deps: set[str] = set()
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith('#'):
            continue
        token = stripped.split(None, 1)[0]
        dep = _field_dependency(token, package, dirs, f'{path}:{lineno}')
        if dep is not None:
            deps.add(dep)
    return sorted(deps)


@functools.lru_cache(maxsize=512)
def _load_msg(package: str, name: str, dirs: tuple[str, ...]) -> tuple[str, tuple[str, ...]]:
    """Return the verbatim ``.msg`` text of ``package/name`` and its direct dependencies."""
    path = _find_interface_file(package, name, '.msg', dirs)
    text = path.read_text(encoding='utf-8')
    return text, tuple(_parse_dependencies(text, package, dirs, path))


@functools.lru_cache(maxsize=256)
def _definition_cached(type_name: str, dirs: tuple[str, ...]) -> str:
    """Build the rosbag2 ``ros2msg`` schema text of a normalized type (cached)."""
    package, name = _split_type_name(type_name)
    seen = {f'{package}/{name}'}

    def append(pkg: str, msg: str, depth: int) -> str:
        if depth > 50:
            raise ValueError(f'{type_name}: message definitions nest more than 50 levels deep')
        try:
            text, deps = _load_msg(pkg, msg, dirs)
        except ValueError as exc:
            if (pkg, msg) == (package, name):
                raise
            raise ValueError(f'{type_name} depends on {pkg}/msg/{msg}: {exc}') from None
        parts = [text]
        for dep in deps:
            if dep in seen:
                continue
            seen.add(dep)
            dep_pkg, dep_msg = dep.split('/')
            parts.append(f'\n{DEFINITION_SEPARATOR}\nMSG: {dep}\n')
            parts.append(append(dep_pkg, dep_msg, depth + 1))
        return ''.join(parts)

    return append(package, name, 0)


def message_definition(
    type_name: str, share_dirs: Iterable[str | os.PathLike[str]] | None = None
) -> str:
    """Return the rosbag2 ``ros2msg`` schema text of a message type.

    The type's ``.msg`` text verbatim, then each dependency (transitively, each once, sorted
    and depth-first like rosbag2's ``LocalMessageDefinitionSource``) as ``\\n`` + a line of 80
    ``=`` + ``MSG: pkg/Type`` + its ``.msg`` text.

    Parameters
    ----------
    type_name : str
        E.g. ``'sensor_msgs/msg/JointState'`` (``'sensor_msgs/JointState'`` works too).
    share_dirs : iterable of path-like, optional
        Directories holding ``<pkg>/msg/<Type>.msg`` (install prefixes are accepted too).
        Default: ``<prefix>/share`` of every AMENT_PREFIX_PATH entry, then ``sys.prefix``.

    Returns
    -------
    str
        The schema text.

    Raises
    ------
    ValueError
        If the type (or a dependency) is unknown or a ``.msg`` file cannot be parsed.
    """
    return _definition_cached(normalize_type_name(type_name), _resolve_dirs(share_dirs))


@functools.lru_cache(maxsize=256)
def _type_hash_cached(type_name: str, dirs: tuple[str, ...]) -> str:
    """Read the RIHS01 hash of a normalized type from its ``.json`` file (cached)."""
    package, name = _split_type_name(type_name)
    path = _find_interface_file(package, name, '.json', dirs)
    try:
        entries = json.loads(path.read_text(encoding='utf-8'))['type_hashes']
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f'{path}: no readable type_hashes list ({exc})') from None
    for entry in entries:
        if isinstance(entry, dict) and entry.get('type_name') == type_name:
            hash_string = entry.get('hash_string')
            if isinstance(hash_string, str) and hash_string.startswith('RIHS01_'):
                return hash_string
            raise ValueError(f'{path}: type hash of {type_name} is not RIHS01: {hash_string!r}')
    raise ValueError(f'{path}: type_hashes has no entry for {type_name}')


def type_hash(type_name: str, share_dirs: Iterable[str | os.PathLike[str]] | None = None) -> str:
    """Return the ``RIHS01_...`` type hash of a message type (rosbag2 ``topic_type_hash``).

    Parameters
    ----------
    type_name : str
        E.g. ``'std_msgs/msg/Float64'``.
    share_dirs : iterable of path-like, optional
        As for :func:`message_definition`.

    Returns
    -------
    str
        The hash string of the type itself, from ``share/<pkg>/msg/<Type>.json``.

    Raises
    ------
    ValueError
        If the type or its ``.json`` file is unknown or holds no hash for it.
    """
    return _type_hash_cached(normalize_type_name(type_name), _resolve_dirs(share_dirs))


# --------------------------------------------------------------------------------------------
# YAML in rosbag2's layout
# --------------------------------------------------------------------------------------------

class _Rosbag2Dumper(yaml.SafeDumper):
    """A YAML dumper close to yaml-cpp's block style (indented sequences, ``~`` for null)."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        """Indent block sequences inside mappings, as yaml-cpp does."""
        super().increase_indent(flow, False)


_Rosbag2Dumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar('tag:yaml.org,2002:null', '~')
)


def _dump_yaml(data: Any) -> str:
    """Dump ``data`` as block YAML in rosbag2's key order."""
    return yaml.dump(
        data, Dumper=_Rosbag2Dumper, default_flow_style=False, sort_keys=False, width=1 << 16,
        allow_unicode=True,
    )


def _qos_enum(key: str, value: Any, topic: str) -> str:
    """Return the rosbag2 v9 string of a QoS enum policy given as str, int or enum."""
    names = _QOS_ENUMS[key]
    raw = getattr(value, 'value', value)
    if isinstance(raw, bool):
        raw = None
    if isinstance(raw, int) and 0 <= raw < len(names):
        return names[raw]
    if isinstance(raw, str) and raw.lower() in names:
        return raw.lower()
    raise ValueError(
        f'topic {topic!r}: QoS {key} {value!r} is not one of {list(names)} (or their rmw values)'
    )


def _qos_duration(key: str, value: Any, topic: str) -> dict[str, int]:
    """Return a QoS duration as ``{sec, nsec}`` from a dict, int ns or rclpy Duration."""
    if isinstance(value, Mapping) and set(value) == {'sec', 'nsec'}:
        sec, nsec = value['sec'], value['nsec']
    else:
        nanoseconds = getattr(value, 'nanoseconds', value)
        if not isinstance(nanoseconds, int) or isinstance(nanoseconds, bool) or nanoseconds < 0:
            raise ValueError(
                f'topic {topic!r}: QoS {key} {value!r} is not {{sec, nsec}} nor nanoseconds >= 0'
            )
        sec, nsec = divmod(nanoseconds, 1_000_000_000)
    if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in (sec, nsec)):
        raise ValueError(f'topic {topic!r}: QoS {key} {value!r} needs integers >= 0')
    return {'sec': sec, 'nsec': nsec}


def _qos_profile(qos: Any, topic: str) -> dict[str, Any]:
    """Return one QoS profile in rosbag2 v9 form from a dict or an rclpy QoSProfile.

    Parameters
    ----------
    qos : dict or object or None
        A dict with any of the keys of :data:`DEFAULT_QOS` (missing keys take their default),
        or an object with those attributes (e.g. ``rclpy.qos.QoSProfile``).
    topic : str
        The topic, for error messages.

    Raises
    ------
    ValueError
        On an unknown key or a bad value.
    """
    if qos is None:
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in DEFAULT_QOS.items()}
    if isinstance(qos, Mapping):
        unknown = sorted(set(qos) - set(DEFAULT_QOS))
        if unknown:
            raise ValueError(
                f'topic {topic!r}: unknown QoS keys {unknown}; known: {list(DEFAULT_QOS)}'
            )
        given = dict(qos)
    else:
        given = {k: getattr(qos, k) for k in DEFAULT_QOS if hasattr(qos, k)}
        if not given:
            raise ValueError(f'topic {topic!r}: QoS {qos!r} is neither a dict nor a QoS profile')
    profile: dict[str, Any] = {}
    for key, default in DEFAULT_QOS.items():
        value = given.get(key, default)
        if key in _QOS_ENUMS:
            profile[key] = _qos_enum(key, value, topic)
        elif key in _QOS_DURATIONS:
            profile[key] = _qos_duration(key, value, topic)
        elif key == 'depth':
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ValueError(f'topic {topic!r}: QoS depth {value!r} is not an integer >= 0')
            profile[key] = value
        else:
            if not isinstance(value, bool):
                raise ValueError(f'topic {topic!r}: QoS {key} {value!r} is not a bool')
            profile[key] = value
    return profile


def _qos_profiles(qos: Any, topic: str) -> list[dict[str, Any]]:
    """Return the offered QoS profiles of a topic (a single profile or a list of them)."""
    if isinstance(qos, (list, tuple)):
        if not qos:
            raise ValueError(f'topic {topic!r}: empty list of QoS profiles')
        return [_qos_profile(q, topic) for q in qos]
    return [_qos_profile(qos, topic)]


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------

@dataclass
class _WriterTopic:
    """Book-keeping of one topic of a :class:`BagWriter`."""

    name: str
    type_name: str
    channel_id: int
    qos_profiles: list[dict[str, Any]]
    type_hash: str
    message_count: int = 0


def _check_bag_dir(bag_dir: Path) -> None:
    """Raise ValueError if ``bag_dir`` exists and is not an empty directory."""
    if not bag_dir.exists():
        return
    if not bag_dir.is_dir():
        raise ValueError(f'bag directory {bag_dir} exists and is not a directory')
    if any(bag_dir.iterdir()):
        raise ValueError(f'bag directory {bag_dir} exists and is not empty')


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
        The bag directory; created, and it must not exist or be empty. The data goes to
        ``<bag_dir>/<bag_dir.name>_0.mcap``, the bag metadata to ``<bag_dir>/metadata.yaml``.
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

    Raises
    ------
    ValueError
        If the directory exists and is not empty, or an argument is invalid.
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
        _check_bag_dir(self.bag_dir)
        name = Path(os.path.abspath(self.bag_dir)).name
        self.file_name = f'{name}_0.mcap'
        self.path = self.bag_dir / self.file_name
        self._share_dirs = _resolve_dirs(share_dirs)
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
            profiles = _qos_profiles(qos, name)
            schema_id = self._schemas.get(canonical)
            if schema_id is None:
                try:
                    text = _definition_cached(canonical, self._share_dirs)
                except ValueError as exc:
                    raise ValueError(f'topic {name!r}: {exc}') from None
                schema_id = self._writer.register_schema(
                    name=canonical, encoding='ros2msg', data=text.encode('utf-8')
                )
                self._schemas[canonical] = schema_id
            try:
                hash_string = _type_hash_cached(canonical, self._share_dirs)
            except ValueError:
                hash_string = ''  # rosbag2 also records an empty hash when it has none
            channel_id = self._writer.register_channel(
                topic=name, message_encoding='cdr', schema_id=schema_id,
                metadata={
                    'offered_qos_profiles': _dump_yaml(profiles),
                    'topic_type_hash': hash_string,
                },
            )
            self._topics[name] = _WriterTopic(name, canonical, channel_id, profiles, hash_string)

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
                publish_time=publish, sequence=info.message_count,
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
                    'rosbag2', {'serialized_metadata': _dump_yaml(metadata)}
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

    def _maybe_flush(self, now: float) -> None:
        """Apply the flush and metadata intervals."""
        if self._dirty_since is not None and now - self._dirty_since >= self._flush_interval:
            self._flush_data()
        if (now - self._last_metadata >= self._metadata_interval
                and self._metadata_count != self._message_count):
            self._flush_data()
            self._write_metadata_yaml()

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
        """Return the rosbag2 v9 BagMetadata of what has been written."""
        start = self._start_ns if self._start_ns is not None else 0
        duration = (self._end_ns - start) if self._end_ns is not None else 0
        topics = [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.type_name,
                    'serialization_format': 'cdr',
                    'offered_qos_profiles': t.qos_profiles,
                    'type_description_hash': t.type_hash,
                },
                'message_count': t.message_count,
            }
            for t in self._topics.values()
        ]
        return {
            'version': ROSBAG2_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._message_count,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.file_name],
            'files': [{
                'path': self.file_name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': self._message_count,
            }],
            'custom_data': self._custom_data,
            'ros_distro': ROS_DISTRO,
        }

    def _write_metadata_yaml(self) -> None:
        """Write ``metadata.yaml`` atomically (temporary file + rename)."""
        text = _dump_yaml({'rosbag2_bagfile_information': self._bag_metadata()})
        target = self.bag_dir / METADATA_FILE
        tmp = self.bag_dir / f'.{METADATA_FILE}.tmp'
        tmp.write_text(text, encoding='utf-8')
        os.replace(tmp, target)
        self._metadata_count = self._message_count
        self._last_metadata = time.monotonic()


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------

class BagMessage(NamedTuple):
    """A decoded message: ``(topic, type_name, log_time_ns, msg)``."""

    topic: str
    type_name: str
    log_time_ns: int
    msg: Any


class RawMessage(NamedTuple):
    """An undecoded message: ``(topic, type_name, log_time_ns, data)`` (CDR bytes)."""

    topic: str
    type_name: str
    log_time_ns: int
    data: bytes


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    type_name: str
    message_count: int
    offered_qos_profiles: str = ''
    type_hash: str = ''


@dataclass
class BagInfo:
    """Summary of a bag, like ``ros2 bag info``.

    Attributes
    ----------
    path : Path
        The bag directory or file given.
    files : list of Path
        The MCAP files read, in order.
    topics : dict of str to TopicInfo
        Per topic: type, message count, QoS YAML, type hash.
    message_count : int
        All messages.
    start_ns, end_ns : int or None
        First and last log time (None without messages).
    duration_ns : int
        ``end_ns - start_ns`` (0 without messages).
    truncated : bool
        Whether some file has no complete footer (writer killed) or ends inside a record.
    reason : str
        Why it is truncated ('' if not).
    """

    path: Path
    files: list[Path]
    topics: dict[str, TopicInfo]
    message_count: int
    start_ns: int | None
    end_ns: int | None
    duration_ns: int
    truncated: bool
    reason: str = ''

    def format(self) -> str:
        """Return a human-readable summary in the spirit of ``ros2 bag info``."""
        lines = [
            f'Files:             {", ".join(p.name for p in self.files)}',
            f'Duration:          {self.duration_ns / 1e9:.9f}s',
            f'Start:             {self.start_ns}',
            f'End:               {self.end_ns}',
            f'Messages:          {self.message_count}',
            f'Truncated:         {self.truncated}' + (f' ({self.reason})' if self.reason else ''),
            'Topic information:',
        ]
        for topic in self.topics.values():
            lines.append(
                f'  Topic: {topic.name} | Type: {topic.type_name} | '
                f'Count: {topic.message_count} | Serialization Format: cdr'
            )
        return '\n'.join(lines)


@dataclass
class _FileStatus:
    """What a scan of one MCAP file found out about its end."""

    path: Path
    truncated: bool = False
    reason: str = ''
    salvaged: int = 0


def _natural_key(path: Path) -> list[Any]:
    """Sort key putting ``bag_2.mcap`` before ``bag_10.mcap``."""
    return [int(part) if part.isdigit() else part for part in re.split(r'(\d+)', path.name)]


def _files_from_metadata(bag_dir: Path) -> list[Path]:
    """Return the files that ``metadata.yaml`` lists, in its order (empty if unreadable)."""
    try:
        data = yaml.safe_load((bag_dir / METADATA_FILE).read_text(encoding='utf-8'))
        names = data['rosbag2_bagfile_information']['relative_file_paths']
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return []
    if not isinstance(names, list):
        return []
    return [bag_dir / Path(str(n)).name for n in names]


def _resolve_files(path: Path) -> list[Path]:
    """Return the MCAP files of a bag directory (in order) or ``[path]`` for a file.

    Raises
    ------
    ValueError
        If the path does not exist or a directory holds no ``.mcap`` file.
    """
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise ValueError(f'bag {path} does not exist')
    present = sorted((p for p in path.glob('*.mcap') if p.is_file()), key=_natural_key)
    if not present:
        raise ValueError(f'bag directory {path} holds no .mcap file')
    listed = [p for p in _files_from_metadata(path) if p in present]
    return listed + [p for p in present if p not in listed]


def _parse_chunk_records(data: bytes, start: int, end: int, path: Path) -> list[Any]:
    """Parse the complete Schema/Channel/Message records in ``data[start:end]``."""
    out: list[Any] = []
    pos = start
    while pos + _RECORD_HEADER.size <= end:
        opcode, length = _RECORD_HEADER.unpack_from(data, pos)
        body_start = pos + _RECORD_HEADER.size
        body_end = body_start + length
        if body_end > end:
            break
        stream = ReadDataStream(io.BytesIO(data[body_start:body_end]))
        try:
            if opcode == Opcode.MESSAGE:
                out.append(Message.read(stream, length))
            elif opcode == Opcode.SCHEMA:
                out.append(Schema.read(stream))
            elif opcode == Opcode.CHANNEL:
                out.append(Channel.read(stream))
        except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
            raise ValueError(f'{path}: corrupt record inside the last chunk: {exc}') from None
        pos = body_end
    return out


def _salvage_chunk(body: bytes, path: Path) -> list[Any]:
    """Return the complete records of an uncompressed chunk cut off by the end of the file."""
    offset = _CHUNK_FIXED_HEADER
    if len(body) < offset + 4:
        return []
    (compression_length,) = struct.unpack_from('<I', body, offset)
    offset += 4
    if compression_length != 0 or len(body) < offset + 8:
        return []  # a compressed chunk cannot be decompressed in part
    return _parse_chunk_records(body, offset + 8, len(body), path)


def _read_record(opcode: int, body: bytes, path: Path, offset: int) -> list[Any]:
    """Parse one complete top-level record into the records the reader cares about."""
    stream = ReadDataStream(io.BytesIO(body))
    try:
        if opcode == Opcode.CHUNK:
            return list(breakup_chunk(Chunk.read(stream)))
        if opcode == Opcode.MESSAGE:
            return [Message.read(stream, len(body))]
        if opcode == Opcode.SCHEMA:
            return [Schema.read(stream)]
        if opcode == Opcode.CHANNEL:
            return [Channel.read(stream)]
        if opcode == Opcode.METADATA:
            return [Metadata.read(stream)]
    except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f'{path}: corrupt record (opcode {opcode:#x}) at offset {offset}: '
                         f'{exc}') from None
    return []


def _iter_file_records(path: Path, status: _FileStatus) -> Iterator[Any]:
    """Yield Schema, Channel, Message and Metadata records of one MCAP file, in file order.

    Reads sequentially (never needs the summary). A file that ends early (no footer, or in the
    middle of a record) sets ``status.truncated`` and ``status.reason``; the complete records of
    an uncompressed chunk cut off at the end are still yielded.

    Raises
    ------
    ValueError
        If the file is not MCAP or holds a malformed record.
    """
    try:
        fh = open(path, 'rb')  # closed below
    except OSError as exc:
        raise ValueError(f'cannot open bag file {path}: {exc}') from None
    with fh:
        magic = fh.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            if MCAP_MAGIC.startswith(magic):
                status.truncated = True
                status.reason = f'file ends after {len(magic)} bytes, inside the MCAP magic'
                return
            raise ValueError(f'{path} is not an MCAP file (starts with {magic!r})')
        in_summary = False
        while True:
            offset = fh.tell()
            head = fh.read(_RECORD_HEADER.size)
            if len(head) < _RECORD_HEADER.size:
                status.truncated = True
                status.reason = (f'no footer: the file ends at byte {offset + len(head)}'
                                 + (' inside a record header' if head else ''))
                return
            opcode, length = _RECORD_HEADER.unpack(head)
            if opcode == 0 or length > _RECORD_SIZE_LIMIT:
                raise ValueError(f'{path}: invalid record (opcode {opcode:#x}, length {length}) '
                                 f'at offset {offset}')
            body = fh.read(length)
            if len(body) < length:
                status.truncated = True
                status.reason = (f'record (opcode {opcode:#x}) at offset {offset} is cut off '
                                 f'after {len(body)} of {length} bytes')
                if opcode == Opcode.CHUNK:
                    salvaged = _salvage_chunk(body, path)
                    status.salvaged = sum(isinstance(r, Message) for r in salvaged)
                    yield from salvaged
                return
            if opcode == Opcode.FOOTER:
                if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                    status.truncated = True
                    status.reason = 'the footer is not followed by the closing MCAP magic'
                return
            if opcode == Opcode.DATA_END:
                in_summary = True
            if not in_summary:
                yield from _read_record(opcode, body, path, offset)


def _summary_info(path: Path) -> tuple[dict[str, TopicInfo], int, int]:
    """Return per-topic info and start/end times from a complete file's summary, or raise."""
    with open(path, 'rb') as fh:
        fh.seek(0, os.SEEK_END)
        size = fh.tell()
        if size < 2 * len(MCAP_MAGIC) + 29:
            raise ValueError('too small')
        fh.seek(size - len(MCAP_MAGIC))
        if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise ValueError('no closing magic')
        fh.seek(0)
        summary = make_reader(fh).get_summary()
    if summary is None or summary.statistics is None:
        raise ValueError('no summary statistics')
    stats = summary.statistics
    topics: dict[str, TopicInfo] = {}
    for channel_id, channel in summary.channels.items():
        schema = summary.schemas.get(channel.schema_id)
        count = stats.channel_message_counts.get(channel_id, 0)
        _merge_topic(topics, channel, schema, count)
    return topics, stats.message_start_time, stats.message_end_time


def _merge_topic(
    topics: dict[str, TopicInfo], channel: Channel, schema: Schema | None, count: int
) -> None:
    """Add ``count`` messages of ``channel`` to ``topics``."""
    previous = topics.get(channel.topic)
    type_name = schema.name if schema is not None else ''
    topics[channel.topic] = TopicInfo(
        name=channel.topic,
        type_name=previous.type_name if previous else type_name,
        message_count=(previous.message_count if previous else 0) + count,
        offered_qos_profiles=channel.metadata.get('offered_qos_profiles', ''),
        type_hash=channel.metadata.get('topic_type_hash', ''),
    )


class BagReader:
    """Read a rosbag2 MCAP bag (directory or ``.mcap`` file) without ROS.

    Iterating yields :class:`BagMessage` tuples ``(topic, type_name, log_time_ns, msg)``
    decoded by ``mcap_ros2``; :meth:`read_raw` yields the CDR bytes instead. Messages come in
    file order (files in ``metadata.yaml`` order, else by name). After a complete iteration
    :attr:`truncated` and :attr:`reason` tell whether some file ended early (writer killed).

    Parameters
    ----------
    path : path-like
        A bag directory (all its ``.mcap`` files) or one ``.mcap`` file.

    Raises
    ------
    ValueError
        If the path does not exist or holds no ``.mcap`` file.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.files = _resolve_files(self.path)
        self.file_status: dict[Path, _FileStatus] = {}

    def __enter__(self) -> BagReader:
        """Return self."""
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Nothing to release: files are opened per iteration."""

    def __iter__(self) -> Iterator[BagMessage]:
        """Yield decoded messages of all topics."""
        return self.messages()

    @property
    def truncated(self) -> bool:
        """Whether a file scanned so far ended early."""
        return any(s.truncated for s in self.file_status.values())

    @property
    def reason(self) -> str:
        """Why the bag is truncated, per file ('' if it is not)."""
        return '; '.join(f'{s.path.name}: {s.reason}' for s in self.file_status.values()
                         if s.truncated)

    def _iter(self, topics: Collection[str] | None) -> Iterator[tuple[Any, ...]]:
        """Yield ``(path, channel, schema, message)`` for every message of the wanted topics."""
        wanted = None if topics is None else set(topics)
        self.file_status = {}
        for path in self.files:
            status = _FileStatus(path)
            self.file_status[path] = status
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            for record in _iter_file_records(path, status):
                if isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        raise ValueError(f'{path}: message on unknown channel id '
                                         f'{record.channel_id}')
                    if wanted is None or channel.topic in wanted:
                        yield path, channel, schemas.get(channel.schema_id), record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Schema):
                    schemas[record.id] = record

    def read_raw(self, topics: Collection[str] | None = None) -> Iterator[RawMessage]:
        """Yield undecoded messages.

        Parameters
        ----------
        topics : collection of str, optional
            Only these topics (default: all).

        Yields
        ------
        RawMessage
            ``(topic, type_name, log_time_ns, data)``.
        """
        for _, channel, schema, message in self._iter(topics):
            type_name = schema.name if schema is not None else ''
            yield RawMessage(channel.topic, type_name, message.log_time, message.data)

    def messages(self, topics: Collection[str] | None = None) -> Iterator[BagMessage]:
        """Yield messages decoded with ``mcap_ros2`` from the bag's own schemas.

        Parameters
        ----------
        topics : collection of str, optional
            Only these topics (default: all).

        Yields
        ------
        BagMessage
            ``(topic, type_name, log_time_ns, msg)``; ``msg`` has the message's fields as
            attributes.

        Raises
        ------
        ValueError
            If a message cannot be decoded (names the file, topic and type).
        """
        factories: dict[Path, DecoderFactory] = {}
        for path, channel, schema, message in self._iter(topics):
            type_name = schema.name if schema is not None else ''
            factory = factories.setdefault(path, DecoderFactory())
            try:
                decoder = factory.decoder_for(channel.message_encoding, schema)
                if decoder is None:
                    raise ValueError(
                        f'encoding {channel.message_encoding!r} / schema encoding '
                        f'{schema.encoding if schema else None!r} is not cdr / ros2msg'
                    )
                msg = decoder(message.data)
            except Exception as exc:  # re-raised with context
                raise ValueError(
                    f'{path}: cannot decode a message on {channel.topic} ({type_name}) at '
                    f'{message.log_time} ns: {exc}'
                ) from exc
            yield BagMessage(channel.topic, type_name, message.log_time, msg)

    def info(self) -> BagInfo:
        """Return a :class:`BagInfo` (summary of complete files, a full scan of others)."""
        topics: dict[str, TopicInfo] = {}
        start: int | None = None
        end: int | None = None
        reasons: list[str] = []
        for path in self.files:
            try:
                file_topics, file_start, file_end = _summary_info(path)
                counted = sum(t.message_count for t in file_topics.values())
                for topic in file_topics.values():
                    _merge_topic_info(topics, topic)
                if counted:
                    start = file_start if start is None else min(start, file_start)
                    end = file_end if end is None else max(end, file_end)
                continue
            except (ValueError, McapError, OSError, struct.error, EOFError):
                pass
            status = _FileStatus(path)
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            counts: dict[int, int] = {}
            for record in _iter_file_records(path, status):
                if isinstance(record, Message):
                    counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                    start = record.log_time if start is None else min(start, record.log_time)
                    end = record.log_time if end is None else max(end, record.log_time)
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Schema):
                    schemas[record.id] = record
            file_topics = {}
            for channel_id, channel in channels.items():
                _merge_topic(file_topics, channel, schemas.get(channel.schema_id),
                             counts.get(channel_id, 0))
            for topic in file_topics.values():
                _merge_topic_info(topics, topic)
            if status.truncated:
                reasons.append(f'{path.name}: {status.reason}')
            else:
                reasons.append('')
        reason = '; '.join(r for r in reasons if r)
        return BagInfo(
            path=self.path,
            files=list(self.files),
            topics=topics,
            message_count=sum(t.message_count for t in topics.values()),
            start_ns=start,
            end_ns=end,
            duration_ns=(end - start) if start is not None and end is not None else 0,
            truncated=bool(reason),
            reason=reason,
        )


def _merge_topic_info(topics: dict[str, TopicInfo], topic: TopicInfo) -> None:
    """Merge one file's :class:`TopicInfo` into the bag's."""
    previous = topics.get(topic.name)
    if previous is None:
        topics[topic.name] = topic
        return
    topics[topic.name] = TopicInfo(
        name=topic.name,
        type_name=previous.type_name or topic.type_name,
        message_count=previous.message_count + topic.message_count,
        offered_qos_profiles=previous.offered_qos_profiles or topic.offered_qos_profiles,
        type_hash=previous.type_hash or topic.type_hash,
    )


def read_bag(
    path: str | os.PathLike[str], topics: Collection[str] | None = None
) -> Iterator[BagMessage]:
    """Yield ``(topic, type_name, log_time_ns, msg)`` of a bag directory or ``.mcap`` file.

    Use :class:`BagReader` (its ``truncated`` attribute) or :func:`bag_info` to learn whether
    the bag was cut off.
    """
    return BagReader(path).messages(topics)


def read_raw(
    path: str | os.PathLike[str], topics: Collection[str] | None = None
) -> Iterator[RawMessage]:
    """Yield ``(topic, type_name, log_time_ns, data)`` (CDR bytes) of a bag."""
    return BagReader(path).read_raw(topics)


def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """Return per-topic types and counts, start, end, duration and the truncated flag of a bag.

    Parameters
    ----------
    path : path-like
        A bag directory or an ``.mcap`` file.

    Returns
    -------
    BagInfo
        The summary.

    Raises
    ------
    ValueError
        If the path is not a readable MCAP bag (the message names the file).
    """
    return BagReader(path).info()

