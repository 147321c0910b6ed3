"""Drive the lifecycle of a pair's managed nodes from the graph runner (issue 13 item 8).

The runner starts every node with ``autostart:=false`` (each waits unconfigured), then asks
each for ``configure`` and, once all are configured, for ``activate`` through the standard
lifecycle services (``<node>/change_state``, ``lifecycle_msgs/srv/ChangeState``), as nav2's
lifecycle_manager does; a respawned node is driven the same way. The driver is one rclpy node
of its own (``/_uwoc_graph_runner_<pid>``) on a private context, in the nodes' ROS domain.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
import contextlib
import os
import time

#: Environment variables that choose how a participant discovers the others (read by rcl and
#: Fast DDS when the context and the node are created): the driver uses the nodes' values.
DISCOVERY_VARIABLES = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
                       'ROS_LOCALHOST_ONLY', 'FASTDDS_BUILTIN_TRANSPORTS',
                       'FASTRTPS_DEFAULT_PROFILES_FILE', 'RMW_IMPLEMENTATION')
#: A lifecycle request without an answer after this long is sent again (by a new client).
RETRY_S = 5.0


@contextlib.contextmanager
def environment(env: Mapping[str, str]) -> Iterator[None]:
    """``os.environ`` holds ``env``'s discovery variables inside the block (restored after)."""
    saved = {name: os.environ.get(name) for name in DISCOVERY_VARIABLES}
    try:
        for name in DISCOVERY_VARIABLES:
            if env.get(name) is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = env[name]
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


class LifecycleDriver:
    """A lifecycle client for the nodes of one graph.

    Parameters
    ----------
    env : mapping
        The nodes' environment (domain and discovery settings).
    """

    def __init__(self, env: Mapping[str, str]) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        with environment(env):
            self.context = rclpy.Context()
            rclpy.init(context=self.context, domain_id=int(env.get('ROS_DOMAIN_ID') or 0),
                       signal_handler_options=SignalHandlerOptions.NO)
            self.node = rclpy.create_node(f'_uwoc_graph_runner_{os.getpid()}',
                                          context=self.context, enable_rosout=False,
                                          start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clients: dict[str, object] = {}

    def _client(self, node: str, service: str, fresh: bool = False):
        """A client of ``node``'s lifecycle ``service`` (a new one with ``fresh``)."""
        from lifecycle_msgs.srv import ChangeState, GetState

        key = f'{node}/{service}'
        if fresh and key in self.clients:
            self.node.destroy_client(self.clients.pop(key))
        if key not in self.clients:
            kind = ChangeState if service == 'change_state' else GetState
            self.clients[key] = self.node.create_client(kind, key)
        return self.clients[key]

    def _spin_until(self, condition: Callable[[], bool], alive: Callable[[], bool],
                    timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition() and alive() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return condition()

    def _call(self, node: str, service: str, request, alive: Callable[[], bool],
              timeout_s: float):
        """``request`` to ``node``'s ``service``: the answer, or why there is none.

        A request is sent again (by a new client) every :data:`RETRY_S` without an answer: a
        respawned node's predecessor may still look matched (DDS forgets a SIGKILLed
        participant only after its lease), and a request sent then reaches nobody.
        """
        deadline = time.monotonic() + timeout_s
        fresh = False
        while alive() and time.monotonic() < deadline:
            client = self._client(node, service, fresh)
            fresh = True
            if not self._spin_until(client.service_is_ready, alive,
                                    deadline - time.monotonic()):
                break
            future = client.call_async(request)
            if self._spin_until(future.done, alive,
                                min(RETRY_S, max(0.0, deadline - time.monotonic()))):
                return future.result()
        if not alive():
            return 'exited before it answered'
        return f'no answer from {node}/{service} within {timeout_s:.0f} s'

    def change_state(self, node: str, transition: str, alive: Callable[[], bool],
                     timeout_s: float) -> str | None:
        """Ask ``node`` (fully qualified name) for ``transition`` (``configure`` or
        ``activate``); None when it succeeded (or the node is already in its goal state),
        else why not.

        ``alive()`` is checked while waiting: a node process that exited fails at once.
        """
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState, GetState

        request = ChangeState.Request()
        request.transition.id, goal = {
            'configure': (Transition.TRANSITION_CONFIGURE, 'inactive'),
            'activate': (Transition.TRANSITION_ACTIVATE, 'active')}[transition]
        answer = self._call(node, 'change_state', request, alive, timeout_s)
        if isinstance(answer, str):
            return answer
        if answer.success:
            return None
        state = self._call(node, 'get_state', GetState.Request(), alive, timeout_s)
        if not isinstance(state, str) and state.current_state.label == goal:
            return None     # a request sent again: the first one did it
        return f'{transition} failed'

    def close(self) -> None:
        """Destroy the client node and shut the private context down."""
        import rclpy

        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
