"""The MPC's parameters: the schema of ``controller.mpc.*`` and the validated settings.

The numbers live in ``config/paper.yaml`` only (the scenario carries them; the scenario schema
delegates the prefix here). docs/mpc.md explains each choice; :mod:`uwoc_ros.core.control.mpc`
builds the controller from :class:`MpcSettings`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from uwoc_ros.core.schema import ParamSpec, Scenario

PREFIX = 'controller.mpc.'
LYAPUNOV_CONTROLLERS = ('lqr_saturated', 'pi')

# Parameters under controller.mpc.* (validated here: the scenario delegates them).
MPC_PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(PREFIX + 'horizon', 'integer', 'prediction horizon N (37a)', 'steps',
              min_value=1, max_value=500),
    ParamSpec(PREFIX + 'q_diag', 'double_array', 'diag of Q_MPC (37a); absent: '
              'controller.lqr.q_diag', '-', min_value=0.0, length=2),
    ParamSpec(PREFIX + 'r', 'double', 'R_MPC (37a); absent: controller.lqr.r', '-',
              min_value=0.0, exclusive_min=True),
    ParamSpec(PREFIX + 'terminal_cost', 'bool', 'terminal cost x̃(N)ᵀ X x̃(N), X from the DARE '
              'of (Q_MPC, R_MPC) (NOTES item 5)'),
    ParamSpec(PREFIX + 'input_bound', 'bool', 'hard |u(i)| <= u_max (37c)'),
    ParamSpec(PREFIX + 'ber_box', 'bool', 'soft BER box on x2 (37d, NOTES item 1)'),
    ParamSpec(PREFIX + 'region', 'bool', 'soft Lyapunov region V(x̃) <= rho (37f)'),
    ParamSpec(PREFIX + 'region_rho', 'double', 'rho of the region V = (x̃2² + x̃3²)/2 <= rho '
              '(37f, NOTES items 2-3)', 'rad²', min_value=0.0, exclusive_min=True),
    ParamSpec(PREFIX + 'region_facets', 'integer', 'facets M of the inner polygon of the '
              'region disc (37f)', '-', min_value=3, max_value=1024),
    ParamSpec(PREFIX + 'contraction', 'bool', 'contraction interval on u(0) (37g, NOTES 4)'),
    ParamSpec(PREFIX + 'lyapunov_controller', 'string', 'h(x) of 37g and of the fallback',
              '-', choices=LYAPUNOV_CONTROLLERS),
    ParamSpec(PREFIX + 'slack_weight', 'double', 'c1: linear (exact) penalty per rad of '
              'slack, in units of R_MPC', '1/rad', min_value=0.0, exclusive_min=True),
    ParamSpec(PREFIX + 'slack_quadratic_weight', 'double', 'c2: quadratic penalty on the '
              'slacks, in units of R_MPC', '1/rad²', min_value=0.0),
    ParamSpec(PREFIX + 'ber_slack', 'string', 'slack of 37d: one per step (sum, L1 penalty) '
              'or one for the horizon (max, L-infinity)', '-', choices=('sum', 'max')),
    ParamSpec(PREFIX + 'ber_when_outside', 'string', 'after a start or a set-point change, '
              'until x̂2 first enters the box: release it, or keep it soft', '-',
              choices=('release', 'soft')),
    ParamSpec(PREFIX + 'region_slack', 'string', 'slack of 37f: sum (per step) or max',
              '-', choices=('sum', 'max')),
    ParamSpec(PREFIX + 'eps_abs', 'double', 'OSQP absolute tolerance', '-', min_value=0.0,
              exclusive_min=True),
    ParamSpec(PREFIX + 'eps_rel', 'double', 'OSQP relative tolerance', '-', min_value=0.0),
    ParamSpec(PREFIX + 'polish', 'bool', 'OSQP solution polishing'),
    ParamSpec(PREFIX + 'refine_eps', 'double', 'tolerance of the continued ADMM when '
              'polishing fails (0: accept the eps_abs/eps_rel solution)', '-', min_value=0.0),
    ParamSpec(PREFIX + 'max_iter', 'integer', 'OSQP iteration limit', '-', min_value=1),
    ParamSpec(PREFIX + 'rho', 'double', 'OSQP initial ADMM step rho', '-', min_value=0.0,
              exclusive_min=True),
    ParamSpec(PREFIX + 'adaptive_rho_interval', 'integer', 'OSQP: iterations between rho '
              'adaptations (0: OSQP chooses from timing, not reproducible)', '-', min_value=0),
    ParamSpec(PREFIX + 'check_termination', 'integer', 'OSQP: iterations between '
              'termination checks (1 for an exact warm start, which stops after one)', '-',
              min_value=1),
    ParamSpec(PREFIX + 'scaling', 'integer', 'OSQP Ruiz scaling iterations', '-',
              min_value=0),
    ParamSpec(PREFIX + 'time_limit_s', 'double', 'OSQP time limit per solve (0: none)', 's',
              min_value=0.0),
    ParamSpec(PREFIX + 'inject_failure_every', 'integer', 'fault injection: every n-th solve '
              'runs with max_iter = 1 (0: never)', '-', min_value=0),
    ParamSpec(PREFIX + 'shortcut', 'bool', 'return the unconstrained (LQR) plan without '
              'calling OSQP when it meets every constraint (it is then the exact optimum)'),
)
MPC_SPEC_BY_KEY: dict[str, ParamSpec] = {spec.name[len(PREFIX):]: spec
                                         for spec in MPC_PARAM_SPECS}


@dataclass(frozen=True)
class MpcSettings:
    """Validated ``controller.mpc.*`` parameters (see :data:`MPC_PARAM_SPECS`)."""

    horizon: int
    q_diag: tuple[float, float]
    r: float
    terminal_cost: bool
    input_bound: bool
    ber_box: bool
    region: bool
    region_rho: float
    region_facets: int
    contraction: bool
    lyapunov_controller: str
    slack_weight: float
    slack_quadratic_weight: float
    ber_slack: str
    ber_when_outside: str
    region_slack: str
    eps_abs: float
    eps_rel: float
    polish: bool
    refine_eps: float
    max_iter: int
    rho: float
    adaptive_rho_interval: int
    check_termination: int
    scaling: int
    time_limit_s: float
    inject_failure_every: int
    shortcut: bool


def mpc_settings(scenario: Scenario, overrides: Mapping[str, Any] | None = None
                 ) -> MpcSettings:
    """Validate ``scenario.controller.mpc_params`` (keys without the prefix).

    The numbers live in ``config/paper.yaml`` only (the scenario carries them); this module
    holds their schema (:data:`MPC_PARAM_SPECS`).

    Parameters
    ----------
    scenario : Scenario
        Its ``controller.mpc_params`` and, for absent ``q_diag``/``r``, ``controller.lqr``.
    overrides : mapping, optional
        Further keys (without the prefix) applied last.

    Raises
    ------
    ValueError
        For an unknown, missing or invalid key, naming ``controller.mpc.<key>``.
    """
    raw = dict(scenario.controller.mpc_params)
    if overrides:
        raw.update(overrides)
    values: dict[str, Any] = {}
    for key, value in raw.items():
        spec = MPC_SPEC_BY_KEY.get(key)
        if spec is None:
            raise ValueError(f'unknown parameter {PREFIX + key!r}; known: '
                             f'{", ".join(PREFIX + k for k in MPC_SPEC_BY_KEY)}')
        values[key] = spec.validate(value)
    values.setdefault('q_diag', tuple(scenario.controller.lqr.q_diag))
    values.setdefault('r', float(scenario.controller.lqr.r))
    missing = [PREFIX + key for key in MPC_SPEC_BY_KEY if key not in values]
    if missing:
        raise ValueError(f'missing parameter(s) {", ".join(missing)} (config/paper.yaml has '
                         'them all)')
    return MpcSettings(**values)
