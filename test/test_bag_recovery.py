"""A bag of a SIGKILLed writer: recovered into a complete bag that outside tools read, and
continued as the next split file when the writer is started again (issue 12 item 6)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
import random
import shutil
import struct
import subprocess

from bag_kill import KILL_TOPICS, kill_writer, lost_seconds, recorder_writer_settings
from mcap.reader import make_reader
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
import yaml

from uwoc_ros.bag import cli as bag_cli
from uwoc_ros.bag.reader import BagReader
from uwoc_ros.bag.writer import BagWriter

#: The target of issue 12 item 6: at most this much of the stream lost by a SIGKILL.
MAX_LOST_S = 0.5
KILL_INSTANTS = 24


def _rosbags_numbers(bag_dir: Path) -> tuple[list[float], list[int]]:
    """Every message of the bag read by rosbags (values in file order, log times)."""
    values, log_times = [], []
    with RosbagsReader(bag_dir) as reader:
        for _, timestamp, raw in reader.messages():
            values.append(struct.unpack_from('<d', raw, 4)[0])
            log_times.append(timestamp)
    return values, log_times


def _digest(bag_dir: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(bag_dir.iterdir())
            if p.is_file()}


def _check_spec_valid(path: Path) -> None:
    """The mcap library reads the file's summary (statistics, chunk indexes) and messages."""
    with open(path, 'rb') as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, path
        count = sum(1 for _ in reader.iter_messages())
    assert count == summary.statistics.message_count


def test_recorder_flush_interval_meets_the_target():
    """The recorder flushes often enough for the target (one period of background flush on
    top of the interval)."""
    settings = recorder_writer_settings()
    assert settings['flush_interval_s'] * 1.25 < MAX_LOST_S


def test_killed_writer_recovered_at_random_instants(tmp_path):
    """SIGKILL at 24 random instants (from the writer's creation to 1.2 s of writing): the
    killed bag is unreadable by rosbags, ``uwoc_bag recover`` makes every one complete, rosbags
    reads it without error, and at most MAX_LOST_S of the stream is lost."""
    rng = random.Random(20261221)
    worst, unreadable_before = 0.0, 0
    for index in range(KILL_INSTANTS):
        bag = tmp_path / f'bag{index}'
        killed = kill_writer(bag, rng.uniform(0.0, 1.2))
        if not (bag.is_dir() and any(bag.glob('*.mcap'))):
            assert killed.written == [], index      # killed before its file existed
            continue
        try:
            _rosbags_numbers(bag)
        except Exception:   # noqa: BLE001 - rosbags raises its own errors: that is the defect
            unreadable_before += 1
        assert bag_cli.main(['recover', str(bag)]) == 0
        values, log_times = _rosbags_numbers(bag)
        numbers = sorted(int(v) for v in values)
        assert numbers == list(range(len(numbers))), index      # a gap-free prefix
        assert len(numbers) <= len(killed.written)
        lost = lost_seconds(killed.written, log_times)
        worst = max(worst, lost)
        assert lost <= MAX_LOST_S, (index, lost, len(killed.written), len(numbers))
        for path in bag.glob('*.mcap'):
            _check_spec_valid(path)
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        assert meta['message_count'] == len(values)
        assert bag_cli.main(['recover', str(bag)]) == 0        # again: nothing left to do
    assert unreadable_before >= KILL_INSTANTS // 2, 'the killed bags were readable anyway?'
    print(f'worst loss {worst:.3f} s over {KILL_INSTANTS} kills; {unreadable_before} killed '
          'bags unreadable by rosbags before the recovery')


def test_recover_to_another_directory_leaves_the_input(tmp_path, capsys):
    killed = kill_writer(tmp_path / 'bag', 0.8)
    assert killed.written
    before = _digest(tmp_path / 'bag')
    BagReader(tmp_path / 'bag')     # reading on the fly changes nothing either
    list(BagReader(tmp_path / 'bag').read_raw())
    assert bag_cli.main(['recover', str(tmp_path / 'bag'), '--out', str(tmp_path / 'out')]) == 0
    assert 'rewritten with' in capsys.readouterr().out
    assert _digest(tmp_path / 'bag') == before
    assert bag_cli.main(['info', str(tmp_path / 'bag')]) == 0
    assert 'Truncated:         True' in capsys.readouterr().out
    assert bag_cli.main(['info', str(tmp_path / 'out')]) == 0
    assert 'Truncated:         False' in capsys.readouterr().out
    values, _ = _rosbags_numbers(tmp_path / 'out')
    assert values and sorted(values) == [float(i) for i in range(len(values))]
    assert bag_cli.main(['recover', str(tmp_path / 'bag'), '--out', str(tmp_path / 'out')]) == 2
    assert 'already holds a bag' in capsys.readouterr().err


def test_recover_errors_are_one_line(tmp_path, capsys):
    assert bag_cli.main(['recover', str(tmp_path / 'nowhere')]) == 2
    assert 'nowhere' in capsys.readouterr().err
    (tmp_path / 'empty').mkdir()
    assert bag_cli.main(['recover', str(tmp_path / 'empty')]) == 2
    assert 'holds no .mcap file' in capsys.readouterr().err
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'junk_0.mcap').write_bytes(b'not an mcap file at all')
    assert bag_cli.main(['recover', str(tmp_path / 'junk')]) == 2
    err = capsys.readouterr().err
    assert 'junk_0.mcap is not an MCAP file' in err and err.count('\n') == 1


def test_restart_continues_as_the_next_split_file(tmp_path):
    """A writer started again on the same directory (twice after a SIGKILL, then closed) goes
    on in ``<bag>_1.mcap``, ``<bag>_2.mcap``: rosbags reads one bag of three files whose
    numbering and MCAP sequence numbers go on across the files."""
    bag = tmp_path / 'bag'
    first = kill_writer(bag, 0.8)
    second = kill_writer(bag, 0.8, first=first.written[-1][0] + 1, append=True)
    start = second.written[-1][0] + 1
    with BagWriter(bag, append=True, **recorder_writer_settings()) as writer:
        for topic in KILL_TOPICS:
            writer.add_topic(topic, 'std_msgs/msg/Float64')
        for number in range(start, start + 10):
            writer.write(KILL_TOPICS[number % 2], struct.pack('<4sd', b'\x00\x01\x00\x00',
                                                              float(number)), 2**62 + number)
    assert sorted(p.name for p in bag.glob('*.mcap')) == ['bag_0.mcap', 'bag_1.mcap',
                                                         'bag_2.mcap']
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['relative_file_paths'] == ['bag_0.mcap', 'bag_1.mcap', 'bag_2.mcap']
    values, _ = _rosbags_numbers(bag)
    assert meta['message_count'] == len(values)
    assert [int(v) for v in values] == sorted(int(v) for v in values)   # in file order
    assert int(values[-1]) == start + 9
    sequences: dict[str, list[int]] = {}
    for name in meta['relative_file_paths']:
        _check_spec_valid(bag / name)
        with open(bag / name, 'rb') as handle:
            for _, channel, message in make_reader(handle).iter_messages(log_time_order=False):
                sequences.setdefault(channel.topic, []).append(message.sequence)
    for topic, numbers in sequences.items():
        assert numbers == list(range(1, len(numbers) + 1)), topic


def test_append_refuses_a_directory_that_is_not_a_bag(tmp_path):
    (tmp_path / 'other').mkdir()
    (tmp_path / 'other' / 'notes.txt').write_text('mine')
    with pytest.raises(ValueError, match='not empty'):
        BagWriter(tmp_path / 'other')
    with pytest.raises(ValueError, match="not a bag's: notes.txt"):
        BagWriter(tmp_path / 'other', append=True)
    shutil.rmtree(tmp_path / 'other')
    with BagWriter(tmp_path / 'other', append=True) as writer:      # a new bag
        assert writer.file_name == 'other_0.mcap'


def test_recover_script_runs(tmp_path):
    """``scripts/recover_bag.sh`` (the user's entry point) recovers a killed bag."""
    killed = kill_writer(tmp_path / 'bag', 0.6)
    assert killed.written
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, UWOC_SKIP_SETUP='1')
    proc = subprocess.run(['bash', str(root / 'scripts' / 'recover_bag.sh'),
                           str(tmp_path / 'bag')],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'metadata.yaml written' in proc.stdout
    values, _ = _rosbags_numbers(tmp_path / 'bag')
    assert values
    usage = subprocess.run(['bash', str(root / 'scripts' / 'recover_bag.sh'), '--help'],
                           capture_output=True, text=True, env=env, timeout=120)
    assert usage.returncode == 0 and '--out' in usage.stdout
