"""In-process closed loop: channel + photodiode, scanning EKF and a controller.

This is the reference every other part is checked against: the ROS graph in lockstep
reproduces it to 1e-9 for the same scenario and seed. One run and the Monte Carlo share the
code: a run over S seeds is a batch of S independent loops, each seed with its own
``numpy.random.Generator`` consumed in the same order as the channel node consumes its own.

Loop order (step k = 0 … N−1), as in the paper's Fig. 2:

1. the controller maps x̂_k and the set-point r_k to u_k (x̂_0 is the prior; the stacked
   measurement needs two samples, so the sample of step 0 only primes the filter);
2. the channel applies u_k: x_{k+1} = A x_k + B u_k + w_k (eq. 18);
3. the photodiode measures Vd_{k+1} = x1 cos(x2 + ψ_{k+1}) + v_{k+1} (eq. 19, 26);
4. the EKF predicts with u_k and updates with [Vd_{k+1}, Vd_k] (eq. 23–32) to give x̂_{k+1}.

Every value that travels between two nodes of the graph (x̂_k to the controller, u_k to the
channel, the applied u_k back to the estimator) is in SI units on its topic; here it makes the
same float round trip (:func:`uwoc_ros.core.units.round_trip`, used by the contract's pack and
unpack functions), so the graph in lockstep equals this loop bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import time

import numpy as np

from uwoc_ros.core.control.controllers import Controller, make_controller
from uwoc_ros.core.estimation.scanning_ekf import ScanningEkf
from uwoc_ros.core.schema import PlantConfig, Scenario
from uwoc_ros.core.units import PER_S2, round_trip, round_trip_state
from uwoc_ros.core.world.paper_plant import (
    measure,
    noise_table,
    propagate,
    scan_offset_rad,
    scan_offsets_rad,
)


@dataclass
class SimResult:
    """Trajectories of S runs of N steps (arrays indexed [seed, step, ...]).

    ``truth``, ``estimate``, ``covariance``, ``vd`` and ``psi_rad`` have N + 1 samples (steps
    0 … N); ``command`` and friends have N (u_k is computed from x̂_k). ``setpoint_rad`` has
    N + 1 entries: r_k, the x2 set-point in effect at step k.
    """

    controller: str
    seeds: np.ndarray
    sample_period_s: float
    truth: np.ndarray
    estimate: np.ndarray
    covariance: np.ndarray
    vd: np.ndarray
    psi_rad: np.ndarray
    setpoint_rad: np.ndarray
    command: np.ndarray
    raw_command: np.ndarray
    violated: np.ndarray
    clipped: np.ndarray
    status_counts: dict[str, int] = field(default_factory=dict)
    ekf_rejections: np.ndarray | None = None
    ekf_predict_only: np.ndarray | None = None
    compute_time_s: np.ndarray | None = None
    diagnostics: list[dict] = field(default_factory=list)

    @property
    def steps(self) -> int:
        """N, the number of control steps."""
        return self.command.shape[1]

    @property
    def time_s(self) -> np.ndarray:
        """Time of each sample, shape (N + 1,)."""
        return np.arange(self.steps + 1) * self.sample_period_s


ProgressCallback = Callable[[int, int], None]
VdFault = Callable[[int, np.ndarray], np.ndarray]


def _controller(scenario: Scenario, controller: str | Controller | None, batch: int
                ) -> Controller:
    """The controller of the run: a registry name (default the scenario's) or a built one."""
    if isinstance(controller, Controller):
        if controller.batch != batch:
            raise ValueError(f'controller batch {controller.batch} != number of seeds {batch}')
        return controller
    return make_controller(controller or scenario.controller.name, scenario, batch)


def _noise(plant: PlantConfig, seeds: np.ndarray, steps: int
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """v_0 (S,), w (S, N, 3) and v (S, N) of every seed, each from its own generator."""
    v0 = np.empty(len(seeds))
    process_noise = np.empty((len(seeds), steps, 3))
    measurement_noise = np.empty((len(seeds), steps))
    for row, seed in enumerate(seeds):
        v0[row], process_noise[row], measurement_noise[row] = noise_table(
            np.random.default_rng(int(seed)), plant, steps)
    return v0, process_noise, measurement_noise


def _empty_result(scenario: Scenario, ctrl: Controller, seeds: np.ndarray, steps: int
                  ) -> SimResult:
    """The result's arrays, to be filled step by step (ψ and the set-point already known)."""
    batch = len(seeds)
    offsets = scan_offsets_rad(scenario.scan)
    return SimResult(
        controller=ctrl.name, seeds=seeds, sample_period_s=scenario.sample_period_s,
        truth=np.empty((batch, steps + 1, 3)), estimate=np.empty((batch, steps + 1, 3)),
        covariance=np.empty((batch, steps + 1, 3, 3)), vd=np.empty((batch, steps + 1)),
        psi_rad=np.array([scan_offset_rad(offsets, k) for k in range(steps + 1)]),
        setpoint_rad=np.array([scenario.setpoint.value_at(k) for k in range(steps + 1)]),
        command=np.empty((batch, steps)), raw_command=np.empty((batch, steps)),
        violated=np.zeros((batch, steps), dtype=bool),
        clipped=np.zeros((batch, steps), dtype=bool), compute_time_s=np.empty((batch, steps)))


def simulate(scenario: Scenario, controller: str | Controller | None = None,
             seeds: Sequence[int] | None = None, steps: int | None = None,
             vd_fault: VdFault | None = None, progress: ProgressCallback | None = None,
             keep_diagnostics: bool = False) -> SimResult:
    """Run the closed loop for each seed.

    Parameters
    ----------
    scenario : Scenario
        Plant, scan, estimator, controller gains, set-point schedule.
    controller : str or Controller, optional
        A registry name (default ``scenario.controller.name``) or a built controller whose
        batch size equals the number of seeds.
    seeds : sequence of int, optional
        One generator ``numpy.random.default_rng(seed)`` per run (default ``[scenario.seed]``).
    steps : int, optional
        N (default ``scenario.steps``).
    vd_fault : callable, optional
        ``vd_fault(k, vd) -> vd`` alters the measured samples of step k (fault injection).
    progress : callable, optional
        ``progress(k, N)`` called every 10 % of the run.
    keep_diagnostics : bool
        Keep the controller's per-step diagnostics (single runs, benchmarks).
    """
    seeds = np.asarray([scenario.seed] if seeds is None else list(seeds), dtype=int)
    batch = len(seeds)
    n_steps = scenario.steps if steps is None else int(steps)
    ctrl = _controller(scenario, controller, batch)
    ctrl.reset()
    v0, process_noise, measurement_noise = _noise(scenario.plant, seeds, n_steps)
    r = _empty_result(scenario, ctrl, seeds, n_steps)
    psi, setpoint = r.psi_rad, r.setpoint_rad
    ekf = ScanningEkf(scenario.estimator, batch)
    r.truth[:, 0] = np.asarray(scenario.plant.initial_state)
    r.vd[:, 0] = measure(r.truth[:, 0], psi[0], v0)
    if vd_fault is not None:
        r.vd[:, 0] = vd_fault(0, r.vd[:, 0].copy())
    ekf.first_sample(r.vd[:, 0], psi[0])
    r.estimate[:, 0], r.covariance[:, 0] = ekf.x, ekf.P
    reference = np.zeros((batch, 2))
    report_every = max(1, n_steps // 10)
    dt = scenario.sample_period_s
    for k in range(n_steps):
        reference[:, 0] = setpoint[k]                                     # step 1: u_k
        started = time.perf_counter()
        out = ctrl.compute(round_trip_state(ekf.x, dt), reference)   # estimate topic
        r.compute_time_s[:, k] = (time.perf_counter() - started) / batch
        r.command[:, k], r.raw_command[:, k] = out.command, out.raw
        r.violated[:, k], r.clipped[:, k] = out.violated, out.clipped
        for status in out.status:
            r.status_counts[status] = r.status_counts.get(status, 0) + 1
        if keep_diagnostics:
            r.diagnostics.append(out.diagnostics)
        applied = round_trip(r.command[:, k], PER_S2, dt)                 # command topic
        r.truth[:, k + 1] = propagate(r.truth[:, k], applied,             # step 2: eq. 18
                                      process_noise[:, k])
        r.vd[:, k + 1] = measure(r.truth[:, k + 1], psi[k + 1],           # step 3: eq. 19
                                 measurement_noise[:, k])
        if vd_fault is not None:
            r.vd[:, k + 1] = vd_fault(k + 1, r.vd[:, k + 1].copy())
        ekf.step(round_trip(applied, PER_S2, dt), r.vd[:, k + 1],         # step 4: eq. 23–32
                 psi[k + 1])                                              # (photodiode topic)
        r.estimate[:, k + 1], r.covariance[:, k + 1] = ekf.x, ekf.P
        if progress is not None and ((k + 1) % report_every == 0 or k + 1 == n_steps):
            progress(k + 1, n_steps)
    r.ekf_rejections = ekf.rejections.copy()
    r.ekf_predict_only = ekf.predict_only_steps.copy()
    return r
