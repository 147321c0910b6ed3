"""``/diagnostics`` of a field graph node (:mod:`uwoc_ros.nodes.health`'s checks and style).

Every field node that declares ``diagnostics_period_s`` publishes one
``diagnostic_msgs/DiagnosticArray`` per period of the steady clock (lockstep too) on the
absolute ``/diagnostics`` topic (its contract: :data:`uwoc_ros.contract.topics.DIAGNOSTICS`):
statuses ``<node>: <check>`` (``robot_a/controller: commands frequency``), ``hardware_id`` =
the node's namespace (``robot_a``, ``world``), a level that says why. The checks: the node's
:class:`~uwoc_ros.nodes.health.FrequencyCheck` of what it produces (samples, estimates,
commands, LED frames; expected 1 / Δ in realtime, any rate in lockstep), its parameter
refusals, then its own statuses (:meth:`FieldNode.node_status`: the world's late samples
and link, a robot's message delivery and controller steps). ``/diagnostics`` is not waited
for; the field recorder records the statuses of its namespaces
(:mod:`uwoc_ros.nodes.field_recorder`).
"""

from __future__ import annotations

from collections.abc import Mapping
import time
from typing import Any

from rclpy.clock import Clock, ClockType

from uwoc_ros.contract.messages import Status, message_class, pack_statuses
from uwoc_ros.contract.topics import DIAGNOSTICS
from uwoc_ros.nodes.health import FrequencyCheck
from uwoc_ros.nodes.qos import qos_profile


class FieldHealth:
    """The ``/diagnostics`` of one field node (module docstring).

    Parameters
    ----------
    node : FieldNode
        Its ``health_state()`` and ``node_status()`` give the running state and the node's
        own statuses; ``parameter_refusals`` its refused parameter sets.
    period_s : float
        ``diagnostics_period_s``.
    """

    def __init__(self, node, period_s: float) -> None:
        self.node = node
        self.name = node.get_fully_qualified_name().lstrip('/')
        self.hardware_id = node.get_namespace().strip('/')
        self.period_s = float(period_s)
        self.checks: list[FrequencyCheck] = []
        self.updates = 0
        self.publisher = node.create_publisher(message_class(DIAGNOSTICS.type_name),
                                               DIAGNOSTICS.name, qos_profile(DIAGNOSTICS.qos))
        self._last = -float('inf')
        self.timer = node.create_timer(self.period_s, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def frequency_check(self, what: str, expected_hz: float | None = None) -> FrequencyCheck:
        """A check ``<node>: <what> frequency`` (tick it with each event)."""
        check = FrequencyCheck(f'{self.name}: {what} frequency', what, expected_hz)
        self.checks.append(check)
        return check

    def status(self, check: str, level: str, message: str,
               values: Mapping[str, Any] | None = None) -> Status:
        """A status ``<node>: <check>`` of this node."""
        return Status(f'{self.name}: {check}', level, message, self.hardware_id,
                      dict(values or {}))

    def statuses(self) -> list[Status]:
        """Every status of one update."""
        now = time.monotonic()
        running, why = self.node.health_state()
        statuses = [check.status(now, self.hardware_id, running, why) for check in self.checks]
        refusals = self.node.parameter_refusals
        statuses.append(self.status(
            'parameters', 'warn' if refusals else 'ok',
            f'{refusals} parameter set(s) refused (see the log)' if refusals
            else 'no parameter set refused', {'Refused sets': refusals}))
        return statuses + self.node.node_status()

    def publish(self) -> None:
        """One update (a timer call less than half a period after the last is skipped: a
        starved timer may fire in a burst)."""
        now = time.monotonic()
        if now - self._last < 0.5 * self.period_s:
            return
        self._last = now
        self.publisher.publish(pack_statuses(self.node.get_clock().now().nanoseconds,
                                             self.statuses()))
        self.updates += 1
