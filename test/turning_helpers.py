"""A short closed loop of our estimator and a field controller under a LOS turning at a
constant rate (field.yaml, robot B circling robot A, fading off, 3 deg starts), shared by the
controlled-agent and rate-bank tests."""

import math
from pathlib import Path

from uwoc_ros.core.control.agent_pairs import make_agent_pair
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.core.world.field_schema import field_config_from_params
from uwoc_ros.params import load_params

FIELD = Path(__file__).resolve().parents[1] / 'config' / 'field.yaml'


def turning_run(rate_deg_s, runs, steps, pair='scanning_lqr'):
    """``pair`` on ``runs`` runs of ``steps`` samples with the LOS turning at ``rate_deg_s``.

    Returns
    -------
    config, agents, record, final
        The field config, the two agents, the run's record and the first sample of the
        scored final part.
    """
    config = field_config_from_params(load_params([FIELD], {
        'field.robot_b.motion.kind': 'los_turn',
        'field.robot_b.motion.rate_rad_per_s': math.radians(rate_deg_s),
        'field.fading.enabled': False,
        'field.gimbal.initial_error_rad': math.radians(3.0)}), str(FIELD))
    agents = make_agent_pair(pair, config)
    record = run_field(config, agents, range(runs), steps=steps)
    final = int(round((1 - config.scoring.final_fraction) * steps))
    return config, agents, record, final
