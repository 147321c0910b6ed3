"""Two-robot field graph runs checked against the in-process loop (issues 14 and 16).

One run of an agent pair through the lockstep field graph (:mod:`uwoc_ros.graph.field_graph`,
in this process, discovery private to it), its bag scored as ``uwoc_field_score`` scores it
(:mod:`uwoc_ros.analysis.field_bag`: the scenario stored in the bag, checked against the
params files), and the same run (run index, samples) of the in-process loop
(:func:`uwoc_ros.core.field_loop.run_field`) scored alike; the largest relative difference of
the record and of the figures says graph = in-process. Used by the main job's field table
(:func:`graph_field_table`, every controller pair that applies to ``config/field.yaml``) and
by ``uwoc_sweep --graph-check`` (:mod:`uwoc_ros.graph.sweep_check`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from pathlib import Path
import sys
import time

#: Samples of each main-job field graph run (30 s of field.yaml; README states the wall time).
MAIN_JOB_GRAPH_STEPS = 300
#: Longest wall time of one field graph run of the main job [s].
GRAPH_TIMEOUT_S = 600.0


@dataclass
class CheckedRun:
    """One graph run of an agent pair and the in-process run it is checked against."""

    agent: str
    bag_dir: Path
    graph: dict[str, float]
    in_process: dict[str, float]
    record_difference: float
    figures_difference: float
    wall_s: float


def check_run(files: Sequence[str], agent: str, bag_dir: Path, steps: int | None = None,
              run_index: int = 0, timeout_s: float = GRAPH_TIMEOUT_S) -> CheckedRun:
    """Run ``agent`` through the lockstep field graph of the scenario ``files`` (one process,
    private discovery), score its bag, and compare it with the in-process run.

    Raises
    ------
    ValueError
        For a bad scenario or agent, or a graph run that did not complete (one line).
    """
    from uwoc_ros.analysis.field_bag import (
        bag_scenario,
        figures_difference,
        record_difference,
        record_from_bag,
    )
    from uwoc_ros.analysis.field_sim import load_field_config
    from uwoc_ros.core.control.agent_pairs import make_agent_pair
    from uwoc_ros.core.field_loop import run_field
    from uwoc_ros.core.field_scoring import score_field
    from uwoc_ros.graph.field_graph import run_field_graph
    from uwoc_ros.params import load_params

    started = time.perf_counter()
    result = run_field_graph(files, agent, steps, run_index, 'lockstep', bag_dir, timeout_s,
                             private=True)
    if not result.complete:
        missing = f' (missing {", ".join(result.missing)})' if result.missing else ''
        raise ValueError(f'field graph of {agent} ended before its last sample{missing}; '
                         f'bag {bag_dir}')
    config, _, _ = bag_scenario(bag_dir, files)
    graph_record = record_from_bag(bag_dir, config, agent)
    reference_config, waypoints = load_field_config(load_params(files), files)
    reference = run_field(reference_config, make_agent_pair(agent, reference_config),
                          [run_index], steps=steps, waypoints=waypoints, agent_name=agent)
    graph_scores = score_field(graph_record, config.scoring)
    reference_scores = score_field(reference, reference_config.scoring)
    return CheckedRun(agent, Path(bag_dir), graph_scores, reference_scores,
                      record_difference(graph_record, reference),
                      figures_difference(graph_scores, reference_scores),
                      time.perf_counter() - started)


def field_agents(path: str | Path) -> tuple[list[str], dict[str, str]]:
    """The registered agent pairs that apply to the scenario at ``path`` (registration
    order), and those that do not, with why."""
    from uwoc_ros.analysis.field_sim import load_field_config
    from uwoc_ros.core.control.agent_pairs import agent_pair_names, get_agent_pair
    from uwoc_ros.params import load_params

    config, _ = load_field_config(load_params([path]), [path])
    applied, skipped = [], {}
    for name in agent_pair_names():
        reason = get_agent_pair(name).not_applicable(config)
        if reason is None:
            applied.append(name)
        else:
            skipped[name] = reason
    return applied, skipped


def format_difference(value: float) -> str:
    """A relative difference as the tables print it."""
    return 'inf' if math.isinf(value) else f'{value:.1e}'


def graph_field_table(path: str | Path, out_dir: Path, steps: int = MAIN_JOB_GRAPH_STEPS,
                      agents: Sequence[str] | None = None, run_index: int = 0,
                      stream=sys.stderr) -> tuple[str, list[str]]:
    """The main job's field table from the bags of the two-robot graph: one lockstep run
    (``run_index``, ``steps`` samples) per agent pair (default: every pair that applies to
    the scenario), its bag under ``out_dir/<agent>``, the short rows of the field table
    (:data:`~uwoc_ros.analysis.field_sim.MAIN_JOB_ROWS`) scored from the bags, and two rows
    against the in-process run of the same run: the largest relative difference of the
    record and of the figures. Progress and wall times go to ``stream``.

    Returns
    -------
    (str, list of str)
        The table with its heading lines, and the failures (one line each; their agents are
        left out of the table).
    """
    from uwoc_ros.analysis.field_sim import MAIN_JOB_ROWS, format_field_table

    names, skipped = field_agents(path) if agents is None else (list(agents), {})
    runs, failures = [], []
    for index, name in enumerate(names):
        stream.write(f'[field {index + 1}/{len(names)}] {name}: lockstep two-robot graph, '
                     f'{steps} samples ...\n')
        stream.flush()
        try:
            run = check_run([str(path)], name, out_dir / name, steps, run_index)
        except ValueError as error:
            failures.append(f'field graph {name}: {" ".join(str(error).split())}')
            continue
        stream.write(f'    {run.wall_s:.1f} s wall (graph, bag scoring and in-process '
                     f'check), bag {run.bag_dir}\n')
        runs.append(run)
    if not runs:
        return '', failures
    table = format_field_table({run.agent: run.graph for run in runs}, MAIN_JOB_ROWS)
    widths = [len(cell) for cell in table.splitlines()[1].split('  ')]
    rows = [('graph vs in-process: record', [format_difference(r.record_difference)
                                             for r in runs]),
            ('graph vs in-process: figures', [format_difference(r.figures_difference)
                                              for r in runs])]
    lines = ['  '.join([label.ljust(widths[0]),
                        *(cell.rjust(width) for cell, width in zip(cells, widths[1:]))])
             for label, cells in rows]
    heading = (f'field scenario: {Path(path).name} through the two-robot ROS graph (lockstep, '
               f'one process), run {run_index}, {steps} samples per controller pair, scored '
               f'from the bags (uwoc_field_score); last rows: largest relative difference '
               f'to the in-process loop on the same run')
    not_run = ''.join(f'\nnot run: {name} ({reason})' for name, reason in skipped.items())
    return heading + '\n' + table + '\n' + '\n'.join(lines) + not_run, failures
