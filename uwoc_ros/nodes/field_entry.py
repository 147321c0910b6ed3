"""One node of the two-robot field graph as a process.

``python -m uwoc_ros.nodes.field_entry NODE [NAMESPACE] --ros-args -p ...`` with NODE one of
``world``, ``recorder`` (namespace ``/world``) or ``estimator``, ``controller``,
``transmitter`` (namespace ``/robot_a`` or ``/robot_b``). The node spins until it is finished
(the world after sample N) or SIGINT/SIGTERM; a robot node or the recorder then goes on
spinning until it received nothing for :data:`QUIET_S` (what was on its way: the answers to
the last sample), every node waits until its messages are acknowledged, the recorder closes
its bag, and the node prints its ``UWOC_STATS`` line. Exit code 0, 2 for a configuration error
(one line), 1 for any other error.
"""

from __future__ import annotations

from collections.abc import Sequence
import json
import signal
import sys
import threading
import time

#: A stopping node spins until it received nothing for this long (s).
QUIET_S = 0.5
#: ... but at most this long (s).
QUIET_MAX_S = 10.0
#: Longest wait for the acknowledgement of a node's messages at exit (s).
ACK_TIMEOUT_S = 5.0
ROBOT_NODE_NAMES = ('estimator', 'controller', 'transmitter')


def make_node(name: str, namespace: str | None):
    """The node ``name`` (robot nodes under ``namespace``).

    Raises
    ------
    ValueError
        For an unknown node or namespace, or a bad scenario.
    """
    from uwoc_ros.nodes import field_robot
    from uwoc_ros.nodes.field_recorder import FieldRecorder
    from uwoc_ros.nodes.world import WorldNode

    if name == 'world':
        return WorldNode()
    if name == 'recorder':
        return FieldRecorder()
    classes = {'estimator': field_robot.FieldEstimator, 'controller': field_robot.FieldController,
               'transmitter': field_robot.FieldTransmitter}
    if name not in classes:
        raise ValueError(f'unknown field node {name!r} (world, recorder, '
                         f'{", ".join(ROBOT_NODE_NAMES)})')
    return classes[name](namespace or '')


def activity(node) -> int:
    """A counter that grows with what the node receives."""
    if hasattr(node, 'total'):
        return node.total()
    return getattr(node, 'answered', getattr(node, 'k', 0))


def _quiet_spin(executor, node) -> None:
    deadline = time.monotonic() + QUIET_MAX_S
    last, since = activity(node), time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - since < QUIET_S:
        executor.spin_once(timeout_sec=0.05)
        now = activity(node)
        if now != last:
            last, since = now, time.monotonic()


def _drain(node) -> None:
    from rclpy.duration import Duration

    for publisher, _ in node.outputs:
        try:
            publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
        except Exception:  # noqa: BLE001 - best effort at exit
            pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run one field node (module docstring); its exit code."""
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from uwoc_ros.contract.topics import STATS_PREFIX
    from uwoc_ros.nodes.base import check_params_files
    from uwoc_ros.nodes.ros_params import one_line

    argv = list(sys.argv[1:] if argv is None else argv)
    ros_at = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    own, ros_args = argv[:ros_at], argv[ros_at:]
    if not own:
        print('usage: field_entry NODE [NAMESPACE] --ros-args ...', file=sys.stderr)
        return 2
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    try:
        check_params_files(ros_args)
        rclpy.init(args=['field_entry', *ros_args],
                   signal_handler_options=SignalHandlerOptions.NO)
    except (ValueError, RCLError) as error:
        print(f'configuration error: {one_line(error)}', file=sys.stderr)
        return 2
    node, code = None, 0
    try:
        node = make_node(own[0], own[1] if len(own) > 1 else None)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set() and not node.finished:
            executor.spin_once(timeout_sec=0.1)
        if own[0] != 'world':
            _quiet_spin(executor, node)
        _drain(node)
    except ValueError as error:
        print(f'configuration error: {one_line(error)}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as error:  # noqa: BLE001 - reported, then a non-zero exit
        print(f'error: {type(error).__name__}: {error}', file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            if hasattr(node, 'close'):
                node.close()
            print(STATS_PREFIX + json.dumps(node.stats(), sort_keys=True), flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    raise SystemExit(main())
