"""rosbag2's bag metadata (``metadata.yaml``, version 9) and offered-QoS profiles, in its layout.

rosbags has no public API for this (its ``Writer`` builds the YAML inline, at ``close()``
only), and the recorder must rewrite ``metadata.yaml`` while it records so that a SIGKILLed
bag stays readable by ``ros2 bag`` (docs/architecture.md has the measurement).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import os
from pathlib import Path
from typing import Any

import yaml

from uwoc_ros.bag.block_yaml import block_yaml, cached_scalar

ROSBAG2_VERSION = 9
ROS_DISTRO = 'jazzy'
METADATA_FILE = 'metadata.yaml'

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


class _Rosbag2Dumper(yaml.SafeDumper):
    """A YAML dumper close to yaml-cpp's block style (indented sequences, ``~`` for null)."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        """Indent block sequences inside mappings, as yaml-cpp does."""
        super().increase_indent(flow, False)


_Rosbag2Dumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar('tag:yaml.org,2002:null', '~')
)


def pyyaml_dump(data: Any) -> str:
    """``data`` as block YAML in rosbag2's key order, by PyYAML (the reference text)."""
    return yaml.dump(
        data, Dumper=_Rosbag2Dumper, default_flow_style=False, sort_keys=False, width=1 << 16,
        allow_unicode=True,
    )


_scalar = cached_scalar(pyyaml_dump)


def dump_yaml(data: Any) -> str:
    """Dump ``data`` as block YAML in rosbag2's key order: :func:`pyyaml_dump`'s text, by the
    fast emitter of :mod:`uwoc_ros.bag.block_yaml` when it can (~50× faster), else by PyYAML."""
    text = block_yaml(data, _scalar)
    return pyyaml_dump(data) if text is None else text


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


def qos_profiles(qos: Any, topic: str) -> list[dict[str, Any]]:
    """Return the offered QoS profiles of a topic (a single profile or a list of them)."""
    if isinstance(qos, (list, tuple)):
        if not qos:
            raise ValueError(f'topic {topic!r}: empty list of QoS profiles')
        return [_qos_profile(q, topic) for q in qos]
    return [_qos_profile(qos, topic)]



def file_entry(file_name: str, message_count: int, start_ns: int | None,
               end_ns: int | None) -> dict[str, Any]:
    """One entry of rosbag2's ``files`` list (start and duration 0 without messages)."""
    start = start_ns if start_ns is not None else 0
    return {'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start},
            'duration': {'nanoseconds': (end_ns - start) if end_ns is not None else 0},
            'message_count': message_count}


def bag_metadata(*, file_name: str, topics: Sequence[Mapping[str, Any]], message_count: int,
                 start_ns: int | None, end_ns: int | None,
                 custom_data: Mapping[str, str] | None = None,
                 files: Sequence[Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """The rosbag2 v9 ``BagMetadata`` of a bag (one MCAP file, or several split files).

    Parameters
    ----------
    file_name : str
        The (last) MCAP file, relative to the bag directory.
    topics : sequence of mapping
        Per topic: ``name``, ``type_name``, ``qos_profiles`` (rosbag2 form), ``type_hash``,
        ``message_count`` (over every file).
    message_count : int
        All messages (every file).
    start_ns, end_ns : int or None
        First and last log time (None without messages).
    custom_data : mapping of str to str, optional
    files : sequence of mapping, optional
        The :func:`file_entry` of every file, in order (default: ``file_name`` alone, holding
        every message).
    """
    start = start_ns if start_ns is not None else 0
    duration = (end_ns - start) if end_ns is not None else 0
    if files is None:
        files = [file_entry(file_name, message_count, start_ns, end_ns)]
    return {
        'version': ROSBAG2_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': message_count,
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t['name'],
                    'type': t['type_name'],
                    'serialization_format': 'cdr',
                    'offered_qos_profiles': t['qos_profiles'],
                    'type_description_hash': t['type_hash'],
                },
                'message_count': t['message_count'],
            }
            for t in topics
        ],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [entry['path'] for entry in files],
        'files': [dict(entry) for entry in files],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }


def write_metadata_yaml(bag_dir: Path, metadata: Mapping[str, Any]) -> None:
    """Write ``<bag_dir>/metadata.yaml`` atomically (temporary file + rename)."""
    text = dump_yaml({'rosbag2_bagfile_information': dict(metadata)})
    target = bag_dir / METADATA_FILE
    tmp = bag_dir / f'.{METADATA_FILE}.tmp'
    tmp.write_text(text, encoding='utf-8')
    os.replace(tmp, target)


def files_from_metadata(bag_dir: Path) -> list[Path]:
    """The files that ``metadata.yaml`` lists, in its order (empty if unreadable)."""
    try:
        data = yaml.safe_load((bag_dir / METADATA_FILE).read_text(encoding='utf-8'))
        names = data['rosbag2_bagfile_information']['relative_file_paths']
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return []
    if not isinstance(names, list):
        return []
    return [bag_dir / Path(str(n)).name for n in names]
