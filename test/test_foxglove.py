"""Foxglove: the committed layout (foxglove/uwoc.json) names only real topics and fields, and
the live bridge (``uwoc_foxglove``) serves a running pair to a WebSocket client on localhost.

The layout check derives everything from the contract (:mod:`uwoc_ros.contract.topics`: topic
names, types, the named-scalar layouts of ``JointState`` topics) and from the message types'
own fields (``get_fields_and_field_types``), never from a list kept here: when a topic or a type
changes, this test names the layout's path that no longer exists.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
import re
import signal
import struct
import subprocess
import sys
import threading
import time

from graph_helpers import run_pair  # test/graph_helpers.py
import pytest

from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract.topics import ESTIMATE, PHOTODIODE, SETPOINT, TOPICS, TRUTH
from uwoc_ros.graph import foxglove_bridge as fb

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / 'foxglove' / 'uwoc.json'
SCRIPT_PREFIX = '/studio_script/'
#: ROS primitive types a Plot panel can draw.
NUMERIC = {'double', 'float', 'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32', 'int64',
           'uint64', 'octet', 'boolean'}
_SEGMENT = re.compile(r'^(\w+)(?:\[(\d+)\])?$')
#: Leads of the pair's step 0 over its start in the bridge test, tried in turn while the graph
#: was ready only after the chosen start (discovery of the bridge may take 2–3 s on a machine
#: with stale Fast DDS shared-memory files; readiness up to start_timeout_s on a busy one).
START_LEADS_S = (8.0, 16.0, 30.0)


def load_layout() -> dict:
    """The committed layout."""
    return json.loads(LAYOUT.read_text(encoding='utf-8'))


def topic_types(namespace: str) -> dict[str, object]:
    """Absolute topic name → contract Topic of a pair under ``namespace``."""
    return {fb.topic_path(namespace, topic.name): topic for topic in TOPICS}


def element_type(field_type: str) -> str | None:
    """The element type of a sequence or array field type, None for a scalar."""
    match = re.match(r'^sequence<(.+?)(?:, ?\d+)?>$', field_type)
    if match:
        return match.group(1)
    match = re.match(r'^(.+?)\[\d*\]$', field_type)
    return match.group(1) if match else None


def walk_fields(type_name: str, segments: list[str]) -> tuple[str | None, str]:
    """Follow ``a.b[i].c`` through the message types; (final ROS type, problem or '')."""
    current = type_name
    for segment in segments:
        match = _SEGMENT.match(segment)
        if match is None:
            return None, f'{segment!r} is not a field name'
        if current in NUMERIC or current.startswith('string'):
            return None, f'{segment!r} below the primitive {current}'
        fields = msgs.message_class(current).get_fields_and_field_types()
        name, index = match.groups()
        if name not in fields:
            return None, f'{current} has no field {name!r} ({", ".join(fields)})'
        current = fields[name]
        if index is not None:
            inner = element_type(current)
            if inner is None:
                return None, f'{name} of {type_name} is not a sequence, cannot take [{index}]'
            current = inner
    return current, ''


def script_info(source: str) -> dict:
    """A user script's inputs, output topic and output fields."""
    inputs = re.search(r'export const inputs = \[(.*?)\];', source, re.S)
    output = re.search(r'export const output = "(.*?)";', source)
    fields = re.search(r'type Output = \{(.*?)\};', source, re.S)
    return {'inputs': re.findall(r'"([^"]+)"', inputs.group(1)) if inputs else [],
            'output': output.group(1) if output else None,
            'fields': re.findall(r'(\w+): number', fields.group(1)) if fields else []}


def check_script(source: str, namespace: str) -> list[str]:
    """Problems of the availability script: its topics, the fields it reads, its constants."""
    topics = topic_types(namespace)
    info = script_info(source)
    problems = [f'script input {name}: not a topic of the pair'
                for name in info['inputs'] if name not in topics]
    if not info['inputs'] or not (info['output'] or '').startswith(SCRIPT_PREFIX):
        problems.append(f'script: inputs {info["inputs"]}, output {info["output"]!r}')
    types = [topics[name].type_name for name in info['inputs'] if name in topics]
    for name in re.findall(r'event\.topic === "([^"]+)"', source):
        if name not in info['inputs']:
            problems.append(f'script compares with topic {name}, not an input')
    for field in set(re.findall(r'event\.message\.(\w+)', source)):
        if not any(walk_fields(t, [field])[0] for t in types):
            problems.append(f'script reads event.message.{field}: no input type has it')
    # The diagnostics walk (transmitter/link) and the photodiode index, from the contract.
    link = fb.topic_path(namespace, 'transmitter/link')
    if link in info['inputs']:
        for variable, chain in (('status', ['status[0]']), ('pair', ['status[0]', 'values[0]'])):
            for field in set(re.findall(rf'\b{variable}\.(\w+)', source)):
                if walk_fields(topics[link].type_name, [*chain, field])[0] is None:
                    problems.append(f'script reads {variable}.{field}: not a field')
        vmin = re.search(r'const VMIN_KEY = "(.*?)";', source)
        if vmin is None or vmin.group(1) != msgs.VMIN_KEY:
            problems.append(f'script VMIN_KEY {vmin and vmin.group(1)!r} != {msgs.VMIN_KEY!r}')
    index = re.search(r'const VD_INDEX = (\d+);', source)
    if index is None or int(index.group(1)) != PHOTODIODE.fields.index('vd'):
        problems.append(f'script VD_INDEX {index and index.group(1)} is not the index of vd '
                        f'in {PHOTODIODE.name} {PHOTODIODE.fields}')
    return problems


def check_series(series: dict, namespace: str, scripts: dict[str, list[str]]) -> list[str]:
    """Problems of one Plot series: topic, fields, plottable, named-scalar index and label."""
    value, label = series.get('value', ''), series.get('label', '')
    for output, fields in scripts.items():
        if value.startswith(output + '.'):
            field = value[len(output) + 1:]
            return [] if field in fields and label.split()[0] == field else [
                f'{value}: the script outputs {fields}, label {label!r} must start with it']
    topics = topic_types(namespace)
    names = sorted((name for name in topics if value.startswith(name + '.')), key=len)
    if not names:
        return [f'{value}: no topic of the pair (namespace {namespace})']
    topic = topics[names[-1]]
    segments = value[len(names[-1]) + 1:].split('.')
    final, problem = walk_fields(topic.type_name, segments)
    if problem:
        return [f'{value}: {problem}']
    if final not in NUMERIC:
        return [f'{value}: {final} is not a number a Plot can draw']
    match = _SEGMENT.match(segments[0])
    if topic.fields and match.group(1) == 'position':
        index = int(match.group(2))
        if index >= len(topic.fields):
            return [f'{value}: {topic.name} has {len(topic.fields)} named values {topic.fields}']
        if label.split()[0] != topic.fields[index]:
            return [f'{value}: label {label!r} must start with {topic.fields[index]!r}, the '
                    f'contract name of position[{index}] of {topic.name}']
    return []


def check_layout(layout: dict, namespace: str = fb.LAYOUT_NAMESPACE) -> list[str]:
    """Every problem of a layout: panels, the split tree, series and scripts."""
    problems = []
    scripts = {}
    for node in layout.get('userNodes', {}).values():
        problems += check_script(node['sourceCode'], namespace)
        info = script_info(node['sourceCode'])
        scripts[info['output']] = info['fields']
    for panel_id, config in layout['configById'].items():
        for series in config.get('paths', []):
            problems += [f'{panel_id}: {p}' for p in check_series(series, namespace, scripts)]
    leaves = []

    def collect(tree) -> None:
        if isinstance(tree, str):
            leaves.append(tree)
        else:
            collect(tree['first'])
            collect(tree['second'])

    collect(layout['layout'])
    if sorted(leaves) != sorted(layout['configById']):
        problems.append(f'layout tree {sorted(leaves)} != panels {sorted(layout["configById"])}')
    return problems


def plotted(layout: dict) -> set[str]:
    """Every series value of the layout."""
    return {s['value'] for c in layout['configById'].values() for s in c.get('paths', [])}


def test_layout_names_only_real_topics_and_fields():
    layout = load_layout()
    assert check_layout(layout) == []
    # It plots what it is for: pointing error, Vd, the command, availability.
    ns = fb.LAYOUT_NAMESPACE
    values = plotted(layout)
    angle = TRUTH.fields.index('gimbal_angle')                   # x2 φ
    assert f'{ns}/truth.position[{angle}]' in values
    assert f'{ns}/estimate.position[{ESTIMATE.fields.index("gimbal_angle")}]' in values
    assert f'{ns}/photodiode.position[{PHOTODIODE.fields.index("vd")}]' in values
    assert any(v.startswith(f'{ns}/command.') for v in values)
    assert any(v.endswith('.available') for v in values)


def message_value(msg, segments: list[str]):
    """The value at ``a.b[i]`` of a decoded message."""
    for segment in segments:
        name, index = _SEGMENT.match(segment).groups()
        msg = getattr(msg, name)
        if index is not None:
            msg = msg[int(index)]
    return msg


def test_layout_paths_read_numbers_from_a_recorded_bag(tmp_path):
    """Every plotted path of the layout reads a number from each message of its topic in a bag
    recorded as the graph records it (graph/sim_bag.py), and the script's inputs are there
    with what it reads (vd, vmin_v)."""
    from uwoc_ros.bag.reader import read_bag
    from uwoc_ros.core.sim import simulate
    from uwoc_ros.graph.sim_bag import write_simulation_bag
    from uwoc_ros.params import load_scenario

    scenario = load_scenario().with_overrides(steps=20)
    bag = write_simulation_bag(tmp_path / 'bag', simulate(scenario, 'lqr', seeds=[1]), scenario,
                               namespace=fb.LAYOUT_NAMESPACE)
    by_topic: dict[str, list] = {}
    for topic, _, _, msg in read_bag(bag):
        by_topic.setdefault(topic, []).append(msg)
    layout = load_layout()
    checked = 0
    for value in sorted(plotted(layout)):
        if value.startswith(SCRIPT_PREFIX):
            continue
        topic = max((t for t in by_topic if value.startswith(t + '.')), key=len, default=None)
        assert topic is not None, f'{value}: no such topic in the bag ({sorted(by_topic)})'
        segments = value[len(topic) + 1:].split('.')
        numbers = [message_value(msg, segments) for msg in by_topic[topic]]
        assert numbers and all(isinstance(n, (int, float)) for n in numbers), (value, numbers)
        checked += 1
    assert checked >= 8
    info = script_info(next(iter(layout['userNodes'].values()))['sourceCode'])
    assert set(info['inputs']) <= set(by_topic)
    link = msgs.unpack_link(by_topic[fb.topic_path(fb.LAYOUT_NAMESPACE, 'transmitter/link')][0])
    assert float(link[msgs.VMIN_KEY]) > 0


@pytest.mark.parametrize('change, expected', [
    (lambda s: s.replace('/truth.position[1]', '/truth.position[7]'), 'named values'),
    (lambda s: s.replace('/truth.position[1]', '/trut.position[1]'), 'no topic'),
    (lambda s: s.replace('angular.z', 'angular.w'), 'no field'),
    (lambda s: s.replace('"gimbal_angle φ', '"gimbal_rate φ'), "must start with 'gimbal_angle'"),
    (lambda s: s.replace('/estimate.position[1]', '/estimate.position'), 'not a number'),
    (lambda s: s.replace('const VD_INDEX = 0;', 'const VD_INDEX = 1;'), 'VD_INDEX'),
    (lambda s: s.replace(r'\"vmin_v\"', r'\"vmin\"'), 'VMIN_KEY'),      # in the script
    (lambda s: s.replace(r'/pair1/transmitter/link\"]', r'/pair1/transmitter/lnk\"]'), 'input'),
    (lambda s: s.replace('pair.key', 'pair.kee'), 'pair.kee'),
    (lambda s: s.replace('.fraction"', '.fractions"'), 'script outputs'),
])
def test_layout_check_catches_wrong_names(change, expected):
    """The checker is not a tautology: each wrong name in the layout is reported."""
    text = LAYOUT.read_text(encoding='utf-8')
    assert change(text) != text
    broken = json.loads(change(text))
    problems = check_layout(broken)
    assert any(expected in p for p in problems), problems


@pytest.mark.parametrize('namespace', ['/pair7', '/', '/fleet/pair2'])
def test_layout_for_another_namespace(namespace):
    moved = fb.layout_for_namespace(load_layout(), namespace)
    assert check_layout(moved, namespace) == []
    prefix = namespace.rstrip('/') + '/'
    assert all(v.startswith((prefix, SCRIPT_PREFIX)) for v in plotted(moved))
    source = next(iter(moved['userNodes'].values()))['sourceCode']
    assert '/pair1/' not in source or namespace == '/pair1'
    assert script_info(source)['inputs'] == [fb.topic_path(namespace, 'photodiode'),
                                             fb.topic_path(namespace, 'transmitter/link')]


def test_print_layout_cli(capsys):
    fb.main(['--print-layout', '--ns', '/pair3'])
    layout = json.loads(capsys.readouterr().out)
    assert check_layout(layout, '/pair3') == []


@pytest.mark.parametrize('argv, expected', [
    (['--ns', '/pair 1'], "--ns '/pair 1': not a ROS namespace"),
    (['--ns', '/1pair'], 'not a ROS namespace'),
    (['--topics', 'photodiode', 'nope'], '--topics nope: not in the contract'),
    (['--port', '70000'], '--port 70000: not a TCP port'),
])
def test_bad_arguments_one_line_exit_2(argv, expected, capsys):
    with pytest.raises(SystemExit) as stopped:
        fb.main(argv)
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    assert expected in err and err.count('\n') == 1 and 'Traceback' not in err


def test_topic_paths_and_qos():
    assert fb.topic_path('/pair1', 'photodiode') == '/pair1/photodiode'
    assert fb.topic_path('/pair1', '/clock') == '/pair1/clock'      # remapped per pair
    assert fb.topic_path('/pair1', '/diagnostics') == '/diagnostics'
    assert fb.topic_path('/', 'photodiode') == '/photodiode'
    assert fb.viewer_qos(SETPOINT) == SETPOINT.qos                  # latched: as published
    assert fb.viewer_qos(PHOTODIODE).reliability == 'best_effort'   # never back-pressures


# ---- the live bridge ---------------------------------------------------------------------

class WsClient:
    """A foxglove.sdk.v1 WebSocket client (``websockets``' sync API) in a thread: it
    subscribes to ``topics`` once they are advertised and keeps every message's payload."""

    def __init__(self, port: int, topics: list[str]) -> None:
        from websockets.sync.client import connect

        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(
            f'ws://{fb.HOST}:{port}', subprotocols=[fb.SUBPROTOCOL], open_timeout=10))
        self.topics = topics
        self.channels: dict[int, dict] = {}
        self.server_info: dict = {}
        self.received: dict[str, list[bytes]] = {topic: [] for topic in topics}
        self._by_subscription: dict[int, str] = {}
        self.error: Exception | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            for frame in self.ws:
                self._handle(frame)
        except ConnectionClosed:
            pass
        except Exception as error:  # noqa: BLE001 - kept for the test's failure message
            self.error = error

    def _handle(self, frame) -> None:
        if isinstance(frame, str):
            message = json.loads(frame)
            if message['op'] == 'serverInfo':
                self.server_info = message
            elif message['op'] == 'advertise':
                subscriptions = []
                for channel in message['channels']:
                    self.channels[channel['id']] = channel
                    if channel['topic'] in self.topics:
                        sub_id = len(self._by_subscription) + 1
                        self._by_subscription[sub_id] = channel['topic']
                        subscriptions.append({'id': sub_id, 'channelId': channel['id']})
                if subscriptions:
                    self.ws.send(json.dumps({'op': 'subscribe',
                                             'subscriptions': subscriptions}))
            return
        # Binary "message data": opcode 1, subscription id (u32), log time (u64), payload.
        if frame[0] == 1:
            sub_id, _ = struct.unpack_from('<IQ', frame, 1)
            self.received[self._by_subscription[sub_id]].append(bytes(frame[13:]))

    def wait(self, condition, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition() and time.monotonic() < deadline:
            time.sleep(0.05)
        return condition()

    def close(self) -> None:
        self._stack.close()
        self._thread.join(5)


@pytest.fixture
def bridge_env(ros_domain_id):  # noqa: ARG001 - conftest: a private ROS_DOMAIN_ID, localhost
    """The environment of the bridge and the pair (namespaces carry the process id too)."""
    return dict(os.environ, UWOC_SKIP_SETUP='1')


def start_bridge(env, namespace: str) -> tuple[subprocess.Popen, int, list[str]]:
    """``uwoc_foxglove --port 0`` as a process; (process, its port, its stdout lines)."""
    proc = subprocess.Popen([sys.executable, '-m', 'uwoc_ros.graph.foxglove_bridge', '--ns',
                             namespace, '--port', '0'], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True).start()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        ready = [line for line in lines if line.startswith(fb.READY_PREFIX)]
        if ready:
            return proc, int(re.search(r':(\d+) ', ready[0]).group(1)), lines
        time.sleep(0.05)
    proc.kill()
    raise AssertionError(f'bridge not ready: {"".join(lines)}')


@pytest.mark.graph
@pytest.mark.slow
def test_bridge_serves_a_running_pair(tmp_path, bridge_env):
    """A client with subprotocol foxglove.sdk.v1 gets the pair's channels (cdr + ros2msg
    schema) and the messages of a short lockstep run, bytes that rclpy deserialises and the
    contract unpacks; a later client still gets the latched set-point schedule; a
    foxglove.websocket.v1-only client is refused with HTTP 400."""
    from rclpy.serialization import deserialize_message
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    from uwoc_ros.params import load_scenario

    ns = f'/fox{os.getpid()}'
    steps = 30
    photodiode, setpoint = fb.topic_path(ns, 'photodiode'), fb.topic_path(ns, 'setpoint')
    proc, port, lines = start_bridge(bridge_env, ns)
    client = late = None
    try:
        client = WsClient(port, [photodiode, fb.topic_path(ns, 'command')])
        assert client.wait(lambda: len(client.channels) == len(TOPICS), 10), client.channels
        advertised = {c['topic']: c for c in client.channels.values()}
        assert advertised[photodiode]['encoding'] == 'cdr'
        assert advertised[photodiode]['schemaEncoding'] == 'ros2msg'
        assert advertised[photodiode]['schemaName'] == PHOTODIODE.type_name
        scenario = tmp_path / 'steps.yaml'
        scenario.write_text(f'/**:\n  ros__parameters:\n    steps: {steps}\n')
        command = fb.topic_path(ns, 'command')
        # The pair does not wait for a viewer: its step 0 comes a lead after its start, so
        # that the bridge is matched first. A run whose graph was ready only after that
        # moment (a busy machine) proves nothing: run again with twice the lead.
        for lead_s in START_LEADS_S:
            for received in client.received.values():
                received.clear()
            start_at = time.time() + lead_s
            _, _, graph = run_pair(tmp_path / f'lead{lead_s:g}', bridge_env, ns,
                                   params=[scenario], mode='lockstep',
                                   extra=['-p', f'start_not_before_unix_s:={start_at:.3f}'])
            late_start = 'after start_not_before_unix_s: starting now' in graph.log('channel')
            # Best effort: a viewer may miss samples, but on localhost it gets most of them.
            got = client.wait(lambda: len(client.received[photodiode]) >= steps // 2
                              and len(client.received[command]) >= steps // 2, 10)
            if got or not late_start:
                break
        assert got, ({topic: len(data) for topic, data in client.received.items()},
                     client.error, late_start, ''.join(lines))
        message_type = msgs.message_class(PHOTODIODE.type_name)
        dt = load_scenario().sample_period_s            # the pair runs the paper scenario's Δ
        samples = [msgs.unpack_photodiode(deserialize_message(data, message_type), dt)
                   for data in client.received[photodiode]]
        stamps = [sample.stamp_ns for sample in samples]
        assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
        print('bridge test: photodiode', len(stamps), 'of', steps + 1, 'samples;',
              {t: len(d) for t, d in client.received.items()})

        late = WsClient(port, [setpoint])
        assert late.wait(lambda: late.received[setpoint], 10), 'no latched set-point'
        entries = [msgs.unpack_setpoint(deserialize_message(
            data, msgs.message_class(SETPOINT.type_name)), dt)
            for data in late.received[setpoint]]
        assert entries and {e.index for e in entries} == set(range(entries[-1].count)), entries

        for offered in (['foxglove.websocket.v1'], None):    # the older protocol, or none
            with pytest.raises(InvalidStatus) as refused:
                connect(f'ws://{fb.HOST}:{port}', subprotocols=offered, open_timeout=10)
            assert refused.value.response.status_code == 400
    finally:
        for each in (client, late):
            if each is not None:
                each.close()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(15)
    assert code == 0, ''.join(lines)
    forwarded = json.loads(next(line for line in lines if 'forwarded' in line).split(
        'forwarded ', 1)[1])
    assert forwarded[photodiode] >= len(client.received[photodiode])


@pytest.mark.graph
def test_port_in_use_one_line_exit_1(bridge_env):
    """A port already taken: one line naming the address, exit 1, no traceback."""
    import socket

    with socket.socket() as taken:
        taken.bind((fb.HOST, 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = subprocess.run([sys.executable, '-m', 'uwoc_ros.graph.foxglove_bridge',
                               '--port', str(port)], env=bridge_env, capture_output=True,
                              text=True, timeout=60)
    assert done.returncode == 1, done
    assert f'cannot serve on {fb.HOST}:{port}' in done.stderr, done.stderr
    assert done.stderr.count('\n') == 1 and 'Traceback' not in done.stderr


def test_installed_script_prints_the_installed_layout(tmp_path):
    """The console script outside the source tree, without an ament index in the environment,
    prints the layout installed under share/uwoc_ros/foxglove."""
    script = Path(sys.executable).parent / 'uwoc_foxglove'
    env = {k: v for k, v in os.environ.items() if k != 'AMENT_PREFIX_PATH'}
    done = subprocess.run([str(script), '--print-layout', '--ns', '/pair4'], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert check_layout(json.loads(done.stdout), '/pair4') == []


def test_foxglove_sdk_pin_and_missing_package(monkeypatch, capsys):
    """The version named in the messages is the one pinned and installed; without the package
    the bridge says how to get it (one line, exit 2)."""
    import importlib.metadata

    pin = re.search(r'^foxglove-sdk==(\S+)', (ROOT / 'requirements.txt').read_text(), re.M)
    assert pin and pin.group(1) == fb.FOXGLOVE_SDK_VERSION
    assert importlib.metadata.version('foxglove-sdk') == fb.FOXGLOVE_SDK_VERSION
    monkeypatch.setattr(fb, 'foxglove', None)
    with pytest.raises(SystemExit) as stopped:
        fb.main(['--ns', '/pair1'])
    err = capsys.readouterr().err
    assert stopped.value.code == 2 and err.count('\n') == 1
    assert f'pip install foxglove-sdk=={fb.FOXGLOVE_SDK_VERSION}' in err
