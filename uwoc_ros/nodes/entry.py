"""Entry points of the node executables: SIGINT/SIGTERM handled from the first moment.

A node process spends its first second or more importing rclpy, numpy and the node's module;
a signal then (a Ctrl-C, the graph runner stopping a pair that is still starting) used to end
in a ``KeyboardInterrupt`` traceback. This module imports nothing heavy: it first installs
handlers that only note the signal (:func:`early_stop_requested`), then imports the node and
runs it; :func:`uwoc_ros.nodes.base.run` sees the note and exits 0 at once.

``python -m uwoc_ros.nodes.entry <node> [--ros-args ...]`` (the graph runner) or the console
scripts ``uwoc_<node>`` (``scripts/<node>.sh``).
"""

from __future__ import annotations

import importlib
import signal
import sys

#: The node executables: node → (module, main function).
NODE_MODULES = {'transmitter': 'uwoc_ros.nodes.transmitter', 'channel': 'uwoc_ros.nodes.channel',
                'estimator': 'uwoc_ros.nodes.estimator', 'controller': 'uwoc_ros.nodes.controller',
                'recorder': 'uwoc_ros.nodes.recorder'}

_received: list[int] = []


def _note(signum, frame) -> None:  # noqa: ARG001
    _received.append(signum)


def install_early_handlers() -> None:
    """Note SIGINT and SIGTERM instead of raising (until the node installs its own)."""
    signal.signal(signal.SIGINT, _note)
    signal.signal(signal.SIGTERM, _note)


def early_stop_requested() -> bool:
    """Whether a SIGINT or SIGTERM arrived before the node installed its own handlers."""
    return bool(_received)


def start(node: str, args: list[str] | None = None) -> None:
    """Install the early handlers, import ``node``'s module, run its ``main``."""
    install_early_handlers()
    try:
        module = NODE_MODULES[node]
    except KeyError:
        print(f'error: unknown node {node!r} (one of {", ".join(NODE_MODULES)})',
              file=sys.stderr)
        raise SystemExit(2) from None
    importlib.import_module(module).main(args)


def transmitter() -> None:
    """``uwoc_transmitter``."""
    start('transmitter')


def channel() -> None:
    """``uwoc_channel``."""
    start('channel')


def estimator() -> None:
    """``uwoc_estimator``."""
    start('estimator')


def controller() -> None:
    """``uwoc_controller``."""
    start('controller')


def recorder() -> None:
    """``uwoc_recorder``."""
    start('recorder')


if __name__ == '__main__':
    # one module, whether run as __main__ or imported (base.run asks early_stop_requested)
    sys.modules.setdefault('uwoc_ros.nodes.entry', sys.modules[__name__])
    if len(sys.argv) < 2:
        print('usage: python -m uwoc_ros.nodes.entry NODE [--ros-args ...]', file=sys.stderr)
        raise SystemExit(2)
    name = sys.argv.pop(1)
    start(name)
