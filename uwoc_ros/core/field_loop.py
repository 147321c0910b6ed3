"""In-process closed loop of the field world: both robots' agents against one world, R runs.

Loop (k = 0 … N−1): the world gives both observations of sample k; each agent (an ``oracle``
is first handed its robot's truth) answers with its action; the world applies both over the
window (t_k, t_{k+1}] and gives the observations of sample k + 1. Everything a scorer needs is
recorded per sample in preallocated arrays (:class:`FieldRecord`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import time

import numpy as np

from uwoc_ros.core.world.field import DIRECTIONS, FieldWorld
from uwoc_ros.core.world.field_schema import FieldConfig

ProgressCallback = Callable[[int, int], None]


@dataclass
class FieldRecord:
    """Per-sample record of R runs over samples 0 … N, arrays indexed [sample, side, run, ...].

    ``side`` is the robot (0: A, 1: B) for robot arrays and the direction (0: A→B, 1: B→A)
    for link arrays. Sample-major, so that recording a step writes contiguous memory.
    """

    agent: str
    run_indices: np.ndarray
    sample_period_s: float
    bits_per_sample: int
    fec_ber_limit: float
    pointing_error_rad: np.ndarray      # (N+1, 2, R)
    scan_centre_error_rad: np.ndarray   # (N+1, 2, R)
    vd_v: np.ndarray                    # (N+1, 2, R)
    gimbal_angle_rad: np.ndarray        # (N+1, 2, R, 2)
    gimbal_accel_rad_per_s2: np.ndarray  # (N+1, 2, R, 2) mean applied over the window
    gimbal_limited: np.ndarray          # (N+1, 2, R) sub-steps cut by a limit
    bit_errors: np.ndarray              # (N+1, 2, R)
    window_ber: np.ndarray              # (N+1, 2, R)
    delivered: np.ndarray               # (N+1, 2, R) bool
    mean_power_w: np.ndarray            # (N+1, 2, R)
    snr_db: np.ndarray                  # (N+1, 2, R)
    elapsed_s: float = 0.0

    @property
    def samples(self) -> int:
        """N + 1."""
        return self.pointing_error_rad.shape[0]

    @property
    def runs(self) -> int:
        """R."""
        return self.pointing_error_rad.shape[2]

    @property
    def time_s(self) -> np.ndarray:
        """t_k of every sample."""
        return np.arange(self.samples) * self.sample_period_s


def _allocate(runs: int, samples: int) -> dict[str, np.ndarray]:
    shape = (samples, 2, runs)
    return {
        'pointing_error_rad': np.empty(shape), 'scan_centre_error_rad': np.empty(shape),
        'vd_v': np.empty(shape), 'gimbal_angle_rad': np.empty(shape + (2,)),
        'gimbal_accel_rad_per_s2': np.zeros(shape + (2,)), 'gimbal_limited': np.zeros(shape),
        'bit_errors': np.empty(shape, dtype=np.int64), 'window_ber': np.empty(shape),
        'delivered': np.empty(shape, dtype=bool), 'mean_power_w': np.empty(shape),
        'snr_db': np.empty(shape)}


def _store(arrays: dict[str, np.ndarray], world: FieldWorld, observations, k: int) -> None:
    for i in (0, 1):
        truth = world.truths[i]
        arrays['pointing_error_rad'][k, i] = truth.pointing_error_rad
        arrays['scan_centre_error_rad'][k, i] = truth.scan_centre_error_rad
        arrays['vd_v'][k, i] = observations[i].vd_v
        arrays['gimbal_angle_rad'][k, i] = truth.gimbal_angle_rad
        arrays['gimbal_accel_rad_per_s2'][k, i] = world.gimbal_samples[i].mean_accel_rad_per_s2
        arrays['gimbal_limited'][k, i] = world.gimbal_samples[i].limited_substeps
    for d in range(len(DIRECTIONS)):
        link = world.links[d]
        arrays['bit_errors'][k, d] = link.bit_errors
        arrays['window_ber'][k, d] = link.window_ber
        arrays['delivered'][k, d] = link.delivered
        arrays['mean_power_w'][k, d] = link.mean_power_w
        arrays['snr_db'][k, d] = link.snr_db


def run_field(config: FieldConfig, agents: Sequence, run_indices: Sequence[int],
              steps: int | None = None, waypoints: Sequence[np.ndarray | None] = (None, None),
              progress: ProgressCallback | None = None, agent_name: str = '',
              initial_gimbal_rad: Sequence[np.ndarray | None] = (None, None),
              ber_method: str = 'table',
              start_positions_m: Sequence[np.ndarray | None] = (None, None)) -> FieldRecord:
    """Run both agents against the world for R runs of N steps.

    Parameters
    ----------
    config : FieldConfig
    agents : (Agent, Agent)
        Robot A's and robot B's agent (robot_io.Agent); batched over the runs.
    run_indices : sequence of int
        Global run indices (random streams per run: a subset gives identical runs).
    steps : int, optional
        N (default ``config.steps``).
    progress : callable, optional
        ``progress(k, N)`` after every step.
    initial_gimbal_rad : (ndarray or None, ndarray or None)
        Start gimbal angles (R, 2) per robot instead of the scenario's start error.
    ber_method : str
        The world's per-sub-step BER (``field.BER_METHODS``: ``table``, or ``exact`` erfc).
    start_positions_m : (ndarray or None, ndarray or None)
        Static start positions (R, 3) per robot (``FieldWorld``): several points of a
        distance sweep as runs of one batch (a run index may repeat: the same draws).
    """
    n_steps = config.steps if steps is None else int(steps)
    world = FieldWorld(config, run_indices, command_modes=[a.command_mode for a in agents],
                       waypoints=waypoints, initial_gimbal_rad=initial_gimbal_rad,
                       horizon_steps=n_steps, ber_method=ber_method,
                       start_positions_m=start_positions_m)
    runs = world.runs
    for index, agent in enumerate(agents):
        agent.reset(runs, np.random.SeedSequence(config.seed, spawn_key=(index, 2**31)))
    arrays = _allocate(runs, n_steps + 1)
    started = time.perf_counter()
    observations = world.reset()
    _store(arrays, world, observations, 0)
    for k in range(n_steps):
        actions = []
        for i, agent in enumerate(agents):
            if hasattr(agent, 'see_truth'):
                agent.see_truth(world.truths[i])
            actions.append(agent.step(observations[i]))
        observations = world.step(actions)
        _store(arrays, world, observations, k + 1)
        if progress is not None:
            progress(k + 1, n_steps)
    return FieldRecord(agent=agent_name or getattr(agents[0], 'name', ''),
                       run_indices=np.asarray(world.run_indices),
                       sample_period_s=config.sample_period_s, bits_per_sample=world.bits,
                       fec_ber_limit=config.fec_ber_limit,
                       elapsed_s=time.perf_counter() - started, **arrays)


def merge_records(records: Sequence[FieldRecord]) -> FieldRecord:
    """One record of the runs of several (runs of one agent split into chunks, e.g. run in
    parallel processes), concatenated along the run axis in the order given."""
    if not records:
        raise ValueError('merge_records needs at least one record')
    first = records[0]
    for other in records[1:]:
        if (other.samples, other.sample_period_s, other.agent) != (
                first.samples, first.sample_period_s, first.agent):
            raise ValueError('merge_records: the records differ in length, period or agent')
    arrays = {name: np.concatenate([getattr(r, name) for r in records], axis=2)
              for name in _allocate(1, 1)}
    return FieldRecord(agent=first.agent,
                       run_indices=np.concatenate([r.run_indices for r in records]),
                       sample_period_s=first.sample_period_s,
                       bits_per_sample=first.bits_per_sample, fec_ber_limit=first.fec_ber_limit,
                       elapsed_s=max(r.elapsed_s for r in records), **arrays)
