"""One registry of the field world's agent pairs (robot A's and robot B's agent), by name.

A pair is what the field tools run against one world: ``uwoc_sweep`` (and any tool that takes
``--agent NAME``) builds both robots' agents through :func:`make_agent_pair`. Adding a
controller is one :func:`register` line: a name, a description, a builder taking the
:class:`FieldConfig` and returning the two agents, and, if the controller is tied to one
sample period, that period (``sample_period_s``), or, if it runs at its own iteration on any
period that divides it (the anchor's 0.5 s), that iteration (``iteration_s``).

Which pairs apply to which protocol (:meth:`AgentPair.not_applicable`):

The agents themselves are built for the scenario's hardware by
:func:`~uwoc_ros.core.control.field_agents.make_field_agents` (this module adds the names'
policy: which protocols each pair applies to).

* ``oracle``, ``frozen``: any scenario (acceleration mode, built for the scenario's gimbal);
* ``scanning`` (ours, issue 15: ``control/scanning_agent.py``, its defaults tuned for the tan
  model, position mode, messages of 5 numbers): ``config/tan.yaml`` with
  ``field.messages.slots: 5`` (the sweep's tan protocols set it) until tuned for 0.1 s;
* ``scanning_mpc``, ``scanning_lqr``, ``scanning_pid``, ``scanning_p`` (ours, issue 16:
  ``control/scanning_controlled.py``, the scanning EKF with the LOS rate estimated, its
  scan centre planned by the field controller; position mode, messages of 5 numbers): any
  sample period;
* ``anchor`` (innovation-gated PI on the anchor's EKF, scan slots 0 and 1) and
  ``extremum_seeking`` (their perturb and observe, dither steps 120° and 90°): position mode,
  at their own 0.5 s iteration wherever Δ divides it (their scan schedule, gains and
  high-pass window count iterations of 0.5 s): as they are on ``config/tan.yaml`` (Δ = 0.5 s),
  and on ``config/field.yaml`` (0.1 s) every 5th sample, the command held in between and Vd
  averaged over their iteration (``control.iteration_hold``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math

from uwoc_ros.core.control.anchor import SAMPLE_PERIOD_S as ANCHOR_PERIOD_S
from uwoc_ros.core.control.anchor import AnchorAgent, AnchorConfig
from uwoc_ros.core.control.extremum_seeking import (
    DITHER_STEP_DEG,
    ExtremumSeekingAgent,
    ExtremumSeekingConfig,
)
from uwoc_ros.core.control.field_agents import (
    make_field_agents,
    rate_bank_settings,
    scanning_agent_config,
)
from uwoc_ros.core.control.iteration_hold import IterationHoldAgent, iteration_ratio
from uwoc_ros.core.control.scanning_agent import MESSAGE_WIDTH as SCANNING_MESSAGE_WIDTH
from uwoc_ros.core.control.scanning_controlled import (
    CONTROLLED_NAMES,
    ControlledScanningAgent,
)
from uwoc_ros.core.world.field_schema import FieldConfig

#: Relative tolerance when matching a scenario's sample period to a pair's own.
PERIOD_RTOL = 1e-9


@dataclass(frozen=True)
class AgentPair:
    """A named pair of agents.

    Attributes
    ----------
    name : str
    description : str
    build : callable
        ``build(config) -> (agent_a, agent_b)``, fresh agents (``robot_io.Agent``).
    sample_period_s : float or None
        The only Δ the pair is designed for (None: any).
    iteration_s : float or None
        The pair's own iteration, run on any Δ that divides it wholly (None: the pair's
        period is the scenario's); ``build`` receives D = iteration_s / Δ.
    message_slots : int or None
        The least message width its agents need (None: any, or the scenario's); a wider
        message is accepted (the scanning agent's heard bit is an optional sixth slot).
    """

    name: str
    description: str
    build: Callable[[FieldConfig], tuple]
    sample_period_s: float | None = None
    message_slots: int | None = None
    iteration_s: float | None = None

    def not_applicable(self, config: FieldConfig) -> str | None:
        """Why the pair does not apply to a scenario, or None if it does."""
        period = self.sample_period_s
        if period is not None and not math.isclose(config.sample_period_s, period,
                                                    rel_tol=PERIOD_RTOL):
            return (f'designed for sample_period_s = {period:g} s (its schedule and gains '
                    f'count iterations), the scenario has {config.sample_period_s:g} s')
        iteration = self.iteration_s
        if iteration is not None and iteration_ratio(iteration, config.sample_period_s) is None:
            return (f'runs at its own iteration of {iteration:g} s (its schedule and gains '
                    f'count iterations), which sample_period_s = {config.sample_period_s:g} s '
                    'does not divide')
        if self.message_slots is not None and config.message_slots < self.message_slots:
            return (f'sends messages of at least {self.message_slots} numbers, the scenario has '
                    f'field.messages.slots = {config.message_slots}')
        return None


AGENT_PAIRS: dict[str, AgentPair] = {}


def register(pair: AgentPair) -> AgentPair:
    """Add a pair to :data:`AGENT_PAIRS` (a name may be registered once)."""
    if pair.name in AGENT_PAIRS:
        raise ValueError(f'agent pair {pair.name!r} is already registered')
    AGENT_PAIRS[pair.name] = pair
    return pair


def agent_pair_names() -> tuple[str, ...]:
    """Every registered name, in registration order."""
    return tuple(AGENT_PAIRS)


def get_agent_pair(name: str) -> AgentPair:
    """The pair of a name; ValueError listing the known names otherwise."""
    try:
        return AGENT_PAIRS[name]
    except KeyError:
        raise ValueError(f'unknown agent {name!r}; known: {", ".join(AGENT_PAIRS)}') from None


def make_agent_pair(name: str, config: FieldConfig) -> tuple:
    """Fresh (agent_a, agent_b) of a registered pair for a scenario.

    Raises
    ------
    ValueError
        Unknown name, or a pair that does not apply to the scenario (the reason given).
    """
    pair = get_agent_pair(name)
    reason = pair.not_applicable(config)
    if reason is not None:
        raise ValueError(f'agent {name!r} does not apply: {reason}')
    return pair.build(config)


def _built(name: str) -> Callable[[FieldConfig], tuple]:
    """The pair of ``name`` configured from the scenario's hardware (``field_agents``)."""
    def build(config: FieldConfig) -> tuple:
        return tuple(make_field_agents(name, config))
    return build


def _held(agents: tuple, config: FieldConfig, calibrated: bool = False) -> tuple:
    """The agents at their own 0.5 s iteration: as they are where Δ is 0.5 s, else each run
    every D-th sample with its command held (``control.iteration_hold``); ``calibrated``:
    there, Vd less the robot's dark level (the one our agent's configuration subtracts)."""
    ratio = iteration_ratio(ANCHOR_PERIOD_S, config.sample_period_s)
    if ratio == 1:
        return agents
    offsets = [scanning_agent_config(config, i).signal_offset_v if calibrated else 0.0
               for i in (0, 1)]
    return tuple(IterationHoldAgent(agent, ratio, offset)
                 for agent, offset in zip(agents, offsets))


def _anchor(config: FieldConfig) -> tuple:
    iteration_s = config.sample_period_s * iteration_ratio(ANCHOR_PERIOD_S,
                                                           config.sample_period_s)
    return _held(tuple(AnchorAgent(AnchorConfig(
        scan_slot=i, sample_period_s=iteration_s, message_width=config.message_slots))
        for i in (0, 1)), config, calibrated=True)


def _extremum_seeking(config: FieldConfig) -> tuple:
    return _held(tuple(ExtremumSeekingAgent(ExtremumSeekingConfig(
        dither_step_rad=math.radians(step))) for step in DITHER_STEP_DEG), config)


def _controlled(controller: str) -> Callable[[FieldConfig], tuple]:
    """Our scanning estimator closed by the field controller ``controller``, both robots."""
    def build(config: FieldConfig) -> tuple:
        return tuple(ControlledScanningAgent(
            controller, scanning_agent_config(config, i),
            robot.gimbal.rate_limit_rad_per_s, robot.gimbal.accel_limit_rad_per_s2,
            config.message_slots, rate_bank=rate_bank_settings(config))
            for i, robot in enumerate(config.robots))
    return build


register(AgentPair('oracle', 'true LOS, deadbeat/time-optimal (the availability ceiling)',
                   _built('oracle')))
register(AgentPair('frozen', 'gimbals held at their start angles (no control)',
                   _built('frozen')))
register(AgentPair('anchor', "the anchor's EKF, circular scan and innovation-gated PI "
                   '(scan slots 0 and 1) at its 0.5 s iteration', _anchor,
                   iteration_s=ANCHOR_PERIOD_S))
register(AgentPair('scanning', 'ours (issue 15): 2-axis scanning EKF, P on the estimate, '
                   'messages (configured from the hardware)', _built('scanning'), ANCHOR_PERIOD_S,
                   SCANNING_MESSAGE_WIDTH))
register(AgentPair('extremum_seeking', "the anchor paper's perturb and observe on Vd "
                   '(dither steps 120° and 90°) at its 0.5 s iteration', _extremum_seeking,
                   iteration_s=ANCHOR_PERIOD_S))
for _name in CONTROLLED_NAMES:
    register(AgentPair(f'scanning_{_name}', f'ours: the scanning EKF and a LOS-rate tracker '
                       f'closed by the field {_name.upper()} on the scan centre',
                       _controlled(_name), message_slots=SCANNING_MESSAGE_WIDTH))
