"""The anchor's own simulation, re-written vectorised, driving our anchor agents through robot_io.

Solanki, Bopardikar, Tan (TMECH) evaluate their EKF alignment in a MATLAB simulation
(``pratapbhanusolanki/tmech2021``: ``Fig8-Simulation/MultitDistanceSimulation.m``,
``Fig9-Simulation/MultiSpeedSimulation.m``, ``Fig7-Simulation/Dependencies/NodeEKF.m``). This
tool is a small, faithful driver of *their* model (docs/anchor.md, section 4), not our field
world: two robots at the same height on a line, each with a two-axis gimbal that reaches its
commanded angles within the iteration, a photodiode voltage

    y = max(0, Ad g(psi_rx) h(psi_tx) exp(-c d) / d^2 + N(0, sigma^2)),
    g(psi) = exp(-(psi / 15 deg)^2),  h(psi) = exp(-(psi / 11 deg)^2),  Ad = 3 V m^2,
    c = 1/36 per m,  sigma = 5.15e-4 V,

psi_rx the angle between the receiver's boresight (scan included) and the line of sight,
psi_tx that of the other robot's LED; their initial-offset draws (one robot's offset is a pure
elevation of 10 (cos t + sin t) degrees, the other's 10 degrees in direction t', drawn once per
run and reused at every distance or speed) and their protocol (error = net_angle, the angle
between boresight and LOS, averaged over the last 20 % of the run and over both robots).

It prints and plots our re-implementation of their EKF (``uwoc_ros.core.control.anchor``) and
extremum seeking (``uwoc_ros.core.control.extremum_seeking``) against the curves of their data
files, side by side on the same initial draws, with the scan-centre error and the throughput.

Usage: ``python benchmarks/anchor_reference.py [--runs 1000] [--speed-runs 1000] [--quick]``
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import sys
import time

import numpy as np

from uwoc_ros.core.control.anchor import AnchorAgent, AnchorConfig
from uwoc_ros.core.control.anchor_world import (  # noqa: F401 (initial_pointing: ours_in_world)
    TheirModel,
    TheirWorld,
    initial_pointing,
    their_to_ours,
)
from uwoc_ros.core.control.extremum_seeking import (
    DITHER_STEP_DEG,
    ExtremumSeekingAgent,
    ExtremumSeekingConfig,
)
from uwoc_ros.core.control.gimbal_frames import (
    angle_between,
    boresight,
    centre_frame_angles,
)
from uwoc_ros.core.control.scanning_agent import ScanningAgent, ScanningAgentConfig
from uwoc_ros.core.estimation.field_ekf import (
    E_AZ,
    E_EL,
    F_AZ,
    F_EL,
    STATIC_PARAMETERS,
    THETA,
    THETA_OTHER,
)
from uwoc_ros.core.estimation.pcrb import (
    joint_angle_bound_rad,
    joint_information,
    nis_band,
    own_angle_bound_rad,
    sample_information,
)

ROOT = Path(__file__).resolve().parents[1]

# Their published curves (SimMultidistanceData.mat, SimMultiSpeedData.mat), degrees.
PUBLISHED_DISTANCES_M = (0.92, 1.38, 1.84, 2.30, 2.76, 3.22, 3.68, 4.14, 4.60, 5.06)
PUBLISHED_EKF_DEG = (0.8991, 0.9076, 0.9112, 0.9157, 1.2637, 1.4504, 1.9189, 2.5085, 3.7663,
                     5.1659)
PUBLISHED_ES_DEG = (28.2504, 7.8639, 3.6761, 3.0000, 3.0000, 3.0000, 3.0000, 2.9999, 3.0027,
                    3.0339)
PUBLISHED_SPEEDS_CM_S = tuple(round(0.1 * i, 1) for i in range(14))
PUBLISHED_SPEED_EKF_DEG = (0.9982, 1.1960, 1.5834, 1.9657, 2.3708, 2.8765, 3.4510, 4.8410,
                           6.3751, 7.7554, 9.5190, 12.7324, 16.0567, 19.5107)
PUBLISHED_SPEED_ES_DEG = (2.9999, 3.0031, 3.0100, 3.0201, 3.0337, 3.0502, 3.0699, 3.0921,
                          3.1166, 3.1436, 3.1724, 3.2036, 3.2369, 3.2726)
#: The definition-of-done points (issue 15) and the tolerance.
CHECK_DISTANCES_M = (0.92, 2.30, 3.68, 5.06)
CHECK_SPEEDS_CM_S = (0.5, 1.0)
#: Runs behind their speed curve (MultiSpeedSimulation.m: num_MC = 100, one shared draw).
PUBLISHED_SPEED_RUNS = 100
TOLERANCE = 0.10
#: A run diverged if a robot's error stays above this throughout the scored window (issue 15).
DIVERGENCE_DEG = 20.0
#: An independent re-implementation's scan-centre error (ANCHORS.md), degrees.
QUOTED_CENTRE_DEG = {0.92: (0.06, 0.09), 2.30: (0.06, 0.09), 3.68: (0.43, 0.43),
                     5.06: (4.1, 4.1)}


@dataclass
class SweepResult:
    """Per-run errors of one agent pair over one batch (degrees)."""

    net_angle_deg: np.ndarray        # (R,) mean over the last 20 % and both robots
    centre_error_deg: np.ndarray     # (R,) the same for the scan centre
    agent_time_s: float
    loop_time_s: float
    robot_steps: int
    centre_rms_deg: np.ndarray | None = None     # (2, R) RMS scan-centre error, last 20 %
    diverged: np.ndarray | None = None           # (R,) either robot > 20 deg throughout
    estimator: dict | None = None                # our estimator's honesty figures


class EstimatorRecorder:
    """Our estimator's figures over the scored window: NIS, gating, PCRB (static), searches.

    The PCRB (``estimation.pcrb``) accumulates each robot's own-signal Fisher information about
    [theta, e, f], and the joint information of both robots' samples about [theta, theta', e,
    f] (ours fuses the other's sample), at the *true* values (ln of the channel, the LOS in
    both centre frames, the scan flown), from the estimator's prior; the bound before sample k
    bounds the estimate that set the centre scored at sample k.
    """

    def __init__(self, agents: tuple, runs: int, model: TheirModel) -> None:
        cfg = agents[0].config.ekf
        self.agents = agents
        self.model = model
        p0 = agents[0].ekf.prior_variances()
        prior = p0[list(STATIC_PARAMETERS)]
        self.information = np.zeros((2, runs, 5, 5))
        self.information[:] = np.diag(1.0 / prior)
        joint_prior = p0[[THETA, THETA_OTHER, E_AZ, E_EL, F_AZ, F_EL]]
        self.joint = np.zeros((2, runs, 6, 6))
        self.joint[:] = np.diag(1.0 / joint_prior)
        self.bound2 = np.zeros((2, runs))
        self.joint_bound2 = np.zeros((2, runs))
        self.nis_sum = np.zeros((2, runs))
        self.nis_count = np.zeros((2, runs))
        self.widths = (cfg.receiver_width_rad, cfg.led_width_rad)

    def record(self, world: TheirWorld, centre: np.ndarray, los: np.ndarray,
               scored: bool) -> None:
        """Before the agents step on sample k: the bound, then sample k's information."""
        if scored:
            for i in range(2):
                self.bound2[i] += own_angle_bound_rad(self.information[i]) ** 2
                self.joint_bound2[i] += joint_angle_bound_rad(self.joint[i]) ** 2
        heading = boresight(world.gimbal_rad)
        theta = np.log(world.last_channel_v)
        e = [centre_frame_angles(centre[i], los[i]) for i in range(2)]
        s = [centre_frame_angles(centre[i], heading[i]) for i in range(2)]
        own = [sample_information(theta[i], e[i], s[i], e[j], s[j], self.model.noise_std_v,
                                  *self.widths) for i, j in ((0, 1), (1, 0))]
        for i, j in ((0, 1), (1, 0)):
            self.information[i] += own[i]
            self.joint[i] += joint_information(own[i], own[j])

    def after_step(self, scored: bool) -> None:
        """After the agents stepped: their NIS of this sample."""
        if scored:
            for i, agent in enumerate(self.agents):
                for used, nis in ((agent.ekf.updated, agent.ekf.nis),
                                  (agent.ekf.updated_other, agent.ekf.nis_other)):
                    self.nis_sum[i] += np.where(used, nis, 0.0)
                    self.nis_count[i] += used

    def summary(self, scored_steps: int) -> dict:
        """Per-run figures (arrays over robots and runs)."""
        count = np.maximum(self.nis_count, 1)
        low, high = nis_band(count)
        mean_nis = self.nis_sum / count
        return {'bound_rms_rad': np.sqrt(self.bound2 / scored_steps),
                'joint_bound_rms_rad': np.sqrt(self.joint_bound2 / scored_steps),
                'mean_nis': mean_nis, 'nis_in_band': (mean_nis >= low) & (mean_nis <= high)
                & (self.nis_count > 0),
                'gated': np.stack([a.ekf.gated for a in self.agents]),
                'skipped': np.stack([a.ekf.skipped for a in self.agents]),
                'searches': np.stack([a.searches for a in self.agents]),
                'observability': np.stack([a.observability for a in self.agents]),
                'radius_rad': np.stack([a.scan_radius_rad for a in self.agents])}


def run_batch(agents: tuple, world: TheirWorld, iterations: int, label: str,
              progress: bool = True) -> SweepResult:
    """Drive both agents through ``iterations`` of their world; errors over the last 20 %."""
    runs = world.runs
    for agent in agents:
        agent.reset(runs)
    first_scored = int(round(iterations * 4 / 5))
    net_sum = np.zeros((2, runs))
    centre_sum = np.zeros((2, runs))
    centre_sq = np.zeros((2, runs))
    net_min = np.full((2, runs), np.inf)
    centre = world.gimbal_rad.copy()
    recorder = (EstimatorRecorder(agents, runs, world.model)
                if isinstance(agents[0], ScanningAgent) else None)
    messages = None
    agent_time = 0.0
    started = time.perf_counter()
    for step in range(iterations):
        observations, psi_rx, los = world.sense(step, messages)
        scored = step >= first_scored
        if scored:
            net_sum += psi_rx
            centre_error = angle_between(boresight(centre), los)
            centre_sum += centre_error
            centre_sq += centre_error ** 2
            net_min = np.minimum(net_min, psi_rx)
        if recorder is not None:
            recorder.record(world, centre, los, scored)
        tick = time.perf_counter()
        actions = [agent.step(obs) for agent, obs in zip(agents, observations)]
        agent_time += time.perf_counter() - tick
        if recorder is not None:
            recorder.after_step(scored)
        messages = [a.tx_message for a in actions]
        commands = np.stack([a.gimbal_command for a in actions])
        centre = commands - np.stack([a.scan_offset_rad for a in actions])
        world.actuate(commands)
        if progress and (step % 10 == 0 or step == iterations - 1):
            _bar(label, step + 1, iterations, started)
    loop_time = time.perf_counter() - started
    scored_steps = iterations - first_scored
    return SweepResult(net_angle_deg=np.degrees(net_sum.mean(axis=0) / scored_steps),
                       centre_error_deg=np.degrees(centre_sum.mean(axis=0) / scored_steps),
                       agent_time_s=agent_time, loop_time_s=loop_time,
                       robot_steps=2 * runs * iterations,
                       centre_rms_deg=np.degrees(np.sqrt(centre_sq / scored_steps)),
                       diverged=(net_min > math.radians(DIVERGENCE_DEG)).any(axis=0),
                       estimator=None if recorder is None else recorder.summary(scored_steps))


def _bar(label: str, done: int, total: int, started: float) -> None:
    width = 30
    filled = int(width * done / total)
    elapsed = time.perf_counter() - started
    eta = elapsed / done * (total - done)
    sys.stderr.write(f'\r  {label:<28} [{"#" * filled}{"." * (width - filled)}] '
                     f'{done}/{total}  {elapsed:5.1f} s  eta {eta:5.1f} s')
    if done == total:
        sys.stderr.write('\n')
    sys.stderr.flush()


def anchor_pair() -> tuple[AnchorAgent, AnchorAgent]:
    """Their rover (scan slot 0) and elevator (slot 1)."""
    return AnchorAgent(AnchorConfig(scan_slot=0)), AnchorAgent(AnchorConfig(scan_slot=1))


def ours_pair() -> tuple[ScanningAgent, ScanningAgent]:
    """Our scanning estimator + P controller on both robots (orthogonal scan slots 0 and 1)."""
    return ScanningAgent(ScanningAgentConfig(scan_slot=0)), ScanningAgent(
        ScanningAgentConfig(scan_slot=1))


def es_pair() -> tuple[ExtremumSeekingAgent, ExtremumSeekingAgent]:
    """Their rover (120-degree dither step) and elevator (90 degrees)."""
    return tuple(ExtremumSeekingAgent(ExtremumSeekingConfig(
        dither_step_rad=math.radians(step))) for step in DITHER_STEP_DEG)


#: The agent pairs of the anchor's reproduction: name, factory, noise stream (same stream =
#: same noise samples).
ANCHOR_PAIRS = (('anchor EKF', anchor_pair, 0), ('extremum seeking', es_pair, 1))


def sweep(kind: str, points: np.ndarray, runs: int, theta_deg: np.ndarray, iterations: int,
          amplitude_deg: float, draws: str, seed: int, progress: bool,
          pairs: tuple = ANCHOR_PAIRS, deliver_messages: bool = True
          ) -> dict[str, SweepResult]:
    """One batch of len(points) x runs runs per agent pair, on the same initial draws.

    ``kind='distance'``: ``points`` are scale factors (distance 2.3 m x scale), static;
    ``kind='speed'``: scale 1 and ``points`` are net speeds (cm/s), the rover moving up and the
    elevator sideways at speed / sqrt(2) each (their del_y, del_z).
    """
    model = TheirModel()
    count = len(points)
    repeat = np.repeat(np.asarray(points, dtype=float), runs)
    theta = np.tile(theta_deg, (1, count))
    scale = repeat if kind == 'distance' else np.ones_like(repeat)
    positions, angles = initial_pointing(scale, theta, amplitude_deg, draws)
    velocity = np.zeros_like(positions)
    if kind == 'speed':
        per_axis = 0.01 * repeat / math.sqrt(2.0)
        velocity[0, :, 2] = per_axis            # their rover: + their y (up) = our +z
        velocity[1, :, 1] = -per_axis           # their elevator: + their z = our -y
    results = {}
    for name, factory, stream in pairs:
        world = TheirWorld(model, positions, angles, velocity,
                           np.random.default_rng([seed, stream, 0 if kind == 'distance' else 1]))
        world.deliver_messages = deliver_messages
        results[name] = run_batch(factory(), world, iterations, f'{kind}: {name}', progress)
    return results


def _their_sized_means(per_run: np.ndarray, size: int, seed: int,
                       resamples: int = 4000) -> np.ndarray:
    """Means over ``size`` runs drawn without replacement, the same runs at every point.

    Parameters
    ----------
    per_run : ndarray, shape (P, N)
        Per-run errors at P points, run j sharing its initial draw across the points.

    Returns
    -------
    ndarray, shape (resamples, P)
    """
    rng = np.random.default_rng([seed, 7])
    count = per_run.shape[1]
    size = min(size, count)
    picks = np.argsort(rng.random((resamples, count)), axis=1)[:, :size]
    return per_run[:, picks].mean(axis=2).T


def _per_point(values: np.ndarray, count: int) -> np.ndarray:
    return values.reshape(count, -1)


def _verdict(ours: float, published: float) -> str:
    return 'pass' if abs(ours / published - 1.0) <= TOLERANCE else 'FAIL'


def main(argv: list[str] | None = None) -> int:
    """Run both sweeps, print the tables, write JSON and PNG; exit 1 if a check fails."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=1000, help='runs per distance (theirs 1000)')
    parser.add_argument('--speed-runs', type=int, default=2000,
                        help='runs per speed (theirs 100, one shared draw)')
    parser.add_argument('--draws', choices=('published', 'uniform'), default='published',
                        help='initial offsets: their draws, or 10 deg random on both robots')
    parser.add_argument('--seed', type=int, default=2021)
    parser.add_argument('--quick', action='store_true', help='100 runs per point')
    parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results'))
    parser.add_argument('--figure', help='also write the PNG here (e.g. docs/figures/...)')
    parser.add_argument('--no-progress', action='store_true')
    args = parser.parse_args(argv)
    if args.quick:
        args.runs = args.speed_runs = 100
    if args.runs < 2 or args.speed_runs < 2:
        parser.error('--runs and --speed-runs must be >= 2')
    progress = not args.no_progress
    load_before = os.getloadavg()
    rng = np.random.default_rng(args.seed)
    scales = np.round(0.2 * np.arange(2, 12), 10)
    theta = rng.uniform(0.0, 360.0, size=(2, args.runs))
    distance = sweep('distance', scales, args.runs, theta, 300, 10.0, args.draws, args.seed,
                     progress)
    theta_speed = rng.uniform(0.0, 360.0, size=(2, args.speed_runs))
    speed = sweep('speed', np.array(PUBLISHED_SPEEDS_CM_S), args.speed_runs, theta_speed, 200,
                  8.0, args.draws, args.seed, progress)
    load_after = os.getloadavg()
    report = _report(args, scales, distance, speed, load_before, load_after)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'anchor_reference.json').write_text(json.dumps(report['json'], indent=1))
    (out / 'anchor_reference.md').write_text(report['markdown'])
    print(report['markdown'])
    figures = [out / 'anchor_reference.png'] + ([Path(args.figure)] if args.figure else [])
    _plot(report['json'], figures)
    for path in figures:
        print(f'wrote {path}', file=sys.stderr)
    return 0 if report['passed'] else 1


def _distance_rows(distances: list[float], ekf: np.ndarray, centre: np.ndarray,
                   es: np.ndarray) -> tuple[list[str], bool]:
    """The distance table's rows (ours against the published EKF and ES); whether every
    checked distance passes."""
    lines = []
    passed = True
    for j, d in enumerate(distances):
        mean = ekf[j].mean()
        se = ekf[j].std(ddof=1) / math.sqrt(ekf.shape[1])
        check = ''
        if any(abs(d - c) < 1e-6 for c in CHECK_DISTANCES_M):
            check = _verdict(mean, PUBLISHED_EKF_DEG[j])
            passed &= check == 'pass'
        lines.append(f'| {d:.2f} | {PUBLISHED_EKF_DEG[j]:.3f} | {mean:.3f} +- {se:.3f} | '
                     f'{mean / PUBLISHED_EKF_DEG[j]:.3f} | {check} | {centre[j].mean():.3f} | '
                     f'{PUBLISHED_ES_DEG[j]:.2f} | {es[j].mean():.2f} |')
    return lines, passed


def _speed_rows(sp: np.ndarray, sp_es: np.ndarray,
               seed: int) -> tuple[list[str], list[dict], bool, bool, bool]:
    """The speed table (header and rows) with the 100-run-means comparison; returns the
    lines, the per-speed rows for the JSON, and whether the checks pass (no FAIL), the
    published figures lie in the 95 % ranges, and every checked speed passes strictly."""
    # Their speed curve is one draw of 100 runs (starting angles shared by all speeds): the
    # distribution of such 100-run means under our runs, by resampling 100 runs at a time.
    subsets = _their_sized_means(sp, PUBLISHED_SPEED_RUNS, seed)
    lines = ['', '| speed (cm/s) | published EKF (100 runs) | ours | ours / published | check '
             '| ours, 100-run means: 95 % range | published at percentile | within +-10 % of '
             'published | published ES | ours ES |', '|---|---|---|---|---|---|---|---|---|---|']
    statistical = strict = passed = True
    speed_rows = []
    for j, v in enumerate(PUBLISHED_SPEEDS_CM_S):
        mean = sp[j].mean()
        se = sp[j].std(ddof=1) / math.sqrt(sp.shape[1])
        published = PUBLISHED_SPEED_EKF_DEG[j]
        low, high = np.percentile(subsets[:, j], [2.5, 97.5])
        percentile = 100.0 * np.mean(subsets[:, j] <= published)
        within = 100.0 * np.mean(np.abs(subsets[:, j] / published - 1.0) <= TOLERANCE)
        check = ''
        if any(abs(v - c) < 1e-6 for c in CHECK_SPEEDS_CM_S):
            consistent = bool(low <= published <= high)
            check = _verdict(mean, published)
            if check != 'pass' and consistent:
                check = 'consistent'
            strict &= check == 'pass'
            statistical &= consistent
            passed &= check != 'FAIL'
        speed_rows.append({'speed_cm_s': v, 'range_100_deg': [low, high],
                           'published_percentile': percentile, 'within_tolerance_pct': within})
        lines.append(f'| {v:.1f} | {published:.3f} | {mean:.3f} +- {se:.3f} | '
                     f'{mean / published:.3f} | {check} | {low:.2f}-{high:.2f} | '
                     f'{percentile:.0f} % | {within:.0f} % | {PUBLISHED_SPEED_ES_DEG[j]:.2f} | '
                     f'{sp_es[j].mean():.2f} |')
    return lines, speed_rows, passed, statistical, strict


def _report(args, scales, distance, speed, load_before, load_after) -> dict:
    n_d = len(scales)
    n_s = len(PUBLISHED_SPEEDS_CM_S)
    ekf = _per_point(distance['anchor EKF'].net_angle_deg, n_d)
    centre = _per_point(distance['anchor EKF'].centre_error_deg, n_d)
    es = _per_point(distance['extremum seeking'].net_angle_deg, n_d)
    es_centre = _per_point(distance['extremum seeking'].centre_error_deg, n_d)
    sp = _per_point(speed['anchor EKF'].net_angle_deg, n_s)
    sp_es = _per_point(speed['extremum seeking'].net_angle_deg, n_s)
    distances = [round(2.3 * s, 2) for s in scales]
    lines = [f'# The anchor re-implemented, in their simulation ({args.draws} initial draws)', '',
             f'Distance sweep: {args.runs} runs per distance, 300 iterations of 0.5 s, 10 deg '
             f'offsets; speed sweep: {args.speed_runs} runs per speed at 2.3 m, 200 '
             'iterations, 8 deg. Error = mean net_angle over the last 20 % and both robots '
             '(degrees); +-: standard error of our mean over runs.', '',
             '| distance (m) | published EKF | ours | ours / published | check | scan-centre '
             '(ours) | published ES | ours ES |',
             '|---|---|---|---|---|---|---|---|']
    rows, passed = _distance_rows(distances, ekf, centre, es)
    lines += rows
    rows, speed_rows, speed_passed, statistical, strict = _speed_rows(sp, sp_es, args.seed)
    lines += rows
    passed &= speed_passed
    lines += ['', '| scan-centre error (deg) | ours | independent re-implementation |',
              '|---|---|---|']
    for d, (lo, hi) in QUOTED_CENTRE_DEG.items():
        j = distances.index(d)
        quoted = f'{lo:.2f}' if lo == hi else f'{lo:.2f}-{hi:.2f}'
        lines.append(f'| {d:.2f} m | {centre[j].mean():.3f} | {quoted} |')
    ekf_run = distance['anchor EKF']
    lines += ['', f'Extremum seeking: {es[3].mean():.2f} deg static at 2.30 m (published 3.00), '
              f'{es[0].mean():.2f} deg at 0.92 m (published 28.25); its scan-centre error at '
              f'2.30 m: {es_centre[3].mean():.3f} deg.', '',
              '| throughput (distance sweep, anchor EKF pair) | robot-steps/s |', '|---|---|',
              f'| agents alone ({ekf_run.robot_steps} robot-steps in {ekf_run.agent_time_s:.2f} s)'
              f' | {ekf_run.robot_steps / ekf_run.agent_time_s:,.0f} |',
              f'| agents + their world ({ekf_run.loop_time_s:.2f} s) | '
              f'{ekf_run.robot_steps / ekf_run.loop_time_s:,.0f} |', '',
              f'Load average before / after: {load_before[0]:.2f} / {load_after[0]:.2f} '
              f'({os.cpu_count()} CPUs). Checks (+-{TOLERANCE:.0%} at '
              f'{", ".join(f"{d:.2f}" for d in CHECK_DISTANCES_M)} m and '
              f'{", ".join(f"{v:.1f}" for v in CHECK_SPEEDS_CM_S)} cm/s): '
              f'{"all pass" if passed else "FAILED"} ("consistent": outside +-10 % of our '
              'many-run mean but inside the 95 % range of 100-run means of ours, the size of '
              'their speed sweep); the published speed figures at '
              f'{", ".join(f"{v:.1f}" for v in CHECK_SPEEDS_CM_S)} cm/s '
              f'{"lie" if statistical else "do NOT lie"} within the 95 % range of 100-run '
              'means of ours (their curve is one draw of 100 runs).', '']
    data = {'draws': args.draws, 'runs': args.runs, 'speed_runs': args.speed_runs,
            'seed': args.seed, 'distances_m': distances,
            'published_ekf_deg': PUBLISHED_EKF_DEG, 'ours_ekf_deg': ekf.mean(axis=1).tolist(),
            'ours_ekf_se_deg': (ekf.std(axis=1, ddof=1) / math.sqrt(ekf.shape[1])).tolist(),
            'ours_centre_deg': centre.mean(axis=1).tolist(),
            'published_es_deg': PUBLISHED_ES_DEG, 'ours_es_deg': es.mean(axis=1).tolist(),
            'ours_es_centre_deg': es_centre.mean(axis=1).tolist(),
            'speeds_cm_s': PUBLISHED_SPEEDS_CM_S, 'published_speed_ekf_deg':
            PUBLISHED_SPEED_EKF_DEG, 'ours_speed_ekf_deg': sp.mean(axis=1).tolist(),
            'ours_speed_ekf_se_deg': (sp.std(axis=1, ddof=1) / math.sqrt(sp.shape[1])).tolist(),
            'published_speed_es_deg': PUBLISHED_SPEED_ES_DEG,
            'ours_speed_es_deg': sp_es.mean(axis=1).tolist(),
            'agent_robot_steps_per_s': ekf_run.robot_steps / ekf_run.agent_time_s,
            'loop_robot_steps_per_s': ekf_run.robot_steps / ekf_run.loop_time_s,
            'speed_100_run_means': speed_rows, 'load_before': load_before,
            'load_after': load_after, 'passed': bool(passed),
            'speed_consistent_with_100_run_draw': bool(statistical),
            'speed_strict_pass': bool(strict)}
    return {'markdown': '\n'.join(lines), 'json': data, 'passed': passed}


def _plot(data: dict, paths: list[Path]) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    ax = axes[0]
    d = data['distances_m']
    ax.plot(d, data['published_ekf_deg'], 'ko-', label='published EKF (their data)')
    ax.errorbar(d, data['ours_ekf_deg'], yerr=data['ours_ekf_se_deg'], fmt='s--', color='C0',
                label='ours of it')
    ax.plot(d, data['ours_centre_deg'], 'v:', color='C2', label='ours: scan-centre error')
    ax.fill_between(d, np.multiply(data['published_ekf_deg'], 1 - TOLERANCE),
                    np.multiply(data['published_ekf_deg'], 1 + TOLERANCE), color='0.85',
                    label='published +-10 %')
    ax.set_xlabel('distance (m)')
    ax.set_ylabel('mean error, last 20 % (deg)')
    ax.set_title('EKF, static, distance sweep')
    ax.legend(fontsize=8)
    ax = axes[1]
    v = data['speeds_cm_s']
    ax.plot(v, data['published_speed_ekf_deg'], 'ko-', label='published EKF (their data)')
    ax.errorbar(v, data['ours_speed_ekf_deg'], yerr=data['ours_speed_ekf_se_deg'], fmt='s--',
                color='C0', label='ours of it')
    ax.fill_between(v, np.multiply(data['published_speed_ekf_deg'], 1 - TOLERANCE),
                    np.multiply(data['published_speed_ekf_deg'], 1 + TOLERANCE), color='0.85',
                    label='published +-10 %')
    ranges = np.array([row['range_100_deg'] for row in data['speed_100_run_means']])
    ax.plot(v, ranges[:, 0], ':', color='C0', lw=1)
    ax.plot(v, ranges[:, 1], ':', color='C0', lw=1, label='ours: 95 % of 100-run means')
    ax.set_xlabel('relative speed (cm/s), 2.3 m')
    ax.set_title('EKF, speed sweep')
    ax.legend(fontsize=8)
    ax = axes[2]
    ax.semilogy(d, data['published_es_deg'], 'ko-', label='published ES, distance')
    ax.semilogy(d, data['ours_es_deg'], 's--', color='C1', label='ours of it, distance')
    ax.semilogy(np.multiply(v, 0) + d[3], data['ours_speed_es_deg'], 'x', color='C3',
                label='ours of it, 2.3 m, all speeds')
    ax.set_xlabel('distance (m)')
    ax.set_title('extremum seeking (3 deg dither)')
    ax.legend(fontsize=8)
    fig.suptitle(f"The anchor re-implemented in their simulation ({data['draws']} draws, "
                 f"{data['runs']} / {data['speed_runs']} runs per point)")
    save_figure(fig, paths)


def save_figure(fig, paths) -> None:
    """Lay ``fig`` out, write it to every path (folders made) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    for path in paths:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
