"""``uwoc_sweep --graph-check N`` (issue 16 item 3, graph/sweep_check.py): grid points of the
sweep rerun through the two-robot lockstep ROS graph equal the in-process loop.

The graph runs in this process on the test's own ROS_DOMAIN_ID (the ``ros_domain_id``
fixture) with private discovery.
"""

from __future__ import annotations

import json

import pytest

from uwoc_ros.bag.field_metadata import SCENARIO_KEY, read_field_custom_data
from uwoc_ros.graph import sweep_check

#: A tiny grid: field.yaml at 3 m and 5 m (5 m is the scenario's own), 1 °/s, fading off.
TINY = ['--protocol', 'field', '--distance-m', '3,5', '--los-rate-deg-s', '1', '--fading',
        'off', '--water', 'clear_ocean', '--led-margin-db', '0', '--runs', '2', '--steps', '12',
        '--jobs', '1', '--no-progress']


def test_spread_takes_first_and_last():
    assert sweep_check.spread(10, 1) == [0]
    assert sweep_check.spread(10, 2) == [0, 9]
    assert sweep_check.spread(10, 3) == [0, 4, 9]
    assert sweep_check.spread(3, 7) == [0, 1, 2]
    assert sweep_check.spread(5, 0) == []


def test_the_sweep_gets_its_own_arguments():
    assert sweep_check.sweep_argv(['--runs', '3', '--graph-check', '2', '--graph-check-steps=5',
                                   '--quick']) == ['--runs', '3', '--quick']


@pytest.mark.graph
def test_graph_check_reruns_grid_points_through_the_graph(tmp_path, ros_domain_id, capsys):
    """2 grid points × 2 agents × 1 run of 12 samples: every rerun equals the in-process loop
    (record and figures, largest relative difference 0), the graph ran each point's own
    scenario (robot B at 3 m, then 5 m, in the bag's stored scenario)."""
    out = tmp_path / 'out'
    code = sweep_check.main([*TINY, '--agent', 'oracle', '--agent', 'scanning_p',
                             '--out', str(out), '--graph-check', '2'])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert ('graph check: 2 grid points x 1 run, 4 graph runs; largest relative difference '
            'graph vs in-process: record 0.0e+00, figures 0.0e+00') in printed
    document = json.loads((out / 'graph_check.json').read_text())
    rows = document['rows']
    assert [(row['distance_m'], row['agent']) for row in rows] == [
        (3.0, 'oracle'), (3.0, 'scanning_p'), (5.0, 'oracle'), (5.0, 'scanning_p')]
    assert all(row['record_difference'] == 0.0 and row['steps'] == 12 for row in rows)
    for row in rows:
        stored = json.loads(read_field_custom_data(row['bag'])[SCENARIO_KEY])
        assert stored['field.robot_b.motion.position_m'][0] == pytest.approx(row['distance_m'])
        assert stored['field.fading.enabled'] is False


@pytest.mark.parametrize('argv, says', [
    (['--graph-check', '-1'], '--graph-check must be >= 0, got -1'),
    (['--graph-check', '1', '--graph-check-steps', '0'], '--graph-check-steps must be >= 1'),
], ids=['negative-count', 'zero-steps'])
def test_bad_graph_check_options_one_line_exit_2(tmp_path, capsys, argv, says):
    assert sweep_check.main([*TINY, *argv, '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err
    assert not (tmp_path / 'o').exists()


def test_a_graph_rerun_that_differs_fails_the_sweep(tmp_path, monkeypatch, capsys):
    """A rerun whose record differs by more than the tolerance: printed, exit 1 (the graph
    replaced by a stand-in that reports a difference of 1e-6)."""
    from pathlib import Path

    from uwoc_ros.graph import field_check

    def differing(files, agent, bag_dir, steps=None, run_index=0, timeout_s=0.0):
        return field_check.CheckedRun(agent, Path(bag_dir), {}, {}, 1e-6, 0.0, 0.1)

    monkeypatch.setattr(field_check, 'check_run', differing)
    code = sweep_check.main([*TINY, '--agent', 'oracle', '--out', str(tmp_path / 'o'),
                             '--graph-check', '1'])
    assert code == 1
    assert 'record 1.0e-06, figures 0.0e+00 (tolerance 1e-09)' in capsys.readouterr().out
