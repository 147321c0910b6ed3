"""Score a two-robot field graph's bag in the field's terms (issue 14 items 8 and 9).

``uwoc_field_score BAG [--params config/field.yaml]... [--agent NAME]`` reads the bag (decoded
by rosbags: :mod:`uwoc_ros.bag.reader`), rebuilds the per-sample record of the run
(:class:`uwoc_ros.core.field_loop.FieldRecord`, one run) from ``/robot_{a,b}/truth``,
``/robot_{a,b}/photodiode`` and ``/world/link`` (:mod:`uwoc_ros.contract.field_topics`) and
prints the field table of :func:`uwoc_ros.core.field_scoring.score_field`, the same table
``uwoc_sim`` prints in-process. The scenario (Δ, the FEC limit and the scoring definitions)
is the one the recorder stored in the bag (:mod:`uwoc_ros.bag.field_metadata`); ``--params``
files are checked against it (a different scenario is refused). A bag without a stored
scenario (recorded before it was stored) needs ``--params``.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
import json
import math
from pathlib import Path
import sys

import numpy as np

from uwoc_ros.bag.field_metadata import (
    AGENT_KEY,
    SCENARIO_KEY,
    read_field_custom_data,
    scenario_json,
)
from uwoc_ros.bag.reader import read_bag
from uwoc_ros.contract import field_messages as fm
from uwoc_ros.contract import field_topics as ft
from uwoc_ros.core.field_loop import FieldRecord
from uwoc_ros.core.field_scoring import score_field
from uwoc_ros.core.world.field_schema import FieldConfig, field_config_from_params
from uwoc_ros.params import load_params

_TRUTH = {'pointing_error_rad': 'pointing_error', 'scan_centre_error_rad': 'scan_centre_error'}


def _series(bag: Path, start_ns: int | None, period_ns: int) -> tuple[dict, int]:
    """{topic: {k: msg}} of the scored topics and t_0 (the first truth stamp if not given)."""
    names = [*ft.TRUTH.full_names(), *ft.PHOTODIODE.full_names(), *ft.LINK.full_names()]
    messages = [(topic, msg) for topic, _, _, msg in read_bag(bag, names)]
    if start_ns is None:
        stamps = [fm.stamp_of(msg) for topic, msg in messages if topic in names[:2]]
        if not stamps:
            raise ValueError(f'{bag}: no {ft.TRUTH.name} messages: not a field graph bag')
        start_ns = min(stamps)
    series: dict[str, dict[int, object]] = {name: {} for name in names}
    for topic, msg in messages:
        k, rest = divmod(fm.stamp_of(msg) - start_ns, period_ns)
        if rest or k in series[topic]:
            raise ValueError(f"{bag}: {topic} stamps are not t_0 + k Δ with the scenario's Δ = "
                             f'{period_ns / 1e9:g} s (a bag of another scenario?)')
        series[topic][k] = msg
    return series, start_ns


def record_from_bag(bag: str | Path, config: FieldConfig, agent: str = '',
                    start_ns: int | None = None) -> FieldRecord:
    """The run of a field graph's bag as a :class:`FieldRecord` (R = 1).

    Raises
    ------
    ValueError
        If a sample of a scored topic is missing (naming the topic and the sample).
    """
    bag = Path(bag)
    period_ns = int(round(config.sample_period_s * 1e9))
    series, _ = _series(bag, start_ns, period_ns)
    samples = max(len(s) for s in series.values())
    for topic, steps in series.items():
        lost = sorted(set(range(samples)) - set(steps))
        if lost:
            raise ValueError(f'{bag}: {topic} lacks samples {lost[:5]}'
                             f'{" ..." if len(lost) > 5 else ""} of 0 … {samples - 1}')
    shape = (samples, 2, 1)
    arrays = {name: np.empty(shape) for name in (
        'pointing_error_rad', 'scan_centre_error_rad', 'vd_v', 'gimbal_limited', 'window_ber',
        'mean_power_w', 'snr_db')}
    arrays['gimbal_angle_rad'] = np.empty(shape + (2,))
    arrays['gimbal_accel_rad_per_s2'] = np.empty(shape + (2,))
    arrays['bit_errors'] = np.empty(shape, dtype=np.int64)
    arrays['delivered'] = np.empty(shape, dtype=bool)
    truth_topics, photodiode_topics = ft.TRUTH.full_names(), ft.PHOTODIODE.full_names()
    link_topic = ft.LINK.full_names()[0]
    bits = 0
    for k in range(samples):
        for i in (0, 1):
            truth = fm.unpack_truth(series[truth_topics[i]][k])
            for key, name in _TRUTH.items():
                arrays[key][k, i, 0] = truth[name]
            arrays['gimbal_angle_rad'][k, i, 0] = (truth['gimbal_pan'], truth['gimbal_tilt'])
            arrays['gimbal_accel_rad_per_s2'][k, i, 0] = (truth['accel_pan'],
                                                          truth['accel_tilt'])
            arrays['gimbal_limited'][k, i, 0] = truth['limited_substeps']
            arrays['vd_v'][k, i, 0] = fm.unpack_photodiode(series[photodiode_topics[i]][k])[0]
        link = fm.unpack_link(series[link_topic][k])
        bits = int(link['bits'])
        for d, direction in enumerate(fm.LINK_DIRECTIONS):
            arrays['bit_errors'][k, d, 0] = int(link[f'{direction}_bit_errors'])
            arrays['window_ber'][k, d, 0] = link[f'{direction}_window_ber']
            arrays['delivered'][k, d, 0] = link[f'{direction}_delivered'] > 0.5
            arrays['mean_power_w'][k, d, 0] = link[f'{direction}_mean_power']
            arrays['snr_db'][k, d, 0] = link[f'{direction}_snr']
    return FieldRecord(agent=agent, run_indices=np.zeros(1, dtype=int),
                       sample_period_s=config.sample_period_s, bits_per_sample=bits,
                       fec_ber_limit=config.fec_ber_limit, **arrays)


#: The arrays of a :class:`FieldRecord` a graph's bag holds (what graph = in-process compares).
RECORD_ARRAYS = ('pointing_error_rad', 'scan_centre_error_rad', 'vd_v', 'gimbal_angle_rad',
                 'gimbal_accel_rad_per_s2', 'gimbal_limited', 'bit_errors', 'window_ber',
                 'delivered', 'mean_power_w', 'snr_db')


def relative_difference(a, b) -> float:
    """Largest |a − b| / max(|b|, tiny) elementwise; equal values (inf, NaN too) count 0, and
    arrays of different shapes (a run cut short) count inf."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return math.inf
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    with np.errstate(invalid='ignore'):
        diff = np.abs(a - b) / np.maximum(np.abs(b), np.finfo(float).tiny)
    diff = np.where(same, 0.0, np.nan_to_num(diff, nan=math.inf, posinf=math.inf))
    return float(np.max(diff)) if diff.size else 0.0


def record_difference(graph: FieldRecord, reference: FieldRecord) -> float:
    """Largest relative difference (:func:`relative_difference`) over every recorded array
    of two records of the same run: a graph's bag against the in-process loop."""
    return max(relative_difference(getattr(graph, name), getattr(reference, name))
               for name in RECORD_ARRAYS)


def figures_difference(graph: Mapping[str, float], reference: Mapping[str, float]) -> float:
    """Largest relative difference over the numeric figures of two field tables (a figure
    in one only counts inf)."""
    worst = 0.0
    for key in set(graph) | set(reference):
        if key not in graph or key not in reference:
            return math.inf
        worst = max(worst, relative_difference(graph[key], reference[key]))
    return worst


def score_bag(bag: str | Path, config: FieldConfig, agent: str = '') -> dict[str, float]:
    """The field figures of a field graph's bag."""
    return score_field(record_from_bag(bag, config, agent), config.scoring)


def bag_scenario(bag: str | Path, files: Sequence[str] = ()) -> tuple[FieldConfig, str, str]:
    """The scenario to score ``bag`` with: (config, where it came from, the stored agent).

    The bag's stored scenario; ``files`` (``--params``), when given, must give the same
    merged parameters. A bag without a stored scenario is scored with ``files``.

    Raises
    ------
    ValueError
        One line: no scenario (neither stored nor given), or ``files`` differ from the stored
        scenario (naming the first differing keys).
    """
    stored = read_field_custom_data(bag)
    agent = stored.get(AGENT_KEY, '')
    if SCENARIO_KEY not in stored:
        if not files:
            raise ValueError(f'{bag}: the bag stores no scenario (recorded before the field '
                             'recorder stored it): give its --params')
        return (field_config_from_params(load_params(files), ', '.join(files)),
                ', '.join(files), agent)
    flat = json.loads(stored[SCENARIO_KEY])
    if files:
        given = json.loads(scenario_json(load_params(files)))
        differ = sorted(key for key in set(flat) | set(given) if flat.get(key) != given.get(key))
        if differ:
            raise ValueError(f'{bag}: --params {", ".join(files)} differ from the scenario '
                             f'stored in the bag in {", ".join(differ[:5])}'
                             f'{" ..." if len(differ) > 5 else ""}')
    return field_config_from_params(flat, f'{bag} (stored scenario)'), 'stored in the bag', agent


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: print the field table of a field graph's bag (exit 2 with one line on bad input)."""
    from uwoc_ros.analysis.field_sim import format_field_table

    parser = argparse.ArgumentParser(prog='uwoc_field_score', description=__doc__.splitlines()[0])
    parser.add_argument('bag', help='bag directory of a field graph run')
    parser.add_argument('--params', action='append', default=[],
                        help='scenario params file(s) of the run: checked against the '
                        'scenario stored in the bag (needed only for a bag without one)')
    parser.add_argument('--agent', help="the column name of the table (default the bag's "
                        "agent, else 'graph')")
    args = parser.parse_args(argv)
    try:
        config, where, stored_agent = bag_scenario(args.bag, args.params)
        agent = args.agent or stored_agent or 'graph'
        scores = score_bag(args.bag, config, agent)
    except (ValueError, OSError) as error:
        print(f'uwoc_field_score: {" ".join(str(error).split())}', file=sys.stderr)
        return 2
    print(f'bag: {args.bag} (scenario {where}; 1 run × {scores["steps"]} steps)')
    print(format_field_table({agent: scores}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
