"""The main job's field table (issue 14 DoD: the paper table stays, the field scenario's
follows it); in-process, so no ROS graph is started."""

import pytest

from uwoc_ros.analysis.field_sim import MAIN_JOB_AGENTS, main_job_field_table
from uwoc_ros.graph import main_job
from uwoc_ros.params import config_dir


def test_the_field_table_follows_the_paper_table(capsys):
    assert main_job.main(['--in-process', '-c', 'p', '--field-runs', '3']) == 0
    out = capsys.readouterr().out
    paper, field = out.index('RMSE x̂2'), out.index('field scenario: field.yaml, 3 runs')
    assert paper < field
    assert 'availability both, after lock' in out[field:]
    assert all(name in out[field:].splitlines()[1] for name in MAIN_JOB_AGENTS)
    assert main_job.main(['--in-process', '-c', 'p', '--field-runs', '0']) == 0
    assert 'field scenario' not in capsys.readouterr().out


def test_bad_field_runs_are_refused_in_one_line(capsys):
    assert main_job.main(['--in-process', '-c', 'p', '--field-runs', '-1']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ['uwoc_main: --field-runs must be >= 0, got -1']


def test_the_field_table_is_the_oracle_ceiling():
    table = main_job_field_table(config_dir() / 'field.yaml', 4)
    rows = {line[:33].strip(): line[33:].split() for line in table.splitlines()[3:]}
    oracle, frozen = (float(v.rstrip('%')) for v in rows['availability a_to_b, after lock'])
    assert oracle > 90.0 and frozen == 0.0


@pytest.mark.graph
def test_the_field_graph_table_is_scored_from_the_bags(tmp_path, ros_domain_id, capsys):
    """Issue 16 DoD: the main job's field table for the controllers from bags of the
    two-robot graph, beside the in-process run: both difference rows print 0."""
    from uwoc_ros.analysis.field_bag import main as score_main
    from uwoc_ros.graph.field_check import field_agents, graph_field_table

    applied, skipped = field_agents(config_dir() / 'field.yaml')
    assert {'oracle', 'frozen', 'scanning_mpc', 'scanning_lqr', 'scanning_pid',
            'scanning_p'} <= set(applied)
    assert not set(applied) & set(skipped)
    table, failures = graph_field_table(config_dir() / 'field.yaml', tmp_path, 20,
                                        ['oracle', 'scanning_p'])
    assert failures == []
    lines = table.splitlines()
    assert lines[1].split() == ['figure', 'oracle', 'scanning_p']
    rows = {line[:33].strip(): line[33:].split() for line in lines[3:]}
    assert rows['graph vs in-process: record'] == ['0.0e+00', '0.0e+00']
    assert rows['graph vs in-process: figures'] == ['0.0e+00', '0.0e+00']
    # the figures are the scorer's, read from each bag alone
    capsys.readouterr()
    assert score_main([str(tmp_path / 'scanning_p')]) == 0
    scored = {line[:33].strip(): line[33:].split()
              for line in capsys.readouterr().out.splitlines()[3:]}
    for label in ('availability a_to_b', 'error a: mean of last 20 % [°]',
                  'measured BER b_to_a'):
        assert rows[label][1] == scored[label][0], label


def test_bad_field_graph_steps_are_refused_in_one_line(capsys):
    assert main_job.main(['--in-process', '-c', 'p', '--field-graph-steps', '-2']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ['uwoc_main: --field-graph-steps must be >= 0, got -2']


@pytest.mark.graph
@pytest.mark.slow
def test_the_main_job_prints_the_field_graph_table_between_its_tables(tmp_path, ros_domain_id,
                                                                      capsys):
    """``uwoc_main -c p --field-graph-steps 10 --field-runs 2``: the paper table from the
    graph, then the field table of every field controller pair from the bags of the
    two-robot graph (each equal to the in-process run), then the in-process Monte Carlo."""
    from uwoc_ros.graph.field_check import field_agents

    code = main_job.main(['-c', 'p', '--runs-dir', str(tmp_path), '--field-graph-steps', '10',
                          '--field-runs', '2'])
    out = capsys.readouterr().out
    assert code == 0, out
    paper = out.index('lockstep ROS graph')
    graph = out.index('field scenario: field.yaml through the two-robot ROS graph')
    monte_carlo = out.index('field scenario: field.yaml, 2 runs')
    assert paper < graph < monte_carlo
    lines = out[graph:monte_carlo].splitlines()
    applied, _ = field_agents(config_dir() / 'field.yaml')
    assert lines[1].split() == ['figure', *applied]
    rows = {line[:33].strip(): line[33:].split() for line in lines[3:]}
    assert rows['graph vs in-process: record'] == ['0.0e+00'] * len(applied)
    assert rows['graph vs in-process: figures'] == ['0.0e+00'] * len(applied)
    run_dir = next(tmp_path.iterdir())
    assert sorted(p.name for p in (run_dir / 'field').iterdir()) == sorted(applied)
