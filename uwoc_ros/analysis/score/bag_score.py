"""Scoring one bag: read, align, the core's figures and the health figures, with context."""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
import time
from typing import Any

import numpy as np

from uwoc_ros.analysis.score.align import (
    RunArrays,
    align,
    format_spans,
    nonfinite_spans,
    step_indices,
)
from uwoc_ros.analysis.score.figures import (
    fault_events,
    health,
    parse_window,
    planned_steps,
    reacquire_figures,
    recorded_u_max_values,
    recorded_vmin,
    score_arrays,
    setpoint_mismatches,
)
from uwoc_ros.analysis.score.read import BagData, read_bag_data
from uwoc_ros.contract import topics as contract
from uwoc_ros.core.schema import Scenario
from uwoc_ros.core.world.link import minimum_voltage_v
from uwoc_ros.params import load_scenario


@dataclass
class BagScore:
    """The score of one bag: flat figures plus context for the report."""

    bag: str
    figures: dict[str, float]
    topic_gaps: dict[str, dict[str, int]]
    truncated: bool
    reason: str
    notes: list[str]
    sources: dict[str, str]
    elapsed_s: float = 0.0
    arrays: RunArrays | None = None
    foreign: dict[str, dict[str, int]] = field(default_factory=dict)

    @property
    def reacquire(self) -> str:
        """``never`` (a fault not re-acquired), ``reacquired``, ``no fault`` or ``no truth``."""
        value = self.figures.get('reacquire_time_s', math.nan)
        if math.isinf(value):
            return 'never'
        if math.isfinite(value):
            return 'reacquired'
        return 'no fault' if not self.figures.get('reacquire_events') else 'no truth'

    def as_json(self) -> dict[str, Any]:
        """JSON-ready mapping (NaN → null, a time never reached → ``"never"``)."""
        return {'bag': self.bag, 'truncated': self.truncated, 'truncation_reason': self.reason,
                'notes': self.notes, 'sources': self.sources, 'reacquire': self.reacquire,
                'figures': {k: _json_number(v, k) for k, v in self.figures.items()},
                'topics': self.topic_gaps, 'foreign_messages': self.foreign,
                'elapsed_s': self.elapsed_s}


def _json_number(value: float, key: str = '') -> float | str | None:
    """A figure for JSON and CSV: NaN (not available) → None; +inf → ``"never"`` for a time
    (``*_time_s``, a state never reached), else ``"inf"``."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    if isinstance(value, float) and math.isinf(value):
        return 'never' if key.endswith('_time_s') and value > 0 else str(value)
    return value


def _health_notes(data: BagData, arrays: RunArrays) -> list[str]:
    """Notes on what the figures do not show: foreign or malformed messages skipped, stamps
    not of the run, messages after the run, non-finite truth or estimates, gaps of the
    transmitter's motion report."""
    notes = []
    if len(data.files) > 1:
        names = ', '.join(path.name for path in data.files)
        notes.append(f'bag of {len(data.files)} split files ({names}; a restarted recorder '
                     'continues its bag): read as one run')
    for topic, counts in data.rejected.items():
        reasons = ', '.join(f'{reason} {count}' for reason, count in counts.items())
        notes.append(f'{topic}: {sum(counts.values())} foreign or malformed message(s) '
                     f'skipped ({reasons})')
    for name, count in arrays.foreign_stamps.items():
        notes.append(f'{data.series[name].topic}: {count} message(s) with a stamp not of the '
                     'run (before t_0, off the sample grid, or far after the end) not scored')
    for topic, gaps in arrays.topic_gaps.items():
        if gaps.get('after_run'):
            notes.append(f'{topic}: {gaps["after_run"]} message(s) after the run\'s last step '
                         'not counted (e.g. safe commands while the channel drained)')
    for name, (count, spans) in arrays.nonfinite.items():
        if count:
            notes.append(f'{name}: {count} samples not finite (NaN/Inf) at steps '
                         f'{format_spans(spans)}; figures of {name} skip them')
    motion = data.series.get(contract.TRANSMITTER_MOTION.name)
    gaps = arrays.topic_gaps.get(motion.topic) if motion is not None else None
    if gaps and gaps['missing']:
        steps = np.unique(step_indices(motion.stamps_ns, arrays.start_ns,
                                       arrays.sample_period_s))
        present = np.zeros(gaps['last_step'] + 1, dtype=bool)
        present[steps[(steps >= 0) & (steps <= gaps['last_step'])]] = True
        notes.append(f'{motion.topic}: {gaps["missing"]} step(s) without a motion report at '
                     f'steps {format_spans(nonfinite_spans(np.where(present, 0.0, np.nan)))} '
                     '(transmitter restarted or lost)')
    return notes


def _bounds(data: BagData, scenario: Scenario, u_max: float | None, vmin_v: float | None,
            sources: dict[str, str]) -> tuple[float, float]:
    """u_max and Vmin: given, else recorded, else the configuration's (``sources`` says which)."""
    if u_max is None:
        recorded = recorded_u_max_values(data)
        u_max = recorded[0] if recorded else scenario.controller.u_max
        sources['u_max'] = (contract.CONTROLLER_STEP.name if recorded
                           else 'configuration')
        if len(recorded) > 1:
            sources['u_max'] += (' (changed during the run: '
                                 + ' → '.join(f'{v:g}' for v in recorded)
                                 + '; violations counted against the first)')
    else:
        sources['u_max'] = 'command line'
    if vmin_v is None:
        vmin_v, source = recorded_vmin(data.link, scenario)
        if vmin_v is None:
            vmin_v, source = minimum_voltage_v(scenario.link), 'configuration link budget'
        sources['vmin_v'] = source
    else:
        sources['vmin_v'] = 'command line'
    return u_max, vmin_v


def score_bag(path: str | Path, *, u_max: float | None = None, vmin_v: float | None = None,
              window_s: str | None = None, sample_period_s: float | None = None,
              namespace: str | None = None, scenario: Scenario | None = None) -> BagScore:
    """Score one bag.

    Parameters
    ----------
    path : path-like
        Bag directory or ``.mcap`` file.
    u_max, vmin_v : float, optional
        Override what the bag records (else the configuration's).
    window_s : str, optional
        ``'START_S:END_S'`` for the windowed RMSE.
    sample_period_s : float, optional
        Δ (default: recorded or inferred).
    namespace : str, optional
        Pair to score in a bag holding several.
    scenario : Scenario, optional
        Fallback parameters (default ``config/paper.yaml``).

    Raises
    ------
    ValueError
        Naming the bag, topic or key at fault.
    """
    started = time.perf_counter()
    scenario = scenario or load_scenario()
    data = read_bag_data(path, namespace)
    arrays = align(data, sample_period_s, scenario)
    sources = {'setpoint': arrays.setpoint_source}
    u_max, vmin_v = _bounds(data, scenario, u_max, vmin_v, sources)
    figures = score_arrays(arrays, u_max, vmin_v, parse_window(window_s,
                                                                arrays.sample_period_s))
    figures['u_max'] = u_max
    figures['vmin_v'] = vmin_v
    figures['sample_period_s'] = arrays.sample_period_s
    figures['duration_s'] = arrays.steps * arrays.sample_period_s
    figures.update(health(data))
    figures['missing_messages'] = float(sum(g['missing'] for g in arrays.topic_gaps.values()))
    figures['setpoint_mismatch_steps'] = setpoint_mismatches(arrays)
    figures['duplicate_messages'] = float(sum(g['duplicates']
                                              for g in arrays.topic_gaps.values()))
    figures['foreign_messages'] = float(sum(sum(c.values()) for c in data.rejected.values()))
    figures['foreign_stamps'] = float(sum(arrays.foreign_stamps.values()))
    figures['after_run_messages'] = float(sum(g['after_run'] for g in arrays.topic_gaps.values()))
    figures['truth_nonfinite_samples'] = float(arrays.nonfinite.get('truth', (0, []))[0]) \
        if arrays.truth is not None else math.nan
    notes = list(arrays.notes) + _health_notes(data, arrays)
    reacquire, reacquire_notes = reacquire_figures(arrays, fault_events(data, arrays))
    figures.update(reacquire)
    notes += reacquire_notes
    planned = planned_steps(data)
    figures['planned_steps'] = math.nan if planned is None else float(planned)
    if planned is not None and arrays.steps < planned:
        notes.append(f'run incomplete: {arrays.steps} of {planned} planned steps recorded')
    if data.truncated:
        notes.append(f'bag truncated ({data.reason}): recovered on the fly up to step '
                     f'{arrays.steps} (t = {arrays.steps * arrays.sample_period_s:.1f} s), the '
                     'input left as it is; `uwoc_bag recover` (or --recover) rewrites it as a '
                     'complete bag')
    for topic_name in ('truth', 'photodiode', 'setpoint'):
        if topic_name not in data.series:
            notes.append(f'no {topic_name} topic: its figures are n/a')
    return BagScore(str(path), figures, arrays.topic_gaps, data.truncated, data.reason, notes,
                    sources, time.perf_counter() - started, arrays, data.rejected)
