"""Helpers shared by the fault tests (test_faults, test_faults_restart): a private
ROS_DOMAIN_ID environment, namespaces unique to the pytest process, per-step figures of
estimates and controller steps.

Not a test module (pytest collects ``test_*.py`` only); imported as ``fault_helpers``.
"""

from __future__ import annotations

import itertools
import os

from graph_helpers import DT_NS, step_of  # test/graph_helpers.py
import numpy as np

from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract.topics import CONTROLLER_STATUSES, CONTROLLER_STEP

_counter = itertools.count()


# Namespaces carry the pytest process id: concurrent runs of the fault tests (other worktrees) may
# land on the same ROS_DOMAIN_ID, and must still not meet.
SUFFIX = f'_{os.getpid()}'


def private_env(**extra) -> dict[str, str]:
    """Environment with a private ROS_DOMAIN_ID in 102–120, localhost discovery, UDP only (no
    shared-memory files left behind by SIGKILLed nodes)."""
    domain = 102 + (os.getpid() * 5 + next(_counter)) % 19
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               UWOC_SKIP_SETUP='1', FASTDDS_BUILTIN_TRANSPORTS='UDPv4', PYTHONUNBUFFERED='1')
    env.update(extra)
    return env


DT = DT_NS / 1e9
STALE = CONTROLLER_STATUSES.index('stale_estimate')


def covariance_trace(msg) -> float:
    """Trace of P_k (per-step units) of an estimate message."""
    return float(np.trace(msgs.unpack_covariance(msg, DT)))


def controller_steps(messages) -> list[tuple[int, dict[str, float]]]:
    """(step, figures in per-step units) of every ``controller/step`` message."""
    return [(step_of(msg), msgs.unpack_step(msg, CONTROLLER_STEP, DT)) for name, msg in messages
            if name == CONTROLLER_STEP.name]
