"""Aligning a decoded bag by step: every message about sample k lands in row k.

Every message about sample k carries ``t_k = t_0 + k Δ``, so the step index of a message is
``round((stamp − t_0) / Δ)`` (:mod:`uwoc_ros.contract.topics`). :func:`align` turns the
series of :mod:`.read` into the per-step arrays :func:`uwoc_ros.core.scoring.score_run` needs
(one formula, one place): estimate, truth, photodiode, commands, the set-point in effect, in
the paper's per-step units (the topics carry SI units: :func:`to_step_units`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import math

import numpy as np

from uwoc_ros.analysis.score.read import BagData, TopicSeries
from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract import topics as contract
from uwoc_ros.contract.topics import NS_PER_S
from uwoc_ros.core.schema import Scenario
from uwoc_ros.core.scoring import longest_run
from uwoc_ros.params import load_scenario

#: Topics whose stamps give the samples (N + 1 of them).
SAMPLE_TOPICS = (contract.ESTIMATE.name, contract.TRUTH.name, contract.PHOTODIODE.name)
#: Topics whose gaps are reported (``missing_messages``): the samples, the commands and the
#: transmitter's motion report (one per sample: a restarted transmitter leaves a gap).
GAP_TOPICS = (*SAMPLE_TOPICS, contract.COMMAND.name, contract.TRANSMITTER_MOTION.name)
#: Topics with one message per command (steps 0 … N − 1); the others of GAP_TOPICS: 0 … N.
COMMAND_TOPICS = (contract.COMMAND.name,)
#: A stamp farther than this fraction of Δ from the sample grid t_0 + k Δ is not the run's.
GRID_TOLERANCE = 0.25
#: Stamps beyond this many runs' lengths after the run's end are not the run's either.
FAR_AFTER_RUNS = 2


def infer_sample_period(series: TopicSeries) -> float | None:
    """Median difference of the distinct stamps of a topic, in seconds."""
    stamps = np.unique(series.stamps_ns)
    if len(stamps) < 2:
        return None
    return float(np.median(np.diff(stamps))) / NS_PER_S


def step_indices(stamps_ns: np.ndarray, start_ns: int, sample_period_s: float) -> np.ndarray:
    """Step index of each stamp, ``round((stamp − t0) / Δ)`` (vectorised)."""
    return np.rint((np.asarray(stamps_ns) - start_ns) / (sample_period_s * NS_PER_S)).astype(
        np.int64)


def place(steps: np.ndarray, values: np.ndarray, length: int) -> np.ndarray:
    """Values by step (NaN where missing; the last message of a step wins; out of range
    dropped)."""
    values = np.asarray(values, dtype=float)
    out = np.full((length,) + values.shape[1:], np.nan)
    keep = (steps >= 0) & (steps < length)
    out[steps[keep]] = values[keep]
    return out


def forward_fill(steps: np.ndarray, values: np.ndarray, length: int,
                 default: float = math.nan) -> np.ndarray:
    """A piecewise-constant signal in effect from each message's step on."""
    out = np.full(length, default, dtype=float)
    order = np.argsort(steps, kind='stable')
    for step, value in zip(steps[order], np.asarray(values, dtype=float)[order]):
        out[max(int(step), 0):] = value
    return out


def gap_report(steps: np.ndarray, first: int = 0, last: int | None = None) -> dict[str, int]:
    """Missing and duplicated steps of one topic between ``first`` and ``last``.

    Returns ``count``, ``first_step``, ``last_step``, ``missing`` (steps absent inside
    ``first … last``), ``gaps`` (runs of missing steps), ``longest_gap`` and ``duplicates``.
    """
    steps = np.asarray(steps, dtype=np.int64)
    if steps.size == 0:
        return {'count': 0, 'first_step': -1, 'last_step': -1, 'missing': 0, 'gaps': 0,
                'longest_gap': 0, 'duplicates': 0}
    unique = np.unique(steps)
    last = int(unique[-1]) if last is None else last
    inside = unique[(unique >= first) & (unique <= last)]
    present = np.zeros(last - first + 1, dtype=bool)
    present[inside - first] = True
    absent = ~present
    runs = int(np.count_nonzero(np.diff(np.concatenate([[0], absent.astype(np.int8)])) == 1))
    return {'count': int(steps.size), 'first_step': int(unique[0]), 'last_step': int(unique[-1]),
            'missing': int(absent.sum()), 'gaps': runs, 'longest_gap': longest_run(absent),
            'duplicates': int(steps.size - unique.size)}


def setpoint_by_step(series: TopicSeries, steps: np.ndarray, samples: int,
                     activation: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The x2 set-point r_k of every sample from the latched schedule messages.

    Each message is an entry in effect from its stamp's step on. With a ``revision`` field,
    a later revision replaces the schedule from the step at which it was published: the step
    after the last estimate logged before the revision's first message (``activation`` holds
    the estimate's log times and steps); without that information a revision applies from its
    own first entry on.
    """
    values = series.values[:, 0]
    if 'revision' not in series.labels:
        first = float(values[np.argmin(steps)])
        return forward_fill(steps, values, samples, default=first)
    revision = series.values[:, series.labels.index('revision')]
    out = np.full(samples, math.nan)
    for number in np.unique(revision):
        chosen = revision == number
        first = float(values[chosen][np.argmin(steps[chosen])])
        schedule = forward_fill(steps[chosen], values[chosen], samples, default=first)
        start = int(max(0, steps[chosen].min()))
        if activation is not None and series.log_times_ns is not None:
            log_times, estimate_steps = activation
            order = np.argsort(log_times, kind='stable')
            published = int(series.log_times_ns[chosen].min())
            index = int(np.searchsorted(log_times[order], published, side='right'))
            start = 0 if index == 0 else int(estimate_steps[order][index - 1]) + 1
        if number == revision.min():
            start = 0
        out[start:] = schedule[start:]
    return out


def run_start_ns(data: BagData, sample_period_s: float) -> int:
    """t_0: as ``transmitter/link`` records it when a sample is stamped there, else the first
    sample stamp of the largest group of sample stamps without a gap of 100 Δ or more (a
    foreign stamp 0 is not the run's start)."""
    stamps = np.unique(np.concatenate([data.series[name].stamps_ns for name in SAMPLE_TOPICS
                                       if name in data.series]))
    recorded = link_number(data.link, msgs.START_TIME_KEY)
    if recorded is not None and stamps.size and np.any(stamps == int(recorded)):
        return int(recorded)
    if stamps.size == 0:
        return 0
    breaks = np.flatnonzero(np.diff(stamps) >= 100 * sample_period_s * NS_PER_S) + 1
    groups = np.split(stamps, breaks)
    return int(max(groups, key=len)[0])


def foreign_stamps(stamps_ns: np.ndarray, start_ns: int, sample_period_s: float,
                   last_step: int | None = None) -> np.ndarray:
    """Which stamps are not of the run: before t_0, off the grid t_0 + k Δ, or (given the
    run's last step N) later than step N + FAR_AFTER_RUNS (N + 1)."""
    position = (np.asarray(stamps_ns) - start_ns) / (sample_period_s * NS_PER_S)
    foreign = (np.rint(position) < 0) | (np.abs(position - np.rint(position)) > GRID_TOLERANCE)
    if last_step is not None:
        foreign |= np.rint(position) > last_step + FAR_AFTER_RUNS * (last_step + 1)
    return foreign


def nonfinite_spans(values: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) steps of each run of rows holding a non-finite value (NaN rows of
    missing messages included: call it on the rows of messages present)."""
    bad = ~np.isfinite(np.asarray(values, dtype=float).reshape(len(values), -1)).all(axis=1)
    edges = np.flatnonzero(np.diff(np.r_[0, bad.astype(np.int8), 0]))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]


def format_spans(spans: list[tuple[int, int]], limit: int = 5) -> str:
    """``'100–120, 150'`` (the first ``limit`` spans, then how many more)."""
    parts = [f'{a}' if a == b else f'{a}–{b}' for a, b in spans[:limit]]
    if len(spans) > limit:
        parts.append(f'… {len(spans) - limit} more')
    return ', '.join(parts)


@dataclass
class RunArrays:
    """A bag aligned by step: what :func:`score_run` needs, plus context.

    ``estimate``, ``truth``, ``vd``, ``psi``, ``applied`` have N + 1 rows (samples 0 … N);
    ``command`` and ``raw_command`` N (u_k answers x̂_k); ``setpoint_rad`` N + 1.
    """

    steps: int
    sample_period_s: float
    start_ns: int
    estimate: np.ndarray
    command: np.ndarray
    raw_command: np.ndarray | None
    setpoint_rad: np.ndarray
    truth: np.ndarray | None = None
    vd: np.ndarray | None = None
    psi: np.ndarray | None = None
    applied: np.ndarray | None = None
    topic_gaps: dict[str, dict[str, int]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    controller_setpoint: np.ndarray | None = None
    schedule_setpoint: np.ndarray | None = None
    setpoint_source: str = ''
    foreign_stamps: dict[str, int] = field(default_factory=dict)
    nonfinite: dict[str, tuple[int, list[tuple[int, int]]]] = field(default_factory=dict)


def link_number(link: Mapping[str, str], key: str) -> float | None:
    """A number of ``transmitter/link`` (None when absent or not a number)."""
    try:
        return float(link[key])
    except (KeyError, TypeError, ValueError):
        return None


def sample_period(data: BagData, scenario: Scenario | None, notes: list[str]) -> float:
    """Δ: recorded on ``transmitter/link``, else the median stamp difference of the estimate,
    else the configuration's (noted)."""
    recorded = link_number(data.link, msgs.SAMPLE_PERIOD_KEY)
    if recorded:
        return recorded / NS_PER_S
    inferred = infer_sample_period(data.series[contract.ESTIMATE.name])
    if inferred is not None:
        notes.append(f'Δ = {inferred:g} s inferred from the estimate stamps')
        return inferred
    configured = (scenario or load_scenario()).sample_period_s
    notes.append(f'Δ = {configured:g} s from the configuration')
    return configured


def _drop_foreign_stamps(data: BagData, start_ns: int, sample_period_s: float
                         ) -> dict[str, int]:
    """Take the messages whose stamps are not the run's out of ``data.series``; their count
    per topic."""
    counts: dict[str, int] = {}
    last = None     # the last sample step on the grid
    for name in SAMPLE_TOPICS:
        if name in data.series:
            stamps = data.series[name].stamps_ns
            steps = step_indices(stamps, start_ns, sample_period_s)[
                ~foreign_stamps(stamps, start_ns, sample_period_s)]
            if steps.size:
                last = int(steps.max()) if last is None else max(last, int(steps.max()))
    for name, series in list(data.series.items()):
        foreign = foreign_stamps(series.stamps_ns, start_ns, sample_period_s, last)
        if foreign.any():
            counts[name] = int(foreign.sum())
            data.series[name] = series.select(~foreign)
    return counts


def _gap_reports(arrays: RunArrays, data: BagData, steps_of: Mapping[str, np.ndarray]) -> None:
    """Per gap topic: the gaps of its in-run steps (0 … N, commands 0 … N − 1), the messages
    after the run and those with foreign stamps, counted apart."""
    for name, steps in steps_of.items():
        if name not in GAP_TOPICS:
            continue
        last = arrays.steps - 1 if name in COMMAND_TOPICS else arrays.steps
        report = gap_report(steps[steps <= last])
        report['after_run'] = int(np.count_nonzero(steps > last))
        report['foreign_stamps'] = arrays.foreign_stamps.get(name, 0)
        arrays.topic_gaps[data.series[name].topic] = report


def _samples_and_commands(data: BagData, sample_period_s: float, notes: list[str]
                          ) -> tuple[RunArrays, dict[str, np.ndarray]]:
    """The arrays of the samples (estimate, truth, photodiode) and of the commands."""
    start_ns = run_start_ns(data, sample_period_s)
    foreign = _drop_foreign_stamps(data, start_ns, sample_period_s)
    series = data.series
    for name in (contract.ESTIMATE.name, contract.COMMAND.name):
        if series[name].stamps_ns.size == 0:
            raise ValueError(f'bag {data.path}: topic {series[name].topic} has no message '
                             'with a stamp of the run')
    steps_of = {name: step_indices(s.stamps_ns, start_ns, sample_period_s)
                for name, s in series.items()}
    # N: commands the channel applied, i.e. those followed by a sample (the controller also
    # answers the last estimate, whose command is never applied).
    last_sample = max(int(steps_of[name].max()) for name in SAMPLE_TOPICS
                      if name in steps_of and steps_of[name].size)
    n_steps = max(1, min(int(steps_of[contract.COMMAND.name].max()) + 1, last_sample))
    samples = n_steps + 1
    arrays = RunArrays(
        steps=n_steps, sample_period_s=sample_period_s, start_ns=start_ns,
        estimate=place(steps_of['estimate'], series['estimate'].values[:, :3], samples),
        command=place(steps_of['command'], series['command'].values[:, 0], n_steps),
        raw_command=None, setpoint_rad=np.zeros(samples), notes=notes, foreign_stamps=foreign)
    if 'truth' in series:
        arrays.truth = place(steps_of['truth'], series['truth'].values[:, :3], samples)
    if 'photodiode' in series:
        diode, steps = series['photodiode'], steps_of['photodiode']
        arrays.vd = place(steps, diode.column('vd', 0), samples)
        arrays.psi = place(steps, diode.column('psi', 1), samples)
        arrays.applied = place(steps, diode.column('applied_command', 2), samples)
    for name in (contract.TRUTH.name, contract.ESTIMATE.name):
        if name in series:
            in_run = (steps_of[name] >= 0) & (steps_of[name] <= n_steps)
            order = np.argsort(steps_of[name][in_run], kind='stable')
            rows = series[name].values[in_run][order, :3]
            bad = ~np.isfinite(rows).all(axis=1)
            steps = steps_of[name][in_run][order]
            arrays.nonfinite[name] = (int(bad.sum()), [(int(steps[a]), int(steps[b]))
                                                       for a, b in nonfinite_spans(rows)])
    _gap_reports(arrays, data, steps_of)
    return arrays, steps_of


def _setpoints(arrays: RunArrays, data: BagData, steps_of: Mapping[str, np.ndarray],
               scenario: Scenario | None) -> None:
    """r_k: as the controller reports it used it for estimate k (exact, also across a
    run-time schedule change), else from the schedule topic, else from the configuration."""
    samples, n_steps = arrays.steps + 1, arrays.steps
    schedule_series = data.series.get(contract.SETPOINT.name)
    has_topic = schedule_series is not None and schedule_series.stamps_ns.size > 0
    if has_topic:
        estimate = data.series[contract.ESTIMATE.name]
        activation = None
        if estimate.log_times_ns is not None and schedule_series.log_times_ns is not None:
            activation = (estimate.log_times_ns, steps_of[contract.ESTIMATE.name])
        arrays.setpoint_rad = setpoint_by_step(schedule_series, steps_of['setpoint'], samples,
                                               activation)
    arrays.schedule_setpoint = arrays.setpoint_rad if has_topic else None
    if arrays.controller_setpoint is not None and np.isfinite(
            arrays.controller_setpoint[:n_steps]).all():
        arrays.setpoint_rad = arrays.controller_setpoint.copy()
        arrays.setpoint_rad[n_steps:] = arrays.setpoint_rad[n_steps - 1]
        arrays.setpoint_source = contract.CONTROLLER_STEP.name
    elif has_topic:
        arrays.setpoint_source = 'set-point topic'
    else:
        schedule = (scenario or load_scenario()).setpoint
        arrays.setpoint_rad = np.array([schedule.value_at(k) for k in range(samples)])
        arrays.setpoint_source = 'configuration'
        arrays.notes.append(f'no set-point topic nor {contract.CONTROLLER_STEP.name}: set-point '
                            'schedule from the configuration')


def _controller_reports(arrays: RunArrays, data: BagData,
                        steps_of: Mapping[str, np.ndarray]) -> None:
    """The raw command and the set-point the controller reports for each estimate
    (``controller/step``)."""
    reports = data.series.get(contract.CONTROLLER_STEP.name)
    if reports is None or not reports.stamps_ns.size:
        return
    steps = steps_of[contract.CONTROLLER_STEP.name]
    arrays.controller_setpoint = place(steps, reports.column('setpoint'), arrays.steps + 1)
    raw = place(steps, reports.column('raw_command'), arrays.steps)
    arrays.raw_command = np.where(np.isfinite(raw), raw, arrays.command)


def to_step_units(data: BagData, sample_period_s: float) -> None:
    """The series of ``data`` (SI, as on the topics) in the paper's per-step units, in place
    and once (rad/s → rad/step, rad/s² → rad/step², by the contract's field kinds)."""
    if data.step_units:
        return
    for name, series in data.series.items():
        topic = contract.TOPICS_BY_NAME.get(name)
        if topic is not None and series.values.size:
            series.values = msgs.step_units(topic, series.labels, series.values,
                                            sample_period_s)
    data.step_units = True


def align(data: BagData, sample_period_s: float | None = None,
          scenario: Scenario | None = None) -> RunArrays:
    """Turn a decoded bag into per-step arrays (step index from the stamps).

    Parameters
    ----------
    data : BagData
    sample_period_s : float, optional
        Δ; default: :func:`sample_period`.
    scenario : Scenario, optional
        Fallback Δ and set-point schedule when the bag records neither.

    Raises
    ------
    ValueError
        If the estimate or command topic has no message.
    """
    for name in (contract.ESTIMATE.name, contract.COMMAND.name):
        if data.series[name].stamps_ns.size == 0:
            raise ValueError(f'bag {data.path}: topic {data.series[name].topic} has no message')
    notes: list[str] = []
    if sample_period_s is None:
        sample_period_s = sample_period(data, scenario, notes)
    to_step_units(data, sample_period_s)
    arrays, steps_of = _samples_and_commands(data, sample_period_s, notes)
    _controller_reports(arrays, data, steps_of)
    _setpoints(arrays, data, steps_of, scenario)
    return arrays
