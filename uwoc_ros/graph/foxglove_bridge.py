"""``uwoc_foxglove``: a pair's topics live in Foxglove, on a WebSocket server on localhost.

A thin rclpy process on the ``foxglove-sdk`` package (PyPI wheels, no ROS build needed):
every topic of the contract (:data:`uwoc_ros.contract.topics.TOPICS`) under the pair's
namespace is subscribed raw (``raw=True``: the CDR bytes as published) and forwarded unchanged
on a Foxglove channel with message encoding ``cdr`` and the type's ``ros2msg`` schema (the
text rosbag2 writes into MCAP, :func:`uwoc_ros.bag.schemas.message_definition`), so Foxglove
decodes the messages exactly as it decodes a recorded bag.

* **Localhost only**: the server binds 127.0.0.1; there is no option to bind anything else.
* **Off by default**: nothing starts it but ``uwoc_foxglove`` / ``scripts/foxglove.sh``.
* **Subprotocol**: foxglove-sdk's server speaks the WebSocket subprotocol ``foxglove.sdk.v1``
  only; a client that offers just ``foxglove.websocket.v1`` (older Foxglove Studio or
  Lichtblick releases, tools with that name built in) or nothing is refused with HTTP 400.
* **QoS**: streams are subscribed best effort (a slow viewer never back-pressures the
  lockstep graph; it may miss samples, the bag does not); latched topics (set-point schedule,
  link parameters) reliable and transient local, and their messages are sent again to each
  client that subscribes later.

Usage::

    uwoc_foxglove [--ns /pair1] [--port 8765] [--topics photodiode command ...]
    uwoc_foxglove --print-layout --ns /pair2 > pair2.json    # foxglove/uwoc.json for /pair2

On a full ROS install prefer ``foxglove_bridge`` (C++, ``ros-jazzy-foxglove-bridge``): it
bridges every topic of the domain, services and parameters too; its 3.x releases speak the
same subprotocol (docs/graph.md, Foxglove).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
from pathlib import Path
import re
import signal
import sys
import threading
from typing import Any

try:
    import foxglove
except ImportError:      # a full ROS install without the pip package: main() says so
    foxglove = None
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from uwoc_ros.bag.schemas import message_definition
from uwoc_ros.contract.messages import message_class
from uwoc_ros.contract.topics import TOPICS, TOPICS_BY_NAME, Qos, Topic
from uwoc_ros.nodes.qos import qos_profile

#: The only address the server binds.
HOST = '127.0.0.1'
DEFAULT_PORT = 8765
#: The foxglove-sdk release pinned in requirements.txt (measured with it).
FOXGLOVE_SDK_VERSION = '0.30.3'
#: The one WebSocket subprotocol foxglove-sdk's server accepts.
SUBPROTOCOL = 'foxglove.sdk.v1'
#: Streams: best effort, the last samples only (a viewer may lose samples, never slow the loop).
VIEWER_STREAM = Qos('best_effort', 'volatile', 'keep_last', 100)
#: Latched messages kept per topic to send again to a client subscribing later.
LATCHED_KEEP = 1000
#: The committed layout (plots of a recorded or live pair) and the namespace it is written for.
SOURCE_LAYOUT = Path(__file__).resolve().parents[2] / 'foxglove' / 'uwoc.json'
LAYOUT_NAMESPACE = '/pair1'
READY_PREFIX = 'uwoc_foxglove: serving '


def topic_path(namespace: str, name: str) -> str:
    """The absolute name of contract topic ``name`` in the pair under ``namespace``.

    Relative names go under the namespace; ``/clock`` too, since the launcher remaps it per
    pair (``/clock:=<ns>/clock``); any other absolute name stays as it is.
    """
    prefix = '/' + namespace.strip('/') if namespace.strip('/') else ''
    if name == '/clock':
        return f'{prefix}/clock'
    if name.startswith('/'):
        return name
    return f'{prefix}/{name}'


def check_namespace(namespace: str) -> str:
    """``namespace`` as ``/a/b`` (``/`` for the root).

    Raises
    ------
    ValueError
        If it holds characters a ROS name may not (names the namespace).
    """
    parts = [part for part in namespace.strip('/').split('/') if part]
    for part in parts:
        if not (part[0].isalpha() or part[0] == '_') or not all(
                c.isalnum() or c == '_' for c in part):
            raise ValueError(f'--ns {namespace!r}: not a ROS namespace (letters, digits, _)')
    return '/' + '/'.join(parts)


def selected_topics(names: Sequence[str] | None) -> tuple[Topic, ...]:
    """The contract topics to bridge: all, or those named (relative names, e.g. ``command``).

    Raises
    ------
    ValueError
        For a name the contract does not have (names it and the known ones).
    """
    if not names:
        return TOPICS
    unknown = [name for name in names if name not in TOPICS_BY_NAME]
    if unknown:
        raise ValueError(f'--topics {", ".join(unknown)}: not in the contract '
                         f'({", ".join(TOPICS_BY_NAME)})')
    return tuple(TOPICS_BY_NAME[name] for name in dict.fromkeys(names))


def viewer_qos(topic: Topic) -> Qos:
    """The bridge's subscription QoS: the contract's for a latched topic, else best effort."""
    return topic.qos if topic.latched else VIEWER_STREAM


def ros2msg_schema(type_name: str) -> foxglove.Schema:
    """The Foxglove schema of a ROS 2 type: name ``pkg/msg/Type``, encoding ``ros2msg``."""
    return foxglove.Schema(name=type_name, encoding='ros2msg',
                           data=message_definition(type_name).encode())


class Bridge:
    """Raw subscriptions of a pair's topics, each forwarded to its Foxglove channel; the
    server's listener (``foxglove.websocket.ServerListener``: ``on_subscribe``).

    Parameters
    ----------
    node : rclpy.node.Node
    context : foxglove.Context
        The channels' context (the server's).
    namespace : str
    topics : sequence of Topic
    """

    def __init__(self, node, context: foxglove.Context, namespace: str,
                 topics: Sequence[Topic]) -> None:
        self.channels: dict[str, foxglove.Channel] = {}
        self.forwarded: dict[str, int] = {}
        self._latched: dict[str, list[bytes]] = {}
        self._lock = threading.Lock()
        for topic in topics:
            path = topic_path(namespace, topic.name)
            self.channels[path] = foxglove.Channel(
                path, schema=ros2msg_schema(topic.type_name), message_encoding='cdr',
                context=context)
            self.forwarded[path] = 0
            if topic.latched:
                self._latched[path] = []
            node.create_subscription(message_class(topic.type_name), path,
                                     self._callback(path), qos_profile(viewer_qos(topic)),
                                     raw=True)

    def _callback(self, path: str):
        channel = self.channels[path]

        def forward(data: bytes) -> None:
            with self._lock:
                if path in self._latched:
                    kept = self._latched[path]
                    kept.append(data)
                    del kept[:-LATCHED_KEEP]
                self.forwarded[path] += 1
            channel.log(data)
        return forward

    def on_subscribe(self, client, channel) -> None:  # noqa: ARG002 - the listener's signature
        """A client subscribed: send it (and the others) the latched messages of the topic."""
        with self._lock:
            kept = list(self._latched.get(channel.topic, ()))
        for data in kept:
            self.channels[channel.topic].log(data)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``uwoc_foxglove``."""
    parser = argparse.ArgumentParser(
        prog='uwoc_foxglove', description="Serve a pair's topics to Foxglove on "
        f'ws://{HOST}:PORT (WebSocket subprotocol {SUBPROTOCOL}; localhost only).')
    parser.add_argument('--ns', default='/', help='namespace of the pair, e.g. /pair1')
    parser.add_argument('--port', type=int, default=DEFAULT_PORT,
                        help=f'TCP port on {HOST} (0: any free port; default {DEFAULT_PORT})')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='only these contract topics (relative names, e.g. command)')
    parser.add_argument('--print-layout', action='store_true',
                        help=f'print foxglove/uwoc.json for --ns (it is written for '
                        f'{LAYOUT_NAMESPACE}) and exit')
    return parser


def layout_for_namespace(layout: Any, namespace: str, written_for: str = LAYOUT_NAMESPACE
                         ) -> Any:
    """``layout`` (parsed JSON) with every topic of ``written_for`` moved to ``namespace``.

    Every ``<written_for>/`` at the start of a string or after a quote (a topic, a message
    path, a quoted topic in a user script) becomes ``<namespace>/``; nothing else changes.
    """
    if isinstance(layout, dict):
        return {key: layout_for_namespace(value, namespace, written_for)
                for key, value in layout.items()}
    if isinstance(layout, list):
        return [layout_for_namespace(value, namespace, written_for) for value in layout]
    if isinstance(layout, str):
        old = re.escape(written_for.rstrip('/') + '/')
        return re.sub(f'(^|["\'`]){old}', lambda m: m.group(1) + namespace.rstrip('/') + '/',
                      layout)
    return layout


def layout_file() -> Path:
    """foxglove/uwoc.json: in the source tree, else where the package installed it
    (``share/uwoc_ros/foxglove``, under ``sys.prefix`` or the ament index).

    Raises
    ------
    ValueError
        If it is in none of these places (names them).
    """
    places = [SOURCE_LAYOUT, Path(sys.prefix) / 'share' / 'uwoc_ros' / 'foxglove' / 'uwoc.json']
    try:
        from ament_index_python.packages import get_package_share_directory

        places.append(Path(get_package_share_directory('uwoc_ros')) / 'foxglove' / 'uwoc.json')
    except (ImportError, LookupError, OSError, ValueError):   # not in an ament index
        pass
    for place in places:
        if place.is_file():
            return place
    raise ValueError(f'layout uwoc.json not found in {", ".join(map(str, places))}')


def print_layout(namespace: str) -> None:
    """Print the committed layout rewritten for ``namespace``."""
    layout = json.loads(layout_file().read_text(encoding='utf-8'))
    print(json.dumps(layout_for_namespace(layout, namespace), indent=2))


def serve(namespace: str, port: int, topics: Sequence[Topic], stop: threading.Event) -> None:
    """Start the server and the subscriptions; forward until ``stop`` is set or ROS shuts
    down; print the per-topic counts at the end.

    Raises
    ------
    RuntimeError
        If the server cannot start (e.g. the port is taken).
    """
    context = foxglove.Context()
    node = rclpy.create_node('uwoc_foxglove', namespace=namespace)
    executor = SingleThreadedExecutor()
    server = None
    try:
        bridge = Bridge(node, context, namespace, topics)
        server = foxglove.start_server(name=f'uwoc_ros {namespace}', host=HOST, port=port,
                                       context=context, server_listener=bridge)
        print(f'{READY_PREFIX}ws://{HOST}:{server.port} (subprotocol {SUBPROTOCOL}), '
              f'{len(topics)} topics of {namespace}', flush=True)
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        print('uwoc_foxglove: forwarded ' + json.dumps(bridge.forwarded, sort_keys=True),
              flush=True)
    finally:
        if server is not None:
            server.stop()
        executor.shutdown()
        node.destroy_node()


def main(argv: Sequence[str] | None = None) -> None:
    """CLI: serve the pair's topics until SIGINT/SIGTERM (exit 0); exit 2 on bad arguments,
    1 if the server cannot start."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        namespace = check_namespace(args.ns)
        topics = selected_topics(args.topics)
        if not 0 <= args.port <= 65535:
            raise ValueError(f'--port {args.port}: not a TCP port (0–65535)')
    except ValueError as error:
        print(f'uwoc_foxglove: {error}', file=sys.stderr)
        raise SystemExit(2) from None
    if foxglove is None and not args.print_layout:
        print(f'uwoc_foxglove: needs the Python package foxglove-sdk (pip install '
              f'foxglove-sdk=={FOXGLOVE_SDK_VERSION}; no rosdep key exists)', file=sys.stderr)
        raise SystemExit(2)
    if args.print_layout:
        try:
            print_layout(namespace)
        except ValueError as error:
            print(f'uwoc_foxglove: {error}', file=sys.stderr)
            raise SystemExit(2) from None
        return
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda signum, frame: stop.set())
    signal.signal(signal.SIGTERM, lambda signum, frame: stop.set())
    code = 0
    try:
        serve(namespace, args.port, topics, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError as error:
        print(f'uwoc_foxglove: cannot serve on {HOST}:{args.port}: {error}', file=sys.stderr)
        code = 1
    except ValueError as error:      # a message type or its .msg definition not installed
        print(f'uwoc_foxglove: {error}', file=sys.stderr)
        code = 2
    finally:
        rclpy.try_shutdown()
    raise SystemExit(code)


if __name__ == '__main__':
    main()
