"""Tests of uwoc_ros.bag: rosbag2-compatible MCAP bags without a ROS graph."""

from __future__ import annotations

import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import textwrap
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
import yaml

from uwoc_ros.bag import schemas as bagschemas
from uwoc_ros.bag.block_yaml import block_yaml, cached_scalar
from uwoc_ros.bag.metadata import dump_yaml, pyyaml_dump
from uwoc_ros.bag.reader import BagReader, bag_info, read_bag, read_raw
from uwoc_ros.bag.schemas import message_definition, type_hash
from uwoc_ros.bag.writer import BagWriter

REPO_ROOT = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000
SEP = '=' * 80

TOPICS = {
    '/float': 'std_msgs/msg/Float64',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/vec': 'geometry_msgs/msg/Vector3Stamped',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/clock': 'rosgraph_msgs/msg/Clock',
}
MSG_CLASSES = {
    '/float': Float64,
    '/joint_states': JointState,
    '/vec': Vector3Stamped,
    '/diagnostics': DiagnosticArray,
    '/clock': Clock,
}


def _share_dir() -> Path:
    """Return the venv's share directory holding the message definitions."""
    return Path(sys.prefix) / 'share'


def _make_message(topic: str, i: int) -> Any:
    """Build message number ``i`` of ``topic`` with values derived from ``i``."""
    sec, nanosec = 100 + i, (i * 1_234_567) % 1_000_000_000
    if topic == '/float':
        return Float64(data=i * 0.25 - 3.0)
    if topic == '/joint_states':
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        msg.header.frame_id = f'base_{i % 3}'
        msg.name = ['j1', 'j2', 'j3'][: 1 + i % 3]
        msg.position = [i * 0.1 + k for k in range(len(msg.name))]
        msg.velocity = [-i * 0.01] * len(msg.name)
        # Not empty: rclpy (Fast CDR) pads an empty trailing float64[] with 4 bytes, which
        # rosbags' deserializer rejects ('CDR message size mismatch'); the bag is not involved.
        msg.effort = [1.5 * (i % 2)] * len(msg.name)
        return msg
    if topic == '/vec':
        msg = Vector3Stamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        msg.header.frame_id = 'odom'
        msg.vector.x, msg.vector.y, msg.vector.z = float(i), -0.5 * i, math.pi * i
        return msg
    if topic == '/diagnostics':
        msg = DiagnosticArray()
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        for k in range(i % 3):
            status = DiagnosticStatus(
                level=bytes([k]), name=f'dev{k}', message=f'ok {i}', hardware_id=f'hw{k}'
            )
            status.values = [KeyValue(key=f'k{j}', value=str(i * j)) for j in range(k + 1)]
            msg.status.append(status)
        return msg
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = sec, nanosec
    return msg


def _ros_fields(msg: Any) -> Any:
    """Return an rclpy message as nested plain Python values."""
    if hasattr(msg, 'get_fields_and_field_types'):
        return {name: _ros_fields(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)) or type(msg).__name__ == 'array':
        return [_ros_fields(v) for v in msg]
    if isinstance(msg, bytes):
        return msg[0] if len(msg) == 1 else list(msg)
    return msg


def _decoded_fields(msg: Any, like: Any) -> Any:
    """Return a decoded (mcap_ros2 or rosbags) message shaped like ``_ros_fields(like)``."""
    if isinstance(like, dict):
        return {name: _decoded_fields(getattr(msg, name), sub) for name, sub in like.items()}
    if isinstance(like, list):
        return [_decoded_fields(v, s) for v, s in zip(list(msg), like)] if like else list(msg)
    if isinstance(like, float):
        return float(msg)
    if isinstance(like, int) and not isinstance(like, bool):
        return int(msg)
    return msg


@pytest.fixture(scope='module')
def written_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple]]:
    """Write a bag with 100 messages on each of the five topics; return it and the inputs."""
    bag_dir = tmp_path_factory.mktemp('bags') / 'roundtrip'
    expected: list[tuple] = []
    with BagWriter(bag_dir, custom_data={'run': 'test'}) as writer:
        for topic, type_name in TOPICS.items():
            writer.add_topic(topic, type_name)
        writer.add_topic('/float', 'std_msgs/msg/Float64')  # idempotent
        t = T0
        for i in range(100):
            for topic in TOPICS:
                msg = _make_message(topic, i)
                data = serialize_message(msg)
                t += 1_000_000
                writer.write(topic, data, t)
                expected.append((topic, TOPICS[topic], t, data, msg))
    return bag_dir, expected


def test_writer_layout_and_metadata_yaml(written_bag: tuple[Path, list[tuple]]) -> None:
    bag_dir, expected = written_bag
    assert sorted(p.name for p in bag_dir.iterdir()) == ['metadata.yaml', 'roundtrip_0.mcap']
    info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['message_count'] == len(expected) == 500
    assert info['starting_time']['nanoseconds_since_epoch'] == expected[0][2]
    assert info['duration']['nanoseconds'] == expected[-1][2] - expected[0][2]
    assert info['relative_file_paths'] == ['roundtrip_0.mcap']
    assert info['files'][0]['path'] == 'roundtrip_0.mcap'
    assert info['files'][0]['message_count'] == 500
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['custom_data'] == {'run': 'test'}
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(topics) == set(TOPICS)
    for name, entry in topics.items():
        meta = entry['topic_metadata']
        assert entry['message_count'] == 100
        assert meta['type'] == TOPICS[name]
        assert meta['serialization_format'] == 'cdr'
        assert meta['type_description_hash'] == type_hash(TOPICS[name])
        assert meta['type_description_hash'].startswith('RIHS01_')
        (qos,) = meta['offered_qos_profiles']
        assert qos['reliability'] == 'reliable' and qos['history'] == 'keep_last'
        assert qos['deadline'] == {'sec': 9223372036, 'nsec': 854775807}


def test_mcap_records_follow_rosbag2(written_bag: tuple[Path, list[tuple]]) -> None:
    bag_dir, _ = written_bag
    with open(bag_dir / 'roundtrip_0.mcap', 'rb') as fh:
        reader = make_reader(fh)
        header = reader.get_header()
        assert header.profile == 'ros2' and 'uwoc_ros' in header.library
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == 500
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == 'cdr' and schema.encoding == 'ros2msg'
            assert schema.name == TOPICS[channel.topic]
            assert schema.data.decode() == message_definition(schema.name)
            assert channel.metadata['topic_type_hash'] == type_hash(schema.name)
            (qos,) = yaml.safe_load(channel.metadata['offered_qos_profiles'])
            assert qos['durability'] == 'volatile' and qos['depth'] == 10
        records = list(reader.iter_metadata())
    (record,) = [r for r in records if r.name == 'rosbag2']
    serialized = yaml.safe_load(record.metadata['serialized_metadata'])
    assert serialized['version'] == 9 and serialized['message_count'] == 500


def test_roundtrip_own_reader(written_bag: tuple[Path, list[tuple]]) -> None:
    bag_dir, expected = written_bag
    reader = BagReader(bag_dir)
    got = list(reader)
    assert not reader.truncated and reader.reason == ''
    assert len(got) == len(expected)
    for (topic, type_name, t, _, msg), item in zip(expected, got):
        assert (item.topic, item.type_name, item.log_time_ns) == (topic, type_name, t)
        want = _ros_fields(msg)
        assert _decoded_fields(item.msg, want) == want, topic
    raw = list(read_raw(bag_dir / 'roundtrip_0.mcap'))
    assert [(r.topic, r.type_name, r.log_time_ns, r.data) for r in raw] == [
        e[:4] for e in expected
    ]
    for r in raw[:25]:
        assert _ros_fields(deserialize_message(r.data, MSG_CLASSES[r.topic])) == _ros_fields(
            expected[raw.index(r)][4])
    only = list(read_bag(bag_dir, topics=['/clock']))
    assert len(only) == 100 and {m.topic for m in only} == {'/clock'}


def test_roundtrip_rosbags(written_bag: tuple[Path, list[tuple]]) -> None:
    bag_dir, expected = written_bag
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    from_bag = get_typestore(Stores.EMPTY)
    with RosbagsReader(bag_dir) as reader:
        assert reader.message_count == 500
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS
        for connection in reader.connections:
            assert connection.msgcount == 100
            assert connection.digest == type_hash(connection.msgtype)
            (qos,) = connection.ext.offered_qos_profiles
            assert qos.history == QosHistory.KEEP_LAST and qos.depth == 10
            assert qos.reliability == QosReliability.RELIABLE
            assert qos.durability == QosDurability.VOLATILE
        for connection in reader.connections:
            from_bag.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        got = list(reader.messages())
    assert len(got) == len(expected)
    for (topic, type_name, t, data, msg), (connection, timestamp, rawdata) in zip(expected, got):
        assert (connection.topic, connection.msgtype, timestamp) == (topic, type_name, t)
        assert bytes(rawdata) == data
        want = _ros_fields(msg)
        for store in (jazzy, from_bag):
            decoded = store.deserialize_cdr(rawdata, connection.msgtype)
            assert _decoded_fields(decoded, want) == want, topic


def test_bag_info(written_bag: tuple[Path, list[tuple]]) -> None:
    bag_dir, expected = written_bag
    info = bag_info(bag_dir)
    assert not info.truncated and info.message_count == 500
    assert info.start_ns == expected[0][2] and info.end_ns == expected[-1][2]
    assert info.duration_ns == expected[-1][2] - expected[0][2]
    assert {t.name: (t.type_name, t.message_count) for t in info.topics.values()} == {
        topic: (type_name, 100) for topic, type_name in TOPICS.items()
    }
    assert '/joint_states' in info.format()


def test_message_definition_nested() -> None:
    text = message_definition('diagnostic_msgs/msg/DiagnosticArray')
    share = _share_dir()

    def msg(pkg: str, name: str) -> str:
        return (share / pkg / 'msg' / f'{name}.msg').read_text()

    expected = msg('diagnostic_msgs', 'DiagnosticArray')
    for dep in ('diagnostic_msgs/DiagnosticStatus', 'diagnostic_msgs/KeyValue',
                'std_msgs/Header', 'builtin_interfaces/Time'):
        expected += f'\n{SEP}\nMSG: {dep}\n' + msg(*dep.split('/'))
    assert text == expected
    for dep in ('DiagnosticStatus', 'KeyValue', 'Header', 'Time'):
        assert text.count(f'/{dep}\n') == 1
    assert message_definition('diagnostic_msgs/DiagnosticArray') == text  # short form, cached
    assert message_definition('std_msgs/msg/Float64') == msg('std_msgs', 'Float64')

    status = DiagnosticStatus(level=b'\x01', name='n', message='m', hardware_id='h')
    status.values = [KeyValue(key='a', value='b')]
    array = DiagnosticArray(status=[status])
    array.header.stamp.sec = 42
    array.header.frame_id = 'f'
    schema = Schema(id=1, name='diagnostic_msgs/msg/DiagnosticArray', encoding='ros2msg',
                    data=text.encode())
    decoded = DecoderFactory().decoder_for('cdr', schema)(serialize_message(array))
    assert decoded.header.stamp.sec == 42 and decoded.header.frame_id == 'f'
    assert decoded.status[0].values[0].key == 'a' and decoded.status[0].level == 1
    types = get_types_from_msg(text, 'diagnostic_msgs/msg/DiagnosticArray')
    assert 'diagnostic_msgs/msg/KeyValue' in types and 'std_msgs/msg/Header' in types


def test_message_definition_field_forms(tmp_path: Path) -> None:
    pkg = tmp_path / 'share' / 'foo_msgs' / 'msg'
    pkg.mkdir(parents=True)
    (pkg / 'A.msg').write_text(textwrap.dedent("""\
        # a comment with words: Bogus type
        Header header
        B[] bs
        B[3] fixed
        B[<=2] bounded
        string<=10 name
        string<=5[<=3] names
        int32[<=5] xs
        uint8 CONST=3
        bar_msgs/C c
        bar_msgs/C[] cs
        """))
    (pkg / 'B.msg').write_text('std_msgs/Header header\nfloat64 x\n')
    bar = tmp_path / 'share' / 'bar_msgs' / 'msg'
    bar.mkdir(parents=True)
    (bar / 'C.msg').write_text('foo_msgs/B b\n')
    dirs = [tmp_path / 'share', _share_dir()]
    text = message_definition('foo_msgs/msg/A', share_dirs=dirs)
    headers = [line for line in text.splitlines() if line.startswith('MSG: ')]
    # sorted, depth first, each once: bar_msgs/C pulls in foo_msgs/B, which pulls in Header
    assert headers == ['MSG: bar_msgs/C', 'MSG: foo_msgs/B', 'MSG: std_msgs/Header',
                       'MSG: builtin_interfaces/Time']
    assert text.count(SEP) == 4
    types = get_types_from_msg(text, 'foo_msgs/msg/A')
    assert set(types) >= {'foo_msgs/msg/A', 'foo_msgs/msg/B', 'bar_msgs/msg/C'}
    schema = Schema(id=1, name='foo_msgs/msg/A', encoding='ros2msg', data=text.encode())
    assert DecoderFactory().decoder_for('cdr', schema) is not None


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match='nope_msgs/msg/Nope'):
        message_definition('nope_msgs/msg/Nope')
    with pytest.raises(ValueError, match='std_msgs/msg/NoSuchType'):
        type_hash('std_msgs/msg/NoSuchType')
    with pytest.raises(ValueError, match='not of the form'):
        message_definition('Float64')
    bad = tmp_path / 'share' / 'bad_msgs' / 'msg'
    bad.mkdir(parents=True)
    (bad / 'D.msg').write_text('float64 ok\nmissing_msgs/Gone g\n')
    with pytest.raises(ValueError, match='missing_msgs/msg/Gone'):
        message_definition('bad_msgs/msg/D', share_dirs=[tmp_path / 'share'])
    (bad / 'E.msg').write_text('# ok\nstd_msgs/msg/Header header\n')
    with pytest.raises(ValueError, match=r'E\.msg:2.*std_msgs/msg/Header'):
        message_definition('bad_msgs/msg/E', share_dirs=[tmp_path / 'share'])

    full = tmp_path / 'full'
    full.mkdir()
    (full / 'x.txt').write_text('x')
    with pytest.raises(ValueError, match=str(full)):
        BagWriter(full)

    with BagWriter(tmp_path / 'ok') as writer:
        writer.add_topic('/a', 'std_msgs/msg/Float64')
        with pytest.raises(ValueError, match="'/a'.*std_msgs/msg/Float64.*std_msgs/msg/Int32"):
            writer.add_topic('/a', 'std_msgs/msg/Int32')
        with pytest.raises(ValueError, match='nope_msgs/msg/Nope'):
            writer.add_topic('/b', 'nope_msgs/msg/Nope')
        with pytest.raises(ValueError, match='/missing'):
            writer.write('/missing', b'\x00\x01\x00\x00', 1)
        with pytest.raises(ValueError, match='speed'):
            writer.add_topic('/c', 'std_msgs/msg/Float64', qos={'speed': 3})
        with pytest.raises(ValueError, match='reliability'):
            writer.add_topic('/c', 'std_msgs/msg/Float64', qos={'reliability': 'maybe'})
        writer.add_topic('/c', 'std_msgs/msg/Float64',
                         qos={'reliability': 2, 'durability': 'transient_local', 'depth': 1})
        writer.write('/a', serialize_message(Float64(data=1.0)), 5)
    with pytest.raises(ValueError, match='closed'):
        writer.write('/a', b'', 6)
    info = yaml.safe_load((tmp_path / 'ok' / 'metadata.yaml').read_text())
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles'][0]
           for t in info['rosbag2_bagfile_information']['topics_with_message_count']}
    assert qos['/c']['reliability'] == 'best_effort' and qos['/c']['depth'] == 1

    not_mcap = tmp_path / 'junk.mcap'
    not_mcap.write_bytes(b'definitely not an mcap file')
    with pytest.raises(ValueError, match='junk.mcap'):
        list(read_raw(not_mcap))
    with pytest.raises(ValueError, match='does-not-exist'):
        BagReader(tmp_path / 'does-not-exist')
    (tmp_path / 'empty_dir').mkdir()
    with pytest.raises(ValueError, match='empty_dir'):
        BagReader(tmp_path / 'empty_dir')


def test_housekeep_applies_the_intervals_early(tmp_path: Path) -> None:
    """``housekeep(early_s)`` flushes and rewrites metadata.yaml when they fall due within
    ``early_s``, not before; bad values and a closed bag are one-line errors."""
    bag_dir = tmp_path / 'kept'
    writer = BagWriter(bag_dir, flush_interval_s=10.0, metadata_interval_s=20.0,
                       background_flush=False)
    writer.add_topic('/a', 'std_msgs/msg/Float64')
    writer.write('/a', serialize_message(Float64(data=1.0)), 5)
    size = writer.path.stat().st_size
    assert writer.housekeep() == (False, False)
    assert writer.housekeep(early_s=5.0) == (False, False)
    assert writer.path.stat().st_size == size                  # the chunk is still open
    assert writer.housekeep(early_s=10.5) == (True, False)
    assert writer.path.stat().st_size > size                   # the chunk is on disk
    assert writer.housekeep(early_s=10.5) == (False, False)    # nothing new to flush
    assert writer.housekeep(early_s=20.5) == (True, True)
    info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['message_count'] == 1
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match=f'{bag_dir}.*early_s'):
            writer.housekeep(early_s=bad)
    writer.close()
    with pytest.raises(ValueError, match='closed'):
        writer.housekeep()


def _random_document(rng: random.Random, depth: int = 0) -> Any:
    words = ['', 'a', '123', '1.5', 'true', 'no', '~', 'null', 'a: b', '- x', ' x', 'x ',
             '#c', "it's", '"q"', 'é ü', '/lat/photodiode', 'RIHS01_5a8a', 'keep_last', '0x1f',
             '2026-12-22', '@at', 'a,b', '[x]', '{y}', '*ref', '&anc', '!tag', '%p', '`b']
    kind = rng.random()
    if depth >= 3 or kind < 0.45:
        return rng.choice([None, True, False, 0, -7, 9223372036854775807, rng.choice(words)])
    if kind < 0.75:
        return {f'k{rng.randrange(6)}_{n}': _random_document(rng, depth + 1)
                for n in range(rng.randrange(0, 4))}
    items = [_random_document(rng, depth + 1) for _ in range(rng.randrange(0, 4))]
    return [item for item in items if not isinstance(item, list) or not item]


def test_fast_metadata_yaml_is_pyyaml_text(written_bag: tuple[Path, list[tuple]]) -> None:
    """The fast emitter writes PyYAML's text: on the bag's metadata and QoS profiles, and on
    random documents of nested mappings, sequences and awkward strings (those it declines
    go to PyYAML)."""
    bag_dir, _ = written_bag
    info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())
    profiles = info['rosbag2_bagfile_information']['topics_with_message_count'][0][
        'topic_metadata']['offered_qos_profiles']
    for document in (info, profiles, info['rosbag2_bagfile_information']):
        fast = block_yaml(document, cached_scalar(pyyaml_dump))
        assert fast is not None and fast == pyyaml_dump(document)
    assert (bag_dir / 'metadata.yaml').read_text() == pyyaml_dump(info)
    rng = random.Random(7)
    written = 0
    for _ in range(2000):
        document = _random_document(rng)
        fast = block_yaml(document, cached_scalar(pyyaml_dump))
        if fast is not None:
            written += 1
            assert fast == pyyaml_dump(document), document
        assert dump_yaml(document) == pyyaml_dump(document)
    assert written >= 500
    assert block_yaml({'k': 1.5}, cached_scalar(pyyaml_dump)) is None       # left to PyYAML
    assert block_yaml({'k': 'two\nlines'}, cached_scalar(pyyaml_dump)) is None


def test_truncated_copies(written_bag: tuple[Path, list[tuple]], tmp_path: Path) -> None:
    """Every prefix of a bag file reads as a prefix of its messages, flagged truncated."""
    bag_dir, expected = written_bag
    data = (bag_dir / 'roundtrip_0.mcap').read_bytes()
    cut_file = tmp_path / 'cut.mcap'
    previous = -1
    for cut in [0, 5, 8, 20, 200, 4000, 4100, 9000] + list(range(10_000, len(data) - 1, 7919)):
        cut_file.write_bytes(data[:cut])
        reader = BagReader(cut_file)
        raw = list(reader.read_raw())
        assert reader.truncated and reader.reason, cut
        assert [(r.topic, r.log_time_ns, r.data) for r in raw] == [
            (e[0], e[2], e[3]) for e in expected[: len(raw)]
        ]
        assert len(raw) >= previous
        previous = len(raw)
        info = bag_info(cut_file)
        assert info.truncated and info.message_count == len(raw)
    assert previous == len(expected)  # the summary section holds no messages


WRITER_SCRIPT = textwrap.dedent("""\
    import os, struct, sys, time
    from uwoc_ros.bag.writer import BagWriter

    bag_dir, count_file, rate, idle_after = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(
        sys.argv[4])
    fd = os.open(count_file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    writer = BagWriter(bag_dir)
    writer.add_topic('/float', 'std_msgs/msg/Float64')
    writer.add_topic('/text', 'std_msgs/msg/String')
    period = 1.0 / rate
    start = time.monotonic()
    i = 0
    while True:
        if i < idle_after:
            now_ns = time.time_ns()
            writer.write('/float', struct.pack('<4sd', b'\\x00\\x01\\x00\\x00', float(i)), now_ns)
            text = f'message {i}'.encode() + b'\\x00'
            cdr = b'\\x00\\x01\\x00\\x00' + struct.pack('<I', len(text)) + text
            writer.write('/text', cdr, now_ns)
            i += 1
            os.pwrite(fd, f'{i:12d}\\n'.encode(), 0)
        time.sleep(max(0.0, start + i * period - time.monotonic()))
    """)


def _run_and_kill(tmp_path: Path, rate: float, idle_after: int, kill_after_s: float) -> int:
    """Run the writer script, SIGKILL it ``kill_after_s`` after its first message; return n."""
    script = tmp_path / 'writer.py'
    script.write_text(WRITER_SCRIPT)
    count_file = tmp_path / 'count.txt'
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO_ROOT), env.get('PYTHONPATH', '')])
    proc = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path / 'killed'), str(count_file), str(rate),
         str(idle_after)], env=env,
    )
    try:
        deadline = time.monotonic() + 8.0
        while not (count_file.exists() and count_file.read_text().strip()):
            assert proc.poll() is None, 'writer exited early'
            assert time.monotonic() < deadline, 'writer did not start'
            time.sleep(0.02)
        time.sleep(kill_after_s)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    return int(count_file.read_text())


def test_sigkill_loses_at_most_one_second(tmp_path: Path) -> None:
    rate = 200.0
    written = _run_and_kill(tmp_path, rate, idle_after=10**9, kill_after_s=2.5)
    bag_dir = tmp_path / 'killed'
    reader = BagReader(bag_dir)
    floats = [m.msg.data for m in reader if m.topic == '/float']
    assert reader.truncated and 'killed_0.mcap' in reader.reason
    assert written >= 300  # ~2.5 s at 200 Hz
    assert floats == [float(i) for i in range(len(floats))]  # a gap-free prefix
    lost = written - len(floats)
    assert 0 <= lost <= rate * 1.0, f'lost {lost} of {written} messages'
    texts = [m.msg.data for m in read_bag(bag_dir, topics=['/text'])]
    assert texts == [f'message {i}' for i in range(len(texts))]
    assert abs(len(texts) - len(floats)) <= 1
    info = bag_info(bag_dir)
    assert info.truncated and info.topics['/float'].message_count == len(floats)
    meta = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and 0 < meta['message_count'] <= info.message_count


def test_sigkill_idle_writer_keeps_everything(tmp_path: Path) -> None:
    """Messages written before the writer went idle reach the file by the background flush."""
    written = _run_and_kill(tmp_path, rate=50.0, idle_after=7, kill_after_s=1.2)
    assert written == 7
    floats = [m.msg.data for m in read_bag(tmp_path / 'killed', topics=['/float'])]
    assert floats == [float(i) for i in range(7)]


def test_multiple_files_and_compression(tmp_path: Path) -> None:
    bag_dir = tmp_path / 'multi'
    bag_dir.mkdir()
    for k, compression in enumerate(['zstd', 'lz4']):
        part = tmp_path / f'part{k}'
        with BagWriter(part, compression=compression, chunk_size=512) as writer:
            writer.add_topic('/f', 'std_msgs/msg/Float64')
            for i in range(50):
                writer.write('/f', serialize_message(Float64(data=float(k * 50 + i))),
                             T0 + (k * 50 + i) * 1000)
        (part / f'{part.name}_0.mcap').rename(bag_dir / f'multi_{k}.mcap')
    values = [m.msg.data for m in read_bag(bag_dir)]
    assert values == [float(i) for i in range(100)]
    info = bag_info(bag_dir)
    assert not info.truncated and info.topics['/f'].message_count == 100
    assert [p.name for p in info.files] == ['multi_0.mcap', 'multi_1.mcap']
    assert bagschemas.normalize_type_name('std_msgs/Float64') == 'std_msgs/msg/Float64'
