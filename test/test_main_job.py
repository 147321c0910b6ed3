"""The main job's field table (issue 14 DoD: the paper table stays, the field scenario's
follows it); in-process, so no ROS graph is started."""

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
