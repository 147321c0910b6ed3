"""The managed (lifecycle) part of the graph's nodes (issue 13 item 8).

:class:`ManagedNode` is rclpy's ``LifecycleNodeMixin`` with the transitions the nodes take:
configure re-checks the configuration, activate starts the work registered with
:meth:`ManagedNode.when_active` (input subscriptions, the recorder's discovery, the channel's
start wait), deactivate is refused (a node of the loop cannot pause), shutdown stops the node as
SIGINT does. ``autostart`` (a node started by hand) configures and activates at once; the graph
runner sets it false and drives the transitions itself.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy._rclpy_pybind11 import RCLError
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn

from uwoc_ros.nodes.ros_params import one_line


class ManagedNode(LifecycleNodeMixin):
    """Lifecycle transitions of :class:`uwoc_ros.nodes.base.UwocNode` (a mixin of a ``Node``
    with ``lifecycle_active``, ``_when_active``, ``finished`` and ``scenario()``)."""

    def configure(self) -> None:
        """Hook of the configure transition: check the configuration (default: the scenario
        of the current parameters validates); raise ValueError with the reason."""
        self.scenario()

    def when_active(self, work: Callable[[], None]) -> None:
        """Run ``work()`` once the node is active (now if it is)."""
        if self.lifecycle_active:
            work()
        else:
            self._when_active.append(work)

    def _transition(self, label: str, work: Callable[[], None]) -> TransitionCallbackReturn:
        """Run a transition's work; FAILURE (the reason logged) if it raises."""
        try:
            work()
        except Exception as error:  # noqa: BLE001 - reported, the transition fails
            self.get_logger().error(f'{label} failed: {error}')
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def _LifecycleNodeMixin__change_state(self, transition_id: int  # noqa: N802 - overrides
                                          ) -> TransitionCallbackReturn:
        """rclpy's transition, except that one not allowed from the current state (e.g. a
        ``configure`` sent twice) fails with a warning instead of raising in the service
        callback, which would end the node."""
        try:
            return LifecycleNodeMixin._LifecycleNodeMixin__change_state(self, transition_id)
        except RCLError as error:
            label = self._state_machine.current_state[1]
            self.get_logger().warning(f'lifecycle transition {transition_id} refused in state '
                                      f'{label}: {one_line(error)}')
            return TransitionCallbackReturn.FAILURE

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """unconfigured → inactive: :meth:`configure`."""
        result = self._transition('configure', self.configure)
        if result == TransitionCallbackReturn.SUCCESS:
            self.get_logger().info('lifecycle: inactive (configured)')
        return result

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """inactive → active: the work registered with :meth:`when_active` starts."""
        def activate() -> None:
            self.lifecycle_active = True
            pending, self._when_active = self._when_active, []
            for work in pending:
                work()

        result = self._transition('activate', activate)
        if result == TransitionCallbackReturn.SUCCESS:
            self.get_logger().info('lifecycle: active')
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Refused: a node of the loop cannot pause (stop it, or shut it down)."""
        self.get_logger().warning('deactivate refused: a running node of the loop cannot '
                                  'pause (shut it down instead)')
        return TransitionCallbackReturn.FAILURE

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """inactive → unconfigured: nothing to release (configure allocates nothing)."""
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """→ finalized: the node stops as on SIGINT (drain, stats, exit 0)."""
        self.finished = True
        return TransitionCallbackReturn.SUCCESS

    def autostart(self) -> None:
        """With ``autostart`` (a node started by hand): configure and activate now.

        Raises
        ------
        ValueError
            If a transition failed (its reason is in the log).
        """
        if not self.get_parameter('autostart').value:
            self.get_logger().info('lifecycle: unconfigured, waiting for configure '
                                   '(autostart false)')
            return
        self.configure_and_activate()

    def configure_and_activate(self) -> None:
        """Drive configure, then activate, in this process (:meth:`autostart`, the
        container).

        Raises
        ------
        ValueError
            If a transition failed (its reason is in the log).
        """
        for trigger, label in ((self.trigger_configure, 'configure'),
                               (self.trigger_activate, 'activate')):
            if trigger() != TransitionCallbackReturn.SUCCESS:
                raise ValueError(f'lifecycle {label} of {self.get_fully_qualified_name()} '
                                 'failed')
